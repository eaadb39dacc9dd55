"""Scores of a denoiser's output: PSNR and SSIM against a clean target (raw and after a gain/offset fit), the share of
the dot pattern that survives, ArUco markers decoded against those in view, and per-frame latency.

The gain/offset fit: for the "fitted" PSNR and SSIM each output is mapped onto the target by the least-squares
a·out + b over the scored pixels (then clipped to 0–255), because IR intensity has no fixed scale against the
visible-light target (exposure, NIR vs visible albedo) and the frontend ignores global gain and offset. The fit is
the best any affine remapping can do, so an output unrelated to the target fits to a flat grey image: score a flat
image beside the methods to see that floor. The dot residual brings the output to the target's mean and contrast
instead (see dot_residual). Images are H×W uint8 (or float on the 0–255 scale); masks H×W bool, None = every pixel.
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import Callable, Sequence

import cv2
import numpy as np

DOT_RESIDUAL_THRESHOLD = 12.0  # grey levels of local peak above the target's: a dot pixel past this still shows a dot
MARKER_CORNER_TOLERANCE_PX = 4.0  # a decoded marker is correct when every corner is this close to the truth
SSIM_SIGMA = 1.5  # Gaussian window of SSIM (Wang et al. 2004: 11×11, σ = 1.5)
_SSIM_C1, _SSIM_C2 = (0.01 * 255) ** 2, (0.03 * 255) ** 2  # Wang et al. 2004, K1 = 0.01, K2 = 0.03, L = 255
_DOT_DISK = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (9, 9))


def _pixels(mask: np.ndarray | None, shape: tuple[int, ...]) -> np.ndarray:
    return np.ones(shape, bool) if mask is None else np.asarray(mask, bool)


def fit_gain_offset(output: np.ndarray, target: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """float64 a·output + b clipped to 0–255, with (a, b) the least-squares fit of output onto target over `mask`."""
    out = output.astype(np.float64)
    m = _pixels(mask, out.shape)
    if not m.any():
        return np.clip(out, 0, 255)
    design = np.stack([out[m], np.ones(int(m.sum()))], axis=1)
    (gain, offset), *_ = np.linalg.lstsq(design, target[m].astype(np.float64), rcond=None)
    return np.clip(gain * out + offset, 0.0, 255.0)


def psnr(output: np.ndarray, target: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Peak signal-to-noise ratio (dB, peak 255) over `mask`; inf for an exact match."""
    m = _pixels(mask, target.shape)
    mse = float(np.mean((output.astype(np.float64)[m] - target.astype(np.float64)[m]) ** 2)) if m.any() else 0.0
    return float("inf") if mse == 0.0 else 10.0 * np.log10(255.0**2 / mse)


def ssim(output: np.ndarray, target: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Mean structural similarity (Wang et al. 2004, Gaussian 11×11 window, σ 1.5) of the SSIM map over `mask`."""
    x, y = output.astype(np.float64), target.astype(np.float64)

    def blur(a: np.ndarray) -> np.ndarray:
        return cv2.GaussianBlur(a, (11, 11), SSIM_SIGMA, borderType=cv2.BORDER_REFLECT)

    mx, my = blur(x), blur(y)
    vx, vy, cxy = blur(x * x) - mx * mx, blur(y * y) - my * my, blur(x * y) - mx * my
    # SSIM = (2 μx μy + C1)(2 σxy + C2) / ((μx² + μy² + C1)(σx² + σy² + C2)), Wang et al. 2004 Eq. 13
    numerator = (2 * mx * my + _SSIM_C1) * (2 * cxy + _SSIM_C2)
    ssim_map = numerator / ((mx * mx + my * my + _SSIM_C1) * (vx + vy + _SSIM_C2))
    m = _pixels(mask, y.shape)
    return float(ssim_map[m].mean()) if m.any() else float("nan")


def match_contrast(output: np.ndarray, reference: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """float64 output with the reference's mean and standard deviation over `mask` (a flat output stays flat).
    Unlike the least-squares fit this keeps the output's structure at full contrast whether or not it resembles
    the reference, so dots in a dark, uncorrelated image are not scaled away."""
    out = output.astype(np.float64)
    m = _pixels(mask, out.shape)
    spread = float(out[m].std()) if m.any() else 0.0
    if spread < 1e-9:
        return out
    ref = reference.astype(np.float64)[m]
    return (out - out[m].mean()) * (ref.std() / spread) + ref.mean()


def local_peaks(image: np.ndarray) -> np.ndarray:
    """White top-hat with a 9×9 disk (float32): how far each pixel stands above its neighbourhood's floor, the
    dot detector of DESIGN.md (dots at 640 px width are 2–80 px blobs about 7 px apart)."""
    return cv2.morphologyEx(image.astype(np.float32), cv2.MORPH_TOPHAT, _DOT_DISK)


@dataclass
class DotResidual:
    """Share of dot pixels whose local peak still exceeds the reference's by more than the threshold, and the same
    share over the other pixels (noise or artefacts that look like dots; the dots' own share is the excess)."""

    on_dots: float
    off_dots: float


def dot_residual(output: np.ndarray, reference: np.ndarray, dot_mask: np.ndarray, mask: np.ndarray | None = None,
                 threshold: float = DOT_RESIDUAL_THRESHOLD) -> DotResidual:
    """How much of the dot pattern survives: where the output, brought to the reference's contrast, stands above
    its neighbourhood (white top-hat) by more than the reference does there plus `threshold` grey levels.

    Local peaks, not plain brightness: "brighter than the target" alone also counts every dark target pixel inside
    a dot's footprint (a flat grey image scored 0.20 on a simulator frame, the dotted input 0.20 too)."""
    m = _pixels(mask, reference.shape)
    excess = local_peaks(match_contrast(output, reference, m)) - local_peaks(reference)
    bright = excess > threshold
    dots = np.asarray(dot_mask, bool) & m
    others = m & ~dots
    return DotResidual(float(bright[dots].mean()) if dots.any() else float("nan"),
                       float(bright[others].mean()) if others.any() else float("nan"))


@dataclass
class ImageScores:
    """One output against its clean target: raw and gain/offset-fitted PSNR (dB) and SSIM, the dot residual (on the
    dot pixels, and the same test off them), the contrast kept: the output's standard deviation over the target's
    (a flat answer scores 0; issue 23's bar in the dark is 0.6), and the fitted SSIM against the NIR target where
    there is one (the scene under even NIR light, the target clear-ir-fusion trains toward; NaN without one)."""

    psnr: float
    ssim: float
    psnr_fitted: float
    ssim_fitted: float
    dot_residual: float
    dot_residual_off: float
    contrast: float
    ssim_fitted_nir: float = float("nan")


def score_image(output: np.ndarray, clean: np.ndarray, dot_mask: np.ndarray,
                mask: np.ndarray | None = None, clean_nir: np.ndarray | None = None) -> ImageScores:
    fitted = fit_gain_offset(output, clean, mask)
    residual = dot_residual(output, clean, dot_mask, mask)
    m = _pixels(mask, clean.shape)
    spread = float(clean.astype(np.float64)[m].std()) if m.any() else 0.0
    contrast = float(output.astype(np.float64)[m].std()) / spread if spread > 0 else float("nan")
    return ImageScores(psnr(output, clean, mask), ssim(output, clean, mask), psnr(fitted, clean, mask),
                       ssim(fitted, clean, mask), residual.on_dots, residual.off_dots, contrast,
                       float("nan") if clean_nir is None else ssim(fit_gain_offset(output, clean_nir, mask),
                                                                   clean_nir, mask))


# ------------------------------------------------------------------------------------------------------- ArUco
Marker = tuple[int, np.ndarray]  # (DICT_4X4_50 id, 4×2 float corners in cv2.aruco's order)


def make_marker_detector() -> cv2.aruco.ArucoDetector:
    """OpenCV's ArUco detector for DICT_4X4_50 (the simulator's markers) with default parameters."""
    return cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50),
                                   cv2.aruco.DetectorParameters())


