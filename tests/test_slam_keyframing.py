"""The keyframe decision counts seconds, not frames: one configuration gives the same keyframes at 5 Hz and 30 Hz."""
import dataclasses

import numpy as np
import pytest

from datasets.camera import D455_IR_640
from datasets.sim.trajectories import decimate, make_trajectory
from slam.config import SlamConfig
from slam.keyframing import keyframe_due
from slam.synthetic import SensorModel, make_room, sequence
from slam.system import Slam

CONFIG = SlamConfig()


def stamps(rate_hz: float, seconds: float) -> np.ndarray:
    """Frame stamps from the stream's start, rounded to the microsecond as a bag's are (0.6000001, not 0.6)."""
    return np.round(np.arange(1, int(round(seconds * rate_hz)) + 1) / rate_hz + 1e-7, 6)


@pytest.mark.parametrize("n_inliers, ref_tracked", [(20, 80), (70, 80), (10, 80)])
def test_same_seconds_give_the_same_decision_at_5_and_30_hz(n_inliers, ref_tracked):
    """Frames at the same time since the last keyframe decide alike at both rates; 30 Hz frames between the 5 Hz
    ones decide as the 5 Hz frame before them."""
    slow, fast = stamps(5.0, 3.0), stamps(30.0, 3.0)
    due_slow = [keyframe_due(s, n_inliers, ref_tracked, CONFIG) for s in slow]
    due_fast = [keyframe_due(s, n_inliers, ref_tracked, CONFIG) for s in fast]
    assert due_fast[5::6] == due_slow
    before = np.searchsorted(slow, fast + 1e-3, side="right") - 1  # the 5 Hz frame at or before each 30 Hz one
    assert [due_slow[b] if b >= 0 else False for b in before] == due_fast


def test_no_keyframe_sooner_than_the_shortest_interval_however_few_points_are_tracked():
    """At 30 Hz a dark frame tracks under 0.8 of the reference's points one frame after it: that alone made
    nearly every frame a keyframe. The 5 Hz stream's first frame after a keyframe (0.2 s) may still be one, as before."""
    assert not keyframe_due(1 / 30, 20, 80, CONFIG)
    assert not keyframe_due(5 / 30, 20, 80, CONFIG)
    assert keyframe_due(6 / 30, 20, 80, CONFIG)
    assert keyframe_due(0.2 - 1e-6, 20, 80, CONFIG)  # the 5 Hz interval, rounded down in the stamps
    assert not keyframe_due(0.2, 10, 80, CONFIG)  # too few tracked: the frame is nearly lost, not a keyframe


def test_the_longest_interval_makes_a_keyframe_at_ten_5_hz_frames_and_sixty_30_hz_ones():
    slow = [keyframe_due(s, 79, 80, CONFIG) for s in stamps(5.0, 2.4)]
    fast = [keyframe_due(s, 79, 80, CONFIG) for s in stamps(30.0, 2.4)]
    assert slow.index(True) == 9 and fast.index(True) == 59


def keyframe_stamps(rate_hz: int, config: SlamConfig = CONFIG) -> np.ndarray:
    world = make_room(n_landmarks=1500, seed=2)
    path = decimate(make_trajectory("fb", np.zeros(2), 1.3, np.array([3.0, 0.5, 0.5]), seed=1), 30 // rate_hz)
    path = type(path)(path.t[: 2 * rate_hz], path.poses[: 2 * rate_hz])  # two seconds
    slam = Slam(D455_IR_640, "rgbd", config)
    for frame in sequence(world, D455_IR_640, path, SensorModel(max_features=250), seed=3, with_depth=True):
        slam.process(frame.t, frame.features, frame.depth)
    return slam.keyframe_trajectory().t


def test_a_30_hz_stream_gets_keyframes_no_closer_than_a_5_hz_one():
    """End to end (RGB-D on the synthetic room, the first two seconds of FB): at 30 Hz keyframes are at least the
    shortest interval apart, as at 5 Hz; the rule in frames (one and ten) makes far more of them at 30 Hz."""
    slow, fast = keyframe_stamps(5), keyframe_stamps(30)
    in_frames = keyframe_stamps(30, dataclasses.replace(CONFIG, keyframe_min_interval_s=1 / 30,
                                                        keyframe_max_interval_s=10 / 30))
    assert np.all(np.diff(fast) >= CONFIG.keyframe_min_interval_s - 1e-3)
    assert np.all(np.diff(slow) >= CONFIG.keyframe_min_interval_s - 1e-3) and len(slow) >= 4
    assert len(fast) <= 2.0 / CONFIG.keyframe_min_interval_s + 1
    assert len(in_frames) >= 2 * len(fast)
