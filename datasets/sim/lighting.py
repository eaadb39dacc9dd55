"""Room lighting: the presets (well-lit, low light, extreme low light) and how room light falls on surfaces.

Levels are irradiances in the projector's units (a median dot at 1 m and default power gives 1). `visible` is the
room light seen by the colour camera (and, through the D455's unfiltered stereo imagers, partly by the IR cameras);
`nir` is ambient 850 nm light (daylight, incandescent), seen by the IR cameras only.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from datasets.errors import InputError
from datasets.sim.pattern import POWER_MAX, POWER_REFERENCE


@dataclass(frozen=True)
class Lighting:
    """One lighting condition: ambient visible and NIR levels and the laser power (0–360)."""

    name: str
    visible: float
    nir: float
    emitter_power: float = POWER_REFERENCE

    def __post_init__(self) -> None:
        if not 0.0 <= self.emitter_power <= POWER_MAX:
            raise InputError(f"laser power {self.emitter_power} is outside 0–{POWER_MAX:.0f}")
        if self.visible < 0 or self.nir < 0:
            raise InputError(f"lighting {self.name!r}: ambient levels must be >= 0")


PRESETS: dict[str, Lighting] = {
    # office light: the IR image is mostly ambient and the dots look dim
    "well-lit": Lighting("well-lit", visible=1.0, nir=0.6),
    # low light: colour still usable but noisy; the dots dominate the IR image
    "ll": Lighting("ll", visible=0.03, nir=0.005),
    # extreme low light: colour mostly noise; IR lit only by the projector
    "ell": Lighting("ell", visible=0.0005, nir=0.0),
}


def lighting_preset(name: str, emitter_power: float | None = None) -> Lighting:
    """A preset by name, optionally with another laser power."""
    if name not in PRESETS:
        raise InputError(f"unknown lighting {name!r} (choose from {', '.join(PRESETS)})")
    preset = PRESETS[name]
    if emitter_power is None:
        return preset
    return Lighting(preset.name, preset.visible, preset.nir, float(emitter_power))


_SKY_SHARE = 0.4  # share of room light that arrives diffusely (interreflection); the rest comes from the lamps
_LAMP_REFERENCE_M = 1.8  # a lamp this far away, straight above a surface, contributes the full lamp share


def room_irradiance(points: np.ndarray, normals: np.ndarray, lights: np.ndarray) -> np.ndarray:
    """Room-light irradiance (N) per unit level at points with unit normals (3×N): a diffuse hemisphere term
    brighter on upward faces plus downward-facing ceiling lamps with cosine emission and 1/r² falloff (unshadowed).
    Multiply by Lighting.visible or Lighting.nir."""
    hemisphere = 0.6 + 0.4 * normals[2]
    lamps = np.zeros(points.shape[1], np.float32)
    for lamp in np.asarray(lights, np.float32):
        to_lamp = lamp[:, None] - points
        r2 = np.maximum((to_lamp * to_lamp).sum(0), 0.05)
        r = np.sqrt(r2)
        cos_surface = np.maximum((to_lamp * normals).sum(0) / r, 0)
        cos_lamp = np.maximum(to_lamp[2] / r, 0)
        lamps += cos_surface * cos_lamp / r2
    lamps *= _LAMP_REFERENCE_M**2 / max(1.0, np.sqrt(len(lights)))
    return (_SKY_SHARE * hemisphere + (1 - _SKY_SHARE) * np.minimum(lamps, 3.0)).astype(np.float32)
