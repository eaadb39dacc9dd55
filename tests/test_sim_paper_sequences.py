"""The paper's FB/SQ1/SQ2 in the simulator: the recordings' figures measured on the generated poses, planar 30 Hz
motion, the shapes DESIGN.md describes, and a fit on every room's free floor (or an error naming the room)."""
import json
import re
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

import slam.cli
from datasets.errors import InputError
from datasets.sim.free_floor import ROBOT_TOP_M, free_floor, place_path
from datasets.sim.materials import uniform_material
from datasets.sim.paper_sequences import PAPER_SEQUENCES, TARGETS, paper_target, paper_trajectory
from datasets.sim.scene import Box, Scene
from datasets.sim.scenes import SCENE_NAMES, make_scene
from slam.evaluation import path_length

VARIANTS = sorted(TARGETS)  # (seq, light)
DESIGN = Path(__file__).resolve().parents[1] / ".." / "shared" / "DESIGN.md"


@lru_cache(maxsize=None)
def scene(name):
    return make_scene(name)


@lru_cache(maxsize=None)
def generated(seq, light, room="test-lab"):
    return paper_trajectory(f"paper-{seq}", light, scene(room), camera_height=0.45, t0=100.0)


def yaw(traj):
    forward = traj.poses[:, :3, 2]
    return np.unwrap(np.arctan2(forward[:, 1], forward[:, 0]))


def speeds(traj):
    return np.linalg.norm(np.diff(traj.positions, axis=0), axis=1) / np.diff(traj.t)


def test_targets_are_designs_table():
    if not DESIGN.is_file():
        pytest.skip("../shared/DESIGN.md is not beside the project")
    rows = {}
    for line in DESIGN.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 7 and re.match(r"[\d.]+", cells[1]):
            rows[cells[0]] = [float(re.match(r"[\d.]+", c).group()) for c in cells[1:]]
    columns = [(seq, light) for light in ("ell", "ll") for seq in ("fb", "sq1", "sq2")]  # the table's order
    for k, key in enumerate(columns):
        t = TARGETS[key]
        assert (t.duration_s, t.path_m, t.speed_mps, t.peak_yaw_dps, t.frames) == (
            rows["duration s"][k], rows["path m"][k], rows["speed while moving m/s"][k],
            rows["peak yaw rate °/s"][k], rows["IR frames"][k]), key


@pytest.mark.parametrize("seq, light", VARIANTS)
def test_matches_the_recording(seq, light):
    target, traj = TARGETS[(seq, light)], generated(seq, light).trajectory
    assert np.allclose(np.diff(traj.t), 1 / 30) and traj.t[0] == 100.0
    assert traj.t[-1] - traj.t[0] == pytest.approx(target.duration_s, abs=1 / 30)
    assert len(traj) == round(target.duration_s * 30) + 1
    # the issue asks for the path within 10 %; the design meets all four figures much closer than that
    assert path_length(traj) == pytest.approx(target.path_m, rel=0.02)
    v = speeds(traj)
    assert v[v > 0.05].mean() == pytest.approx(target.speed_mps, rel=0.03)
    yaw_rate = np.degrees(np.abs(np.diff(yaw(traj)))) * 30
    assert yaw_rate.max() == pytest.approx(target.peak_yaw_dps, rel=0.02)
    # it also stands still for a while, as the recording's duration is longer than its driving
    assert np.mean(v < 0.05) > 0.02


@pytest.mark.parametrize("seq, light", VARIANTS)
def test_planar_level_camera(seq, light):
    traj = generated(seq, light).trajectory
    assert np.allclose(traj.positions[:, 2], 0.45)
    R = traj.poses[:, :3, :3]
    assert np.allclose(R[:, :, 1], [0.0, 0.0, -1.0])  # optical y straight down: no roll, no pitch
    assert np.allclose(R[:, 2, 2], 0.0)  # looking horizontally
    assert np.allclose(np.linalg.det(R), 1.0)


