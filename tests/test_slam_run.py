"""`slam run` end to end on the bundled sample and on bad input: outputs, DNI honesty, one-line errors."""
import json
from pathlib import Path

import pytest

import slam.cli
from slam.pipeline import RunOptions, image_scale

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "sample" / "test-office_sq1_ell" / "seq.bag"


def run(*argv):
    return slam.cli.main(["run", *map(str, argv)])


@pytest.mark.slow
def test_run_writes_trajectory_and_report(tmp_path, capsys):
    out = tmp_path / "out"
    assert run(SAMPLE, "--frontend", "ir-classical", "--max-frames", "30", "--out", out, "--rrd", tmp_path / "r.rrd") == 0
    report = json.loads((out / "report.json").read_text())
    assert report["frames"] == 30 and report["frontend"] == "ir-classical"
    assert isinstance(report["reinitialisations"], int) and report["reinitialisations"] >= 0
    assert (out / "trajectory.tum").is_file() and (out / "keyframes.tum").is_file() and (out / "report.md").is_file()
    assert (tmp_path / "r.rrd").stat().st_size > 0
    headline = capsys.readouterr().out.splitlines()[1]  # after the line that names the mode
    if report["dni"]:
        assert "DNI" in headline and "RMSE" not in headline and report["accuracy"] is None
    else:
        assert report["accuracy"]["ate_rmse"] >= 0 and "ATE RMSE" in headline
        lat = report["latency_ms"]  # the tracker's stages are part of all the SLAM work of a frame
        assert 0 < lat["tracker"]["mean"] <= lat["track_total"]["mean"]


@pytest.mark.slow
def test_never_initialising_says_dni_and_prints_no_number(tmp_path, capsys):
    # two frames cannot initialise a monocular map: the report must say DNI, not an RMSE
    out = tmp_path / "dni"
    assert run(SAMPLE, "--frontend", "raw-ir", "--mode", "mono", "--max-frames", "1", "--out", out) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["dni"] and report["accuracy"] is None
    line = capsys.readouterr().out.splitlines()[1]
    assert "DNI" in line and "RMSE" not in line
    # and says why, in the terminal and the report
    assert "needs a second view" in line and "needs a second view" in report["init_failure"]
    assert "| initialisation | DNI (last attempt: only a reference frame" in (out / "report.md").read_text()


@pytest.mark.parametrize("argv, message", [
    (["/nonexistent.bag"], "no such file"),
    ([SAMPLE, "--frontend", "rgb"], "colour stream"),
    ([SAMPLE, "--frontend", "clahe", "--mode", "rgbd"], "IR frontend"),
    ([SAMPLE, "--resize", "0"], "--resize"),
    ([SAMPLE, "--frontend", "unet", "--weights", "/nonexistent.pt"], "nonexistent.pt"),
])
def test_bad_input_is_one_line_exit_2(tmp_path, capsys, argv, message):
    assert run(*argv, "--out", tmp_path / "o") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


def test_headline_says_when_the_estimate_held_still():
    from slam.run_report import Accuracy, RunReport

    def headline(moved, still_rmse=float("nan"), path=2.16):
        acc = Accuracy("se3", 0.6, 0.5, 0.1, 0.01, 1.0, 60, path, moved, still_rmse)
        return RunReport(bag="s.bag", frontend="clear-ir", features="orb", mode="rgbd", frames=60, tracked=60,
                         keyframes=2, map_points=10, initialised_at_frame=0, lost=0, relocalisations=0,
                         loops_accepted=0, loops_rejected=0, loop_closure="on", interrupted=False,
                         latency_ms={}, accuracy=acc).headline()

    assert "held still" in headline(0.01) and "0.01 m of the true 2.16 m" in headline(0.01)
    assert "held still" not in headline(2.0)
    assert "explains little of the motion" in headline(2.0, still_rmse=0.9)  # 0.6 m against standing still's 0.9
    assert "explains little" not in headline(2.0, still_rmse=3.0)
    # a camera on a stand (the first second of a recording): no share of a path, no verdict against it
    standing = headline(0.05, still_rmse=0.0, path=0.0)
    assert "the true camera stood still" in standing and "held still" not in standing and "of path" not in standing


