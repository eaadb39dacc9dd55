"""Keyframe culling (ORB-SLAM's KeyFrameCulling, Mur-Artal et al. 2015, Sec. VI-E): a keyframe whose map points
other keyframes nearly all see as well adds nothing but cost, and without culling a map that keeps revisiting one room
grows with the recording instead of with the room (issue 26: memory flat in sequence length).

A keyframe is redundant when at least `share` of its points are observed by at least `min_observers` other
keyframes. Checked on the covisible keyframes of each new keyframe, after its local bundle adjustment, so the counts
are the mapped ones. Culled keyframes keep their ids (nothing is renumbered); their frames are re-expressed on a
parent, the covisible keyframe nearest in time.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slam.map import Keyframe, Map


@dataclass(frozen=True)
class CulledKeyframe:
    """A keyframe taken out, and the keyframe its frames and points now ride along with."""

    kf_id: int
    parent_id: int


def is_redundant(map_: Map, kf: Keyframe, min_observers: int, share: float) -> bool:
    """Whether `share` of kf's live points are seen by `min_observers` other keyframes."""
    points = map_.keyframe_points(kf)
    if len(points) == 0:
        return False
    others = map_.points.n_obs[points] - 1
    return bool(np.mean(others >= min_observers) >= share)


def cull_keyframes(map_: Map, kf: Keyframe, protected: set[int], min_observers: int, share: float,
                   min_point_views: int) -> list[CulledKeyframe]:
    """Cull the redundant keyframes among kf's covisible ones (never kf itself nor `protected`), one at a time so
    each culling's lost observations count for the next; drops points left with under `min_point_views` views."""
    culled = []
    neighbours, _ = map_.covisible(kf)
    for nb in neighbours:
        nb = int(nb)
        if nb in protected or nb == kf.id or not map_.kf_alive[nb]:
            continue
        candidate = map_.keyframes[nb]
        if not is_redundant(map_, candidate, min_observers, share):
            continue
        sharing, _ = map_.covisible(candidate)
        sharing = sharing[map_.kf_alive[sharing]]
        if len(sharing) == 0:
            continue
        # the parent nearest in time, not the one sharing most: after a loop that one may lie on another lap, and
        # a later correction between the laps would carry the culled keyframe's frames with it
        parent = int(sharing[np.argmin(np.abs(sharing - nb))])
        seen = map_.cull_keyframe(nb, parent)
        P = map_.points
        map_.remove_points(seen[P.alive[seen] & (P.n_obs[seen] < min_point_views)])
        culled.append(CulledKeyframe(nb, parent))
    return culled
