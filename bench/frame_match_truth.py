"""How many of a frontend's frame-to-frame matches are true, on a rendered sequence with ground truth.

For frame pairs (i, i + gap) of a `slam sim` folder, each frontend's image (its preprocessing at its own scale, or
the simulator's clean target for clean-oracle) goes through the extractor and the L2/Hamming matcher; a match is
correct when frame i's keypoint, moved into frame i + gap with the depth stream and the ground-truth poses, lands
within 3 px of its partner (at the scale the keypoints were found; frontend.evaluation's depth transfer, which
also drops points hidden in the other view; the correct ones' median error and how many land within 1 px say how
well the keypoints are placed, which bounds the parallax a monocular map can measure, and `motion kept` how much
of the scene's image motion the matches show: under 1 when the output lags the scene, held back by what rides with
the camera), and image-fixed when it is wrong and kept its
pixel (< 2 px): the projector's pattern rides with the camera. With --flow, frame i's strongest keypoints are also
followed into frame i + gap by the SLAM's optical flow (slam/optical_flow.py, as `slam run` sets it for the
frontend, or with --flow-window) and scored the same way. Medians over pairs, as a Markdown table. Run:
    python -m bench.frame_match_truth SEQ_DIR [SEQ_DIR ...] [--frontends clear-ir clean-oracle] [--gaps 1 3] \
        [--flow [--flow-window PX]] [--weights FILE]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from datasets.bag_reader import open_recording
from datasets.sim.truth import TruthReader
from denoise.registry import make_denoiser
from denoise.weights import MODELS
from frontend.evaluation import CORRECT_PX, correct_matches, depth_transfers
from frontend.matching import Matches, match_features
from frontend.registry import make_extractor
from slam.bench.plan import frontend_choice
from slam.config import SlamConfig
from slam.optical_flow import follow
from slam.pipeline import ORACLE_FRONTEND

FIXED_PX = 2.0
MOTION_PX = (2.0, 8.0)  # motion_kept: true image motions in this range (px at the scale found), a straight's
KEPT_SHARE = 0.6  # motion_kept: matches ending within this share of the true motion's length of its end
FLOW_KEYPOINTS = 300


def frame_images(seq: Path, frontend: str, scale: float | None, weights: Path | None = None):
    """(t, image at the frontend's scale, depth in metres at full size) of every frame, and the IR1 camera;
    `weights`: a learned frontend's denoiser weights (default: the shipped file; classical frontends and the oracle
    ignore them, so one command can compare a candidate file with the classical rows)."""
    oracle = frontend == ORACLE_FRONTEND
    choice = frontend_choice(frontend)
    s = choice.scale if scale is None else scale
    learned = choice.denoiser in MODELS
    denoiser = None if oracle else make_denoiser(choice.denoiser, weights if learned else None)
    truth = TruthReader(seq / "truth") if oracle else None
    out = []
    with open_recording(seq / "seq.bag") as rec:
        cam, gt = rec.rig.ir1, rec.ground_truth
        size = (round(cam.width * s), round(cam.height * s))
        view = cam.scaled(s) if s != 1 else cam
        for f in rec.frames(depth=True, color=False, ir2=False):
            if oracle:
                image = truth.clean(f.index, size[::-1])
            else:
                depth = cv2.resize(f.depth, size, interpolation=cv2.INTER_NEAREST) if s != 1 else f.depth
                image = denoiser.denoise_view(cv2.resize(f.ir, size, interpolation=cv2.INTER_AREA) if s != 1 else f.ir,
                                              depth * rec.rig.depth_scale, view, f.t)
            out.append((f.t, image, f.depth.astype(np.float64) / 1000.0))  # Frame depth is millimetres
    return out, cam, gt


def followed_counts(image_a: np.ndarray, image_b: np.ndarray, keypoints: np.ndarray, a_to_b, scale: float,
                    window: int) -> tuple[int, int]:
    """(followed, correct) of the strongest keypoints of image a followed into image b by the SLAM's optical flow
    (SlamConfig's settings with a Lucas-Kanade `window` in px at the flow's scale)."""
    c = SlamConfig()
    shrink = lambda im: cv2.resize(im, None, fx=c.flow_image_scale, fy=c.flow_image_scale,  # noqa: E731
                                   interpolation=cv2.INTER_AREA)
    uv = keypoints[:FLOW_KEYPOINTS].astype(np.float64)
    moved, keep = follow(shrink(image_a), shrink(image_b), uv, window, c.flow_levels,
                         c.flow_max_forward_backward_px, c.fixed_pattern_px, c.flow_image_scale)
    idx = np.flatnonzero(keep)
    same = Matches(np.arange(len(idx)), np.arange(len(idx)), np.zeros(len(idx)))
    correct = correct_matches(uv[idx] / scale, moved[idx] / scale, same, a_to_b, CORRECT_PX / scale)
    return len(idx), int(correct.sum())


def motion_kept(start: np.ndarray, matched: np.ndarray, true_end: np.ndarray, seen: np.ndarray) -> float:
    """Median share of the true image motion that the matched keypoints show along it, over small motions
    (MOTION_PX: a straight's steps; the turns' 15-60 px jump whatever holds a keypoint back and keep ~1.00). A match
    counts when it ends within KEPT_SHARE of the true motion's length from the true end: a window symmetric about a
    match that moved exactly as the scene did, so selection alone does not pull the median either way (the clean
    target scores 1.00). NaN without such matches."""
    true = true_end - start
    length = np.linalg.norm(true, axis=1)
    keep = (seen & (length >= MOTION_PX[0]) & (length <= MOTION_PX[1])
            & (np.linalg.norm(matched - true_end, axis=1) < KEPT_SHARE * length))
    if not keep.any():
        return float("nan")
    along = np.sum((matched - start)[keep] * true[keep], axis=1) / length[keep] ** 2
    return float(np.median(along))


def pair_counts(frames, cam, gt, gap: int, extractor, flow_window: int | None = None) -> np.ndarray:
    """Per pair: keypoints, matches, correct, correct within 1 px, the correct ones' median error (px at the scale
    found), the share of the scene's motion the matches show (motion_kept), image-fixed wrong ones; with a
    `flow_window` also followed and correct."""
    poses = [gt.poses[np.argmin(np.abs(gt.t - t))] for t, _, _ in frames]
    feats = [extractor.extract(image) for _, image, _ in frames]
    rows = []
    for i in range(len(frames) - gap):
        j = i + gap
        s = feats[i].image_size[0] / cam.width
        m = match_features(feats[i], feats[j])
        k0, k1 = feats[i].keypoints / s, feats[j].keypoints / s  # in IR1's full-size pixels, where depth is
        i_to_j, _ = depth_transfers(cam, frames[i][2], frames[j][2], poses[i], poses[j])
        landed, seen = i_to_j(k0[m.index0])
        error = np.linalg.norm(landed - k1[m.index1], axis=1) * s  # px at the scale they were found
        correct = seen & (error <= CORRECT_PX)  # frontend.evaluation.correct_matches, at the scale found
        fixed = np.linalg.norm(k1[m.index1] - k0[m.index0], axis=1) * s < FIXED_PX
        row = (len(feats[i]), len(m), correct.sum(), (correct & (error <= 1)).sum(),
               np.median(error[correct]) if correct.any() else np.nan,
               motion_kept(k0[m.index0] * s, k1[m.index1] * s, landed * s, seen), (fixed & ~correct).sum())
        if flow_window is not None:
            row += followed_counts(frames[i][1], frames[j][1], feats[i].keypoints, i_to_j, s, flow_window)
        rows.append(row)
    return np.array(rows)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sequences", nargs="+", type=Path, help="slam sim output folders (seq.bag and truth/)")
    p.add_argument("--frontends", nargs="+", default=["clear-ir", ORACLE_FRONTEND])
    p.add_argument("--resize", type=float, default=None, help="image scale (default: each frontend's own)")
    p.add_argument("--gaps", nargs="+", type=int, default=[1, 3])
    p.add_argument("--features", default="orb")
    p.add_argument("--weights", type=Path, default=None,
                   help="denoiser weights of the learned frontends (default: the shipped file; classical ones ignore it)")
    p.add_argument("--flow", action="store_true",
                   help=f"also follow the {FLOW_KEYPOINTS} strongest keypoints by the SLAM's optical flow")
    p.add_argument("--flow-window", type=int, default=None,
                   help="the flow's Lucas-Kanade window in px at its scale (default: the frontend's, as `slam run`)")
    args = p.parse_args()
    extractor = make_extractor(args.features)
    flow_columns = " followed | followed correct |" if args.flow else ""
    print("| sequence | frontend | gap | keypoints | matches | correct | within 1 px | error of correct, px |"
          " motion kept (2-8 px) | wrong, image-fixed |" + flow_columns)
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |" + " --- | --- |" * args.flow)
    for seq in args.sequences:
        for frontend in args.frontends:
            frames, cam, gt = frame_images(seq, frontend, args.resize, args.weights)
            window = args.flow_window or frontend_choice(frontend).flow_window
            for gap in args.gaps:
                rows = pair_counts(frames, cam, gt, gap, extractor, window if args.flow else None)
                med = np.nanmedian(rows, axis=0)
                cells = [f"{v:.2f}" if k in (4, 5) else f"{v:.0f}" for k, v in enumerate(med)]
                print(f"| {seq.name} | {frontend} | {gap} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
