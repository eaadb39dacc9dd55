"""`slam bench`: the table pools seeds honestly (DNI, lost, skipped), matches the per-run reports, and resumes."""
import argparse
import csv
import hashlib
import importlib.util
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

import slam.cli
from datasets.trajectory import Trajectory
from slam.bench import command as bench
from slam.bench import runs as bench_runs
from slam.bench.executors import CellPool, cells, new_counts
from slam.bench.plan import Sequence, plan
from slam.bench.plot import COLOURS, Track, draw_top_view
from slam.bench.runs import RUN_RECORD, code_sha256, finished, run_record, source_sha256
from slam.bench.sequences import SIM_RECORD, rendered, sim_argv
from slam.bench.table import RunRecord, make_cell, markdown, targets
from slam.pipeline import ORACLE_FRONTEND, RunOptions
from slam.run_report import Accuracy, RunReport


def report(dni=False, rmse=0.1, tracked=None, frames=50, pre=(2.0, 0.5), loops=0, path=5.0, moved=None,
           tracker=9.0, frame=9.0) -> dict:
    """A report.json as `slam run` writes it (tracking 80% of the frames unless told)."""
    tracked = round(0.8 * frames) if tracked is None else tracked
    acc = None if dni else Accuracy("sim3", rmse, rmse, 0.01, 0.01, 1.0, tracked, path, path if moved is None else moved)
    r = RunReport(bag="seq.bag", frontend="clear-ir", features="orb", mode="mono", frames=frames,
                  tracked=0 if dni else tracked, keyframes=0 if dni else 5, map_points=0, lost=0,
                  initialised_at_frame=None if dni else 3, relocalisations=0, loops_accepted=loops, loops_rejected=0,
                  loop_closure="on", interrupted=False, accuracy=acc,
                  latency_ms={"preprocess": {"mean": pre[0], "median": pre[0], "p95": pre[0], "std": pre[1]},
                              "tracker": {"mean": tracker, "median": tracker, "p95": tracker, "std": 1.0},
                              "track_total": {"mean": frame, "median": frame, "p95": frame, "std": 1.0}})
    return json.loads(r.to_json())


def record(seed, rep=None, frontend="clear-ir", seq="sq1", light="ell", variant="main", mode="mono", reason=""):
    return RunRecord("test-office", seq, light, seed, frontend, variant, mode, "done" if rep else "skipped",
                     reason=reason, report=rep)


def test_cells_say_dni_lost_and_skipped_and_never_print_a_number_for_them():
    dni = make_cell([record(0, report(dni=True)), record(1, report(dni=True))])
    assert dni.status == "dni" and dni.text() == "DNI" and dni.ate_rmse_mean is None and dni.failed
    mixed = make_cell([record(0, report(dni=True)), record(1, report(rmse=0.2, tracked=15))])
    assert mixed.text() == "0.200 (15%†, 1/2 DNI)" and mixed.failed  # tracked: (0% + 30%) / 2
    skipped = make_cell([record(0, reason="no weights: denoise/weights/zero-dce.pt not found")])
    assert skipped.text() == "skipped (no weights)" and skipped.runs == 0
    assert not any(ch.isdigit() for ch in skipped.text())
    # tracked every frame yet moved 0.1 m of a 5 m path: locked onto features fixed to the camera
    still = make_cell([record(0, report(rmse=0.6, tracked=50, moved=0.1))])
    assert still.text() == "0.600 (100%, 1/1 held still‡)" and still.failed
    assert not make_cell([record(0, report(rmse=0.6, tracked=50, moved=4.0))]).failed


def test_seeds_pool_into_mean_sample_std_and_frame_weighted_latency():
    cell = make_cell([record(0, report(rmse=0.1, frames=10, pre=(1.0, 0.0), path=4.0)),
                      record(1, report(rmse=0.3, frames=30, pre=(3.0, 0.0), path=4.0))])
    assert cell.ate_rmse_mean == pytest.approx(0.2) and cell.ate_rmse_std == pytest.approx(np.std([0.1, 0.3], ddof=1))
    assert cell.ate_percent_of_path == pytest.approx(5.0)
    samples = np.r_[np.full(10, 1.0), np.full(30, 3.0)]  # what the pooled figures must equal
    assert cell.preprocess_ms_mean == pytest.approx(samples.mean())
    assert cell.preprocess_ms_std == pytest.approx(samples.std())
    assert cell.text() == "0.200 ± 0.141 (80%)" and not cell.failed


