"""Many laps in one run, each its own lane and speed: a long drive whose laps differ (datasets/sim/laps.py)."""
import numpy as np
import pytest

from datasets.sim.laps import MAX_INSET, laps_trajectory, plan_laps
from datasets.sim.trajectories import RobotMotion, make_trajectory

CENTRE, HALF, LAPS = np.array([0.5, -0.2]), 1.3, 6


@pytest.fixture(scope="module")
def drive():
    return laps_trajectory(CENTRE, HALF, LAPS, RobotMotion(), seed=4)


def yaw_of(traj):
    fwd = traj.poses[:, :3, 2]
    return np.unwrap(np.arctan2(fwd[:, 1], fwd[:, 0]))


def lap_index(traj):
    """Which lap each pose is on, counted by the heading turned since the start (a lap turns through 2π)."""
    return np.minimum(((yaw_of(traj) - yaw_of(traj)[0]) / (2 * np.pi)).astype(int), LAPS - 1)


def test_ground_robot_limits_and_level_camera(drive):
    m = RobotMotion()
    p = drive.positions
    speed = np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1) * m.fps
    assert speed[0] < 0.05 and speed[-1] < 0.05  # from rest to rest
    assert speed.max() <= m.speed * 1.25 + 1e-6
    assert np.abs(np.diff(speed)).max() * m.fps <= m.accel * 1.1
    # the lane changes bend the corners a little: at most a quarter faster than sq1's fastest turn
    assert np.abs(np.diff(yaw_of(drive))).max() * m.fps <= 1.25 * (1.25 * m.speed / m.turn_radius)
    assert np.all(np.abs(p[:, :2] - CENTRE) <= HALF)
    assert np.all((p[:, 2] > 0.3) & (p[:, 2] < 0.6)) and np.all(drive.poses[:, 2, 1] < -0.99)
    assert np.allclose(np.diff(drive.t), 1 / m.fps)
    assert yaw_of(drive)[-1] - yaw_of(drive)[0] == pytest.approx(2 * np.pi * LAPS, abs=0.05)


def test_each_lap_drives_its_own_lane_and_speed(drive):
    plan = plan_laps(LAPS, RobotMotion().speed, seed=4)
    lap = lap_index(drive)
    # the lane: how far inside sq1's square the robot drives, read off its distance from the centre
    outer = HALF - 0.1
    inset = outer - np.abs(drive.positions[:, :2] - CENTRE).max(axis=1)
    durations = np.array([np.sum(lap == k) for k in range(LAPS)]) / RobotMotion().fps
    sq1_lap = len(make_trajectory("sq1", CENTRE, HALF, np.zeros(3))) / RobotMotion().fps
    for k in range(1, LAPS - 1):  # the first and last laps start or stop at rest
        mid = (lap == k)
        mid &= np.arange(len(lap)) < np.flatnonzero(mid)[0] + 0.6 * mid.sum()  # before the lane change
        assert np.median(inset[mid]) == pytest.approx(plan.insets[k], abs=0.03)
        # a lap's time follows its speed (sq1's lap at 0.4 m/s less its start and stop, scaled; lane shortens it)
        assert durations[k] < 1.05 * sq1_lap * RobotMotion().speed / plan.speeds[k]
    assert np.ptp(plan.insets) > MAX_INSET / 3 and np.ptp(plan.speeds) > 0.05  # the laps do differ
    assert np.ptp(durations[1:-1]) > 1.0


def test_seeded_start_phase_and_plan():
    a = laps_trajectory(CENTRE, HALF, 2, seed=1)
    b = laps_trajectory(CENTRE, HALF, 2, seed=1)
    c = laps_trajectory(CENTRE, HALF, 2, seed=2)
    assert np.array_equal(a.poses, b.poses)
    assert np.linalg.norm(a.positions[0, :2] - c.positions[0, :2]) > 0.1  # another start point
    with pytest.raises(ValueError, match="laps"):
        laps_trajectory(CENTRE, HALF, 0)
