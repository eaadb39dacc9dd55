"""Local mapping, run synchronously on each new keyframe (ORB-SLAM's LocalMapping, Mur-Artal et al. 2015, Sec. VI).

Recent-point culling (found/visible ratio, too few views), triangulation of new points with the best covisible
keyframes (descriptor matches among epipolar-compatible pairs, then parallax and reprojection checks), fusion of
duplicates by projection, and a local bundle adjustment over the covisibility window with the keyframes around it
held fixed.
"""
from __future__ import annotations

import time

import numpy as np

from slam.bundle_adjustment import BundleOptions, bundle_adjust
from slam.config import SlamConfig
from slam.geometry import fundamental_from_poses, invert, parallax_cosines, project, triangulate
from slam.map import Keyframe, Map
from slam.matcher import Matcher

CHI2_1D, CHI2_2D = 3.841, 5.991


def visible_mask(K: np.ndarray, size: tuple[int, int], T_world_cam: np.ndarray, X: np.ndarray, normal: np.ndarray,
                 max_view_angle_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Points that project inside the image, in front of the camera, seen within the angle of their mean view.
    Scale-free, as a monocular map's unit is arbitrary and drifts: a near limit in map units (it was 0.05) hid every
    point of a map that had shrunk below it."""
    uv, z = project(K, invert(T_world_cam), X)
    w, h = size
    ray = X - T_world_cam[:3, 3]
    cos_view = np.sum(ray * normal, axis=1) / np.maximum(np.linalg.norm(ray, axis=1), 1e-12)
    ok = (z > 0) & (uv[:, 0] >= 0) & (uv[:, 0] <= w - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= h - 1)
    return ok & (cos_view >= np.cos(np.radians(max_view_angle_deg))), uv


def fuse_points_into(map_: Map, kf: Keyframe, point_ids: np.ndarray, K: np.ndarray, matcher: Matcher,
                     radius: float, max_view_angle_deg: float) -> int:
    """Project points into kf; a match on a free keypoint becomes an observation, a match on a keypoint that already
    has a point merges the two (the better-observed one survives). Returns how many matches were applied."""
    pts = np.unique(point_ids)
    pts = pts[map_.points.alive[pts] & ~np.isin(pts, kf.point_ids)]
    if len(pts) == 0:
        return 0
    P = map_.points
    ok, uv = visible_mask(K, kf.features.image_size, kf.T_world_cam, P.position[pts], P.normal[pts],
                          max_view_angle_deg)
    pts, uv = pts[ok], uv[ok]
    pairs = matcher.match_guided(kf.features.descriptors, kf.features.keypoints, P.descriptor[pts], uv, radius)
    if len(pairs) == 0:
        return 0
    kp, pid = pairs[:, 0], pts[pairs[:, 1]]
    existing = kf.point_ids[kp]
    free = existing < 0
    map_.add_observations(kf, kp[free], pid[free])
    q, p = existing[~free], pid[~free]
    keep_q = P.n_obs[q] >= P.n_obs[p]
    map_.fuse_points(np.where(keep_q, p, q), np.where(keep_q, q, p))
    return len(pairs)


def triangulate_checked(K: np.ndarray, T_world_a: np.ndarray, T_world_b: np.ndarray, xa: np.ndarray, xb: np.ndarray,
                        pixel_sigma: float, min_parallax_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """N×3 world points of N pixel pairs and which of them to keep: in front of both views, reprojected within χ²
    (2 dof), and seen under at least `min_parallax_deg` between the two rays."""
    X = triangulate(K, T_world_a, T_world_b, xa, xb)
    uva, za = project(K, invert(T_world_a), X)
    uvb, zb = project(K, invert(T_world_b), X)
    s2 = pixel_sigma**2
    good = np.isfinite(X).all(1) & (za > 0) & (zb > 0)
    good &= (np.sum((uva - xa) ** 2, 1) < CHI2_2D * s2) & (np.sum((uvb - xb) ** 2, 1) < CHI2_2D * s2)
    good &= parallax_cosines(X, T_world_a[:3, 3], T_world_b[:3, 3]) < np.cos(np.radians(min_parallax_deg))
    return X, good


class LocalMapper:
    def __init__(self, map_: Map, K: np.ndarray, config: SlamConfig, matcher: Matcher, rgbd: bool):
        self.map, self.K, self.config, self.matcher, self.rgbd = map_, K, config, matcher, rgbd
        self.bundle_options = BundleOptions(config.pixel_sigma, config.ba_iterations,
                                            config.stereo_baseline if rgbd else None)

    def process_keyframe(self, kf: Keyframe, epipolar: bool = True) -> dict[str, float]:
        """Cull, triangulate (descriptor matches along epipolar lines, unless `epipolar` is False because the
        caller makes new points otherwise), fuse and bundle-adjust around a newly inserted keyframe; stage
        latencies in ms."""
        lat: dict[str, float] = {}
        t0 = time.perf_counter()
        self.cull_recent_points(kf)
        neighbours, _ = self.map.covisible(kf)
        if len(neighbours) == 0 and kf.id > 0:
            neighbours = np.array([kf.id - 1])
        t1 = time.perf_counter()
        for nb in neighbours[: self.config.triangulation_neighbours if epipolar else 0]:
            self.triangulate_with(kf, self.map.keyframes[nb])
        t2 = time.perf_counter()
        for nb in neighbours[: self.config.triangulation_neighbours]:
            nb_kf = self.map.keyframes[nb]
            fuse_points_into(self.map, nb_kf, self.map.keyframe_points(kf), self.K, self.matcher,
                             self.config.fuse_radius, self.config.max_view_angle_deg)
            fuse_points_into(self.map, kf, self.map.keyframe_points(nb_kf), self.K, self.matcher,
                             self.config.fuse_radius, self.config.max_view_angle_deg)
        t3 = time.perf_counter()
        self.local_bundle_adjustment(kf)
        t4 = time.perf_counter()
        lat.update(cull=(t1 - t0) * 1e3, triangulate=(t2 - t1) * 1e3, fuse=(t3 - t2) * 1e3, local_ba=(t4 - t3) * 1e3)
        return lat

    def cull_recent_points(self, kf: Keyframe) -> None:
        """Drop points of the last three keyframes that tracking rarely finds or that too few keyframes see."""
        P = self.map.points
        age = kf.id - P.first_kf
        recent = P.alive & (age >= 1) & (age <= 3)
        min_views = 2 if self.rgbd else 3
        bad = recent & ((P.n_found < self.config.cull_found_ratio * P.n_visible) | ((age >= 2) & (P.n_obs < min_views)))
        self.map.remove_points(np.flatnonzero(bad))

    def triangulate_with(self, kf: Keyframe, nb: Keyframe) -> int:
        """New points from matches between the two keyframes' unassociated keypoints; returns how many."""
        baseline = np.linalg.norm(kf.centre - nb.centre)
        nb_pts = self.map.keyframe_points(nb)
        if len(nb_pts) == 0:
            return 0
        depths = (self.map.points.position[nb_pts] - nb.centre) @ nb.T_world_cam[:3, 2]
        if baseline / max(float(np.median(depths)), 1e-9) < 0.01:
            return 0
        free_a, free_b = np.flatnonzero(kf.point_ids < 0), np.flatnonzero(nb.point_ids < 0)
        if len(free_a) == 0 or len(free_b) == 0:
            return 0
        # ORB-SLAM's SearchForTriangulation: descriptor matching among the pairs the epipolar geometry allows (χ²,
        # 1 dof). Matching over the whole image first and gating afterwards loses most true pairs when a frame has
        # few keypoints on repetitive texture (the ratio test fails against look-alikes anywhere in the image);
        # look-alikes on the same epipolar line still fail the ratio test here, and parallax and reprojection
        # checks follow
        xa_all = kf.features.keypoints[free_a].astype(np.float64)
        xb_all = nb.features.keypoints[free_b].astype(np.float64)
        F = fundamental_from_poses(self.K, nb.T_world_cam, kf.T_world_cam)
        lines = np.column_stack([xb_all, np.ones(len(xb_all))]) @ F.T  # in kf's image, one per nb keypoint
        num = xa_all @ lines[:, :2].T + lines[:, 2]
        epi = num**2 / np.maximum(np.sum(lines[:, :2] ** 2, 1), 1e-12)
        s2 = self.config.pixel_sigma**2
        ca, cb = np.nonzero(epi < CHI2_1D * s2)
        pairs = self.matcher.match_candidates(kf.features.descriptors[free_a], nb.features.descriptors[free_b], ca, cb)
        if len(pairs) == 0:
            return 0
        ia, ib = free_a[pairs[:, 0]], free_b[pairs[:, 1]]
        X, good = triangulate_checked(self.K, kf.T_world_cam, nb.T_world_cam, xa_all[pairs[:, 0]],
                                      xb_all[pairs[:, 1]], self.config.pixel_sigma, self.config.min_parallax_deg)
        if not good.any():
            return 0
        ids = self.map.add_points(kf, ia[good], X[good])
        self.map.add_observations(nb, ib[good], ids)
        return int(good.sum())

    def local_bundle_adjustment(self, kf: Keyframe) -> None:
        """BA over kf and its best covisible keyframes; keyframes outside that see the points are fixed."""
        neighbours, _ = self.map.covisible(kf)
        window = np.concatenate([[kf.id], neighbours[: self.config.ba_window - 1]]).astype(np.int64)
        rows = self.map.observation_rows(self.map.local_points(window))
        outside = self.map.obs_kf[rows][~np.isin(self.map.obs_kf[rows], window)]
        ids, counts = np.unique(outside, return_counts=True)
        fixed = ids[np.argsort(-counts, kind="stable")][: self.config.ba_max_fixed]
        if len(fixed) == 0:  # the map's first keyframes: hold the oldest to fix the gauge
            fixed, window = window[window == window.min()], window[window != window.min()]
        rows = rows[np.isin(self.map.obs_kf[rows], np.concatenate([window, fixed]))]
        result = bundle_adjust(self.map, self.K, window, fixed, rows, self.bundle_options)
        self.remove_outliers(result.outlier_rows)

    def remove_outliers(self, rows: np.ndarray) -> None:
        """Drop bad observations, then the points left with too few to stay determined."""
        touched = np.unique(self.map.obs_point[rows])
        self.map.remove_observation_rows(rows)
        P = self.map.points
        self.map.remove_points(touched[P.alive[touched] & (P.n_obs[touched] < (1 if self.rgbd else 2))])
