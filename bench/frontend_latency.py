"""Extraction latency (median ms) of every extractor at 640×480 and 320×240, plus matching cost at those counts.

SuperPoint runs with random weights (its cost does not depend on their values, only the keypoint count does, which
top_k caps). The frame is the real office IR frame from ../shared/realir when present, else a synthetic one.
Rounds alternate between methods so load drift on a shared machine hits all alike. Run:
    python -m bench.frontend_latency [--threads 2] [--rounds 15] [--top-k 1000] [--device cpu]
"""
from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from frontend.matching import match_features, match_guided
from frontend.registry import make_extractor
from frontend.synthetic_shapes import render_synthetic
from frontend.xfeat import xfeat_available

REAL_FRAME = Path(__file__).resolve().parents[1].parent / "shared" / "realir" / "office_ir_left_emitter_off_raw16.png"


def test_frame(height: int, width: int) -> tuple[np.ndarray, str]:
    raw = cv2.imread(str(REAL_FRAME), cv2.IMREAD_UNCHANGED) if REAL_FRAME.is_file() else None
    if raw is not None:
        grey = np.clip(raw, 0, 255).astype(np.uint8)
        return cv2.resize(grey, (width, height), interpolation=cv2.INTER_AREA), REAL_FRAME.name
    rng = np.random.default_rng(0)
    tiles = [render_synthetic(rng, height // 2, width // 2, s).image for s in ("checkerboard", "cube", "star", "lines")]
    return np.block([[tiles[0], tiles[1]], [tiles[2], tiles[3]]]), "synthetic shapes"


def timed(fn, device: str) -> float:
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    fn()
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    return (time.perf_counter() - t0) * 1000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--top-k", type=int, default=1000)
    parser.add_argument("--device", default="cpu", help="torch device for SuperPoint")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    extractors = {
        "superpoint": make_extractor("superpoint", weights="random", top_k=args.top_k, device=args.device),
        "orb": make_extractor("orb", top_k=args.top_k),
    }
    if xfeat_available():
        extractors["xfeat"] = make_extractor("xfeat", top_k=args.top_k)
    print(f"{args.threads} thread(s), top-k {args.top_k}, {args.rounds} rounds, superpoint on {args.device}")
    print(f"{'size':<9}{'method':<12}{'median ms':>10}{'keypoints':>11}{'match ms':>10}{'guided ms':>11}")
    for height, width in ((480, 640), (240, 320)):
        image, source = test_frame(height, width)
        features = {name: ex.extract(image) for name, ex in extractors.items()}  # warm-up
        times: dict[str, list[float]] = {name: [] for name in extractors}
        for _ in range(args.rounds):
            for name, ex in extractors.items():
                times[name].append(timed(lambda: ex.extract(image), args.device))
        for name, f in features.items():
            # matching against itself at the same count: the cost a tracker pays per frame pair
            match_ms = statistics.median(timed(lambda: match_features(f, f), "cpu") for _ in range(args.rounds))
            guided_ms = statistics.median(timed(lambda: match_guided(f.keypoints + 1.5, f.descriptors, f, radius=10),
                                                "cpu") for _ in range(args.rounds))
            print(f"{width}×{height:<5}{name:<12}{statistics.median(times[name]):>10.1f}{len(f):>11d}"
                  f"{match_ms:>10.1f}{guided_ms:>11.1f}")
        print(f"  (frame: {source})")


if __name__ == "__main__":
    main()