@pytest.mark.parametrize("light", ["ell", "ll"])
def test_fb_straight_forward_then_reversed_back(light):
    target, traj = TARGETS[("fb", light)], generated("fb", light).trajectory
    xy = traj.positions[:, :2]
    heading = yaw(traj)
    assert np.degrees(np.ptp(heading)) < 8.0  # never turns round: a few degrees of steering correction
    direction = np.array([np.cos(heading[0]), np.sin(heading[0])])
    along = (xy - xy[0]) @ direction
    far = int(np.argmax(along))
    assert along[far] == pytest.approx(target.out_m, rel=0.02)  # DESIGN: a 4.6-5.1 m straight
    assert 4.6 - 0.01 <= along[far] <= 5.1 + 0.01
    assert np.abs((xy - xy[0]) @ [-direction[1], direction[0]]).max() < 0.1  # stays on its line
    assert along[-1] == pytest.approx(target.out_m - (target.path_m - target.out_m), abs=0.05)
    # out with the camera leading, back with it trailing: motion against the camera's forward axis
    step = np.diff(xy, axis=0)
    forward = traj.poses[1:, :2, 2]
    moving = np.linalg.norm(step, axis=1) * 30 > 0.05
    ahead = np.sum(step * forward, axis=1)[moving]
    assert np.all(ahead[: np.sum(moving[:far])] > 0) and np.all(ahead[np.sum(moving[:far]):] < 0)


@pytest.mark.parametrize("seq, light", [v for v in VARIANTS if v[0] != "fb"])
def test_laps_anticlockwise_round_a_rounded_rectangle(seq, light):
    target, run = TARGETS[(seq, light)], generated(seq, light)
    traj = run.trajectory
    heading = yaw(traj)
    assert heading[-1] - heading[0] == pytest.approx(2 * np.pi * target.laps, abs=0.02)
    assert np.all(np.diff(heading) > -1e-9)  # anticlockwise only
    if target.laps == int(target.laps):
        assert np.linalg.norm(traj.positions[-1] - traj.positions[0]) < 0.02  # back where it started
    # DESIGN: about 5 × 3 m in a room with space for it (test-lab)
    long_side, wide = run.extent_m
    assert 4.0 <= long_side <= 5.5 and 2.3 <= wide <= 3.5
    # straights between the corners: a good share of the driving does not turn
    rate = np.degrees(np.diff(heading)) * 30
    assert np.mean(rate[speeds(traj) > 0.05] < 0.5) > 0.2


def exact_clearance(room, xy):
    """Distance from each point to the nearest wall or low obstacle box, written out here as the test's own oracle."""
    lo, hi = room.bounds
    d = np.minimum(xy - lo[:2], hi[:2] - xy).min(axis=1)
    for p in room.primitives:
        if (isinstance(p, Box) and p.inward) or p.aabb[0][2] > ROBOT_TOP_M:
            continue
        gap = np.maximum(np.maximum(p.aabb[0][:2] - xy, xy - p.aabb[1][:2]), 0.0)
        d = np.minimum(d, np.linalg.norm(gap, axis=1))
    return d


@pytest.mark.parametrize("room", SCENE_NAMES)
def test_fits_every_room_or_names_it(room):
    fitted = []
    for seq, light in VARIANTS:
        try:
            run = paper_trajectory(f"paper-{seq}", light, scene(room))
        except InputError as e:
            assert f"'{room}'" in str(e) and f"paper-{seq}" in str(e) and "\n" not in str(e)
            assert seq != "fb"  # every room has space for the straights
            continue
        fitted.append((seq, light))
        # the scenes' contract for where the robot drives: every object at least 0.4 m away
        assert exact_clearance(scene(room), run.trajectory.positions[:, :2]).min() >= 0.4 - 1e-9
    if room in ("test-lab", "test-warehouse"):
        assert fitted == VARIANTS  # the reserved rooms a paper-protocol bench needs all of them in