def test_targets_compare_loop_closure_against_no_loop():
    on = make_cell([record(0, report(rmse=0.1, loops=2), seq="sq2")])
    off = make_cell([record(0, report(rmse=0.3), seq="sq2", variant="no-loop")])
    verdicts = {t.claim: t for t in targets([on, off], ["clear-ir"])}
    loop = next(t for claim, t in verdicts.items() if "loop closure" in claim)
    assert loop.verdict == "met" and "0.100 vs 0.300" in loop.detail
    worse = make_cell([record(0, report(rmse=0.05), seq="sq2", variant="no-loop")])
    assert next(t for t in targets([on, worse], ["clear-ir"]) if "loop closure" in t.claim).verdict == "not met"
    no_loop_closed = make_cell([record(0, report(rmse=0.1, loops=0), seq="sq2")])
    chance = next(t for t in targets([no_loop_closed, off], ["clear-ir"]) if "loop closure" in t.claim)
    assert chance.verdict == "not measured" and "(not scored)" in chance.detail
    text = markdown([on, off], [], ["sq2"], ["ell"], ["clear-ir"], [])
    assert "| test-office | SQ2 ELL | clear-ir | mono, --no-loop (1 seed) | 0.300 (80%) |" in text


def test_rgbd_loop_closure_is_scored_against_rgbd_without_loops():
    mono_on = make_cell([record(0, report(rmse=0.9, loops=1), seq="sq2")])
    mono_off = make_cell([record(0, report(rmse=0.5), seq="sq2", variant="no-loop")])
    rgbd_on = make_cell([record(0, report(rmse=0.08, loops=4), seq="sq2", variant="rgbd", mode="rgbd")])
    rgbd_off = make_cell([record(0, report(rmse=0.09), seq="sq2", variant="rgbd-no-loop", mode="rgbd")])
    cells = [mono_on, mono_off, rgbd_on, rgbd_off]
    loop = {t.claim: t for t in targets(cells, ["clear-ir"]) if "loop closure" in t.claim}
    mono = loop["loop closure lowers SQ2's RMSE against --no-loop (clear-ir, mono)"]
    rgbd = loop["loop closure lowers SQ2's RMSE against --no-loop (clear-ir, rgbd)"]
    assert mono.verdict == "not met" and "0.900 vs 0.500" in mono.detail  # not paired across modes
    assert rgbd.verdict == "met" and "0.080 vs 0.090 m, 4 loops accepted" in rgbd.detail
    text = markdown(cells, [], ["sq2"], ["ell"], ["clear-ir"], [])
    assert text.count("| test-office | SQ2 ELL | clear-ir | rgbd (1 seed) | 0.080 (80%) |") == 1
    assert "| test-office | SQ2 ELL | clear-ir | rgbd, --no-loop (1 seed) | 0.090 (80%) |" in text
    assert "| clear-ir RGB-D |" not in text
    both = markdown(cells, [], ["sq2"], ["ell"], ["clear-ir"], [], with_rgbd=True)  # --mode both: a row of its own
    rows = [line for line in both.splitlines() if line.startswith("| clear-ir")]
    assert rows[0].startswith("| clear-ir | 0.900 (80%) |") and rows[1].startswith("| clear-ir RGB-D | 0.080 (80%) |")


def test_tracker_target_is_the_tracking_stages_and_says_what_keyframe_mapping_adds():
    def verdict(tracker, frame):
        cell = make_cell([record(0, report(tracker=tracker, frame=frame))])
        return next(t for t in targets([cell], ["clear-ir"]) if "tracker's own work" in t.claim)
    fast = verdict(tracker=20.0, frame=120.0)
    assert fast.verdict == "met" and "20.0–20.0 ms" in fast.detail and "120.0–120.0 ms" in fast.detail
    assert verdict(tracker=31.0, frame=31.0).verdict == "not met"


def parse(*argv) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    bench.configure(p)
    return p.parse_args(list(map(str, argv)))


