"""`slam run` as a user meets it: the mode it picks, where it writes, what its report and console say, how fast it
rejects a mistake."""
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import pytest

import slam.cli
from datasets.bag_reader import open_recording
from datasets.bag_writer import BagWriter
from datasets.camera import Rig
from datasets.errors import InputError
from slam.run_folder import RunIdentity, check, default_folder, record, snapshot, written_since

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "data" / "sample" / "test-office_sq1_ell" / "seq.bag"


def run(*argv):
    return slam.cli.main(["run", *map(str, argv)])


@pytest.fixture(scope="module")
def ir_only_bag(tmp_path_factory) -> Path:
    """The sample's first 8 frames without their depth: a recording monocular mode is the only choice for."""
    path = tmp_path_factory.mktemp("ir-only") / "ir.bag"
    with open_recording(SAMPLE) as rec:
        rig = Rig(ir1=rec.rig.ir1)
        with BagWriter(path, rig, fps=10.0, streams=["ir"]) as writer:
            for frame, _ in zip(rec.frames(depth=False, color=False, ir2=False), range(8)):
                writer.write(frame)
    return path


@pytest.mark.slow
def test_auto_mode_is_rgbd_with_aligned_depth_and_mono_without_and_says_so(tmp_path, capsys, ir_only_bag):
    assert run(SAMPLE, "--frontend", "raw-ir", "--max-frames", "3", "--out", tmp_path / "a") == 0
    assert "slam run: mode rgbd (auto: the recording has depth aligned to IR1)" in capsys.readouterr().out
    report = json.loads((tmp_path / "a" / "report.json").read_text())
    assert report["mode"] == "rgbd" and report["mode_choice"] == "auto: the recording has depth aligned to IR1"

    assert run(ir_only_bag, "--frontend", "raw-ir", "--out", tmp_path / "b") == 0
    assert "slam run: mode mono (auto: the recording has no depth aligned to IR1)" in capsys.readouterr().out
    report = json.loads((tmp_path / "b" / "report.json").read_text())
    assert report["mode"] == "mono" and report["depth_odometry"] == "off (monocular)"

    assert run(SAMPLE, "--frontend", "raw-ir", "--max-frames", "3", "--mode", "mono", "--out", tmp_path / "c") == 0
    assert "slam run: mode mono (--mode mono)" in capsys.readouterr().out
    report = json.loads((tmp_path / "c" / "report.json").read_text())
    assert report["mode"] == "mono" and report["depth_odometry"] == "off (monocular)"
    assert "| mode | mono (--mode mono) |" in (tmp_path / "c" / "report.md").read_text()
    assert "| depth odometry |" not in (tmp_path / "c" / "report.md").read_text()


def test_explicit_rgbd_on_a_bag_without_depth_is_a_one_line_error(tmp_path, capsys, ir_only_bag):
    assert run(ir_only_bag, "--mode", "rgbd", "--out", tmp_path / "o") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs a depth stream" in err[0]


def test_default_folder_keeps_bags_of_the_same_name_and_modes_apart(tmp_path):
    a, b = tmp_path / "office_sq1" / "seq.bag", tmp_path / "lab_sq2" / "seq.bag"
    assert default_folder(a, "clear-ir", "rgbd") == Path("runs/office_sq1-seq_clear-ir_rgbd")
    assert len({default_folder(a, "clear-ir", "rgbd"), default_folder(b, "clear-ir", "rgbd"),
                default_folder(a, "clear-ir", "mono"), default_folder(a, "raw-ir", "rgbd")}) == 4


