"""Classical baselines: CLAHE and multi-scale Retinex for the colour stream, and the best dot remover without learning.

`ir-classical` was chosen by `python -m bench.denoise_classical --seeds 3` (synthetic dotted IR at 640×480 from
denoise.synthetic; gain-invariant PSNR dB / SSIM against the clean image; bright room, low light, dark):

    raw                  26.1/0.53  15.5/0.30  14.1/0.38   mean 18.6/0.40
    median 7×7           28.3/0.82  19.0/0.43  14.4/0.41   mean 20.6/0.55
    grey opening 7       28.5/0.82  21.8/0.48  14.6/0.38   mean 21.6/0.56
    top-hat>20 + Telea   24.7/0.69  23.5/0.41  13.9/0.32   mean 20.7/0.47
    closing 11 + blur    25.8/0.80  20.3/0.59  18.4/0.54   mean 21.5/0.64
    dot-peak interp.     24.5/0.78  21.2/0.64  20.2/0.60   mean 22.0/0.67
    ir-classical         28.9/0.82  22.3/0.60  20.2/0.60   mean 23.8/0.67

Removing dots (opening, median, inpainting) works only while ambient light fills the image between them; in the dark
the dots are the only samples of the scene, and removing them leaves black. So `remove_dots` blends two estimates
per pixel: the grey opening (the image between the dots) where ambient light dominates, and a normalised
convolution of the dots' peak values (Knutsson & Westin 1993) where the dots dominate, weighted by the local ratio
of the two. It has the best mean PSNR and SSIM, the best PSNR in the bright room and the dark, and is 1.3 dB behind
inpainting in low light (where inpainting's SSIM is far lower).
"""
from __future__ import annotations

import cv2
import numpy as np

from denoise.base import Denoiser, to_grey

DOT_SPACING_KERNEL = 7  # a disk about the D455's dot spacing at 640×480 (DESIGN.md: ~7 px)
TOPHAT_KERNEL = 9  # DESIGN.md's dot detector: white top-hat 9×9
PEAK_MIN_CONTRAST = 10  # grey levels above the local floor for a local maximum to count as a dot
INTERPOLATION_SIGMA = 4.0  # px, about half the dot spacing
RATIO_SIGMA = 6.0  # px, smoothing of the ambient-fraction estimate


def _disk(size: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))


