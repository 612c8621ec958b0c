"""The model's objective: the shortest run."""
from __future__ import annotations

from egrap.cpsat.variables import Variables


def minimise_makespan(variables: Variables) -> None:
    """The run ends when its last piece or retreat does (``constraints`` bounds ``makespan`` by each)."""
    variables.model.minimize(variables.makespan)