def test_report_counts_reinitialisations_beside_losses_and_old_reports_still_tabulate():
    from slam.bench.table import RunRecord, make_cell
    from slam.run_report import LoopRecord, RunReport

    report = RunReport(bag="s.bag", frontend="clear-ir", features="orb", mode="mono", frames=90, tracked=70,
                       keyframes=6, map_points=300, initialised_at_frame=4, lost=12, relocalisations=3,
                       reinitialisations=2, loops_accepted=0, loops_rejected=1, loop_closure="on", interrupted=False)
    written = json.loads(report.to_json())
    assert (written["lost"], written["relocalisations"], written["reinitialisations"]) == (12, 3, 2)
    keys = list(written)
    assert keys.index("reinitialisations") == keys.index("relocalisations") + 1
    assert "| lost / relocalised / re-initialised | 12 / 3 / 2 |" in report.to_markdown()

    report.loops = [LoopRecord(12.5, 0.25, 88, True, rotation_error_deg=0.734), LoopRecord(13.0, 4.0, 31, False)]
    assert "| 12.500 | 0.250 | 88 | yes | 0.73 |  |" in report.to_markdown()
    assert json.loads(report.to_json())["loops"][1] == {
        "query_t": 13.0, "match_t": 4.0, "n_inliers": 31, "accepted": False, "external": False,
        "rotation_error_deg": None, "translation_error_m": None}

    older = {k: v for k, v in written.items() if k not in ("reinitialisations", "loops")}  # from before the fields
    cell = make_cell([RunRecord("test-office", "sq1", "ell", 0, "clear-ir", "main", "mono", "done", report=older)])
    assert cell.runs == 1 and cell.tracked_share == pytest.approx(70 / 90)


@pytest.mark.slow
def test_learned_ir_frontends_run_at_half_size_unless_resize_says_otherwise(tmp_path):
    assert image_scale(RunOptions(frontend="clear-ir")) == 0.5 and image_scale(RunOptions(frontend="unet")) == 0.5
    assert image_scale(RunOptions(frontend="clear-ir", resize=1.0)) == 1.0
    assert image_scale(RunOptions(frontend="rgb")) == image_scale(RunOptions(frontend="raw-ir")) == 1.0
    out = tmp_path / "out"
    assert run(SAMPLE, "--frontend", "clear-ir", "--max-frames", "2", "--out", out) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["image_scale"] == 0.5 and "images x0.5" in (out / "report.md").read_text()


@pytest.mark.slow
def test_rgbd_reports_the_frames_depth_odometry_posed_and_the_flag_turns_it_off(tmp_path):
    for flag, state in (([], "on"), (["--no-depth-odometry"], "off (--no-depth-odometry)")):
        out = tmp_path / state.split()[0]
        assert run(SAMPLE, "--frontend", "clear-ir", "--mode", "rgbd", "--max-frames", "6", "--out", out, *flag) == 0
        report = json.loads((out / "report.json").read_text())
        assert report["depth_odometry"] == state and report["tracked"] == 6
        assert (report["depth_posed"] > 0) == (state == "on")  # the sample's first frames: a wall and the floor
        assert f"| depth odometry | {state}: {report['depth_posed']} of 6 tracked frames" in (out / "report.md").read_text()
        assert ("slam/depth_odometry" in report["latency_ms"]) == (state == "on")


@pytest.mark.slow
def test_each_frontend_runs_the_optical_flow_with_its_own_window(tmp_path, monkeypatch):
    import slam.system

    windows = {}

    class Recording(slam.system.Slam):
        def __init__(self, camera, mode, config, **kwargs):
            windows[frontend] = config.flow_window
            super().__init__(camera, mode, config, **kwargs)

    monkeypatch.setattr(slam.system, "Slam", Recording)
    for frontend in ("raw-ir", "ir-classical"):
        assert run(SAMPLE, "--frontend", frontend, "--max-frames", "2", "--out", tmp_path / frontend) == 0
    # the denoisers' smooth output needs the wide window; sharp frames (raw, colour, the clean target) the small one
    assert windows == {"raw-ir": 11, "ir-classical": 21}
