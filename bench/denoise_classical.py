"""Which classical dot remover is best? Candidates on synthetic dotted IR (denoise.synthetic) against the clean image.

Scores are gain-invariant: each output is first fitted to the clean image by least squares (a·out + b), since the
frontend ignores global gain and offset, then PSNR (dB) and SSIM are taken. Run:
    python -m bench.denoise_classical [--size 480 640] [--seeds 3]
"""
from __future__ import annotations

import argparse
from typing import Callable

import cv2
import numpy as np
import torch

from denoise.classical import interpolate_dot_peaks, remove_dots
from denoise.loss import ssim
from denoise.synthetic import REGIMES, dotted_example


def _disk(k: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))


def _tophat_inpaint(ir: np.ndarray, threshold: int, method: int) -> np.ndarray:
    dots = cv2.morphologyEx(ir, cv2.MORPH_TOPHAT, _disk(9)) > threshold
    return cv2.inpaint(ir, cv2.dilate(dots.astype(np.uint8), _disk(3)), 3, method)


CANDIDATES: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "raw": lambda ir: ir,
    **{f"median{k}": (lambda ir, k=k: cv2.medianBlur(ir, k)) for k in (3, 5, 7)},
    **{f"opening{k}": (lambda ir, k=k: cv2.morphologyEx(ir, cv2.MORPH_OPEN, _disk(k))) for k in (3, 5, 7)},
    **{f"tophat>{t}+telea": (lambda ir, t=t: _tophat_inpaint(ir, t, cv2.INPAINT_TELEA)) for t in (10, 20, 40)},
    "tophat>20+ns": lambda ir: _tophat_inpaint(ir, 20, cv2.INPAINT_NS),
    **{f"closing{k}+blur": (lambda ir, k=k: cv2.GaussianBlur(cv2.morphologyEx(ir, cv2.MORPH_CLOSE, _disk(k)),
                                                               (0, 0), k / 4)) for k in (7, 9, 11)},
    "dot-peak-interp": lambda ir: np.clip(np.round(interpolate_dot_peaks(ir)), 0, 255).astype(np.uint8),
    "ir-classical": remove_dots,
}


def score(out: np.ndarray, clean: np.ndarray) -> tuple[float, float]:
    """(PSNR dB, SSIM) after the least-squares gain/offset fit of `out` onto `clean`."""
    a = np.stack([out.ravel().astype(np.float64), np.ones(out.size)], axis=1)
    coef, *_ = np.linalg.lstsq(a, clean.ravel().astype(np.float64), rcond=None)
    fitted = np.clip(a @ coef, 0, 255).reshape(out.shape) / 255.0
    ref = clean / 255.0
    psnr = 10 * np.log10(1.0 / max(float(np.mean((fitted - ref) ** 2)), 1e-12))
    s = ssim(torch.from_numpy(fitted).float()[None, None], torch.from_numpy(ref).float()[None, None])
    return psnr, float(s)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, nargs=2, default=(480, 640), metavar=("H", "W"))
    parser.add_argument("--seeds", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)
    results = {name: {r: [] for r in REGIMES} for name in CANDIDATES}
    for regime in REGIMES:
        for seed in range(args.seeds):
            ir, clean = dotted_example(*args.size, regime, seed)
            for name, method in CANDIDATES.items():
                results[name][regime].append(score(method(ir), clean))
    header = "".join(f"{r:>20}" for r in REGIMES)
    print(f"{'method':<18}{header}{'mean':>20}   (PSNR dB / SSIM, gain-invariant, {args.seeds} seeds)")
    for name, per_regime in results.items():
        cells = [np.mean(v, axis=0) for v in per_regime.values()]
        mean = np.mean(cells, axis=0)
        print(f"{name:<18}" + "".join(f"{p:>12.2f} / {s:.3f}" for p, s in [*cells, mean]))


if __name__ == "__main__":
    main()
