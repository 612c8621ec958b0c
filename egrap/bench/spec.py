"""What a bench runs: the families, the trials of each with their seeds, the faults, and the jobs
(one teardown per condition of a trial, plus a detection pass), all checked before any work.

A trial is one device of one family with one seed. Its conditions share that seed (the same drive,
the same fault stream as far as the runs coincide):

- ``recovery``: the paper's kinds of faults injected, recovery on (Table 5 with recovery, and the
  layer times, L1 fine alignment and schedule quality);
- ``no_recovery``: the same faults, no retries and no re-scan recoveries (Table 5's baseline);
- ``coarse_only``: the same faults, recovery on, fine alignment skipped (Table 4, sim only);
- ``detection``: the detector on views of the trial's device and seed (Table 1, sim only).
"""
from __future__ import annotations

import random
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Any

from egrap.bench.default_faults import DEFAULT_FAULTS
from egrap.perception.backends import check_detector
from engine.errors import UsageError
from engine.fault_rates import parse_rates
from engine.pack.loader import load_pack
from engine.suggest import did_you_mean
from executors.kinematic.executor import FaultRates
from sim.faults import FAULTS
from sim.model import available_models

RUN_CONDITIONS = ("recovery", "no_recovery", "coarse_only")
DETECTION = "detection"
SIM_ONLY = ("coarse_only", DETECTION)


@dataclass(frozen=True)
class Job:
    """One unit of work: a condition of a trial (a teardown, or the detection pass)."""

    family: str
    index: int
    seed: int
    condition: str
    pack: str
    cell: str
    config: dict[str, Any] = field(default_factory=dict)  # the teardown's (egrap.teardown_run)
    views: int = 0          # detection: views per layer
    detector: str = ""      # detection: the detector's name

    @property
    def trial(self) -> str:
        return f"{self.family}-{self.index:02d}-s{self.seed}"


@dataclass(frozen=True)
class BenchSpec:
    pack: str
    families: tuple[str, ...]
    trials: int
    seed: int
    faults: tuple[str, ...]
    executor: str = "sim"
    cell: str = "paper_testbed"
    views: int = 2             # detection views per layer (0: no detection pass)
    detector: str = "torch"
    conditions: tuple[str, ...] = RUN_CONDITIONS
    scanner: str = "oracle"    # what the teardowns see through (detector: egrap teardown's default)
    align: str | None = "truth"  # how the sim measures their fine alignment (image: egrap teardown's default)

    def as_dict(self) -> dict[str, Any]:
        return {"pack": self.pack, "families": list(self.families), "trials": self.trials, "seed": self.seed,
                "faults": list(self.faults), "executor": self.executor, "cell": self.cell, "views": self.views,
                "detector": self.detector, "conditions": list(self.conditions), "scanner": self.scanner,
                "align": self.align}


def trial_seed(bench_seed: int, family: str, index: int) -> int:
    """The seed of trial ``index`` of ``family``: fixed by the bench's seed, the same on every machine."""
    return random.Random(f"egrap-bench:{bench_seed}:{family}:{index}").randrange(2**31)


def make_spec(pack: str, families: Sequence[str] | None, trials: int, seed: int, faults: Sequence[str] | None,
              executor: str = "sim", cell: str = "paper_testbed", views: int = 2, detector: str = "torch",
              scanner: str = "oracle", align: str | None = None) -> BenchSpec:
    """A checked spec: known families of the pack, at least one trial, faults the executor knows
    (``None``: the documented defaults), the conditions the executor can run.

    ``pack``, ``families`` (None: every model), ``trials``, ``seed``, ``faults``, ``executor``,
    ``cell``: what runs; ``views``, ``detector``: the detection pass; ``scanner``: what the teardowns see
    through (``oracle``, the sim's truth, or ``detector``, egrap teardown's default); ``align``:
    how the sim measures their fine alignment (None: ``truth`` on the sim, nothing elsewhere)."""
    if trials < 1:
        raise UsageError(f"--trials must be at least 1, got {trials}")
    if views < 0:
        raise UsageError(f"--views must be 0 (no detection pass) or more, got {views}")
    if executor not in DEFAULT_FAULTS:
        raise UsageError(f"no executor '{executor}' for a bench{did_you_mean(executor, list(DEFAULT_FAULTS))} "
                         f"(executors: {', '.join(DEFAULT_FAULTS)})")
    models = sorted(available_models(load_pack(pack)))
    chosen = list(families) if families else models
    if not chosen:
        raise UsageError(f"pack '{pack}' has no device models to bench")
    for family in chosen:
        if family not in models:
            raise UsageError(f"pack '{pack}' has no device family '{family}'{did_you_mean(family, models)} "
                             f"(families: {', '.join(models)})")
    if len(set(chosen)) != len(chosen):
        raise UsageError(f"--devices names a family twice: {', '.join(chosen)}")
    fault_items = tuple(DEFAULT_FAULTS[executor] if faults is None else faults)
    known = list(FAULTS) if executor == "sim" else [f.name for f in fields(FaultRates)]
    parsed = parse_rates(fault_items, known)  # a bad name or rate is refused here
    if len(parsed) != len(fault_items):
        raise UsageError(f"--fault names a fault twice: {', '.join(fault_items)}")
    conditions = tuple(c for c in RUN_CONDITIONS if executor == "sim" or c not in SIM_ONLY)
    if views and executor == "sim":  # the detection pass comes after the teardowns: refused before them
        check_detector(detector, {})
    return BenchSpec(pack, tuple(chosen), trials, seed, fault_items, executor, cell,
                     views if executor == "sim" else 0, detector, conditions, scanner,
                     (align or "truth") if executor == "sim" else align)


def fault_rates(spec: BenchSpec) -> dict[str, float]:
    return {item.partition("=")[0]: float(item.partition("=")[2]) for item in spec.faults}


def jobs(spec: BenchSpec) -> list[Job]:
    """Every job of the bench, trial by trial, each teardown's config checked as ``egrap teardown`` would."""
    from egrap.teardown_run import new_config  # the teardown's modules load when a bench is run

    out: list[Job] = []
    for family in spec.families:
        for index in range(spec.trials):
            seed = trial_seed(spec.seed, family, index)
            for condition in spec.conditions:
                config = new_config(spec.pack, family, seed, spec.cell, spec.executor, list(spec.faults),
                                    # by default the bench's teardowns see through the oracle and align from
                                    # the sim's truth plus noise: a tenth of the cost of the detector and frames
                                    scanner=spec.scanner, align=spec.align,
                                    coarse_only=condition == "coarse_only", recovery=condition != "no_recovery")
                out.append(Job(family, index, seed, condition, spec.pack, spec.cell, config))
            if spec.views:
                out.append(Job(family, index, seed, DETECTION, spec.pack, spec.cell, views=spec.views,
                               detector=spec.detector))
    return out

