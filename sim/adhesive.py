"""Adhesive under a part, as a device model gives it, and the state of one glued joint through a run.

A glued part resists being lifted, pried or pulled off until its adhesive lets go. It lets go when
it is cut while soft (a ``heat`` at or above its softening temperature, held at least ``heat_s``,
ended at most ``soft_for_s`` before the cut starts: the softening decays as the part cools), or,
for adhesive with pull tabs, when a ``pull`` on the part draws the tabs out. A cut of adhesive that
is not soft stalls the blade. Pure Python: the kinematic executor and the pybullet world keep one
joint per glued part and ask it the same questions.
"""
from __future__ import annotations

from dataclasses import dataclass

_EPS = 1e-9


@dataclass(frozen=True, slots=True)
class Adhesive:
    """The adhesive under a part: its hold (N), the temperature it softens at (°C), how long it
    stays soft once the heat ends (s), the heating it needs (s at that temperature) and whether
    pull tabs release it."""

    strength_n: float
    softens_at_c: float
    soft_for_s: float
    heat_s: float = 0.0
    pull_tabs: bool = False


@dataclass
class GlueJoint:
    """One glued part's adhesive through a run: the last heat that softened it, when it let go."""

    adhesive: Adhesive
    softened_until: float | None = None  # the softening heat's end plus soft_for_s
    released_at: float | None = None

    def heat(self, temperature_c: float, seconds: float, ended: float) -> bool:
        """A heat of ``seconds`` at ``temperature_c`` ended at ``ended``; whether it softened the glue."""
        if temperature_c + _EPS < self.adhesive.softens_at_c or seconds + _EPS < self.adhesive.heat_s:
            return False
        self.softened_until = ended + self.adhesive.soft_for_s
        return True

    def soft_at(self, at: float) -> bool:
        """Whether the glue is soft at ``at`` (heated enough, recently enough)."""
        return self.softened_until is not None and at <= self.softened_until + _EPS

    def holds(self, at: float) -> bool:
        """Whether the glue still holds its part at ``at``."""
        return self.released_at is None or self.released_at > at + _EPS

    def cut(self, started: float, ended: float) -> bool:
        """A cut from ``started`` to ``ended``: the glue lets go at ``ended`` if it was soft as the cut
        began; False (the blade stalls) if it still holds and is not soft."""
        if not self.holds(started):
            return True
        if not self.soft_at(started):
            return False
        self.released_at = ended
        return True

    def pull_tabs(self, at: float) -> bool:
        """A pull on the part at ``at``: adhesive with pull tabs lets go; whether it did."""
        if self.adhesive.pull_tabs and self.holds(at):
            self.released_at = at
            return True
        return False

    def why_hard(self, at: float) -> str:
        """Why a cut at ``at`` met hard adhesive, for the outcome's detail."""
        a = self.adhesive
        if self.softened_until is None:
            return f"never heated to {a.softens_at_c:g} °C for {a.heat_s:g} s"
        return (f"soft until {self.softened_until:.1f} s ({a.soft_for_s:g} s after its heat), "
                f"cut at {at:.1f} s")