def dot_peaks(ir: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(H×W bool: the dots' peak pixels, H×W lightly smoothed IR whose values there are the dots' brightness)."""
    smooth = cv2.GaussianBlur(ir, (0, 0), 1.0)
    local_max = smooth == cv2.dilate(smooth, np.ones((5, 5), np.uint8))
    contrast = cv2.morphologyEx(ir, cv2.MORPH_TOPHAT, _disk(TOPHAT_KERNEL))
    return local_max & (contrast > PEAK_MIN_CONTRAST), smooth


def interpolate_dot_peaks(ir: np.ndarray, sigma: float = INTERPOLATION_SIGMA) -> np.ndarray:
    """float32 reflectance estimate from the dots alone: each dot's peak value spread by a normalised Gaussian
    convolution over the dot positions (Knutsson & Westin 1993), so dots light the dark between them."""
    peaks, smooth = dot_peaks(ir)
    certainty = peaks.astype(np.float32)
    values = cv2.GaussianBlur(smooth.astype(np.float32) * certainty, (0, 0), sigma)
    return values / np.maximum(cv2.GaussianBlur(certainty, (0, 0), sigma), 1e-3)


def remove_dots(ir: np.ndarray) -> np.ndarray:
    """H×W uint8 emitter-dotted IR → H×W uint8 without the dot pattern (see the module docstring for why)."""
    floor = cv2.morphologyEx(ir, cv2.MORPH_OPEN, _disk(DOT_SPACING_KERNEL)).astype(np.float32)
    envelope = interpolate_dot_peaks(ir)
    ambient_fraction = (cv2.GaussianBlur(floor, (0, 0), RATIO_SIGMA)
                        / np.maximum(cv2.GaussianBlur(envelope, (0, 0), RATIO_SIGMA), 1.0))
    weight = np.clip((ambient_fraction - 0.15) / 0.35, 0.0, 1.0)
    # bring the dot envelope to the floor's brightness where both are seen, so the blend has no seams
    lit = weight > 0.5
    scale = float(np.median(ambient_fraction[lit])) if lit.sum() > 100 else 1.0
    out = weight * floor + (1.0 - weight) * scale * envelope
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


def _blur_surround(image: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian surround of a large σ computed on a downscaled copy (σ ≥ 8 px there is smooth enough that bilinear
    upsampling loses nothing visible), so σ = 250 costs milliseconds instead of a 1500-tap filter."""
    factor = max(1.0, sigma / 8.0)
    h, w = image.shape[:2]
    small_size = (max(1, int(round(w / factor))), max(1, int(round(h / factor))))
    small = cv2.resize(image, small_size, interpolation=cv2.INTER_AREA)
    blurred = cv2.GaussianBlur(small, (0, 0), sigma / factor, borderType=cv2.BORDER_REFLECT)
    return cv2.resize(blurred, (w, h), interpolation=cv2.INTER_LINEAR).reshape(image.shape)


def msrcr(rgb: np.ndarray, sigmas: tuple[float, ...] = (15.0, 80.0, 250.0), alpha: float = 125.0,
          beta: float = 46.0, clip_percent: float = 1.0) -> np.ndarray:
    """Multi-scale Retinex with colour restoration (Jobson, Rahman & Woodell 1997), H×W×3 (or H×W) uint8 in,
    float32 in [0, 1] out.

    R_i = Σ_n (1/N) [log I_i − log(F_n ∗ I_i)] (Gaussian surrounds F_n of the three scales);
    C_i = β [log(α I_i) − log Σ_j I_j]; MSRCR_i = C_i · R_i. The paper's final gain/offset (G = 192, b = −30) is an
    affine map, here replaced by the usual clip of `clip_percent` % at each end and stretch ("simplest colour
    balance", Limare et al. 2011) so the output fills the range whatever the scene.
    """
    image = rgb.astype(np.float32) + 1.0
    log_image = np.log(image)
    retinex = sum(log_image - np.log(_blur_surround(image, s)) for s in sigmas) / len(sigmas)
    if image.ndim == 3:
        retinex = retinex * beta * (np.log(alpha * image) - np.log(image.sum(axis=2, keepdims=True)))
    lo, hi = np.percentile(retinex, (clip_percent, 100.0 - clip_percent))
    return np.clip((retinex - lo) / max(float(hi - lo), 1e-6), 0.0, 1.0).astype(np.float32)


class Clahe(Denoiser):
    """`clahe`: contrast-limited adaptive histogram equalisation (OpenCV) of the luminance."""

    name = "clahe"
    input_stream = "color"

    def __init__(self, clip_limit: float = 2.0, tiles: int = 8):
        self._clahe = cv2.createCLAHE(clipLimit=clip_limit, tileGridSize=(tiles, tiles))

    def _denoise(self, image: np.ndarray) -> np.ndarray:
        return self._clahe.apply(to_grey(image))


class Retinex(Denoiser):
    """`retinex`: multi-scale Retinex with colour restoration, then luminance."""

    name = "retinex"
    input_stream = "color"

    def _denoise(self, image: np.ndarray) -> np.ndarray:
        return to_grey(np.round(msrcr(image) * 255.0).astype(np.uint8))


class IRClassical(Denoiser):
    """`ir-classical`: the dot remover of `remove_dots`."""

    name = "ir-classical"

    def _denoise(self, image: np.ndarray) -> np.ndarray:
        return remove_dots(to_grey(image))
