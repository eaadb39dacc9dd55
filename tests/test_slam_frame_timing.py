"""Per-second thresholds: the frame an image-fixed test compares with, and a per-interval motion scaled to a frame."""
import numpy as np

from slam.frame_timing import RecentFrames, reached, share_of, weight_over


def stream(rate_hz: float, n: int) -> np.ndarray:
    return np.round(np.arange(n) / rate_hz + 1e-7, 6)  # microsecond stamps, as a bag's


def compared_with(rate_hz: float, n: int, interval_s: float = 0.2) -> list:
    """For each frame, the index of the frame RecentFrames hands back for it (None for the first)."""
    frames, out = RecentFrames(interval_s), []
    for i, t in enumerate(stream(rate_hz, n)):
        out.append(frames.before(t))
        frames.add(t, i)
    return out


def test_5_hz_compares_with_the_frame_before():
    assert compared_with(5.0, 8) == [None, 0, 1, 2, 3, 4, 5, 6]


def test_30_hz_compares_with_the_frame_as_long_before_and_the_oldest_until_then():
    got = compared_with(30.0, 20)
    assert got[:7] == [None, 0, 0, 0, 0, 0, 0]
    assert got[7:] == list(range(1, 14))  # frame i with frame i - 6: 0.2 s before


def test_a_dropped_frame_compares_with_the_newest_old_enough_one():
    frames = RecentFrames(0.2)
    for i, t in enumerate([0.0, 1 / 30, 2 / 30, 0.3]):
        frames.add(t, i)
    assert frames.before(0.3 + 1 / 30) == 2  # 0.267 s before; frame 3 is only 0.033 s before


def test_a_motion_per_interval_is_scaled_to_the_frame_and_kept_exactly_at_5_fps():
    assert share_of(0.2000004, 0.2) == 1.0 and share_of(0.1999996, 0.2) == 1.0 and share_of(0.4, 0.2) == 1.0
    assert np.isclose(2.0 * share_of(1 / 30, 0.2), 1 / 3)
    assert share_of(-1.0, 0.2) == 0.0
    assert reached(1.9995, 2.0) and not reached(1.99, 2.0)


def test_a_running_mean_decays_as_fast_per_second_at_30_hz_as_at_5_fps():
    assert weight_over(0.3, 0.2000004, 0.2) == 0.3
    w = weight_over(0.3, 1 / 30, 0.2)
    assert np.isclose(1 - (1 - w) ** 6, 0.3)  # six 30 Hz frames weigh what one 5 fps frame did
    assert np.isclose(weight_over(0.3, 0.4, 0.2), 1 - 0.7**2)