@pytest.mark.slow
def test_a_folder_holding_another_run_is_refused_unless_forced(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    first = ["--frontend", "raw-ir", "--max-frames", "3"]
    assert run(SAMPLE, *first, "--rrd") == 0
    folder = tmp_path / "runs" / "test-office_sq1_ell-seq_raw-ir_rgbd"
    assert (folder / "report.json").is_file() and (folder / "recording.rrd").stat().st_size > 0
    capsys.readouterr()

    assert run(SAMPLE, "--frontend", "raw-ir", "--max-frames", "3", "--mode", "mono", "--out", folder) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "refusing to replace" in err[0] and "--mode rgbd" in err[0] and "--force" in err[0]
    assert json.loads((folder / "report.json").read_text())["mode"] == "rgbd"  # untouched

    assert run(SAMPLE, *first) == 0  # the same run again replaces its own outputs, and no stale recording stays
    assert not (folder / "recording.rrd").exists()

    assert run(SAMPLE, "--frontend", "raw-ir", "--max-frames", "3", "--mode", "mono", "--out", folder, "--force") == 0
    assert json.loads((folder / "report.json").read_text())["mode"] == "mono"

    # a forced run that fails on the way leaves the outputs, and the record, of the run before
    assert run(SAMPLE, "--frontend", "rgb", "--out", folder, "--force") == 2
    assert "needs a colour stream" in capsys.readouterr().err
    assert json.loads((folder / "report.json").read_text())["mode"] == "mono"
    assert json.loads((folder / "run.json").read_text())["settings"]["mode"] == "mono"


def test_a_folder_is_refused_to_another_run_and_keeps_only_the_outputs_of_the_run_that_wrote_last(tmp_path):
    rgbd, mono = RunIdentity("/b/seq.bag", {"mode": "rgbd"}), RunIdentity("/b/seq.bag", {"mode": "mono"})
    check(tmp_path, mono, force=False)  # an empty folder takes any run
    before = snapshot(tmp_path)
    for name in ("trajectory.tum", "report.json", "recording.rrd"):
        (tmp_path / name).write_text("rgbd")
    (tmp_path / "notes.txt").write_text("mine")
    record(tmp_path, rgbd, written_since(tmp_path, before))
    with pytest.raises(InputError, match="holds the run of /b/seq.bag --mode rgbd; refusing"):
        check(tmp_path, mono, force=False)
    check(tmp_path, rgbd, force=False)  # the same run again
    before = snapshot(tmp_path)
    (tmp_path / "report.json").unlink()
    (tmp_path / "report.json").write_text("rgbd again")  # a new file, as every output is written
    assert written_since(tmp_path, before) == ["report.json"]
    record(tmp_path, rgbd, written_since(tmp_path, before))  # the earlier run's other outputs go
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt", "report.json", "run.json"]
    check(tmp_path, mono, force=True)
    assert json.loads((tmp_path / "run.json").read_text())["settings"] == {"mode": "rgbd"}  # until mono has run


def test_a_folder_with_outputs_of_unknown_origin_is_refused(tmp_path, capsys):
    (tmp_path / "trajectory.tum").write_text("")
    assert run(SAMPLE, "--frontend", "raw-ir", "--max-frames", "2", "--out", tmp_path) == 2
    assert "outputs of another run" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["--rrd", "view.txt"], "--rrd view.txt: expected a file name ending in .rrd"),
    (["--gt", "/nonexistent.tum"], "--gt /nonexistent.tum: no such file"),
    (["--calibration", "/nonexistent.yaml"], "--calibration /nonexistent.yaml: no such file"),
])
def test_bad_flags_are_one_line_errors(tmp_path, capsys, argv, message):
    assert run(SAMPLE, *argv, "--out", tmp_path / "o") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "o").exists()


def test_a_missing_bag_is_rejected_in_under_a_second_without_the_heavy_imports():
    """CPU time, not wall time: on a machine whose cores are busy (CI beside a training run) the wall clock measures
    the neighbours; what the check controls is the work done before the answer."""
    probe = ("import sys, slam.cli; rc = slam.cli.main(['run', '/nonexistent.bag']); "
             "print(rc, *(m in sys.modules for m in ('torch', 'gtsam', 'cv2', 'rosbags')))")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=60)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    assert done.stdout.split() == ["2", "False", "False", "False", "False"], done.stderr
    assert done.stderr.strip() == "slam run: error: /nonexistent.bag: no such file or directory"
    assert cpu < 1.0, f"{cpu:.2f} s of CPU ({wall:.2f} s wall) to reject a missing file"


@pytest.mark.slow
def test_interrupted_run_says_so_in_report_and_console(tmp_path, capsys, monkeypatch):
    from slam.system import Slam

    real = Slam.process
    calls = {"n": 0}

    def process(self, *a, **k):
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt
        return real(self, *a, **k)

    monkeypatch.setattr(Slam, "process", process)
    out = tmp_path / "o"
    assert run(SAMPLE, "--frontend", "raw-ir", "--out", out) == 130
    lines = capsys.readouterr().out.splitlines()
    assert "(interrupted after 3 frames)" in lines[1]
    assert lines[2].startswith("interrupted: the frames before Ctrl-C are in ")
    report = json.loads((out / "report.json").read_text())
    assert report["interrupted"] is True and report["frames"] == 3
    assert "| interrupted | yes" in (out / "report.md").read_text()


