"""Are SuperPoint's descriptors or its keypoints the limit? Homography self-matches on labelled training frames.

Frames and ALIKED-t16 labels come from an `aliked-labels` cache (RUNS_DIR/aliked_labels.npz, 320×240, training
scenes only). Each of six frames (every 60th) is matched against its warp by a random homography (seed 0), in each
view, with the tracker's L2 matcher (mutual NN, ratio 0.85, cap 1), two ways: `own`, the network's own keypoints
(threshold 0.005, top-k 1000), correct within 3 px; `aliked`, ALIKED's labels in A and their exact warps in B, so
repeatability is perfect and only the descriptors (sampled from the 1/8 map) decide. Run:
    python -m bench.superpoint_dense_descriptors RUNS_DIR/aliked_labels.npz WEIGHTS [WEIGHTS ...]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np
import torch

from frontend.aliked_labels import VIEWS
from frontend.eval_scores import TRACKER_MATCHER
from frontend.features import Features
from frontend.homography import sample_homography, warp_points
from frontend.matching import match_features
from frontend.superpoint import SuperPointExtractor


def _match(a: Features, b: Features):
    return match_features(a, b, ratio=TRACKER_MATCHER.ratio, max_distance=TRACKER_MATCHER.max_distance)


def _at(extractor: SuperPointExtractor, image: np.ndarray, keypoints: np.ndarray) -> Features:
    """Features at given keypoints: the extractor's descriptors sampled there."""
    from frontend.keypoints import sample_descriptors
    from frontend.superpoint import CELL, pad_to_cell

    with torch.inference_mode():
        _, dmap = extractor.net(pad_to_cell(torch.from_numpy(image).float()[None, None] / 255.0))
    desc = sample_descriptors(dmap[0], torch.from_numpy(keypoints), CELL).numpy()
    return Features(keypoints, np.ones(len(keypoints), np.float32), desc, False, image.shape[::-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("cache", type=Path)
    p.add_argument("weights", nargs="+", type=Path)
    args = p.parse_args()
    torch.set_num_threads(1)
    with np.load(args.cache) as z:
        ids = list(range(0, len(z["frames"]), 60))[:6]
        frames = [z["frames"][i] for i in ids]
        labels = [z[f"keypoints_{i}"] for i in ids]
    h, w = frames[0].shape[:2]
    rng = np.random.default_rng(0)
    homs = [sample_homography(rng, h, w) for _ in frames]
    print("| weights | view | keypoints | own: matches / precision / MS | aliked: matches / precision / MS |")
    print("| --- | --- | --- | --- | --- |")
    for path in args.weights:
        extractor = SuperPointExtractor(path, top_k=1000)
        for v, view in enumerate(VIEWS):
            own = [0, 0, 0]  # keypoints, matches, correct
            given = [0, 0, 0]
            for frame, kp, hom in zip(frames, labels, homs):
                a = np.ascontiguousarray(frame[..., v])
                b = cv2.warpPerspective(a, hom, (w, h))
                fa, fb = extractor.extract(a), extractor.extract(b)
                m = _match(fa, fb)
                err = np.linalg.norm(warp_points(hom, fa.keypoints[m.index0]) - fb.keypoints[m.index1], axis=1)
                own = [own[0] + len(fa.keypoints), own[1] + len(m), own[2] + int((err < 3).sum())]
                kb = warp_points(hom, kp)
                inside = (kb >= 0).all(1) & (kb[:, 0] <= w - 1) & (kb[:, 1] <= h - 1)
                m = _match(_at(extractor, a, kp[inside]), _at(extractor, b, kb[inside].astype(np.float32)))
                given = [given[0] + int(inside.sum()), given[1] + len(m), given[2] + int((m.index0 == m.index1).sum())]
            cells = [f"{n} / {c / max(n, 1):.2f} / {c / max(k, 1):.3f}" for k, n, c in (own, given)]
            print(f"| {path.parent.name}/{path.name} | {view} | {own[0] / len(frames):.0f} | {cells[0]} | {cells[1]} |")


if __name__ == "__main__":
    main()
