"""The map: keyframes, map points in flat arrays and a flat observation table, so map queries stay vectorised.

A keyframe keeps its features and, per keypoint, the id of the map point it observes (-1 for none); the observation
table (keyframe, point, keypoint) is the same information indexed the other way, for covisibility and bundle
adjustment. Removed points and observations are flagged dead, so ids stay stable between compactions, which drop them
once they outnumber the live ones (a long run's memory then follows the map, not the recording).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from frontend.features import Features


@dataclass
class Keyframe:
    """A tracked frame kept in the map. `depth` holds metric depth per keypoint (0: none) in RGB-D mode.

    `local_scale` is the product of the Sim(3) scale corrections applied to this keyframe by loop closure; poses of
    ordinary frames are stored relative to their reference keyframe and rescaled by it.
    """

    id: int
    frame_index: int
    t: float
    T_world_cam: np.ndarray
    features: Features
    point_ids: np.ndarray
    depth: np.ndarray | None = None
    local_scale: float = 1.0
    pose_from_depth: bool = False  # tracked by depth odometry: bundle adjustment holds the pose
    culled: bool = False  # redundant and taken out of the map (slam/keyframe_culling.py); its id stays taken

    @property
    def centre(self) -> np.ndarray:
        return self.T_world_cam[:3, 3]


class MapPoints:
    """Growing arrays of 3-D points with their descriptors and tracking counters (ORB-SLAM's found/visible)."""

    def __init__(self, dim: int, binary: bool):
        self.position = np.zeros((0, 3))
        self.descriptor = np.zeros((0, dim), np.uint8 if binary else np.float32)
        self.normal = np.zeros((0, 3))
        self.n_visible = np.zeros(0, np.int64)
        self.n_found = np.zeros(0, np.int64)
        self.n_obs = np.zeros(0, np.int64)
        self.ref_kf = np.zeros(0, np.int64)
        self.first_kf = np.zeros(0, np.int64)
        self.alive = np.zeros(0, bool)

    def __len__(self) -> int:
        return len(self.alive)

    def add(self, position: np.ndarray, descriptor: np.ndarray, normal: np.ndarray, kf_id: int) -> np.ndarray:
        n = len(position)
        ids = np.arange(len(self), len(self) + n)
        self.position = np.concatenate([self.position, position])
        self.descriptor = np.concatenate([self.descriptor, descriptor.astype(self.descriptor.dtype)])
        self.normal = np.concatenate([self.normal, normal])
        self.n_visible = np.concatenate([self.n_visible, np.ones(n, np.int64)])
        self.n_found = np.concatenate([self.n_found, np.ones(n, np.int64)])
        self.n_obs = np.concatenate([self.n_obs, np.zeros(n, np.int64)])
        self.ref_kf = np.concatenate([self.ref_kf, np.full(n, kf_id, np.int64)])
        self.first_kf = np.concatenate([self.first_kf, np.full(n, kf_id, np.int64)])
        self.alive = np.concatenate([self.alive, np.ones(n, bool)])
        return ids


class Map:
    def __init__(self, descriptor_dim: int, binary: bool):
        self.keyframes: list[Keyframe] = []
        self.points = MapPoints(descriptor_dim, binary)
        self.obs_kf = np.zeros(0, np.int64)
        self.obs_point = np.zeros(0, np.int64)
        self.obs_kp = np.zeros(0, np.int64)
        self.obs_alive = np.zeros(0, bool)
        self.kf_alive = np.zeros(0, bool)  # per keyframe id: not culled
        self.version = 0  # bumped whenever poses or points move, so trackers refresh cached local maps

    # ---- building --------------------------------------------------------------------------------------------
    def add_keyframe(self, frame_index: int, t: float, T_world_cam: np.ndarray, features: Features,
                     depth: np.ndarray | None = None, pose_from_depth: bool = False) -> Keyframe:
        kf = Keyframe(len(self.keyframes), frame_index, t, T_world_cam.copy(), features,
                      np.full(len(features), -1, np.int64), depth, pose_from_depth=pose_from_depth)
        self.keyframes.append(kf)
        self.kf_alive = np.append(self.kf_alive, True)
        return kf

    def add_observations(self, kf: Keyframe, kp: np.ndarray, point_ids: np.ndarray) -> None:
        """kf's keypoints `kp` observe `point_ids` (one-to-one, keypoints not yet associated)."""
        kp, point_ids = np.asarray(kp, np.int64), np.asarray(point_ids, np.int64)
        if len(kp) == 0:
            return
        kf.point_ids[kp] = point_ids
        self.obs_kf = np.concatenate([self.obs_kf, np.full(len(kp), kf.id, np.int64)])
        self.obs_point = np.concatenate([self.obs_point, point_ids])
        self.obs_kp = np.concatenate([self.obs_kp, kp])
        self.obs_alive = np.concatenate([self.obs_alive, np.ones(len(kp), bool)])
        np.add.at(self.points.n_obs, point_ids, 1)

    def add_points(self, kf: Keyframe, kp: np.ndarray, position: np.ndarray) -> np.ndarray:
        """New points seen by `kf` at keypoints `kp`; their descriptors come from those keypoints."""
        normal = position - kf.centre
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
        ids = self.points.add(position, kf.features.descriptors[kp], normal, kf.id)
        self.add_observations(kf, kp, ids)
        return ids

    # ---- queries ---------------------------------------------------------------------------------------------
    def observation_rows(self, point_ids: np.ndarray) -> np.ndarray:
        """Indices of live observation rows of the given points."""
        return np.flatnonzero(self.obs_alive & np.isin(self.obs_point, point_ids))

    def keyframe_points(self, kf: Keyframe) -> np.ndarray:
        """Live map points of a keyframe (unique ids)."""
        ids = kf.point_ids[kf.point_ids >= 0]
        return ids[self.points.alive[ids]]

    def covisible(self, kf: Keyframe, min_shared: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Keyframes sharing points with kf and the share counts, most shared first (kf itself excluded)."""
        rows = self.observation_rows(self.keyframe_points(kf))
        counts = np.bincount(self.obs_kf[rows], minlength=len(self.keyframes))
        counts[kf.id] = 0
        ids = np.flatnonzero(counts >= min_shared)
        order = np.argsort(-counts[ids], kind="stable")
        return ids[order], counts[ids][order]

    def local_points(self, kf_ids: np.ndarray) -> np.ndarray:
        """Unique live points seen by a set of keyframes."""
        if len(kf_ids) == 0:
            return np.zeros(0, np.int64)
        ids = np.concatenate([self.keyframes[k].point_ids for k in kf_ids])
        ids = np.unique(ids[ids >= 0])
        return ids[self.points.alive[ids]]

    def alive_points(self) -> np.ndarray:
        return np.flatnonzero(self.points.alive)

    # ---- removal and fusion ----------------------------------------------------------------------------------
    def remove_observation_rows(self, rows: np.ndarray) -> None:
        rows = rows[self.obs_alive[rows]]
        if len(rows) == 0:
            return
        self.obs_alive[rows] = False
        np.add.at(self.points.n_obs, self.obs_point[rows], -1)
        kfs = self.obs_kf[rows]
        for k in np.unique(kfs):
            self.keyframes[k].point_ids[self.obs_kp[rows[kfs == k]]] = -1

    def remove_points(self, point_ids: np.ndarray) -> None:
        point_ids = np.asarray(point_ids, np.int64)
        if len(point_ids) == 0:
            return
        self.remove_observation_rows(self.observation_rows(point_ids))
        self.points.alive[point_ids] = False

    def cull_keyframe(self, kf_id: int, parent_id: int) -> np.ndarray:
        """Take a redundant keyframe out: its observations go, the points it was the reference of ride along with
        `parent_id` from now on, and its features are released (what makes a long run's memory bounded). Returns the
        points it observed, for the caller to drop those left under-determined."""
        kf = self.keyframes[kf_id]
        seen = self.keyframe_points(kf)
        rows = self.observation_rows(seen)
        self.remove_observation_rows(rows[self.obs_kf[rows] == kf_id])
        self.points.ref_kf[self.points.ref_kf == kf_id] = parent_id
        kf.culled = True
        kf.features = Features.empty(kf.features.dim, kf.features.binary, kf.features.image_size)
        kf.point_ids, kf.depth = np.zeros(0, np.int64), None
        self.kf_alive[kf_id] = False
        self.version += 1
        return seen

    def needs_compaction(self) -> bool:
        """Whether dead points or observation rows outnumber the live ones (compacting then is amortised O(1))."""
        n_alive, n_obs_alive = int(self.points.alive.sum()), int(self.obs_alive.sum())
        return len(self.points) > 2 * n_alive + 1000 or len(self.obs_alive) > 2 * n_obs_alive + 1000

    def compact(self) -> np.ndarray:
        """Drop dead points and observation rows, renumbering the points; returns old id -> new id (-1: dropped).
        Point ids held outside the map are stale afterwards, so call it only where none are (slam/keyframing.py
        compacts at the end of a keyframe's mapping, before the tracker's state is re-read from the keyframe)."""
        P = self.points
        alive = np.flatnonzero(P.alive)
        remap = np.full(len(P), -1, np.int64)
        remap[alive] = np.arange(len(alive))
        for name in ("position", "descriptor", "normal", "n_visible", "n_found", "n_obs", "ref_kf", "first_kf",
                     "alive"):
            setattr(P, name, getattr(P, name)[alive])
        live = self.obs_alive & (remap[self.obs_point] >= 0)
        self.obs_kf, self.obs_kp = self.obs_kf[live], self.obs_kp[live]
        self.obs_point, self.obs_alive = remap[self.obs_point[live]], self.obs_alive[live]
        for kf in self.keyframes:
            if len(kf.point_ids):
                kf.point_ids = np.where(kf.point_ids >= 0, remap[np.maximum(kf.point_ids, 0)], -1)
        self.version += 1
        return remap

    def fuse_points(self, old: np.ndarray, new: np.ndarray) -> None:
        """Replace points `old[i]` by `new[i]` everywhere (duplicates of the same landmark, e.g. across a loop)."""
        old, new = np.asarray(old, np.int64), np.asarray(new, np.int64)
        keep = (old != new) & self.points.alive[old] & self.points.alive[new]
        old, new = old[keep], new[keep]
        old, first = np.unique(old, return_index=True)
        new = new[first]
        if len(old) == 0:
            return
        rows = self.observation_rows(old)
        target = new[np.searchsorted(old, self.obs_point[rows])]
        kfs = self.obs_kf[rows]
        clash = np.zeros(len(rows), bool)
        for k in np.unique(kfs):  # the keyframe already observes the survivor (its point ids are its live rows)
            m = kfs == k
            clash[m] = np.isin(target[m], self.keyframes[k].point_ids)
        key = kfs * np.int64(len(self.points) + 1) + target
        _, first_of_key = np.unique(key, return_index=True)
        repeated = np.ones(len(rows), bool)
        repeated[first_of_key] = False
        clash |= repeated  # two old copies seen by one keyframe: keep one observation of the survivor
        # a keyframe seeing both copies keeps the surviving one; the others now observe the survivor
        self.remove_observation_rows(rows[clash])
        moved, moved_target = rows[~clash], target[~clash]
        np.add.at(self.points.n_obs, self.obs_point[moved], -1)
        np.add.at(self.points.n_obs, moved_target, 1)
        self.obs_point[moved] = moved_target
        kfs = self.obs_kf[moved]
        for k in np.unique(kfs):
            m = kfs == k
            self.keyframes[k].point_ids[self.obs_kp[moved[m]]] = moved_target[m]
        np.add.at(self.points.n_visible, new, self.points.n_visible[old])
        np.add.at(self.points.n_found, new, self.points.n_found[old])
        self.points.alive[old] = False
        self.version += 1
