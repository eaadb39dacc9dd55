"""`ir-fusion`: the projector's dot samples of the last frames, moved into the current frame by depth odometry,
filled inside depth layers, and averaged with the last output moved the same way (a running average in the scene).

Why: the dots ride with the camera while the scene moves under them, so one frame samples the scene at the same
image positions every time and a one-frame reconstruction "peak-locks" (its keypoints jump between dot positions).
Samples from several frames, each moved to where its surface point is now, sample the scene densely at positions
that move with it. Each sample's brightness is freed of the 1/d² falloff (by the aligned depth) and of its dot's own
brightness (a running flat field of the projector). On the simulator's reserved SQ1 ELL, the clean target sampled at
one frame's dots and filled is held still under monocular SLAM, and the samples of 5-10 frames moved by the true
poses track (docs/denoiser-dark.md, `python -m bench.dot_sampling_ceiling`). Here the motion comes from the
recording itself: point-to-plane ICP on the aligned depth (slam.depth_odometry), which the D455 computes from these
very dots, so it holds in the dark.

A frame without depth, or whose alignment fails, starts the history again from its own samples.
"""
from __future__ import annotations

import cv2
import numpy as np

from datasets.camera import Camera
from denoise.base import Denoiser, to_grey
from denoise.classical import dot_peaks
from denoise.exposure import CLIP_QUANTILE, exposure_gain
from denoise.fill import depth_fill, gauss_fill

FRAMES = 8  # the frame and the 7 before it
FILL_SIGMA = 3.5  # px at 640×480 (half the dot spacing); scaled with the image width
Z_TEST = 0.05  # a moved sample is kept where it lands within this share of the frame's own depth
OUTPUT_MEAN = 0.45  # the filled image is scaled to this mean brightness
MIN_INLIER_SHARE = 0.7  # of the frame's depth points that must find their surface for an alignment to be kept
FLAT_FIELD_PRIOR = 3.0  # frames' worth of the typical brightness a dot's running mean starts from
EXPOSURE_MEAN = 0.35  # each frame's samples are brought to one exposure first (denoise.exposure)
CARRY = 0.95  # share of the last output, moved into the frame, kept where it lands on the surface (DotFusion._carried)
CARRY_INTERVAL_S = 0.2  # CARRY is per this much time (the 5 fps it was tuned at): a frame dt later keeps
# CARRY ** (dt / 0.2)
# (per frame, a 30 Hz recording kept 0.7 s of the scene where 5 fps keeps 4 s, and monocular SLAM on ir-fusion at
# 30 Hz FB ELL collapsed: 10.0 % of path against 2.1 % in time; docs/robustness.md)


def splat(points: np.ndarray, values: np.ndarray, camera: Camera, depth: np.ndarray,
          z_test: float = Z_TEST) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """N×3 points in the current camera with their values → (value sums, counts, depth sums), H×W float64 images of
    the samples that land in the image on the surface the current depth (H×W metres, 0 = none) sees there."""
    h, w = depth.shape
    sums = [np.zeros(h * w) for _ in range(3)]
    front = points[:, 2] > 1e-3
    if not front.any():
        return tuple(s.reshape(h, w) for s in sums)
    points, values = points[front], values[front]
    uv = camera.project(points)
    c, r = np.rint(uv[:, 0]).astype(np.int64), np.rint(uv[:, 1]).astype(np.int64)
    inside = (c >= 0) & (c < w) & (r >= 0) & (r < h)
    c, r, z, v = c[inside], r[inside], points[inside, 2], values[inside]
    own = depth[r, c]
    ok = (own > 0) & (np.abs(own - z) <= z_test * own)
    flat = r[ok] * w + c[ok]
    out = [np.bincount(flat, weights=x, minlength=h * w) for x in (v[ok], np.ones(int(ok.sum())), z[ok])]
    return tuple(o.reshape(h, w) for o in out)


