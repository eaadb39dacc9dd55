import numpy as np
import pytest

from datasets.sim.trajectories import RobotMotion, decimate, make_trajectory
from slam.evaluation import path_length

CENTRE, HALF, TARGET = np.array([0.0, 0.0]), 1.3, np.array([3.0, 0.5, 0.5])


def yaw_of(traj):
    fwd = traj.poses[:, :3, 2]
    return np.unwrap(np.arctan2(fwd[:, 1], fwd[:, 0]))


@pytest.mark.parametrize("seq", ["fb", "sq1", "sq2"])
def test_ground_robot_limits(seq):
    m = RobotMotion()
    tr = make_trajectory(seq, CENTRE, HALF, TARGET, m, seed=3)
    p = tr.positions
    speed = np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1) * m.fps
    assert 0.3 <= speed.max() <= 0.5 + 1e-6
    assert np.all((p[:, 2] > 0.3) & (p[:, 2] < 0.6))
    yaw_rate = np.abs(np.diff(yaw_of(tr))) * m.fps
    assert yaw_rate.max() <= m.speed / m.turn_radius * 1.05
    # closes the loop: back at the start
    assert np.linalg.norm(p[0, :2] - p[-1, :2]) < 0.02
    if seq == "fb":  # drives out of the square toward the object, stopping short of it
        assert np.linalg.norm(p[:, :2] - TARGET[:2], axis=1).min() > 0.8
    else:  # stays inside the free drive area
        assert np.all(np.abs(p[:, :2] - CENTRE) <= HALF)
    # optical frame: y axis points down (level camera on a ground robot, small vibration only)
    assert np.all(tr.poses[:, 2, 1] < -0.99)
    assert np.allclose(np.diff(tr.t), 1 / m.fps)


def test_square_laps_and_fb_reversal():
    sq1 = make_trajectory("sq1", CENTRE, HALF, TARGET)
    sq2 = make_trajectory("sq2", CENTRE, HALF, TARGET)
    assert path_length(sq2) == pytest.approx(2 * path_length(sq1), rel=0.02)
    # a full lap turns through 2π (counter-clockwise), two laps 4π
    assert yaw_of(sq1)[-1] - yaw_of(sq1)[0] == pytest.approx(2 * np.pi, abs=0.05)
    assert yaw_of(sq2)[-1] - yaw_of(sq2)[0] == pytest.approx(4 * np.pi, abs=0.05)
    fb = make_trajectory("fb", CENTRE, HALF, TARGET)
    fwd = fb.poses[:, :2, 2]
    d_target = np.linalg.norm(fb.positions[:, :2] - TARGET[:2], axis=1)
    k = np.argmin(d_target)
    assert 0.2 * len(fb) < k < 0.8 * len(fb)  # drives in, then reverses out
    # the camera keeps facing the target on the way back (reversing, not turning round)
    to_target = (TARGET[:2] - fb.positions[:, :2]) / d_target[:, None]
    assert np.all(np.sum(fwd * to_target, axis=1) > 0.95)


def test_vibration_is_seeded_and_decimation():
    a = make_trajectory("sq1", CENTRE, HALF, TARGET, seed=1)
    b = make_trajectory("sq1", CENTRE, HALF, TARGET, seed=1)
    c = make_trajectory("sq1", CENTRE, HALF, TARGET, seed=2)
    assert np.array_equal(a.poses, b.poses)
    assert not np.array_equal(a.poses, c.poses)
    half = decimate(a, 2)
    assert len(half) == (len(a) + 1) // 2 and np.allclose(np.diff(half.t), 2 / 30)


def test_unknown_sequence():
    with pytest.raises(ValueError, match="unknown sequence"):
        make_trajectory("sq3", CENTRE, HALF, TARGET)
