"""The projector's dot pattern: ~5000 pseudo-random dots over 86°×57°, fixed per device, plus a faint scatter lobe.

A VCSEL array imaged through a diffractive element replicates one pseudo-random emitter tile over the field; we
model that as a jittered grid whose jitter repeats every `tile` cells, rotated a few degrees so that rows of dots do
not line up with the stereo epipolar lines. Irradiance units: a median dot at default power (150), 1 m away at normal
incidence, gives irradiance 1 at its centre; E = P · I_dot(ω) · cos θ_i / d_p² with I_dot in those units per power.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

POWER_REFERENCE = 150.0  # the D4xx default laser power; power 0–360
POWER_MAX = 360.0


@dataclass(frozen=True, eq=False)
class DotPattern:
    """directions: 3×N unit vectors in the projector frame (x right, y down, z forward); intensity: N radiant
    intensities per unit power (irradiance at 1 m is power · intensity); dot_sigma_rad: the angular standard
    deviation of one dot (fixed angle, so its size in pixels barely changes with distance)."""

    directions: np.ndarray
    intensity: np.ndarray
    dot_sigma_rad: float
    fov_deg: tuple[float, float]
    scatter_fraction: float
    scatter_sigma_rad: float

    def scatter(self, cos_axis: np.ndarray) -> np.ndarray:
        """Radiant intensity per unit power of the diffuse scatter at angle acos(cos_axis) off the projector axis."""
        angle = np.arccos(np.clip(cos_axis, -1.0, 1.0))
        peak = self.scatter_fraction / POWER_REFERENCE
        return (peak * np.exp(-0.5 * (angle / self.scatter_sigma_rad) ** 2)).astype(np.float32)


def make_pattern(device_seed: int, n_dots: int = 5000, fov_deg: tuple[float, float] = (86.0, 57.0),
                 dot_sigma_deg: float = 0.15, tile: int = 24, rotation_deg: float = 7.0, jitter: float = 0.32,
                 scatter_fraction: float = 0.03, scatter_sigma_deg: float = 25.0) -> DotPattern:
    """The pattern of one device (same seed → same dots)."""
    rng = np.random.default_rng([device_seed, 0x5D07])
    half_x, half_y = np.tan(np.radians(fov_deg[0] / 2)), np.tan(np.radians(fov_deg[1] / 2))
    spacing = np.sqrt(4 * half_x * half_y / n_dots)  # grid pitch in the projector's tangent plane
    reach = np.hypot(half_x, half_y)
    cells = int(np.ceil(reach / spacing)) + 1
    i, j = np.meshgrid(np.arange(-cells, cells + 1), np.arange(-cells, cells + 1))
    tile_jitter = rng.uniform(-jitter, jitter, (2, tile, tile))
    tile_power = rng.lognormal(0.0, 0.25, (tile, tile))  # emitter-to-emitter power spread of the VCSEL
    ti, tj = i % tile, j % tile
    gx = (i + 0.5 + tile_jitter[0, tj, ti]) * spacing
    gy = (j + 0.5 + tile_jitter[1, tj, ti]) * spacing
    rot = np.radians(rotation_deg)
    x = np.cos(rot) * gx - np.sin(rot) * gy
    y = np.sin(rot) * gx + np.cos(rot) * gy
    inside = (np.abs(x) <= half_x) & (np.abs(y) <= half_y)
    x, y, power = x[inside], y[inside], tile_power[tj, ti][inside]
    # Diffraction orders farther off axis carry a little less power.
    order_efficiency = 1.0 - 0.25 * (x**2 + y**2) / reach**2
    intensity = power * order_efficiency
    intensity = intensity / np.median(intensity) / POWER_REFERENCE
    d = np.stack([x, y, np.ones_like(x)])
    d /= np.linalg.norm(d, axis=0)
    return DotPattern(d.astype(np.float32), intensity.astype(np.float32), float(np.radians(dot_sigma_deg)),
                      fov_deg, scatter_fraction, float(np.radians(scatter_sigma_deg)))
