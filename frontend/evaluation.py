"""Feature-benchmark metrics on image pairs with known geometry: repeatability, matching score, homography and
relative-pose accuracy, and the phantom-feature rate (keypoints on projected dots).

A pair's geometry is a `PointTransfer` each way: where a keypoint of one image lands in the other and whether it is
seen there. `HomographyTransfer` covers synthetic warps (SuperPoint / HPatches protocol); `DepthTransfer` covers
frame pairs of a sequence (true depth of the first image, true relative pose, occlusion checked against the second
image's depth). All metrics are vectorised over keypoints.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import cv2
import numpy as np

from datasets.camera import Camera
from frontend.features import Features
from frontend.homography import inside, warp_points
from frontend.matching import Matches, l2_distances

CORRECT_PX = 3.0  # a keypoint is repeated / a match is correct within this many pixels (SuperPoint, HPatches)
SHARED_MARGIN_PX = 4.0  # a transferred point must land this far inside the other image (drops warp-edge artefacts)
OCCLUSION_ABS_M, OCCLUSION_REL = 0.03, 0.05  # transferred depth must agree with the other view's depth this well
RANSAC_PX = 3.0


class PointTransfer(Protocol):
    def __call__(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """N×2 pixels of one image → (N×2 pixels in the other image, N bool: seen there)."""


@dataclass(frozen=True)
class HomographyTransfer:
    """Points through a 3×3 homography into an image of `size` = (width, height)."""

    homography: np.ndarray
    size: tuple[int, int]
    margin: float = SHARED_MARGIN_PX

    def __call__(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        mapped = warp_points(self.homography, points)
        return mapped, inside(mapped, self.size[1], self.size[0], self.margin)


def homography_transfers(homography: np.ndarray, size_a: tuple[int, int],
                         size_b: tuple[int, int]) -> tuple[HomographyTransfer, HomographyTransfer]:
    """(A → B, B → A) for an image B = A warped by `homography`."""
    return (HomographyTransfer(np.asarray(homography, np.float64), size_b),
            HomographyTransfer(np.linalg.inv(homography), size_a))


@dataclass(frozen=True)
class DepthTransfer:
    """Points of image A through A's true depth (H×W metres, 0 = none) and the pose T_b_a into image B.

    Seen in B: A has depth there, the point is in front of B and inside it, and B's own depth at the landing pixel
    agrees with the point's depth in B (else something hides it, or it fell off a depth edge).
    """

    camera: Camera
    depth_a: np.ndarray
    depth_b: np.ndarray
    T_b_a: np.ndarray
    margin: float = SHARED_MARGIN_PX

    def __call__(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        points = np.asarray(points, np.float64).reshape(-1, 2)
        h, w = self.depth_a.shape
        col = np.clip(np.rint(points[:, 0]).astype(int), 0, w - 1)
        row = np.clip(np.rint(points[:, 1]).astype(int), 0, h - 1)
        z_a = self.depth_a[row, col].astype(np.float64)
        p_b = self.camera.backproject(points, z_a) @ self.T_b_a[:3, :3].T + self.T_b_a[:3, 3]
        z_b = p_b[:, 2]
        in_front = (z_a > 0) & (z_b > 1e-3)
        mapped = self.camera.project(np.where(in_front[:, None], p_b, [0.0, 0.0, 1.0]))
        seen = in_front & inside(mapped, h, w, self.margin)
        col_b = np.clip(np.rint(mapped[:, 0]).astype(int), 0, w - 1)
        row_b = np.clip(np.rint(mapped[:, 1]).astype(int), 0, h - 1)
        seen &= np.abs(self.depth_b[row_b, col_b] - z_b) <= np.maximum(OCCLUSION_ABS_M, OCCLUSION_REL * z_b)
        return mapped.astype(np.float32), seen


def depth_transfers(camera: Camera, depth_a: np.ndarray, depth_b: np.ndarray, T_world_a: np.ndarray,
                    T_world_b: np.ndarray) -> tuple[DepthTransfer, DepthTransfer]:
    """(A → B, B → A) for two views of a static scene with true depths and camera poses T_world_cam."""
    T_b_a = np.linalg.inv(T_world_b) @ T_world_a
    return (DepthTransfer(camera, depth_a, depth_b, T_b_a),
            DepthTransfer(camera, depth_b, depth_a, np.linalg.inv(T_b_a)))


def relative_pose(T_world_a: np.ndarray, T_world_b: np.ndarray) -> np.ndarray:
    """T_b_a: maps points in camera A into camera B."""
    return np.linalg.inv(T_world_b) @ T_world_a


# --------------------------------------------------------------------------------------- detection and matching
@dataclass(frozen=True)
class PairScores:
    """Counts of one image pair: shared_a / shared_b, keypoints seen in the other image; repeated, shared keypoints
    (of both images) re-detected there; correct, matches whose A keypoint lands within CORRECT_PX of its B keypoint.
    Rates over several pairs pool these counts, so a pair with a handful of keypoints weighs a handful."""

    shared_a: int
    shared_b: int
    repeated: int
    matches: int
    correct: int

    @property
    def repeatability(self) -> float:
        """Share of the shared keypoints re-detected (DeTone et al. 2018, Sec. 7.2); nan when none are shared."""
        return _ratio(self.repeated, self.shared_a + self.shared_b)

    @property
    def matching_score(self) -> float:
        """Correct matches over the mean number of shared keypoints (SuperPoint's M.Score)."""
        return _ratio(2 * self.correct, self.shared_a + self.shared_b)

    @property
    def match_precision(self) -> float:
        return _ratio(self.correct, self.matches)

    def __add__(self, other: PairScores) -> PairScores:
        return PairScores(self.shared_a + other.shared_a, self.shared_b + other.shared_b,
                          self.repeated + other.repeated, self.matches + other.matches, self.correct + other.correct)

    @staticmethod
    def zero() -> PairScores:
        return PairScores(0, 0, 0, 0, 0)


def _nearest_distance(points: np.ndarray, others: np.ndarray) -> np.ndarray:
    """For every point, the pixel distance to the nearest of `others` (inf when there are none)."""
    if len(others) == 0:
        return np.full(len(points), np.inf)
    if len(points) == 0:
        return np.zeros(0)
    return l2_distances(points, others).min(dim=1).values.numpy()


def repeated(keypoints_a: np.ndarray, keypoints_b: np.ndarray, a_to_b: PointTransfer, b_to_a: PointTransfer,
             threshold: float = CORRECT_PX) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(shared A mask, repeated A mask, shared B mask, repeated B mask): a shared keypoint is repeated when a shared
    keypoint of the other image lies within `threshold` px of where it lands (DeTone et al. 2018, Sec. 7.2)."""
    in_b, seen_a = a_to_b(keypoints_a)
    in_a, seen_b = b_to_a(keypoints_b)
    hit_a = np.zeros(len(keypoints_a), bool)
    hit_b = np.zeros(len(keypoints_b), bool)
    hit_a[seen_a] = _nearest_distance(in_b[seen_a], keypoints_b[seen_b]) <= threshold
    hit_b[seen_b] = _nearest_distance(in_a[seen_b], keypoints_a[seen_a]) <= threshold
    return seen_a, hit_a, seen_b, hit_b


def correct_matches(keypoints_a: np.ndarray, keypoints_b: np.ndarray, matches: Matches, a_to_b: PointTransfer,
                    threshold: float = CORRECT_PX) -> np.ndarray:
    """True per match when A's keypoint is seen in B and lands within `threshold` px of the matched B keypoint."""
    landed, seen = a_to_b(keypoints_a[matches.index0])
    error = np.linalg.norm(landed - keypoints_b[matches.index1], axis=1)
    return seen & (error <= threshold)


def _ratio(num: float, den: float) -> float:
    return float(num / den) if den > 0 else float("nan")


def score_pair(features_a: Features, features_b: Features, matches: Matches, a_to_b: PointTransfer,
               b_to_a: PointTransfer, threshold: float = CORRECT_PX) -> PairScores:
    """Repeatability, matching score and match precision counts of one pair with known geometry."""
    kp_a, kp_b = features_a.keypoints, features_b.keypoints
    seen_a, hit_a, seen_b, hit_b = repeated(kp_a, kp_b, a_to_b, b_to_a, threshold)
    return PairScores(shared_a=int(seen_a.sum()), shared_b=int(seen_b.sum()), repeated=int(hit_a.sum() + hit_b.sum()),
                      matches=len(matches), correct=int(correct_matches(kp_a, kp_b, matches, a_to_b, threshold).sum()))


# --------------------------------------------------------------------------------------------- geometry estimation
def estimate_homography(keypoints_a: np.ndarray, keypoints_b: np.ndarray, matches: Matches,
                        seed: int = 0) -> np.ndarray | None:
    """RANSAC homography A → B from the matches (None with fewer than 4 or when RANSAC finds none)."""
    if len(matches) < 4:
        return None
    cv2.setRNGSeed(seed)
    try:
        H, _ = cv2.findHomography(keypoints_a[matches.index0], keypoints_b[matches.index1], cv2.RANSAC, RANSAC_PX)
    except cv2.error:  # degenerate point sets (all collinear or coincident)
        return None
    return None if H is None or not np.all(np.isfinite(H)) else H


def corner_error(estimated: np.ndarray | None, truth: np.ndarray, size: tuple[int, int]) -> float:
    """Mean distance of the image's four corners mapped by the estimate and by the truth (DeTone et al. 2018,
    Sec. 7.3); inf when there is no estimate."""
    if estimated is None:
        return float("inf")
    w, h = size
    corners = np.array([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]], np.float64)
    return float(np.linalg.norm(warp_points(estimated, corners) - warp_points(truth, corners), axis=1).mean())