def test_light_picks_the_variant_and_a_suffix_pins_it():
    assert paper_target("paper-sq2", "ell") is TARGETS[("sq2", "ell")]
    assert paper_target("paper-sq2", "ll") is TARGETS[("sq2", "ll")]
    assert paper_target("paper-sq2-ll", "ell") is TARGETS[("sq2", "ll")]
    assert paper_target("paper-fb-ell", "well-lit") is TARGETS[("fb", "ell")]
    with pytest.raises(InputError, match="paper-fb-ell"):
        paper_target("paper-fb", "well-lit")
    with pytest.raises(InputError, match="unknown paper sequence"):
        paper_target("paper-sq3", "ell")
    assert set(PAPER_SEQUENCES) == {"paper-fb", "paper-sq1", "paper-sq2"}


def test_deterministic():
    a = paper_trajectory("paper-sq1", "ll", scene("office-3")).trajectory
    b = paper_trajectory("paper-sq1", "ll", scene("office-3")).trajectory
    assert np.array_equal(a.poses, b.poses) and np.array_equal(a.t, b.t)


def test_placement_steers_round_an_obstacle():
    wall = uniform_material(0.5, 0.5)
    shell = Box([4.0, 3.0, 1.5], [4.0, 3.0, 1.5], (wall,), inward=True)
    pillar = Box([2.0, 3.0, 0.5], [0.3, 0.3, 0.5], (wall,))
    room = Scene([shell, pillar], name="pillar-room")
    line = np.stack([np.linspace(0, 4.5, 200), np.zeros(200)], axis=1)
    theta, offset = place_path(free_floor(room), line, "a line")
    placed = line @ np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]]).T + offset
    assert exact_clearance(room, placed).min() > 0.9  # room for 1 m either side, away from the pillar
    tiny = Scene([Box([1.5, 1.5, 1.5], [1.5, 1.5, 1.5], (wall,), inward=True)], name="cupboard")
    with pytest.raises(InputError, match="^paper-sq1-ell, even as a square lap, does not fit scene 'cupboard'"):
        paper_trajectory("paper-sq1", "ell", tiny)


def test_slam_sim_renders_a_paper_sequence(tmp_path, capsys):
    out = tmp_path / "fb"
    assert slam.cli.main(["sim", "--scene", "test-lab", "--seq", "paper-fb", "--light", "ll", "--max-frames", "2",
                          "--no-color", "--out", str(out)]) == 0
    meta = json.loads((out / "meta.json").read_text())
    assert meta["fps"] == 30.0 and meta["frames"] == 2 and meta["paper_recording"] == "paper-fb-ll"
    assert slam.cli.main(["sim", "--seq", "paper-fb", "--speed", "0.5", "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--speed" in err[0]
    assert slam.cli.main(["sim", "--seq", "paper-sq1", "--light", "well-lit", "--out", str(tmp_path / "bad")]) == 2


def test_bench_measures_what_it_is_given():
    from bench.paper_sequences import measure
    from datasets.sim.trajectories import level_camera_rotation
    from datasets.trajectory import Trajectory

    # 2 s still, then 0.5 m/s: 2 m along +x and 2 m round an arc of radius 1 m (0.5 rad/s)
    t = np.arange(301) / 30.0
    s = np.clip(t - 2.0, 0.0, None) * 0.5
    x = np.where(s < 2.0, s, 2.0 + np.sin((s - 2.0) / 1.0))
    y = np.where(s < 2.0, 0.0, 1.0 - np.cos((s - 2.0) / 1.0))
    heading = np.where(s < 2.0, 0.0, s - 2.0)
    poses = np.tile(np.eye(4), (len(t), 1, 1))
    poses[:, :3, :3] = level_camera_rotation(heading)
    poses[:, :3, 3] = np.column_stack([x, y, np.full(len(t), 0.4)])
    m = measure(Trajectory(t, poses))
    assert m["duration"] == pytest.approx(10.0) and m["frames"] == 301
    assert m["path"] == pytest.approx(4.0, rel=1e-3) and m["speed"] == pytest.approx(0.5, rel=1e-3)
    assert m["peak_yaw"] == pytest.approx(np.degrees(0.5), rel=1e-3)
    assert m["median_turn"] == pytest.approx(np.degrees(0.5), rel=1e-3)
    assert m["straight"] == pytest.approx(2.0, abs=0.02)
