"""How each model material looks to the cameras: colour, and how often a depth pixel drops out on it."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Material:
    rgba: tuple[float, float, float, float]
    depth_dropout: float  # probability a depth pixel on it has no return (shiny metal scatters the pattern)
    metallic: bool


MATERIALS: dict[str, Material] = {
    "aluminium": Material((0.70, 0.71, 0.73, 1.0), 0.04, True),
    "steel": Material((0.50, 0.51, 0.53, 1.0), 0.10, True),
    "stainless_steel": Material((0.80, 0.81, 0.83, 1.0), 0.25, True),
    "platter_glass": Material((0.86, 0.87, 0.92, 1.0), 0.60, True),
    "fr4": Material((0.08, 0.38, 0.16, 1.0), 0.0, False),
    "plastic": Material((0.15, 0.15, 0.16, 1.0), 0.0, False),
}
FIXTURE = Material((0.25, 0.27, 0.30, 1.0), 0.0, False)
BIN = Material((0.20, 0.35, 0.60, 1.0), 0.0, False)