def rotation_angle_deg(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Angle of the rotation taking R_a to R_b, degrees."""
    cos = (np.trace(R_a.T @ R_b) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def direction_angle_deg(t_a: np.ndarray, t_b: np.ndarray) -> float:
    """Angle between two translation directions up to sign (an essential matrix fixes t only up to scale and, through
    the cheirality check, a sign that can flip on bad data; SuperGlue's evaluation, Sarlin et al. 2020)."""
    cos = abs(float(np.dot(t_a, t_b))) / max(np.linalg.norm(t_a) * np.linalg.norm(t_b), 1e-12)
    return float(np.degrees(np.arccos(np.clip(cos, 0.0, 1.0))))


def relative_pose_error(keypoints_a: np.ndarray, keypoints_b: np.ndarray, matches: Matches, K: np.ndarray,
                        T_b_a: np.ndarray, seed: int = 0) -> tuple[float, float]:
    """(rotation error, translation-direction error) in degrees of the pose recovered from a RANSAC essential matrix
    on the matches, against the true T_b_a; (inf, inf) when fewer than 5 matches or no pose is found."""
    if len(matches) < 5:
        return float("inf"), float("inf")
    pa = keypoints_a[matches.index0].astype(np.float64)
    pb = keypoints_b[matches.index1].astype(np.float64)
    cv2.setRNGSeed(seed)
    try:
        E, inliers = cv2.findEssentialMat(pa, pb, K, method=cv2.RANSAC, prob=0.999, threshold=1.0)
    except cv2.error:  # OpenCV's 5-point solver asserts on degenerate sets, e.g. no motion (dots fixed in view)
        return float("inf"), float("inf")
    if E is None or E.shape != (3, 3):  # degenerate data can give none or several stacked solutions
        return float("inf"), float("inf")
    n_good, R, t, _ = cv2.recoverPose(E, pa, pb, K, mask=inliers)
    if n_good == 0:
        return float("inf"), float("inf")
    return rotation_angle_deg(R, T_b_a[:3, :3]), direction_angle_deg(t.ravel(), T_b_a[:3, 3])


# ------------------------------------------------------------------------------------------------- phantom features
def dilate_mask(mask: np.ndarray, radius_px: int) -> np.ndarray:
    """The mask grown by a disc of `radius_px` (0: unchanged)."""
    if radius_px <= 0:
        return mask.astype(bool)
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius_px + 1, 2 * radius_px + 1))
    return cv2.dilate(mask.astype(np.uint8), disc).astype(bool)


def on_dots(keypoints: np.ndarray, dot_mask: np.ndarray, dilation_px: int = 1) -> np.ndarray:
    """True per phantom-feature candidate: a keypoint whose nearest pixel is on the simulator's dot mask grown by
    `dilation_px` (a detector fires on a dot's rim as well as its centre). The phantom rate is the mean."""
    mask = dilate_mask(dot_mask, dilation_px)
    h, w = mask.shape
    col = np.clip(np.rint(keypoints[:, 0]).astype(int), 0, w - 1)
    row = np.clip(np.rint(keypoints[:, 1]).astype(int), 0, h - 1)
    return mask[row, col]
