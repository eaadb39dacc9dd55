"""The real D455 office frames in ../shared/realir as dot-removal test pairs: each emitter-on viewer screenshot
aligned onto the raw emitter-off frame of the same view.

The emitter-off frame is a 1280×720 16-bit PNG holding 0–255 values; the emitter-on frames are realsense-viewer
screenshots (about 1280×715, slightly different crops and exposures, a text overlay at the top left). Both are
taken to 640×360 (area averaging), where the dots have the size and spacing of the D455's own 640-wide streams.
Each screenshot is then registered onto the emitter-off frame by an affine ECC fit (Evangelidis & Psarakis 2008,
cv2.findTransformECC: invariant to the exposure difference) of Gaussian-blurred copies, blurred so the dots do not
steer it, with the overlay masked out, and resampled into the emitter-off frame's pixels. Pixels the warped
screenshot does not cover, and its overlay, are left out of the scores; the fit's correlation is reported.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from datasets.errors import InputError
from denoise.evaluation import local_peaks, match_contrast

EMITTER_OFF = "office_ir_left_emitter_off_raw16.png"
EMITTER_ON = ("office_ir_emitter_on_screenshot_a.png", "office_ir_emitter_on_screenshot_b.png",
              "office_ir_emitter_on_screenshot_low_exposure.png")
SIZE = (640, 360)  # (width, height) of the evaluation frames
OVERLAY = (0, 0, 270, 26)  # x, y, width, height of the viewer's text overlay at SIZE
ALIGN_BLUR_SIGMA = 2.5  # px at SIZE: wider than a dot, so registration follows the scene
DOT_MIN_PEAK = 20.0  # DESIGN.md's dot detector: white top-hat 9×9 above 20 grey levels
DOT_MAX_AREA_PX, DOT_MAX_SIDE_PX = 60, 12  # a dot is a small blob; longer or larger ones are edges or glare
_ECC_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 200, 1e-6)


@dataclass
class RealPair:
    """One emitter-on frame aligned onto the emitter-off frame (both H×W uint8 at SIZE). valid: pixels both cover;
    dot_mask: dot-sized blobs of valid pixels whose local peak stands more than DOT_MIN_PEAK above the emitter-off
    frame's (the dots);
    alignment_ncc: normalised correlation of the blurred pair over `valid` after registration."""

    name: str
    emitter_on: np.ndarray
    emitter_off: np.ndarray
    valid: np.ndarray
    dot_mask: np.ndarray
    alignment_ncc: float


def _read_grey(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise InputError(f"{path}: missing or unreadable image")
    if image.dtype == np.uint16:
        image = np.clip(image, 0, 255).astype(np.uint8)  # the raw16 file holds 0–255 values
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2GRAY if image.shape[2] == 4 else cv2.COLOR_BGR2GRAY)
    return cv2.resize(image, SIZE, interpolation=cv2.INTER_AREA)


def _blur(image: np.ndarray) -> np.ndarray:
    return cv2.GaussianBlur(image.astype(np.float32), (0, 0), ALIGN_BLUR_SIGMA)


def align(moving: np.ndarray, fixed: np.ndarray, moving_mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(moving resampled into fixed's pixels, bool mask of the pixels it covers, correlation of the blurred pair)."""
    warp = np.eye(2, 3, dtype=np.float32)
    mask8 = moving_mask.astype(np.uint8)
    try:
        _, warp = cv2.findTransformECC(_blur(fixed), _blur(moving), warp, cv2.MOTION_AFFINE, _ECC_CRITERIA,
                                       mask8, 5)
    except cv2.error:
        warp = np.eye(2, 3, dtype=np.float32)  # no convergence: keep the plain resize (the correlation tells)
    h, w = fixed.shape
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP  # ECC's warp maps fixed pixels into the moving image
    aligned = cv2.warpAffine(moving, warp, (w, h), flags=flags, borderMode=cv2.BORDER_REPLICATE)
    covered = cv2.warpAffine(mask8, warp, (w, h), flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP) > 0
    covered = cv2.erode(covered.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    a, b = _blur(aligned)[covered], _blur(fixed)[covered]
    ncc = float(np.corrcoef(a, b)[0, 1]) if covered.any() else float("nan")
    return aligned, covered, ncc


def dot_blobs(candidates: np.ndarray) -> np.ndarray:
    """The connected components of a bool mask that are dot-sized blobs: an affine fit cannot undo the viewer's
    non-linear tone curve at saturated edges and windows, which leaves long or large difference regions."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(candidates.astype(np.uint8), connectivity=8)
    keep = ((stats[:, cv2.CC_STAT_AREA] <= DOT_MAX_AREA_PX) & (stats[:, cv2.CC_STAT_WIDTH] <= DOT_MAX_SIDE_PX)
            & (stats[:, cv2.CC_STAT_HEIGHT] <= DOT_MAX_SIDE_PX))
    keep[0] = False  # the background
    return keep[labels]


def load_real_pairs(folder: str | Path) -> list[RealPair]:
    """Every emitter-on screenshot of `folder` aligned onto its emitter-off frame; InputError if a file is missing."""
    folder = Path(folder)
    off = _read_grey(folder / EMITTER_OFF)
    overlay_free = np.ones(off.shape, bool)
    x, y, w, h = OVERLAY
    overlay_free[y:y + h, x:x + w] = False
    pairs = []
    for name in EMITTER_ON:
        on, valid, ncc = align(_read_grey(folder / name), off, overlay_free)
        excess = local_peaks(match_contrast(on, off, valid)) - local_peaks(off)
        pairs.append(RealPair(Path(name).stem, on, off, valid, dot_blobs(valid & (excess > DOT_MIN_PEAK)), ncc))
    return pairs