def test_quick_plan_covers_table_2_and_the_ablations(tmp_path):
    s = bench.settings_from(parse("--out", tmp_path, "--quick"))
    runs = plan(s)
    assert s.run.resize is None and s.seeds == 1 and s.scenes == ["test-office"]  # each frontend its own scale
    main = {(r.sequence.seq, r.sequence.light, r.frontend) for r in runs if r.variant == "main"}
    assert len(main) == 3 * 2 * (4 + 1) and len(runs) == len(main) + 8  # four frontends and the oracle
    assert {f for _, _, f in main} == {"raw-ir", "ir-classical", "clear-ir", "rgb", ORACLE_FRONTEND}
    extra = {(r.sequence.seq, r.sequence.light, r.variant, r.frontend) for r in runs if r.variant != "main"}
    assert extra == {(seq, "ell", variant, f) for f in ("clear-ir", ORACLE_FRONTEND)
                     for seq, variant in [("sq2", "no-loop"), ("sq1", "rgbd"), ("sq2", "rgbd"), ("sq2", "rgbd-no-loop")]}
    assert {r.options(s.run).mode for r in runs if r.variant.startswith("rgbd")} == {"rgbd"}
    assert not [r for r in runs if r.variant == "rgbd-no-loop" and r.options(s.run).loop_closure]
    assert {r.options(s.run).frontend for r in runs if r.frontend == ORACLE_FRONTEND} == {"raw-ir"}
    assert not [r for r in plan(bench.settings_from(parse("--out", tmp_path, "--quick", "--no-oracle")))
                if r.frontend == ORACLE_FRONTEND]
    assert not [r for r in runs if r.variant == "no-loop" and r.options(s.run).loop_closure]
    assert bench.settings_from(parse("--out", tmp_path, "--quick", "--seeds", "2", "--resize", "1")).seeds == 2
    both = plan(bench.settings_from(parse("--out", tmp_path, "--quick", "--mode", "both", "--no-ablations")))
    assert {(r.frontend, r.variant) for r in both} == {(f, "main") for f in ("raw-ir", "ir-classical", "clear-ir",
                                                                              "rgb", ORACLE_FRONTEND)} | {
        (f, "rgbd") for f in ("raw-ir", "ir-classical", "clear-ir", ORACLE_FRONTEND)}  # rgb has no depth of its own
    assert len(both) == 6 * 9
    with_ablations = plan(bench.settings_from(parse("--out", tmp_path, "--quick", "--mode", "both")))
    assert len(with_ablations) == len(set(with_ablations)) == 6 * 9 + 4  # the ablations' RGB-D rows not twice


def test_a_cached_sequence_is_reused_only_when_rendered_alike(tmp_path):
    seq = Sequence("test-office", "fb", "ell", 0)
    s = bench.settings_from(parse("--out", tmp_path, "--max-frames", "5"))
    folder = tmp_path / "seq"
    folder.mkdir()
    (folder / "seq.bag").write_bytes(b"x")
    (folder / "meta.json").write_text(json.dumps({"interrupted": False}))
    (folder / SIM_RECORD).write_text(json.dumps({"argv": sim_argv(seq, s, color=True)}))
    assert rendered(folder, sim_argv(seq, s, color=True))
    assert rendered(folder, sim_argv(seq, s, color=False))  # colour present but unused: fine
    assert not rendered(folder, sim_argv(Sequence("test-office", "fb", "ell", 1), s, color=True))
    (folder / SIM_RECORD).write_text(json.dumps({"argv": sim_argv(seq, s, color=False)}))
    assert not rendered(folder, sim_argv(seq, s, color=True))  # no colour stream to run rgb on
    (folder / "meta.json").write_text(json.dumps({"interrupted": True}))
    assert not rendered(folder, sim_argv(seq, s, color=False))


def test_a_render_redone_for_its_colour_says_so(tmp_path, monkeypatch):
    """A cached render made without colour is rendered again for a colour frontend (minutes at 30 Hz): one line
    says why, where a user would otherwise see a cache that did not hold."""
    from datasets.sim import command as sim
    from slam.bench.sequences import render

    seq = Sequence("test-office", "fb", "ell", 0)
    s = bench.settings_from(parse("--out", tmp_path, "--max-frames", "5"))
    folder = s.sequences / seq.name
    folder.mkdir(parents=True)
    (folder / "seq.bag").write_bytes(b"x")
    (folder / "meta.json").write_text(json.dumps({"interrupted": False}))
    (folder / SIM_RECORD).write_text(json.dumps({"argv": sim_argv(seq, s, color=False)}))
    rendered_with = []
    monkeypatch.setattr(sim, "run", lambda args: rendered_with.append(args.no_color) or 0)
    said = []
    assert render(seq, s, True, said.append) == folder / "seq.bag"
    assert rendered_with == [False] and "no colour stream" in said[0]
    assert json.loads((folder / SIM_RECORD).read_text())["argv"] == sim_argv(seq, s, color=True)