class DotFusion(Denoiser):
    """`ir-fusion` (see the module docstring). Needs each frame's depth and camera: `denoise_view`."""

    name = "ir-fusion"
    uses_depth = True
    without_depth = "fuses no frames and fills each frame's own dots"

    def __init__(self, frames: int = FRAMES, carry: float = CARRY):
        self.frames = frames
        self.carry = carry
        self.reset()

    def reset(self) -> None:
        self._history: list[tuple[np.ndarray, np.ndarray]] = []  # (N×3 points in the last frame's camera, values)
        self._pyramid = None
        self._motion = np.eye(4)  # T_prev_cur of the last step: the next alignment's first guess
        self._flat_sum = None  # per pixel: summed falloff-corrected dot brightness over the frames seen
        self._flat_count = None
        self._last = None  # the last output (H×W float32) and its depth, for the carried share
        self._last_t = None  # its stamp (s), or None

    def _samples(self, grey: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(peak pixels H×W bool, H×W float32 brightness at one exposure)."""
        gain = exposure_gain(grey, EXPOSURE_MEAN, CLIP_QUANTILE)
        peaks, smooth = dot_peaks(grey)
        return peaks, smooth.astype(np.float32) * np.float32(gain / 255.0)

    def _flattened(self, rows: np.ndarray, cols: np.ndarray, values: np.ndarray, shape) -> np.ndarray:
        """Values over the running mean brightness of the dots at their pixels (a flat field of the projector): each
        dot has a brightness of its own that rides with the camera while the scene under it changes, and on dark
        frames that, not the scene, is most of a dot's brightness (docs/denoiser-dark.md, `bench.dark_input_budget`).
        The mean starts from FLAT_FIELD_PRIOR frames' worth of the frame's typical value."""
        if self._flat_sum is None or self._flat_sum.shape != shape:
            self._flat_sum, self._flat_count = np.zeros(shape, np.float32), np.zeros(shape, np.float32)
        self._flat_sum[rows, cols] += values
        self._flat_count[rows, cols] += 1.0
        # the 3×3 neighbourhood: a dot's peak moves by a pixel as the depth it lands on changes (projector parallax)
        total = cv2.boxFilter(self._flat_sum, -1, (3, 3), normalize=False)[rows, cols]
        count = cv2.boxFilter(self._flat_count, -1, (3, 3), normalize=False)[rows, cols]
        typical = float(np.median(values))
        mean = (total + typical * FLAT_FIELD_PRIOR) / (count + FLAT_FIELD_PRIOR)
        return values / np.maximum(mean, 1e-6) * typical

    @staticmethod
    def _output(filled: np.ndarray) -> np.ndarray:
        mean = max(float(filled.mean()), 1e-3)
        return np.clip(np.round(filled * (OUTPUT_MEAN * 255.0 / mean)), 0, 255).astype(np.uint8)

    def _carry_share(self, t: float | None) -> float:
        """The last output's share in this frame: CARRY per CARRY_INTERVAL_S of the stamps' step (a frame without a
        stamp, or after one without, counts as one CARRY_INTERVAL_S, as clear-ir-fusion's training inputs do)."""
        last_t, self._last_t = self._last_t, t
        if t is None or last_t is None:
            return self.carry
        return self.carry ** round(max(t - last_t, 0.0) / CARRY_INTERVAL_S, 6)  # 5 fps stamps give CARRY exactly

    def _carried(self, filled: np.ndarray, depth_m: np.ndarray, camera: Camera, T_prev_cur: np.ndarray | None,
                 carry: float) -> np.ndarray:
        """`filled` blended with the last output moved into this frame: a running average in the scene, as
        KinectFusion averages a surface over frames (Newcombe et al. 2011). Each frame's fill changes as new samples
        arrive, so without it a corner does not keep its look over frames (on quick-bench SQ1 ELL, ORB matches kept
        over 3 frames: 11 without, 72 with CARRY 0.95; docs/denoiser-dark.md)."""
        out = filled / max(float(filled.mean()), 1e-6)
        if carry > 0 and T_prev_cur is not None and self._last is not None and self._last[0].shape == out.shape:
            last, last_depth = self._last
            h, w = depth_m.shape
            rows, cols = np.nonzero(depth_m > 0)
            p = camera.backproject(np.stack([cols, rows], 1).astype(np.float64), depth_m[rows, cols])
            p = p @ T_prev_cur[:3, :3].T + T_prev_cur[:3, 3]
            uv = camera.project(p).astype(np.float32)
            map_x, map_y = np.full((h, w), -1.0, np.float32), np.full((h, w), -1.0, np.float32)
            map_x[rows, cols], map_y[rows, cols] = uv[:, 0], uv[:, 1]
            moved = cv2.remap(last, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=-1)
            seen_z = cv2.remap(last_depth, map_x, map_y, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                               borderValue=0)
            z = np.zeros((h, w), np.float32)
            z[rows, cols] = p[:, 2]
            ok = (moved >= 0) & (seen_z > 0) & (np.abs(seen_z - z) <= Z_TEST * np.maximum(z, 1e-3))
            out = np.where(ok, (1 - carry) * out + carry * moved, out)
        self._last = (out.astype(np.float32), depth_m.astype(np.float32))
        return out

    def _denoise(self, image: np.ndarray) -> np.ndarray:
        """Without depth: this frame's own samples, plainly filled (the history restarts)."""
        self.reset()
        peaks, brightness = self._samples(to_grey(image))
        sigma = FILL_SIGMA * image.shape[1] / 640.0
        return self._output(gauss_fill(brightness * peaks, peaks.astype(np.float32), sigma))

    def denoise_view(self, image: np.ndarray, depth_m: np.ndarray | None = None,
                     camera: Camera | None = None, t: float | None = None) -> np.ndarray:
        if depth_m is None or camera is None:
            return self(image)
        from slam.depth_odometry import align, depth_pyramid  # the SLAM room's ICP, imported where depth is given

        grey = to_grey(self._checked(image))
        peaks, brightness = self._samples(grey)
        pyramid = depth_pyramid(depth_m, camera.K)
        T_prev_cur = None
        if self._pyramid is not None and self._history:
            step = align(self._pyramid, pyramid, self._motion)
            # a direction the geometry leaves free keeps the motion model's guess: fine for samples a few frames old,
            # so unlike the tracker the fusion asks only that most points found their surface
            if step.inlier_share >= MIN_INLIER_SHARE:
                T_cur_prev = np.linalg.inv(step.T_ref_cur)
                self._history = [(p @ T_cur_prev[:3, :3].T + T_cur_prev[:3, 3], v) for p, v in self._history]
                self._motion = T_prev_cur = step.T_ref_cur
            else:
                self._history, self._motion = [], np.eye(4)
        self._pyramid = pyramid
        rows, cols = np.nonzero(peaks & (depth_m > 0))
        points = camera.backproject(np.stack([cols, rows], 1).astype(np.float64), depth_m[rows, cols])
        values = brightness[rows, cols].astype(np.float64)
        if len(values):  # a dot's irradiance falls as 1/d² (inverse square): undo it about the median depth
            z = depth_m[rows, cols]
            values = values * (z / np.median(z)) ** 2
            values = self._flattened(rows, cols, values, peaks.shape)
        self._history = [(points, values), *self._history][:self.frames]
        values = np.concatenate([v for _, v in self._history])
        sums, counts, depths = splat(np.concatenate([p for p, _ in self._history]), values, camera, depth_m)
        sigma = FILL_SIGMA * camera.width / 640.0
        filled = depth_fill(sums.astype(np.float32), counts.astype(np.float32), depth_m.astype(np.float32),
                            (depths / np.maximum(counts, 1.0)).astype(np.float32), sigma)
        return self._output(self._carried(filled, depth_m, camera, T_prev_cur, self._carry_share(t)))
