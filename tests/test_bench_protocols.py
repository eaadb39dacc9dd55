"""`slam bench --protocol paper` and `--sweep robustness`: what they plan and render, the preprocessed-frame cache,
and tables that give the share of the path beside the metres."""
import argparse
import json

import numpy as np
import pytest

from datasets.errors import InputError
from slam.bench import command as bench
from slam.bench.plan import plan
from slam.bench.preprocessed import CachedPreprocessing, cache_path
from slam.bench.sequences import sim_argv
from slam.bench.sweep import CONDITIONS, sweep_markdown
from slam.bench.table import RunRecord, make_cells, paper_markdown
from slam.pipeline import ORACLE_FRONTEND
from slam.run_report import Accuracy, RunReport


def parse(*argv) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    bench.configure(p)
    return p.parse_args(list(map(str, argv)))


def test_paper_protocol_plans_the_papers_sequences_at_30_hz_in_both_modes(tmp_path):
    s = bench.settings_from(parse("--out", tmp_path, "--protocol", "paper", "--frontends", "clear-ir", "rgb"))
    runs = plan(s)
    assert s.scenes == ["test-lab"] and s.seeds == 3 and not s.ablation_lights
    assert {r.sequence.seq for r in runs} == {"paper-fb", "paper-sq1", "paper-sq2"}
    assert {r.sequence.decimate for r in runs} == {1} and all(r.sequence.name.endswith("_30hz") for r in runs)
    one = [r for r in runs if r.sequence == runs[0].sequence]
    assert {(r.frontend, r.options(s.run).mode) for r in one} == {
        ("clear-ir", "mono"), ("rgb", "mono"), (ORACLE_FRONTEND, "mono"), ("clear-ir", "rgbd"),
        (ORACLE_FRONTEND, "rgbd")}
    assert len(runs) == 3 * 2 * 3 * 5
    argv = sim_argv(runs[0].sequence, s, color=False)
    assert argv[argv.index("--seq") + 1] == "paper-fb" and argv[argv.index("--decimate") + 1] == "1"
    rgbd_only = bench.settings_from(parse("--out", tmp_path, "--protocol", "paper", "--mode", "rgbd", "--no-oracle",
                                          "--frontends", "clear-ir", "--seeds", "1"))
    assert {r.options(rgbd_only.run).mode for r in plan(rgbd_only)} == {"rgbd"} and len(plan(rgbd_only)) == 6


def test_robustness_sweep_renders_each_condition_apart(tmp_path):
    s = bench.settings_from(parse("--out", tmp_path, "--sweep", "robustness", "--no-oracle"))
    runs = plan(s)
    assert s.conditions == list(CONDITIONS) and s.frontends == ["raw-ir", "clear-ir"]
    by_condition = {}
    for r in runs:
        by_condition.setdefault(r.sequence.condition, set()).add(r.sequence)
    assert {q.seq for q in by_condition["fast-sq2"]} == {"sq2"} and len(by_condition["30hz"]) == 3 * 2
    names = {q.name for qs in by_condition.values() for q in qs}
    assert len(names) == sum(map(len, by_condition.values()))  # no two conditions share a render folder
    fast = next(iter(by_condition["fast-sq2"]))
    argv = sim_argv(fast, s, color=False)
    assert argv[argv.index("--speed") + 1] == "0.9" and argv[argv.index("--decimate") + 1] == "3"
    noisy = next(iter(by_condition["depth-x2"]))
    assert sim_argv(noisy, s, color=False)[-3:] == ["--depth-noise", "2", "--no-color"]
    assert {(r.frontend, r.options(s.run).mode) for r in runs} == {(f, m) for f in ("raw-ir", "clear-ir")
                                                                   for m in ("mono", "rgbd")}
    part = bench.settings_from(parse("--out", tmp_path, "--sweep", "robustness", "--conditions", "30hz", "5hz",
                                     "--seqs", "fb", "--lights", "ell", "--mode", "rgbd", "--no-oracle"))
    assert [r.sequence.decimate for r in plan(part)] == [1, 1, 6, 6]


@pytest.mark.parametrize("argv, flag", [(["--conditions", "5hz"], "--conditions"),
                                        (["--protocol", "paper", "--quick"], "--protocol paper"),
                                        (["--sweep", "robustness", "--quick"], "--sweep")])
def test_protocol_flags_that_do_not_combine_are_refused(tmp_path, argv, flag):
    with pytest.raises(InputError, match=flag):
        bench.settings_from(parse("--out", tmp_path, *argv))