def test_a_run_is_finished_only_if_complete_with_the_same_options_and_weights(tmp_path):
    options, bag = RunOptions(frontend="clear-ir", resize=0.5), tmp_path / "seq.bag"
    made = run_record(options, bag, "ab12")
    (tmp_path / RUN_RECORD).write_text(json.dumps(made))
    rep = report()
    (tmp_path / "report.json").write_text(json.dumps(rep))
    assert finished(tmp_path, run_record(options, bag, "ab12")) == rep
    assert finished(tmp_path, run_record(RunOptions(frontend="clear-ir", resize=0.25), bag, "ab12")) is None
    assert finished(tmp_path, run_record(options, bag, "cd34")) is None  # retrained weights: run again
    with pytest.MonkeyPatch.context() as mp:  # other code: run again
        mp.setattr(bench_runs, "code_sha256", lambda: "0" * 64)
        assert finished(tmp_path, run_record(options, bag, "ab12")) is None
    (tmp_path / "report.json").write_text(json.dumps(rep | {"interrupted": True}))
    assert finished(tmp_path, made) is None


def test_source_hash_follows_python_sources_only(tmp_path):
    (tmp_path / "pkg" / "sub").mkdir(parents=True)
    (tmp_path / "pkg" / "a.py").write_text("x = 1\n")
    (tmp_path / "pkg" / "sub" / "b.py").write_text("y = 2\n")
    first = source_sha256([tmp_path / "pkg"])
    (tmp_path / "pkg" / "notes.md").write_text("not code")
    assert source_sha256([tmp_path / "pkg"]) == first
    (tmp_path / "pkg" / "sub" / "b.py").write_text("y = 3\n")
    assert source_sha256([tmp_path / "pkg"]) != first
    assert len(code_sha256()) == 64


def test_top_view_draws_each_estimate():
    t = np.arange(20) * 0.1
    poses = np.tile(np.eye(4), (20, 1, 1))
    poses[:, 2, 3] = np.linspace(0, 2, 20)  # straight ahead along the first camera's z
    shifted = poses.copy()
    shifted[:, 0, 3] += 0.2
    img = draw_top_view(Trajectory(t, poses), [Track("clear-ir", "clear-ir 0.2 m", Trajectory(t, shifted))], "t")
    box = img[60:660, 60:620]
    assert (np.abs(box.astype(int) - COLOURS["clear-ir"]).sum(axis=2) < 30).sum() > 100


BENCH = ["--scenes", "test-office", "--seqs", "fb", "--lights", "ell", "--frontends", "raw-ir", "ir-classical",
         "zero-dce", "--seeds", "1", "--max-frames", "8", "--resize", "0.5", "--threads", "1", "--no-ablations"]


def run_bench(out: Path) -> int:
    """The tiny bench: one 8-frame sequence, two frontends that run and zero-dce with its weights file missing."""
    import denoise.registry  # bound to the real default_weights_path before the patch, so the patch cannot leak
    import denoise.weights   # into later tests through a first import of the registry inside it

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(denoise.weights, "default_weights_path", lambda name: out.parent / f"missing-{name}.pt")
        return slam.cli.main(["bench", *BENCH, "--out", str(out)])


