"""ATE/RPE must equal evo's figures on the same TUM files (evo_ape tum gt est -as is the monocular convention)."""
import numpy as np
import pytest

from datasets.sim.trajectories import make_trajectory
from datasets.trajectory import Trajectory, quaternion_to_rotation, read_tum, write_tum
from slam.evaluation import ate, associate, path_length, relative_pose_error, rpe, still_rmse, umeyama

evo_sync = pytest.importorskip("evo.core.sync", reason="evo is a test dependency: pip install -e '.[test]'")
from evo.core import metrics  # noqa: E402
from evo.tools import file_interface  # noqa: E402


def distorted_estimate(gt: Trajectory, scale: float, seed: int = 0) -> Trajectory:
    """The ground truth seen from another frame, at another scale, with drift and noise, on shifted stamps."""
    rng = np.random.default_rng(seed)
    R = quaternion_to_rotation(rng.normal(size=4))[0]
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, rng.normal(size=3)
    poses = np.linalg.inv(T) @ gt.poses
    poses[:, :3, 3] = scale * poses[:, :3, 3] + np.cumsum(rng.normal(0, 0.003, (len(gt), 3)), axis=0)
    return Trajectory(gt.t + rng.uniform(-0.004, 0.004, len(gt)), poses)


@pytest.fixture
def files(tmp_path):
    gt = make_trajectory("sq1", np.zeros(2), 1.3, np.array([3, 0, 0.5]), seed=4)
    est = distorted_estimate(gt, scale=0.37)
    write_tum(tmp_path / "gt.tum", gt)
    write_tum(tmp_path / "est.tum", est)
    return tmp_path / "gt.tum", tmp_path / "est.tum"


@pytest.mark.parametrize("align, correct_scale", [("sim3", True), ("se3", False)])
def test_ate_equals_evo(files, align, correct_scale):
    gt_file, est_file = files
    ours = ate(read_tum(gt_file), read_tum(est_file), align=align)
    ref, est = file_interface.read_tum_trajectory_file(str(gt_file)), file_interface.read_tum_trajectory_file(str(est_file))
    ref, est = evo_sync.associate_trajectories(ref, est, max_diff=0.02)
    est.align(ref, correct_scale=correct_scale)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    assert ours.stats.n == len(ape.error)
    for name in ("rmse", "mean", "median", "std", "max"):
        assert getattr(ours.stats, name) == pytest.approx(ape.get_statistic(getattr(metrics.StatisticsType, name)), rel=1e-6)


def test_rpe_equals_evo(files):
    gt_file, est_file = files
    gt, est = read_tum(gt_file), read_tum(est_file)
    est.poses[:, :3, 3] /= 0.37  # metric, so RPE needs no scale
    ours = rpe(gt, est, delta=5)
    write_tum(est_file, est)
    ref, e = evo_sync.associate_trajectories(
        file_interface.read_tum_trajectory_file(str(gt_file)), file_interface.read_tum_trajectory_file(str(est_file)), max_diff=0.02)
    m = metrics.RPE(metrics.PoseRelation.translation_part, delta=5, delta_unit=metrics.Unit.frames, all_pairs=True)
    m.process_data((ref, e))
    assert ours.rmse == pytest.approx(m.get_statistic(metrics.StatisticsType.rmse), rel=1e-6)
    assert ours.n == len(m.error)


def test_umeyama_recovers_a_known_similarity():
    rng = np.random.default_rng(0)
    src = rng.normal(size=(50, 3))
    R = quaternion_to_rotation(rng.normal(size=4))[0]
    dst = 2.5 * src @ R.T + np.array([1.0, -2.0, 0.5])
    al = umeyama(src, dst, with_scale=True)
    assert al.scale == pytest.approx(2.5)
    assert np.allclose(al.R, R) and np.allclose(al.t, [1.0, -2.0, 0.5])


def test_association_is_one_to_one_and_respects_tolerance():
    gt = Trajectory(np.arange(10) * 0.1, np.tile(np.eye(4), (10, 1, 1)))
    est = Trajectory(np.array([0.001, 0.002, 0.31, 0.55]), np.tile(np.eye(4), (4, 1, 1)))
    i_gt, i_est = associate(gt, est, max_dt=0.02)
    assert i_gt.tolist() == [0, 3] and i_est.tolist() == [0, 2]