def detect_markers(image: np.ndarray, detector: cv2.aruco.ArucoDetector | None = None) -> list[Marker]:
    corners, ids, _ = (detector or make_marker_detector()).detectMarkers(image)
    if ids is None:
        return []
    return [(int(i), c.reshape(4, 2).astype(np.float32)) for i, c in zip(ids.ravel(), corners)]


@dataclass
class MarkerCounts:
    """ArUco outcome: markers in view, decoded correctly (id and corners), missed, and false positives (decoded
    where no marker of that id is in view, or with corners off by more than the tolerance)."""

    in_view: int = 0
    correct: int = 0
    missed: int = 0
    false_positives: int = 0

    def __add__(self, other: "MarkerCounts") -> "MarkerCounts":
        return MarkerCounts(*(a + b for a, b in zip(asdict(self).values(), asdict(other).values())))


def _match(marker: Marker, candidates: list[Marker], tolerance_px: float) -> int | None:
    """Index of the candidate with the marker's id and every corner within tolerance_px, if any."""
    marker_id, corners = marker
    for k, (candidate_id, candidate_corners) in enumerate(candidates):
        if candidate_id == marker_id and np.linalg.norm(corners - candidate_corners, axis=1).max() <= tolerance_px:
            return k
    return None


def count_markers(detections: Sequence[Marker], truth: Sequence[Marker], ignore: Sequence[Marker] = (),
                  tolerance_px: float = MARKER_CORNER_TOLERANCE_PX) -> MarkerCounts:
    """Match detections to the markers in view (same id, every corner within tolerance_px; each true marker matches
    one detection at most). A detection of a marker in `ignore` (in the image but too small, oblique or partly
    hidden to count as in view) is neither correct nor false."""
    unmatched = list(truth)
    correct = ignored = 0
    for detection in detections:
        k = _match(detection, unmatched, tolerance_px)
        if k is not None:
            correct += 1
            del unmatched[k]
        elif _match(detection, list(ignore), tolerance_px) is not None:
            ignored += 1
    return MarkerCounts(len(truth), correct, len(truth) - correct, len(detections) - correct - ignored)


# ----------------------------------------------------------------------------------------------------- latency
@dataclass
class Latency:
    """Wall time of one call, milliseconds, and the process's CPU time (with one thread, what an idle machine's wall
    time would be: much less disturbed by other jobs on a shared machine)."""

    mean_ms: float
    std_ms: float
    median_ms: float
    rounds: int
    cpu_median_ms: float = float("nan")


def measure_latency(methods: dict[str, Callable[[], object]], rounds: int, warmup: int = 2) -> dict[str, Latency]:
    """Time each zero-argument call `rounds` times after `warmup` untimed calls; rounds alternate between the
    methods so a shared machine's changing load hits every method alike."""
    for call in methods.values():
        for _ in range(warmup):
            call()
    times: dict[str, list[float]] = {name: [] for name in methods}
    cpu: dict[str, list[float]] = {name: [] for name in methods}
    for _ in range(rounds):
        for name, call in methods.items():
            t0, c0 = time.perf_counter(), time.process_time()
            call()
            times[name].append(1000.0 * (time.perf_counter() - t0))
            cpu[name].append(1000.0 * (time.process_time() - c0))
    return {name: Latency(float(np.mean(ts)), float(np.std(ts)), float(np.median(ts)), rounds,
                          float(np.median(cpu[name]))) for name, ts in times.items()}
