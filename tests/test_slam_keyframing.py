"""The keyframe decision counts seconds, not frames: one configuration gives the same keyframes at 5 Hz and 30 Hz."""
import numpy as np
import pytest

from slam.config import SlamConfig
from slam.keyframing import keyframe_due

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
    nearly every frame a keyframe. The 5 Hz stream's first frame after a keyframe (0.2 s) may still be one, as
    before."""
    assert not keyframe_due(1 / 30, 20, 80, CONFIG)
    assert not keyframe_due(5 / 30, 20, 80, CONFIG)
    assert keyframe_due(6 / 30, 20, 80, CONFIG)
    assert keyframe_due(0.2 - 1e-6, 20, 80, CONFIG)  # the 5 Hz interval, rounded down in the stamps
    assert not keyframe_due(0.2, 10, 80, CONFIG)  # too few tracked: the frame is nearly lost, not a keyframe


def test_rgbd_tracking_that_weakens_against_its_reference_makes_a_keyframe_before_the_shortest_interval():
    """Dark RGB-D matches fade within frames of their keyframe: under a quarter of the most a frame tracked against
    the reference, the frame renews the map from its depth at once; a depth-posed frame even with fewer than
    keyframe_min_tracked (its pose does not rest on them). Monocular (no best count) waits as before."""
    assert not keyframe_due(2 / 30, 30, 900, CONFIG, ref_best=100)
    assert keyframe_due(2 / 30, 24, 900, CONFIG, ref_best=100)
    assert not keyframe_due(2 / 30, 10, 900, CONFIG, ref_best=100)  # the features posed it: nearly lost
    assert keyframe_due(2 / 30, 10, 900, CONFIG, ref_best=100, posed_by_depth=True)
    assert not keyframe_due(2 / 30, 24, 900, CONFIG)


def test_the_longest_interval_makes_a_keyframe_at_ten_5_hz_frames_and_sixty_30_hz_ones():
    slow = [keyframe_due(s, 79, 80, CONFIG) for s in stamps(5.0, 2.4)]
    fast = [keyframe_due(s, 79, 80, CONFIG) for s in stamps(30.0, 2.4)]
    assert slow.index(True) == 9 and fast.index(True) == 59
