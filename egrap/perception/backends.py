"""Building a detector by name, through the registry, with the options the command line gives it."""
from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from pathlib import Path

from egrap.perception.registry import load_detector_registry
from engine.protocols.perception import Detector
from engine.protocols.plugins import check_options, options_for

log = logging.getLogger("egrap")


def make_detector(name: str, *, weights: Path | None = None, labels: Sequence[str] | None = None,
                  label_of_body: Mapping[int, str] | None = None, noise: str = "", seed: int = 0) -> Detector:
    """The registered detector ``name``, built by its ``from_options``.

    :param weights: its weights or model file (``--weights``), where the user gave one
    :param labels: the model's class names in its order (``--labels``)
    :param label_of_body: the sim's body ids to labels, on simulated frames (None on real ones)
    :param noise: the oracle's noise, as ``OracleNoise.parse`` reads it (``--noise``)
    :param seed: the run's seed
    What the user gave is refused by a detector that does not take it; ``label_of_body`` and
    ``seed`` go to those that take them.
    """
    registry = load_detector_registry()
    for problem in registry.problems:
        log.warning(problem)
    kind = registry.get(name)
    given = {"weights": weights, "labels": labels, "noise": noise}
    return kind.from_options(options_for(kind.options, given, {"label_of_body": label_of_body, "seed": seed}))


def check_detector(name: str, given: Mapping[str, object]) -> None:
    """Refuse, before any work, a detector ``name`` that is not registered, or an option the user
    ``given`` (set, not empty: ``weights``, ``labels``, ``noise``) that it does not take."""
    kind = load_detector_registry().get(name)
    check_options("detector", name, kind.options, given)