@pytest.mark.slow
def test_interrupted_before_the_first_frame_says_nothing_was_written(tmp_path, capsys, monkeypatch):
    from slam.system import Slam

    def process(self, *a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(Slam, "process", process)
    out = tmp_path / "o"
    assert run(SAMPLE, "--frontend", "raw-ir", "--out", out) == 130
    assert capsys.readouterr().out.splitlines()[-1] == "slam run: interrupted; nothing written"
    assert not (out / "report.json").exists() and not (out / "trajectory.tum").exists()


def test_report_carries_the_verdicts(tmp_path):
    from slam.run_report import Accuracy, RunReport

    def report(initialised=0, moved=2.0, still=3.0, interrupted=False, accuracy=True):
        acc = Accuracy("sim3", 0.6, 0.5, 0.1, 0.01, 1.0, 60, 2.16, moved, still) if accuracy else None
        return RunReport(bag="s.bag", frontend="clear-ir", features="orb", mode="mono", frames=60, tracked=60,
                         keyframes=2, map_points=10, initialised_at_frame=initialised, lost=0, relocalisations=0,
                         loops_accepted=0, loops_rejected=0, loop_closure="on", interrupted=interrupted,
                         mode_choice="auto: the recording has no depth aligned to IR1", accuracy=acc)

    def fields(r):
        d = json.loads(r.to_json())
        return d["dni"], d["held_still"], d["interrupted"], d["mode"], d["verdict"].split(":")[0]

    assert fields(report()) == (False, False, False, "mono", "tracked")
    assert fields(report(still=0.9)) == (False, True, False, "mono", "held still")  # 0.6 m against 0.9 standing
    assert fields(report(moved=0.1)) == (False, True, False, "mono", "held still")
    assert fields(report(initialised=None, accuracy=False)) == (True, None, False, "mono", "DNI (did not initialise)")
    assert fields(report(accuracy=False, interrupted=True))[1:3] == (None, True)
    md = report(still=0.9).to_markdown()
    assert "| verdict | held still" in md and "| mode | mono (auto: the recording has no depth aligned to IR1) |" in md


def test_ir_fusion_on_a_recording_without_depth_says_it_fuses_nothing(tmp_path, capsys, ir_only_bag):
    assert run(ir_only_bag, "--frontend", "ir-fusion", "--max-frames", "3", "--out", tmp_path / "f") == 0
    assert "no depth stream: ir-fusion fuses no frames" in capsys.readouterr().err
    assert json.loads((tmp_path / "f" / "report.json").read_text())["frontend"] == "ir-fusion"


def test_ir_fusion_reads_depth_in_monocular_mode(tmp_path, monkeypatch):
    from denoise.fusion import DotFusion

    seen, fuse = [], DotFusion.denoise_view
    monkeypatch.setattr(DotFusion, "denoise_view",
                        lambda self, image, depth_m=None, camera=None, t=None: seen.append(
                            depth_m is not None and (depth_m > 0).mean() > 0.5 and t is not None)
                        or fuse(self, image, depth_m, camera, t))
    assert run(SAMPLE, "--frontend", "ir-fusion", "--mode", "mono", "--max-frames", "3", "--out", tmp_path / "m") == 0
    assert seen == [True, True, True]  # every frame came with its depth (metres, at the image's size) and stamp


@pytest.mark.slow
def test_ctrl_c_stops_a_threaded_run_promptly_and_keeps_its_frames(tmp_path):
    """A real SIGINT, which lands wherever the main thread waits (a stage's queue, the mapping join)."""
    import signal

    from bench.looped_recording import loop_recording

    bag, out = tmp_path / "long" / "seq.bag", tmp_path / "o"
    bag.parent.mkdir()
    loop_recording(SAMPLE, bag, laps=6)  # long enough that no machine finishes it before the signal
    proc = subprocess.Popen([sys.executable, "-m", "slam.cli", "run", str(bag), "--frontend", "clear-ir",
                             "--threads", "1", "--out", str(out)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert proc.stdout.readline().startswith("slam run: mode rgbd")
    # the model loaded and frames tracked: 12 s on an idle machine, longer in proportion on a loaded one
    time.sleep(12.0 * max(1.0, os.getloadavg()[0] / (os.cpu_count() or 1)))
    proc.send_signal(signal.SIGINT)
    sent = time.monotonic()
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert time.monotonic() - sent < 30
    assert "interrupted after" in stdout and (out / "trajectory.tum").read_text().strip()
    assert json.loads((out / "report.json").read_text())["interrupted"] is True
