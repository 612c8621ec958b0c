"""An edge of the part graph: ``source`` must go before ``target``, by these rules. A plain record
(no networkx), so the run's records and reports name edges without loading the graph."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True, order=True)
class Edge:
    source: str
    target: str
    rules: tuple[str, ...]