def test_relative_pose_error_measures_a_loop_against_the_truth():
    gt = make_trajectory("sq1", np.zeros(2), 1.3, np.array([3, 0, 0.5]), seed=4)
    a, b = 10, 200
    true = np.linalg.inv(gt.poses[a]) @ gt.poses[b]
    assert relative_pose_error(gt, gt.t[a], gt.t[b], true) == pytest.approx((0.0, 0.0), abs=1e-4)
    yaw = np.radians(5.0)
    off = np.eye(4)
    off[:3, :3] = [[np.cos(yaw), 0, np.sin(yaw)], [0, 1, 0], [-np.sin(yaw), 0, np.cos(yaw)]]
    off[:3, 3] = [0.03, 0.0, -0.04]
    measured = true @ off
    measured[:3, :3] *= 2.0  # a Sim(3): the scale does not count as rotation error
    rot, trans = relative_pose_error(gt, gt.t[a] + 0.005, gt.t[b], measured)
    assert rot == pytest.approx(5.0, abs=1e-4)
    assert trans == pytest.approx(np.linalg.norm(measured[:3, 3] - true[:3, 3]))
    assert relative_pose_error(gt, gt.t[-1] + 1.0, gt.t[b], true) is None  # no ground truth then


def test_a_collapsing_monocular_map_scores_like_standing_still_and_is_called_so():
    """A Sim(3) alignment of an estimate whose scale shrinks along the run fits the stretch that moved: its RMSE
    is the standing-still baseline's order, where a drifting but consistent estimate's is far below it."""
    from slam.run_report import Accuracy

    gt = make_trajectory("sq1", np.zeros(2), 1.3, np.array([3, 0, 0.5]), seed=4)
    rng = np.random.default_rng(1)
    standing = Trajectory(gt.t, np.repeat(np.eye(4)[None], len(gt), axis=0))
    standing.poses[:, :3, 3] += rng.normal(0, 1e-6, (len(gt), 3))
    assert ate(gt, standing, "sim3").stats.rmse == pytest.approx(still_rmse(gt), rel=1e-2)

    def accuracy(est):
        result = ate(gt, est, "sim3")
        return Accuracy("sim3", result.stats.rmse, 0, 0, 0, result.alignment.scale, len(est), path_length(result.gt),
                        path_length(result.aligned), still_rmse(result.gt))

    collapsing = Trajectory(gt.t, gt.poses.copy())
    shrink = np.exp(-6 * np.arange(len(gt)) / len(gt))[:, None]  # the map's unit shrinks ~400-fold over the lap
    steps = np.diff(gt.positions, axis=0, prepend=gt.positions[:1]) * shrink
    collapsing.poses[:, :3, 3] = np.cumsum(steps, axis=0) + rng.normal(0, 1e-5, (len(gt), 3))
    consistent = distorted_estimate(gt, scale=0.37)
    collapsed = accuracy(collapsing)
    assert collapsed.held_still and not accuracy(consistent).held_still
    assert collapsed.estimated_path_length > 0.25 * collapsed.path_length  # the jitter, inflated: no help there


@pytest.mark.parametrize("align", ["sim3", "se3"])
def test_the_truth_carried_into_the_estimates_frame_lies_on_the_estimate(align):
    """What the rerun view draws: the ground truth moved by the inverse of the ATE's alignment, so an accurate
    estimate and the truth overlap where they are drawn, and their distance there is the ATE error (times the scale)."""
    gt = make_trajectory("sq1", np.zeros(2), 1.3, np.array([3, 0, 0.5]), seed=2)
    est = distorted_estimate(gt, scale=0.37 if align == "sim3" else 1.0)
    result = ate(gt, est, align)
    i_gt, i_est = associate(gt, est)
    drawn = result.alignment.to_estimate_frame(gt.positions[i_gt])
    apart = np.linalg.norm(drawn - est.positions[i_est], axis=1) * result.alignment.scale
    np.testing.assert_allclose(apart, result.errors, atol=1e-9)
    unaligned = np.linalg.norm(gt.positions[i_gt] - est.positions[i_est], axis=1)
    assert result.stats.rmse < 0.2 and unaligned.min() > 0.5  # drawn in their own frames they would lie apart