class Counting:
    name, uses_depth = "counting", False

    def __init__(self):
        self.calls = 0

    def reset(self):
        pass

    def denoise_view(self, image, depth_m=None, camera=None, t=None):
        self.calls += 1
        return (image // 2 + self.calls).astype(np.uint8)


def test_a_second_run_replays_the_first_runs_frames_and_latency(tmp_path):
    frames = [np.full((6, 8), 10 * i, np.uint8) for i in range(4)]
    path = cache_path(tmp_path, "clear-ir", 0.5, "ab" * 32, "cd" * 32)
    inner = Counting()
    first = CachedPreprocessing(inner, path)
    made = [first.denoise_view(f) for f in frames]
    assert not first.replaying and not path.exists()  # saved only once the run is complete
    first.save()
    second = CachedPreprocessing(inner, path)
    second.reset()
    assert second.replaying and all(np.array_equal(a, second.denoise_view(f)) for a, f in zip(made, frames))
    assert inner.calls == 4 and second.measured_ms() == pytest.approx(first.measured_ms())
    with pytest.raises(RuntimeError, match="delete the file"):
        second.denoise_view(frames[0])  # a fifth frame the cache never saw
    assert cache_path(tmp_path, "clear-ir", 1.0, "ab" * 32, "cd" * 32) != path


def report(rmse, path, mode, dni=False):
    acc = None if dni else Accuracy("se3", rmse, rmse, 0.01, 0.01, 1.0, 40, path, path)
    return json.loads(RunReport(bag="seq.bag", frontend="clear-ir", features="orb", mode=mode, frames=50,
                                tracked=0 if dni else 50, keyframes=5, map_points=0, lost=0,
                                initialised_at_frame=None if dni else 1, relocalisations=0, loops_accepted=0,
                                loops_rejected=0, loop_closure="on", interrupted=False, accuracy=acc,
                                latency_ms={}).to_json())


def test_tables_give_the_share_of_path_beside_the_metres_and_score_the_targets():
    def rec(frontend, seq, mode, rep, condition=""):
        return RunRecord("test-office", seq, "ell", 0, frontend, "rgbd" if mode == "rgbd" else "main", mode, "done",
                         report=rep, condition=condition)
    sweep = make_cells([rec("clear-ir", "fb", "rgbd", report(0.05, 10.0, "rgbd"), "10hz"),
                        rec("clear-ir", "fb", "rgbd", report(0.3, 10.0, "rgbd"), "30hz"),
                        rec("raw-ir", "fb", "mono", report(0, 0, "mono", dni=True), "30hz")])
    text = sweep_markdown(sweep, [], ["fb"], ["ell"])
    assert "| 10 Hz | 0.5 % · 0.050 m (100%) |" in text and "| 30 Hz | 3.0 % · 0.300 m (100%) |" in text
    assert "**not met**: RGB-D with CLEAR-IR at ELL within 1 % of the path (over it: FB 30 Hz)" in text
    assert "**met**: raw IR fails" in text and "| 30 Hz | DNI |" in text
    paper = make_cells([rec("clear-ir", "paper-sq1", "rgbd", report(0.1, 13.7, "rgbd")),
                        rec("clear-ir", "paper-sq1", "mono", report(0.2, 13.7, "mono"))])
    table = paper_markdown(paper, [], ["fb", "sq1"], ["ell"], [])
    assert "| clear-ir |  | 1.5 % · 0.200 m (100%) |" in table
    assert "| clear-ir RGB-D |  | 0.7 % · 0.100 m (100%) |" in table
    assert table.index("| clear-ir |") < table.index("| clear-ir RGB-D |")
    assert "**met**: RGB-D with CLEAR-IR" in table


@pytest.mark.slow
def test_tiny_sweep_runs_end_to_end_and_the_rgbd_run_replays_the_denoised_frames(tmp_path):
    import slam.cli

    out = tmp_path / "b"
    argv = ["bench", "--sweep", "robustness", "--conditions", "30hz", "15hz", "--seqs", "fb", "--lights", "ell",
            "--frontends", "ir-classical", "--max-frames", "5", "--resize", "0.5", "--threads", "1", "--no-oracle",
            "--out", str(out)]
    assert slam.cli.main(argv) == 0
    runs = out / "runs"
    assert sorted(p.name for p in runs.iterdir()) == ["test-office_fb_ell_seed0_15hz", "test-office_fb_ell_seed0_30hz"]
    mono, rgbd = (json.loads((runs / "test-office_fb_ell_seed0_30hz" / r / "report.json").read_text())
                  for r in ("ir-classical", "ir-classical_rgbd"))
    assert (mono["preprocess_replayed"], rgbd["preprocess_replayed"]) == (False, True)
    assert rgbd["latency_ms"]["preprocess"] == mono["latency_ms"]["preprocess"]  # measured once, reported twice
    assert json.loads((out / "sequences" / "test-office_fb_ell_seed0_15hz" / "meta.json").read_text())["fps"] == 15
    table = (out / "table.md").read_text()
    assert "## ir-classical, RGB-D" in table and "| 30 Hz |" in table and "| 15 Hz |" in table
