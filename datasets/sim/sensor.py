"""Image sensor: auto-exposure toward a set point within exposure and gain limits, shot and read noise, full-well
and 8-bit clipping, quantisation. Radiance is in the projector's irradiance units per steradian (see pattern.py)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SensorModel:
    """electrons_per_radiance_s: photo-electrons per second per unit radiance (quantum efficiency × pixel area ×
    lens étendue, folded into one number); at gain 1 the full well maps to 255 DN. gamma: output encoding
    (1 = linear, as the RealSense IR streams; 2.2 for the colour stream)."""

    electrons_per_radiance_s: float
    full_well_e: float = 8000.0
    read_noise_e: float = 4.0
    min_exposure_s: float = 20e-6
    max_exposure_s: float = 0.033
    max_gain: float = 16.0
    ae_setpoint_dn: float = 100.0
    ae_max_saturated: float = 0.003  # AE lets at most this share of the pixels saturate
    gamma: float = 1.0

    @property
    def e_per_dn(self) -> float:
        return self.full_well_e / 255.0


@dataclass(frozen=True)
class Exposure:
    """Exposure time (s) and analogue gain (≥ 1) of one frame."""

    exposure_s: float
    gain: float

    @property
    def product(self) -> float:
        return self.exposure_s * self.gain


def expected_dn(radiance: np.ndarray, exposure: Exposure, sensor: SensorModel) -> np.ndarray:
    """Noise-free linear digital number before clipping."""
    scale = sensor.electrons_per_radiance_s * exposure.product / sensor.e_per_dn
    return (radiance * np.float32(scale)).astype(np.float32)


def auto_exposure(radiance: np.ndarray, sensor: SensorModel, previous: Exposure | None = None,
                  smoothing: float = 1.0) -> Exposure:
    """The exposure that brings the mean clipped DN to the set point, but no brighter than lets more than
    ae_max_saturated of the pixels saturate (so a dark room's dots do not all clip, while the brightest few, on
    near or glossy surfaces, still do): exposure time first (up to its maximum), then gain. With a previous exposure and smoothing < 1 the new one moves only part of the way (in log exposure), as a
    real AE loop does from frame to frame; smoothing = 1 converges within the frame."""
    sample = radiance[::4, ::4].astype(np.float32).ravel()
    unit = sensor.electrons_per_radiance_s / sensor.e_per_dn  # DN per (radiance · second of exposure product)
    lowest, highest = sensor.min_exposure_s, sensor.max_exposure_s * sensor.max_gain
    mean = float(sample.mean()) * unit
    product = highest if mean <= 0 else float(np.clip(sensor.ae_setpoint_dn / mean, lowest, highest))
    for _ in range(8):  # clipping lowers the mean: fixed-point iteration, monotone from below
        clipped = float(np.minimum(sample * np.float32(unit * product), 255.0).mean())
        if clipped <= 0:
            break
        product = float(np.clip(product * sensor.ae_setpoint_dn / clipped, lowest, highest))
    highlight = float(np.percentile(sample, 100.0 * (1.0 - sensor.ae_max_saturated))) * unit
    if highlight > 0:
        product = float(np.clip(min(product, 255.0 / highlight), lowest, highest))
    if previous is not None and smoothing < 1.0:
        product = float(np.exp((1 - smoothing) * np.log(previous.product) + smoothing * np.log(product)))
    exposure_s = float(np.clip(product, sensor.min_exposure_s, sensor.max_exposure_s))
    gain = float(np.clip(product / exposure_s, 1.0, sensor.max_gain))
    return Exposure(exposure_s, gain)


def noise_sigma_dn(dn: np.ndarray, exposure: Exposure, sensor: SensorModel) -> np.ndarray:
    """Standard deviation (DN, linear) of shot plus read noise at a noise-free level dn."""
    dn_per_e = exposure.gain / sensor.e_per_dn
    electrons = np.maximum(dn, 0) / dn_per_e
    return (np.sqrt(electrons + sensor.read_noise_e**2) * dn_per_e).astype(np.float32)


def expose(radiance: np.ndarray, exposure: Exposure, sensor: SensorModel, rng: np.random.Generator) -> np.ndarray:
    """Radiance → uint8 image: photo-electrons with shot noise (Gaussian approximation) and read noise, full-well
    clipping, gain, output gamma, rounding and clipping to 0–255."""
    electrons = radiance * np.float32(sensor.electrons_per_radiance_s * exposure.exposure_s)
    noise = rng.standard_normal(radiance.shape, dtype=np.float32)
    electrons = electrons + np.sqrt(electrons + np.float32(sensor.read_noise_e**2)) * noise
    np.clip(electrons, 0, sensor.full_well_e, out=electrons)
    dn = electrons * np.float32(exposure.gain / sensor.e_per_dn)
    if sensor.gamma != 1.0:
        dn = np.float32(255.0) * (np.minimum(dn, np.float32(255.0)) * np.float32(1 / 255.0)) ** np.float32(1 / sensor.gamma)
    dn += np.float32(0.5)  # non-negative: truncating dn + 0.5 rounds
    return np.minimum(dn, np.float32(255.0), out=dn).astype(np.uint8)