@pytest.fixture(scope="module")
def tiny_bench(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "b"
    assert run_bench(out) == 0
    return out


def test_tiny_bench_tables_match_the_run_reports(tiny_bench):
    out = tiny_bench
    rows = {r["frontend"]: r for r in csv.DictReader((out / "table.csv").open())}
    assert set(rows) == {"raw-ir", "ir-classical", "zero-dce", ORACLE_FRONTEND}
    table = (out / "table.md").read_text()
    for frontend in ("raw-ir", "ir-classical", ORACLE_FRONTEND):
        row = rows[frontend]
        rep = json.loads((out / "runs" / "test-office_fb_ell_seed0" / frontend / "report.json").read_text())
        assert rep["frames"] == 8 and int(row["runs"]) == 1
        assert float(row["tracked_share"]) == pytest.approx(rep["tracked_share"])
        assert float(row["preprocess_ms_mean"]) == pytest.approx(rep["latency_ms"]["preprocess"]["mean"])
        if rep["dni"]:
            assert row["status"] == "dni" and row["entry"] == "DNI" and row["ate_rmse_mean"] == ""
        elif rep["accuracy"] is None:
            assert row["status"] == "no-ate" and row["ate_rmse_mean"] == ""
        else:
            assert float(row["ate_rmse_mean"]) == pytest.approx(rep["accuracy"]["ate_rmse"])
        assert f"| {frontend} | {row['entry']} |" in table
    assert rows["zero-dce"]["status"] == "skipped" and rows["zero-dce"]["entry"] == "skipped (no weights)"
    assert "zero-dce skipped: no weights:" in table and "missing-zero-dce.pt" in table
    assert not (out / "runs" / "test-office_fb_ell_seed0" / "zero-dce").exists()
    results = json.loads((out / "results.json").read_text())
    assert results["bench"]["runs_run"] == 3 and results["bench"]["sequences_rendered"] == 1
    assert (out / "sequences" / ".gitignore").read_text().splitlines()[-1] == "*"  # the bags stay out of git
    oracle = json.loads((out / "runs" / "test-office_fb_ell_seed0" / ORACLE_FRONTEND / "report.json").read_text())
    raw = json.loads((out / "runs" / "test-office_fb_ell_seed0" / "raw-ir" / "report.json").read_text())
    assert oracle["frontend"] == ORACLE_FRONTEND and oracle["bag"] == raw["bag"]
    assert oracle["initialised_at_frame"] is not None  # the clean target carries the scene even at ELL
    assert [r["report"] for r in results["runs"] if r["frontend"] == "raw-ir"][0] == json.loads(
        (out / "runs" / "test-office_fb_ell_seed0" / "raw-ir" / "report.json").read_text())
    plot = cv2.imread(str(out / "plots" / "test-office_fb_ell_seed0.png"))
    assert plot is not None and plot.shape == (720, 960, 3)


def test_rerun_resumes_skipping_finished_runs_and_the_cached_sequence(tiny_bench):
    out = tiny_bench
    runs = out / "runs" / "test-office_fb_ell_seed0"
    before = {f: (runs / f / "report.json").stat().st_mtime_ns for f in ("raw-ir", "ir-classical")}
    assert run_bench(out) == 0
    results = json.loads((out / "results.json").read_text())["bench"]
    assert (results["runs_run"], results["runs_reused"], results["sequences_reused"]) == (0, 3, 1)
    assert before == {f: (runs / f / "report.json").stat().st_mtime_ns for f in before}
    (runs / "raw-ir" / "report.json").unlink()  # as if interrupted before it finished
    assert run_bench(out) == 0
    results = json.loads((out / "results.json").read_text())["bench"]
    assert (results["runs_run"], results["runs_reused"]) == (1, 2) and (runs / "raw-ir" / "report.json").is_file()


@pytest.mark.slow
def test_jobs_run_the_sequences_in_worker_processes_with_the_serial_results(tmp_path):
    argv = ["bench", "--scenes", "test-office", "--seqs", "fb", "--lights", "ll", "ell", "--frontends", "raw-ir",
            "ir-classical", "--seeds", "1", "--max-frames", "6", "--resize", "0.5", "--threads", "1", "--no-ablations",
            "--no-oracle", "--sequences", str(tmp_path / "sequences")]
    assert slam.cli.main([*argv, "--out", str(tmp_path / "serial")]) == 0
    assert slam.cli.main([*argv, "--out", str(tmp_path / "parallel"), "--jobs", "2"]) == 0
    serial, parallel = (json.loads((tmp_path / d / "results.json").read_text()) for d in ("serial", "parallel"))
    assert parallel["bench"]["runs_run"] == 4 and parallel["bench"]["sequences_reused"] == 2
    assert [(r["seq"], r["light"], r["frontend"]) for r in parallel["runs"]] == [
        (r["seq"], r["light"], r["frontend"]) for r in serial["runs"]]  # the plan's order
    for r in serial["runs"]:
        rel = Path(r["run_dir"]) / "trajectory.tum"
        assert (tmp_path / "parallel" / rel).read_bytes() == (tmp_path / "serial" / rel).read_bytes()


@pytest.mark.parametrize("argv, message", [
    (["--seeds", "0"], "--seeds"),
    (["--max-frames", "2"], "--max-frames"),
    (["--resize", "0"], "--resize"),
    (["--jobs", "0"], "--jobs"),
    (["--weights", "clear-ir=no-such.pt"], "--weights clear-ir=no-such.pt: no-such.pt not found"),
    (["--weights", "clahe=x.pt"], "--weights clahe=x.pt: unknown name 'clahe'"),
    (["--weights", "clear-ir"], "--weights clear-ir: expected NAME=FILE"),
])
def test_bad_flags_are_one_line_exit_2(tmp_path, capsys, argv, message):
    assert slam.cli.main(["bench", "--out", str(tmp_path / "b"), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


def test_weights_flag_scores_candidate_weights_instead_of_the_shipped_file(tmp_path):
    from denoise.weights import build_model, default_weights_path, save_weights
    from slam.bench.runs import build_denoisers

    torch.manual_seed(0)
    candidate = tmp_path / "candidate.pt"
    sha = save_weights(candidate, "clear-ir", build_model("clear-ir"))
    built, skipped = build_denoisers(["clear-ir", "raw-ir"], {"clear-ir": str(candidate)})
    assert not skipped and built["clear-ir"].weights_sha256 == sha and built["raw-ir"].weights_sha256 is None
    shipped, _ = build_denoisers(["clear-ir"])
    assert shipped["clear-ir"].weights_sha256 == hashlib.sha256(default_weights_path("clear-ir").read_bytes()).hexdigest()
    frame = np.random.default_rng(0).integers(0, 255, (48, 64), dtype=np.uint8)
    assert not np.array_equal(built["clear-ir"].denoiser(frame), shipped["clear-ir"].denoiser(frame))
    # the bench records which file it scored
    argv = ["bench", "--scenes", "test-office", "--seqs", "fb", "--lights", "ell", "--frontends", "clear-ir",
            "--seeds", "1", "--max-frames", "4", "--threads", "1", "--no-ablations", "--no-oracle",
            "--weights", f"clear-ir={candidate}", "--out", str(tmp_path / "b")]
    assert slam.cli.main(argv) == 0
    results = json.loads((tmp_path / "b" / "results.json").read_text())
    assert results["bench"]["settings"]["weights"] == {"clear-ir": str(candidate)}
    assert results["bench"]["weights_sha256"] == {"clear-ir": sha}
    assert f"({candidate}, not the shipped file)" in (tmp_path / "b" / "table.md").read_text()


def deterministic(results: dict) -> dict:
    """results.json without what measures time or the machine: the bench header, every latency figure, a run's wall
    time and frame rate, and the targets on them (the tracker's milliseconds)."""
    def strip(value):
        if isinstance(value, dict):
            return {k: strip(v) for k, v in value.items()
                    if "latency" not in k and not k.startswith("wall_") and not k.endswith(("_ms_mean", "_ms_std"))}
        return [strip(v) for v in value] if isinstance(value, list) else value
    timed = [t for t in results["targets"] if " ms" in t["claim"]]
    assert len(timed) == 1  # the tracker's: if another target measures time, strip it here too
    return strip({k: v for k, v in results.items() if k != "bench"}
                 | {"targets": [t for t in results["targets"] if t not in timed]})


def ray_bench_argv(*extra) -> list[str]:
    return ["bench", "--scenes", "test-office", "--seqs", "fb", "--lights", "ll", "ell", "--frontends", "raw-ir",
            "ir-classical", "--seeds", "1", "--max-frames", "6", "--resize", "0.5", "--threads", "1", "--no-ablations",
            "--no-oracle", "--sequences", "sequences", *extra]


@pytest.mark.slow
def test_ray_executor_gives_the_serial_results_locally_and_on_a_cluster(tmp_path, monkeypatch):
    ray = pytest.importorskip("ray")
    import subprocess
    import sys

    monkeypatch.chdir(tmp_path)  # relative folders: the Ray workers must resolve them as the driver does
    assert slam.cli.main(ray_bench_argv("--out", "serial")) == 0
    assert slam.cli.main(ray_bench_argv("--out", "local", "--executor", "ray", "--jobs", "2")) == 0  # its own instance
    # a cluster of one node, started here as `ray start --head` would; its workers import this checkout's toolkit
    root = str(Path(slam.cli.__file__).parents[1])
    monkeypatch.setenv("PYTHONPATH", root)
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    ray.init(num_cpus=2, include_dashboard=False)
    try:
        address = ray.get_runtime_context().gcs_address
        driver = subprocess.run([sys.executable, "-m", "slam.cli", *ray_bench_argv("--out", "cluster", "--executor",
                                 "ray", "--address", address)], capture_output=True, text=True, timeout=600)
        assert driver.returncode == 0, driver.stderr[-2000:]
    finally:
        ray.shutdown()
    serial = json.loads(Path("serial", "results.json").read_text())
    for out in ("local", "cluster"):
        results = json.loads(Path(out, "results.json").read_text())
        assert results["bench"]["runs_run"] == 4 and results["bench"]["sequences_reused"] == 2
        assert deterministic(results) == deterministic(serial), out  # runs in the plan's order, cells, targets
        assert [r["report"]["bag"] for r in results["runs"]] == [
            f"sequences/test-office_fb_{light}_seed0/seq.bag" for light in ("ll", "ll", "ell", "ell")]
        for r in serial["runs"]:
            for name in ("trajectory.tum", "keyframes.tum"):
                rel = Path(r["run_dir"]) / name
                assert Path(out, rel).read_bytes() == Path("serial", rel).read_bytes(), (out, rel)


def test_missing_ray_and_a_bad_address_are_one_line_errors(tmp_path, capsys, monkeypatch):
    import socket
    import sys

    def error(*argv) -> str:
        assert slam.cli.main(["bench", "--out", str(tmp_path / "b"), *argv]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1, err
        return err[0]
    assert "--address joins a Ray cluster: use it with --executor ray" in error("--address", "127.0.0.1:1")
    with monkeypatch.context() as mp:
        mp.setitem(sys.modules, "ray", None)  # as if not installed
        assert "pip install 'clear-ir-slam[cluster]'" in error("--executor", "ray")
    if importlib.util.find_spec("ray") is None:
        return
    assert "--address localhost: expected HOST:PORT" in error("--executor", "ray", "--address", "localhost")
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    assert f"--address 127.0.0.1:{port}: no Ray head answers there" in error("--executor", "ray", "--address",
                                                                           f"127.0.0.1:{port}")
    assert "--jobs sizes the local Ray instance" in error("--executor", "ray", "--address", "127.0.0.1:1",
                                                          "--jobs", "2")


class FakePool(CellPool):
    """Cells finish in reverse order; Ctrl-C after the first one, when one more returns what it finished."""

    label = "fake"

    def start(self):
        self.submitted = []

    def submit(self, settings, cell):
        self.submitted.append(cell)
        return len(self.submitted) - 1

    def wait(self, pending):
        if len(pending) < len(self.submitted):
            raise KeyboardInterrupt
        return [max(pending)]

    def result(self, handle):
        cell = self.submitted[handle]
        records = [record(0, report(), frontend=p.frontend, seq=p.sequence.seq, light=p.sequence.light)
                   for p in cell]
        return records, {**new_counts(), "runs_run": len(records), "interrupted": handle == 0}

    def interrupt(self, pending):
        return [min(pending)]

    def stop(self):
        self.stopped = True


def test_cell_pools_keep_plan_order_and_what_finished_before_ctrl_c(tmp_path):
    s = bench.settings_from(parse("--out", tmp_path, "--seqs", "fb", "sq1", "sq2", "--lights", "ell", "--scenes",
                                  "test-office", "--seeds", "1", "--frontends", "raw-ir", "--no-ablations"))
    assert [len(c) for c in cells(s)] == [2, 2, 2]  # raw-ir and the oracle on each sequence
    pool, counts = FakePool(), new_counts()
    records = pool.run(s, counts)
    assert [r.seq for r in records] == ["fb", "fb", "sq2", "sq2"]  # sq2 finished, fb stopped early, sq1 dropped
    assert counts["interrupted"] and counts["runs_run"] == 4 and pool.stopped
