"""Frame-to-frame depth odometry: point-to-plane ICP on the depth image aligned to IR1.

The D455's depth comes from matching its two IR images on the projector's dots, so it stays dense in the dark, where
the denoised IR gives few repeatable corners. Projective data association over a coarse-to-fine pyramid
(KinectFusion, Newcombe et al. 2011) and the linearised point-to-plane error (Low 2004), Huber-weighted at a robust
scale of the residuals; the coarse levels weigh the guess's translation as a prior. Along a direction the geometry
leaves unconstrained (sliding along a wall) the guess is kept and returned as free, for the features to weigh in; a
guess the motion model got wrong by a turn step is first re-turned by a coarse yaw search.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slam.geometry import invert, orthonormalised, se3_exp, se3_log
from slam.point_to_plane import normal_equations, surface_smoothed, truncated_cost


NULL_SHARE = 1e-4  # a direction seen this much less than a level's best is numerically null: no step along it


@dataclass(frozen=True)
class DepthOdometryOptions:
    finest_width: int = 160  # px: the depth image is halved until it is this wide (160×120 from 640×480)
    levels: int = 3
    iterations: tuple[int, ...] = (4, 4, 3)  # per level, coarse to fine
    max_distance_m: tuple[float, ...] = (0.2, 0.1, 0.1)  # a correspondence farther apart is not one: at the finest
    # level 5 cm refused a fifth of the frames under doubled depth noise (docs/robustness.md, the sweep)
    source_stride: int = 2  # every n-th pixel of the current frame (in both directions) at the finest level
    turn_search_dps: float = 60.0  # yaw guesses within this rate × the frame interval of the motion model's (the
    # fastest turns of the paper's recordings), scored at the coarsest level: ±12° at 5 fps, ±2° at 30 Hz. A search
    # as wide at 30 Hz as at 5 fps found wrong minima in corners (docs/robustness.md)
    turn_step_dps: float = 15.0  # × the frame interval: 3° steps at 5 fps, 0.5° at 30 Hz
    min_inlier_share: float = 0.7  # of the current frame's points that land on a reference pixel with depth, at the
    # finest level; counted over all of them, a turn under doubled depth noise (the view and its holes moving on) put
    # converged alignments at 0.69 and handed their frames to a features-only pose 5-30 cm off (docs/robustness.md)
    min_overlap_share: float = 0.5  # and at least this share of them lands on such a pixel
    min_constraint: float = 0.018  # eigenvalue of the per-point information below which a direction is left free
    guess_accel: float = 2.0  # m/s²: the guess's translation is trusted to ½·a·dt² (1.1 mm at 30 Hz, 4 cm at 5 fps), a
    # prior weighed against the depth at the coarse levels (SlamConfig.free_motion_accel sets it in `slam run`)
    min_level_points: int = 200  # a coarse level with fewer valid pixels in either frame is skipped: at 3 m the
    # coarsest (40×30) kept 40 of its 1200 pixels (noisy far depth fails the one-surface test of _halve), and ICP
    # there gave no pose on 40 of the first 60 frames of the paper's FB in test-lab, the camera standing still


@dataclass
class DepthLevel:
    K: np.ndarray
    vertex: np.ndarray  # H×W×3 float32 camera-frame points
    normal: np.ndarray  # H×W×3 float32 unit normals facing the camera
    valid: np.ndarray  # H×W bool: depth and a normal

    def __post_init__(self):
        # row-major float64 copies, read by flat pixel index on every ICP step (slam/point_to_plane.py); the same
        # values
        self.flat_vertex = self.vertex.reshape(-1, 3).astype(np.float64)
        self.flat_normal = self.normal.reshape(-1, 3).astype(np.float64)
        self.flat_valid = self.valid.ravel()
        self._sources: dict[int, np.ndarray] = {}

    def sources(self, stride: int) -> np.ndarray:
        """N×3 float64 points of the valid pixels on every `stride`-th row and column (cached: a frame is aligned
        from up to four starts)."""
        if stride not in self._sources:
            self._sources[stride] = self.vertex[::stride, ::stride][self.valid[::stride, ::stride]].astype(np.float64)
        return self._sources[stride]


@dataclass
class DepthPyramid:
    """One frame's depth at the odometry's levels, coarse to fine (built once, used as current then reference)."""

    levels: list[DepthLevel]


@dataclass
class DepthAlignment:
    T_ref_cur: np.ndarray
    n_inliers: int
    inlier_share: float  # of the current frame's points
    rmse_m: float
    constraint: float  # smallest eigenvalue of the per-point information matrix
    ok: bool
    free: np.ndarray  # 6×k basis of the twists (ω, v) of T_ref_cur ← exp(δ)·T_ref_cur the geometry leaves free


def _halve(z: np.ndarray) -> np.ndarray:
    """2×2 mean where all four pixels have depth and lie on one surface (no averaging across a depth edge)."""
    h, w = z.shape[0] // 2 * 2, z.shape[1] // 2 * 2
    a, b, c, d = z[0:h:2, 0:w:2], z[1:h:2, 0:w:2], z[0:h:2, 1:w:2], z[1:h:2, 1:w:2]
    lo = np.minimum(np.minimum(a, b), np.minimum(c, d))
    hi = np.maximum(np.maximum(a, b), np.maximum(c, d))
    mean = (a + b + c + d) * np.float32(0.25)
    return np.where((lo > 0) & (hi - lo <= 0.05 * mean), mean, np.float32(0))


def _level(z: np.ndarray, K: np.ndarray) -> DepthLevel:
    """Vertices of the depth as measured; normals of the surface-smoothed depth: a point-to-plane Jacobian built from
    noisy normals biases the fit along what the geometry sees weakly (errors in the regressors; docs/robustness.md)."""
    h, w = z.shape
    u = np.arange(w, dtype=np.float32)[None, :]
    v = np.arange(h, dtype=np.float32)[:, None]
    V = np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z], axis=2).astype(np.float32)
    zs = surface_smoothed(z)
    Vs = np.stack([(u - K[0, 2]) * zs / K[0, 0], (v - K[1, 2]) * zs / K[1, 1], zs], axis=2).astype(np.float32)
    dx, dy = np.zeros_like(V), np.zeros_like(V)
    dx[:, 1:-1] = Vs[:, 2:] - Vs[:, :-2]
    dy[1:-1] = Vs[2:] - Vs[:-2]
    N = np.cross(dx, dy)
    norm = np.linalg.norm(N, axis=2)
    has = z > 0
    valid = has & (norm > 0)
    valid[:, 1:-1] &= has[:, 2:] & has[:, :-2]
    valid[1:-1] &= has[2:] & has[:-2]
    valid[:, [0, -1]] = False
    valid[[0, -1]] = False
    N /= np.maximum(norm, 1e-12)[..., None]
    N *= np.where(np.sum(N * V, axis=2) > 0, -1.0, 1.0).astype(np.float32)[..., None]  # face the camera
    return DepthLevel(K, V, N, valid)


def _scaled_K(K: np.ndarray, s: float) -> np.ndarray:
    """Intrinsics of an image resampled by s (pixel centres kept: c' = (c + 0.5)·s − 0.5)."""
    Ks = K.astype(np.float64).copy()
    Ks[0, 0], Ks[1, 1] = K[0, 0] * s, K[1, 1] * s
    Ks[0, 2], Ks[1, 2] = (K[0, 2] + 0.5) * s - 0.5, (K[1, 2] + 0.5) * s - 0.5
    return Ks


def depth_pyramid(depth_m: np.ndarray, K: np.ndarray, options: DepthOdometryOptions = DepthOdometryOptions(),
                  ) -> DepthPyramid:
    """The odometry's levels of a metric depth image (H×W float, 0 = none) taken with intrinsics K."""
    z = depth_m.astype(np.float32)
    s = 1.0
    while z.shape[1] >= 2 * options.finest_width:
        z, s = _halve(z), s / 2
    levels = []
    for i in range(options.levels):
        levels.append(_level(z, _scaled_K(K, s)))
        if i < options.levels - 1:
            z, s = _halve(z), s / 2
    return DepthPyramid(levels[::-1])


@dataclass
class _Step:
    T: np.ndarray
    n_inliers: int
    n_partnered: int  # points on a reference pixel with depth, inliers or not
    rmse_m: float
    eigval: np.ndarray  # of the per-point information matrix at the last linearisation
    eigvec: np.ndarray


def _iterate(ref: DepthLevel, src: np.ndarray, T: np.ndarray, T0: np.ndarray, iterations: int, max_distance: float,
             min_constraint: float, guess_sigma_m: float) -> _Step | None:
    """Gauss-Newton on the point-to-plane error of src (N×3, current camera) against ref, with a prior at the guess T0
    of standard deviation `guess_sigma_m` on the translation (0: none); None: no overlap. The prior is weighed against
    the residuals' own spread, so a direction the depth sees far less than the guess is known keeps the guess, graded
    by its information: a level with few points cannot slide along a wall on noise."""
    step = None
    h, w = ref.valid.shape
    for _ in range(iterations):
        H, g, n, rmse, partnered = normal_equations(src, T, ref.K, ref.flat_vertex, ref.flat_normal, ref.flat_valid,
                                                    w, h, max_distance)
        if n < 6:
            return None
        eigval, eigvec = np.linalg.eigh(H / n)
        # no step along a direction the geometry leaves free, nor, at any level, along a numerically null one (with
        # normals of the smoothed depth a lone wall's roll is null, not noise)
        constrained = (eigval >= min_constraint) & (eigval >= NULL_SHARE * eigval[-1])
        V = eigvec[:, constrained]
        if guess_sigma_m > 0:  # MAP: Σr² + (rmse/σ)²·|v − v0|², v the twist's translation (to first order from T0)
            weight = np.diag([0.0, 0, 0, 1, 1, 1]) * (rmse / guess_sigma_m) ** 2
            H, g = H + weight, g + weight @ se3_log(T @ invert(T0))
        delta = -V @ np.linalg.solve(V.T @ H @ V + 1e-9 * np.eye(V.shape[1]), V.T @ g)  # within the constrained span
        T = se3_exp(delta) @ T
        step = _Step(T, n, partnered, rmse, eigval, eigvec)
        if np.abs(delta).max() < 1e-6:
            break
    return step


def _best_turn(ref: DepthLevel, src: np.ndarray, T: np.ndarray, options: DepthOdometryOptions,
               dt_s: float) -> np.ndarray:
    """The guess turned about the camera's vertical axis by whichever yaw fits the coarse depth best: a motion model
    misses the start and end of a turn by a whole turn step, and from there ICP falls into a wrong minimum."""
    best, best_cost = T, np.inf
    h, w = ref.valid.shape
    search, step = options.turn_search_dps * dt_s, options.turn_step_dps * dt_s
    for yaw in np.radians(np.arange(-search, search + 1e-9, step)):
        candidate = T @ se3_exp(np.array([0.0, yaw, 0.0, 0.0, 0.0, 0.0]))
        cost = truncated_cost(src, candidate, ref.K, ref.flat_vertex, ref.flat_normal, ref.flat_valid, w, h,
                              options.max_distance_m[0])
        if cost < best_cost:
            best, best_cost = candidate, cost
    return best


def align(reference: DepthPyramid, current: DepthPyramid, T_ref_cur: np.ndarray,
          options: DepthOdometryOptions = DepthOdometryOptions(), dt_s: float = 0.2) -> DepthAlignment:
    """The pose of the current frame in the reference frame's camera, refined from T_ref_cur; along directions the
    geometry leaves free (solution remapping, Zhang, Kaess & Singh 2016) it keeps the guess. ICP runs from the guess
    and, where the coarse yaw search prefers another turn, from that too; the alignment whose inliers fit closer (lower
    rmse) wins: the coarsest depth alone sometimes prefers a wrong turn by a step, and a pose slid along a wall keeps
    more inliers, less closely. `dt_s`: seconds between the two frames, which sizes the yaw search and the prior on
    the guess's translation (default: 5 fps)."""
    T0 = orthonormalised(T_ref_cur)
    sigma = 0.5 * options.guess_accel * dt_s ** 2 if dt_s > 0 else 0.0
    result = _refine(reference, current, T0, T0, options, sigma)
    if options.turn_search_dps > 0 and dt_s > 0:
        coarse = current.levels[0]
        turned = _best_turn(reference.levels[0], coarse.sources(1), T0, options, dt_s)
        if not np.array_equal(turned, T0):
            other = _refine(reference, current, turned, T0, options, sigma)
            if (other.ok, -other.rmse_m) > (result.ok, -result.rmse_m):
                result = other
    return result


def _refine(reference: DepthPyramid, current: DepthPyramid, T: np.ndarray, T0: np.ndarray,
            options: DepthOdometryOptions, guess_sigma_m: float) -> DepthAlignment:
    """Coarse-to-fine ICP from T, with the prior at the guess T0; free directions keep T0."""
    step = None
    last = len(reference.levels) - 1
    for i, (ref, cur) in enumerate(zip(reference.levels, current.levels)):
        if i < last and min(ref.valid.sum(), cur.valid.sum()) < options.min_level_points:
            continue
        stride = options.source_stride if i == last else 1
        src = cur.sources(stride)
        # the coarse levels have too few points to tell a free direction (the finest level decides): they step in every
        # direction, weighed against the prior on the guess. Stepping freely, the coarsest slid 5 cm along a wall on
        # 252 points in a turn of the test-lab SQ1, to where the finest saw that direction as constrained; stepping
        # only along what they see, they lost the start of the test-lab FB (docs/robustness.md)
        step = _iterate(ref, src, T, T0, options.iterations[i], options.max_distance_m[i],
                        *((options.min_constraint, 0.0) if i == last else (0.0, guess_sigma_m)))
        if step is None:
            return DepthAlignment(T0.copy(), 0, 0.0, np.inf, 0.0, False, np.eye(6))
        T = step.T
    free = step.eigval < options.min_constraint
    if free.any():  # early steps, before the rotation was right, may have moved along a free direction: undo that
        constrained = step.eigvec[:, ~free]
        T = se3_exp(constrained @ (constrained.T @ se3_log(T @ invert(T0)))) @ T0
        step = _iterate(reference.levels[last], src, T, T0, options.iterations[last], options.max_distance_m[last],
                        options.min_constraint, 0.0) or step
    share = step.n_inliers / max(len(src), 1)
    agreeing = step.n_inliers / max(step.n_partnered, 1)
    overlap = step.n_partnered / max(len(src), 1)
    free = step.eigval < options.min_constraint
    # a free direction that is mostly rotation: the guess's turn rate decided it, and that is what a motion model gets
    # wrong (the start and end of a turn); a free translation keeps the guess's speed, which a robot holds
    turn_free = bool(np.any(np.linalg.norm(step.eigvec[:3, free], axis=0) > 0.5))
    return DepthAlignment(step.T, step.n_inliers, share, step.rmse_m, float(step.eigval[0]),
                          agreeing >= options.min_inlier_share and overlap >= options.min_overlap_share
                          and not turn_free, step.eigvec[:, free])
