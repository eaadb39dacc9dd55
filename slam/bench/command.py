"""`slam bench --out DIR`: the paper's Table 2 on simulator sequences of the reserved test scenes.

Every selected sequence (FB, SQ1, SQ2) × light (LL, ELL) × seed is rendered once with `slam sim` into
DIR/sequences/ (or --sequences) and reused while its recorded `slam sim` options match; every frontend then runs on
it through slam.pipeline.run_recording, the same code as `slam run`, into DIR/runs/SEQUENCE/RUN/. Seed k renders the
sequence with `slam sim --seed k`, which draws the device's dot pattern, the frame noise and the chassis vibration;
the path, scene and lighting stay. Besides the frontend rows, the ablation frontend (clear-ir) runs SQ2 again with
--no-loop, SQ1 again in RGB-D, and SQ2 in RGB-D with and without loop closure (the metric odometry the loops correct
on denoised IR, where the monocular map is lost in corners). A frontend whose weights are missing is listed as skipped
with the reason.
The clean-oracle row (off with --no-oracle) tracks the simulator's clean target of every IR frame, ablations
included: the SLAM's own ceiling, so a failing row tells a denoiser that falls short from a tracker that does.

Outputs: DIR/table.md, table.csv (one row per cell: scene, sequence, light, frontend, variant over the seeds),
results.json (the bench settings, cells, issue-5 targets and every run with its report), plots/*.png (top views).
Resumable: a run whose report.json is complete and whose options, weights and code match is not run again.
--jobs N runs N sequences at a time in worker processes (each with --threads torch threads); a run's result does not
depend on which process ran it.

--quick: test-office only, one seed, frontends raw-ir, ir-classical, clear-ir and rgb, images at half size,
sequences at 5 fps (--decimate 6), the ablations at ELL only. The full bench (defaults) is all three test scenes,
every frontend, three seeds, each frontend at its own scale, 10 fps; hours on a 2-core machine, so run it where there
are cores to spare, with --jobs.
"""
from __future__ import annotations

import argparse
import contextlib
import functools
import hashlib
import io
import json
import os
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from tqdm import tqdm

from datasets.atomic import atomic_write_text
from datasets.errors import InputError
from datasets.sim.lighting import PRESETS
from datasets.sim.scenes import TEST_SCENES
from datasets.sim.trajectories import SEQUENCES
from datasets.trajectory import read_tum
from slam.bench.table import RunRecord, csv_text, make_cells, markdown, results_json
from slam.frontends import FRONTENDS, frontend_scales
from slam.pipeline import ORACLE_FRONTEND
from slam.run_options import FEATURES, RunOptions, check_options, image_scale

SIM_RECORD = "bench-sim.json"  # beside a rendered sequence: the `slam sim` options it was rendered with
RUN_RECORD = "bench-run.json"  # beside a run's report: the options it ran with

# resize None: every frontend at its own default image scale (slam.frontends.FrontendChoice.scale)
QUICK = {"scenes": ["test-office"], "seeds": 1, "frontends": ["raw-ir", "ir-classical", "clear-ir", "rgb"],
         "resize": None, "decimate": 6, "ablation_lights": ["ell"]}
FULL = {"scenes": list(TEST_SCENES), "seeds": 3, "frontends": list(FRONTENDS), "resize": None, "decimate": 3,
        "ablation_lights": None}  # None: every selected light


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, type=Path, help="bench folder: tables, plots, runs (and sequences)")
    p.add_argument("--quick", action="store_true",
                   help="a few minutes: test-office, 1 seed, raw-ir/ir-classical/clear-ir/rgb, "
                        "--decimate 6, ablations at ELL only (flags given explicitly still win)")
    p.add_argument("--scenes", nargs="+", choices=TEST_SCENES, default=None, help="default: all reserved test scenes")
    p.add_argument("--seqs", nargs="+", choices=SEQUENCES, default=list(SEQUENCES), help="sequences")
    p.add_argument("--lights", nargs="+", choices=list(PRESETS), default=["ll", "ell"], help="room lighting")
    p.add_argument("--frontends", nargs="+", choices=list(FRONTENDS), default=None, metavar="NAME",
                   help=f"frontends of the rows: {', '.join(FRONTENDS)} (default: all)")
    p.add_argument("--seeds", type=int, default=None, metavar="N", help="runs per cell: sim seeds 0..N-1 (default 3)")
    p.add_argument("--features", default="orb", choices=FEATURES, help="keypoint extractor")
    p.add_argument("--mode", default="mono", choices=["mono", "rgbd"], help="SLAM mode of the frontend rows")
    p.add_argument("--resize", type=float, default=None, metavar="S", help=f"image scale for SLAM (default: each frontend's own, {frontend_scales()})")
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads (per job)")
    p.add_argument("--jobs", type=int, default=1, metavar="N",
                   help="worker processes, one sequence each at a time (the full bench on a many-core machine: "
                        "--jobs 8 --threads 2 on 16 cores)")
    p.add_argument("--decimate", type=int, default=None, metavar="K",
                   help="render every K-th frame (default 3: 10 fps)")
    p.add_argument("--max-frames", type=int, default=None, metavar="N", help="render at most N frames per sequence")
    p.add_argument("--ablation-frontend", default="clear-ir", choices=list(FRONTENDS), metavar="NAME",
                   help="frontend of the loop-closure (SQ2 --no-loop, mono and RGB-D) and RGB-D (SQ1, SQ2) rows")
    p.add_argument("--no-ablations", action="store_true", help="only the frontend rows")
    p.add_argument("--no-oracle", action="store_true",
                   help=f"leave out the {ORACLE_FRONTEND} row (SLAM on the simulator's clean target: the ceiling)")
    p.add_argument("--sequences", type=Path, default=None, help="rendered-sequence cache (default OUT/sequences)")
    p.add_argument("--weights", nargs="+", default=[], metavar="MODEL=FILE",
                   help="a learned denoiser's weights instead of the shipped file, e.g. clear-ir=runs/ft/clear-ir.pt "
                        "(candidate weights scored before they are shipped)")


@dataclass(frozen=True)
class Settings:
    out: Path
    sequences: Path
    scenes: list[str]
    seqs: list[str]
    lights: list[str]
    frontends: list[str]
    seeds: int
    decimate: int
    max_frames: int | None
    ablation_frontend: str
    ablation_lights: list[str]  # empty: no ablation rows
    oracle: bool  # add the ORACLE_FRONTEND row (and its ablations)
    run: RunOptions  # the options of the frontend rows (frontend filled per run)
    quick: bool
    weights: dict[str, str] = field(default_factory=dict)  # learned denoiser → weights file (default: shipped)


def parse_weights(items: list[str]) -> dict[str, str]:
    """--weights MODEL=FILE ... → {model: file}, each model learned and each file present."""
    from denoise.weights import MODELS
    from slam.cli import name_file_pairs

    out = {}
    for item, model, file in name_file_pairs(items, "--weights", list(MODELS), "clear-ir=runs/ft/clear-ir.pt"):
        if not Path(file).is_file():
            raise InputError(f"--weights {item}: {file} not found")
        out[model] = file
    return out


def settings_from(args: argparse.Namespace) -> Settings:
    preset = QUICK if args.quick else FULL

    def pick(name: str):
        value = getattr(args, name)
        return preset[name] if value is None else value

    settings = Settings(
        out=args.out, sequences=args.sequences or args.out / "sequences", scenes=pick("scenes"), seqs=args.seqs,
        lights=args.lights, frontends=list(dict.fromkeys(pick("frontends"))), seeds=pick("seeds"),
        decimate=pick("decimate"), max_frames=args.max_frames, ablation_frontend=args.ablation_frontend,
        ablation_lights=[] if args.no_ablations else [l for l in (preset["ablation_lights"] or args.lights)
                                                       if l in args.lights],
        oracle=not args.no_oracle, run=RunOptions(features=args.features, mode=args.mode, resize=pick("resize"), threads=args.threads),
        quick=args.quick, weights=parse_weights(args.weights))
    if settings.seeds < 1:
        raise InputError(f"--seeds must be >= 1, got {settings.seeds}")
    if settings.decimate < 1:
        raise InputError(f"--decimate must be >= 1, got {settings.decimate}")
    if settings.max_frames is not None and settings.max_frames < 3:
        raise InputError(f"--max-frames must be >= 3 (ATE needs 3 poses), got {settings.max_frames}")
    if args.threads < 1:
        raise InputError(f"--threads must be >= 1, got {args.threads}")
    if args.jobs < 1:
        raise InputError(f"--jobs must be >= 1, got {args.jobs}")
    check_options(replace(settings.run, frontend="raw-ir"))
    if settings.out.exists() and not settings.out.is_dir():
        raise InputError(f"--out {settings.out} exists and is not a folder")
    return settings


@dataclass(frozen=True)
class Sequence:
    scene: str
    seq: str
    light: str
    seed: int

    @property
    def name(self) -> str:
        return f"{self.scene}_{self.seq}_{self.light}_seed{self.seed}"


def ablation_frontends(settings: Settings) -> list[str]:
    return [settings.ablation_frontend] + ([ORACLE_FRONTEND] if settings.oracle else [])


def frontend_choice(frontend: str):
    """The slam.frontends choice a bench row runs with (the oracle reads IR1, like raw-ir, then swaps the image)."""
    return FRONTENDS["raw-ir" if frontend == ORACLE_FRONTEND else frontend]


@dataclass(frozen=True)
class PlannedRun:
    sequence: Sequence
    frontend: str
    variant: str  # "main", "no-loop", "rgbd" or "rgbd-no-loop" (see slam.bench.table.RunRecord)

    @property
    def name(self) -> str:
        return self.frontend if self.variant == "main" else f"{self.frontend}_{self.variant}"

    def options(self, base: RunOptions) -> RunOptions:
        return replace(base, frontend=frontend_choice(self.frontend).name,
                       loop_closure=not self.variant.endswith("no-loop"),
                       mode="rgbd" if self.variant.startswith("rgbd") else base.mode)


def plan(settings: Settings) -> list[PlannedRun]:
    """Every run, grouped by sequence so each sequence is rendered just before its first run."""
    runs = []
    for scene in settings.scenes:
        for seq in settings.seqs:
            for light in settings.lights:
                for seed in range(settings.seeds):
                    s = Sequence(scene, seq, light, seed)
                    runs += [PlannedRun(s, f, "main") for f in settings.frontends]
                    if settings.oracle:
                        runs.append(PlannedRun(s, ORACLE_FRONTEND, "main"))
                    if light in settings.ablation_lights:
                        for f in ablation_frontends(settings):
                            if seq == "sq2":
                                runs.append(PlannedRun(s, f, "no-loop"))
                            if seq in ("sq1", "sq2") and settings.run.mode != "rgbd":
                                runs.append(PlannedRun(s, f, "rgbd"))
                                if seq == "sq2":
                                    runs.append(PlannedRun(s, f, "rgbd-no-loop"))
    return runs


def sim_argv(sequence: Sequence, settings: Settings, color: bool) -> list[str]:
    argv = ["--scene", sequence.scene, "--seq", sequence.seq, "--light", sequence.light, "--seed", str(sequence.seed),
            "--decimate", str(settings.decimate)]
    if settings.max_frames is not None:
        argv += ["--max-frames", str(settings.max_frames)]
    return argv + ([] if color else ["--no-color"])


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def rendered(folder: Path, argv: list[str]) -> bool:
    """Whether `folder` holds a complete render made with these `slam sim` options (one with colour serves a
    request without)."""
    record, meta = _read_json(folder / SIM_RECORD), _read_json(folder / "meta.json")
    if record is None or meta is None or meta.get("interrupted") or not (folder / "seq.bag").is_file():
        return False
    have = record.get("argv", [])
    strip = [a for a in argv if a != "--no-color"]
    return [a for a in have if a != "--no-color"] == strip and ("--no-color" in argv or "--no-color" not in have)


def keep_out_of_git(cache: Path) -> None:
    """A `*` .gitignore in the sequence cache (as `python -m venv` does): a bench folder inside a repository keeps
    its tables and reports under version control but never its hundreds of MB of rendered bags."""
    cache.mkdir(parents=True, exist_ok=True)
    ignore = cache / ".gitignore"
    if not ignore.exists():
        atomic_write_text(ignore, "# rendered by slam bench, remade on demand\n*\n")


def render(sequence: Sequence, settings: Settings, color: bool, log) -> Path | None:
    """The sequence's bag, rendered now unless a matching render is cached; None if rendering was interrupted."""
    from datasets.sim import command as sim

    folder = settings.sequences / sequence.name
    keep_out_of_git(settings.sequences)
    argv = sim_argv(sequence, settings, color)
    if rendered(folder, argv):
        return folder / "seq.bag"
    (folder / SIM_RECORD).unlink(missing_ok=True)
    parser = argparse.ArgumentParser(prog="slam sim")
    sim.configure(parser)
    with contextlib.redirect_stdout(io.StringIO()) as said:
        code = sim.run(parser.parse_args([*argv, "--out", str(folder)]))
    log(f"{sequence.name}: {said.getvalue().strip()}")
    if code != 0:
        return None
    atomic_write_text(folder / SIM_RECORD, json.dumps({"argv": argv}, indent=2) + "\n")
    return folder / "seq.bag"


def source_sha256(roots: list[Path]) -> str:
    """sha256 over the Python sources under `roots` (relative paths and contents, in sorted order)."""
    digest = hashlib.sha256()
    for root in roots:
        for path in sorted(root.rglob("*.py")):
            digest.update(f"{root.name}/{path.relative_to(root).as_posix()}\0".encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


@functools.cache
def code_sha256() -> str:
    """The toolkit code a run executes (datasets, denoise, frontend, slam), so a run made by other code is run
    again instead of being reused with stale figures."""
    import datasets
    import denoise
    import frontend

    return source_sha256([Path(m.__file__).parent for m in (datasets, denoise, frontend)] + [Path(__file__).parents[1]])


def run_record(options: RunOptions, bag: Path, weights_sha256: str | None) -> dict:
    """What a run's result depends on: its options, its recording, the denoiser weights (None: not learned) and the
    code."""
    return {"bag": str(bag), **{k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(options).items()},
            "image_scale": image_scale(options), "weights_sha256": weights_sha256, "code_sha256": code_sha256()}


def finished(run_dir: Path, record: dict) -> dict | None:
    """The report of a complete earlier run made alike (same `run_record`), or None."""
    report = _read_json(run_dir / "report.json")
    if report is None or report.get("interrupted", True) or _read_json(run_dir / RUN_RECORD) != record:
        return None
    return report


@dataclass
class Preprocessing:
    denoiser: object  # a denoise.base.Denoiser
    weights_sha256: str | None  # of the weights file (shipped or --weights), for learned methods


def build_denoisers(frontends: list[str], weights: dict[str, str] | None = None
                    ) -> tuple[dict[str, Preprocessing], dict[str, str]]:
    """Each frontend's preprocessing, built once (learned ones from `weights` where it names them, else the shipped
    file); frontends that cannot run map to the reason instead."""
    from denoise.registry import make_denoiser
    from denoise.weights import MODELS, default_weights_path

    built, skipped = {}, {}
    for f in dict.fromkeys(frontends):
        name = frontend_choice(f).denoiser
        path = Path((weights or {}).get(name) or default_weights_path(name)) if name in MODELS else None
        if path is not None and not path.is_file():
            skipped[f] = f"no weights: {path} not found (train with `slam train-denoiser --model {name}`)"
            continue
        try:
            denoiser = make_denoiser(name, path)
        except InputError as e:
            skipped[f] = f"unusable weights: {e}"
            continue
        built[f] = Preprocessing(denoiser, hashlib.sha256(path.read_bytes()).hexdigest() if path else None)
    return built, skipped


def _tracked_camera(bag: Path, frontend: str):
    from datasets.bag_reader import open_recording
    from slam.frontends import camera_for

    with open_recording(bag) as rec:
        return camera_for(frontend_choice(frontend), rec.rig, str(bag))[1]


def write_plots(settings: Settings, records: list[RunRecord]) -> list[str]:
    """One top view per rendered sequence (first seed): every frontend's estimate over the ground truth."""
    from slam.bench.plot import Track, align_to_ground_truth, write_top_view

    paths = []
    by_sequence: dict[str, list[RunRecord]] = {}
    for r in records:
        if r.variant == "main" and r.status == "done" and r.seed == 0:
            by_sequence.setdefault(Path(r.run_dir).parent.name, []).append(r)
    for name, runs in by_sequence.items():
        folder = settings.sequences / name
        gt = read_tum(folder / "groundtruth.tum")
        tracks = []
        for r in runs:
            rep = r.report
            aligned = None
            if not rep["dni"] and rep["accuracy"] is not None:
                est = read_tum(settings.out / r.run_dir / "trajectory.tum")
                aligned = align_to_ground_truth(gt, est, r.mode, _tracked_camera(Path(rep["bag"]), r.frontend))
            if rep["dni"]:
                label = "DNI"
            else:
                rmse = f"{rep['accuracy']['ate_rmse']:.3f} m" if rep["accuracy"] else "no ATE"
                label = f"{rmse} ({rep['tracked_share']:.0%} tracked)"
            tracks.append(Track(r.frontend, f"{r.frontend} {label}", aligned))
        r0 = runs[0]
        rel = f"plots/{name}.png"
        write_top_view(settings.out / rel, gt, tracks,
                       f"{r0.scene} {r0.seq.upper()} {r0.light.upper()} seed {r0.seed} ({r0.mode})")
        paths.append(rel)
    return paths


def _header(settings: Settings, argv: list[str], wall_s: float, counts: dict, load: tuple,
            weights: dict[str, str]) -> list[str]:
    fps = 30.0 / settings.decimate
    r = settings.run
    frames = f", at most {settings.max_frames} frames" if settings.max_frames else ""
    end_load = os.getloadavg()[2]
    images = f"x{r.resize:g}" if r.resize is not None else f"at each frontend's own scale ({frontend_scales()})"
    return [f"Command: `slam bench {' '.join(argv)}`",
            "",
            f"Wall time of this invocation: {wall_s / 60:.1f} min ({wall_s:.0f} s) on {os.cpu_count()} CPU cores "
            f"(load average {load[0]:.1f} at the start, {end_load:.1f} over the last 15 min at the end"
            + (": above the core count, the machine was shared" if max(load[0], end_load) > os.cpu_count() else "")
            + f"); {counts['runs_run']} runs run, "
            f"{counts['runs_reused']} reused, {counts['sequences_rendered']} sequences rendered, "
            f"{counts['sequences_reused']} reused"
            + ("; INTERRUPTED: the table holds the runs finished so far" if counts["interrupted"] else "") + ".",
            "",
            f"Settings: features `{r.features}`, mode `{r.mode}`, images {images}, sequences at {fps:g} fps "
            f"(`slam sim --decimate {settings.decimate}`{frames}), seeds 0..{settings.seeds - 1} (`slam sim --seed`: "
            f"dot pattern, frame noise and vibration), torch threads {r.threads}."
            + "".join(f" {f} weights sha256 {sha[:12]}"
                      + (f" ({settings.weights[frontend_choice(f).denoiser]}, not the shipped file)."
                         if frontend_choice(f).denoiser in settings.weights else ".") for f, sha in weights.items())]


def execute(settings: Settings, planned_runs: list[PlannedRun], preprocessing: dict[str, Preprocessing],
            skipped: dict[str, str], counts: dict, bar=None) -> list[RunRecord]:
    """Render and run `planned_runs` in order (reusing what is done); stops at Ctrl-C with counts["interrupted"]
    set. `bar`: a progress bar to advance (default: one of its own)."""
    from slam.pipeline import run_recording

    color = any(frontend_choice(f).stream == "color" for f in settings.frontends if f not in skipped)
    records: list[RunRecord] = []
    bags: dict[Sequence, Path] = {}
    own_bar = bar is None
    bar = tqdm(total=len(planned_runs), desc="bench", unit="run", disable=None, file=sys.stderr) if own_bar else bar

    def add(record: RunRecord) -> None:
        records.append(record)
        bar.update(1)
    try:
        for planned in planned_runs:
            s = planned.sequence
            options = planned.options(settings.run)
            run_dir = Path("runs") / s.name / planned.name
            record = RunRecord(s.scene, s.seq, s.light, s.seed, planned.frontend, planned.variant, options.mode,
                               status="skipped", run_dir=str(run_dir))
            bar.set_postfix_str(f"{s.name} {planned.name}")
            if planned.frontend in skipped:
                add(replace(record, reason=skipped[planned.frontend]))
                continue
            if options.mode == "rgbd" and frontend_choice(planned.frontend).stream != "ir":
                add(replace(record, reason="n/a: RGB-D uses the depth aligned to IR1, so IR frontends only"))
                continue
            if s not in bags:
                cached = rendered(settings.sequences / s.name, sim_argv(s, settings, color))
                bag = render(s, settings, color, bar.write)
                if bag is None:
                    counts["interrupted"] = True
                    break
                counts["sequences_reused" if cached else "sequences_rendered"] += 1
                bags[s] = bag
            pre = preprocessing[planned.frontend]
            oracle = planned.frontend == ORACLE_FRONTEND
            made = run_record(options, bags[s], pre.weights_sha256) | ({"oracle": True} if oracle else {})
            report = finished(settings.out / run_dir, made)
            if report is None:
                atomic_write_text(settings.out / run_dir / RUN_RECORD, json.dumps(made, indent=2) + "\n")
                result = run_recording(bags[s], settings.out / run_dir, options, denoiser=pre.denoiser,
                                       leave_progress=False, oracle_truth=bags[s].parent / "truth" if oracle else None)
                if result.interrupted:
                    counts["interrupted"] = True
                    break
                report = json.loads(result.to_json())
                counts["runs_run"] += 1
            else:
                counts["runs_reused"] += 1
            add(replace(record, status="done", report=report))
    except KeyboardInterrupt:
        counts["interrupted"] = True
    finally:
        if own_bar:
            bar.close()
    return records


def _execute_sequence(settings: Settings, planned_runs: list[PlannedRun]) -> tuple[list[RunRecord], dict]:
    """One worker process of --jobs: its own preprocessing models and torch threads, one sequence's runs."""
    import torch

    torch.set_num_threads(settings.run.threads)
    preprocessing, skipped = build_denoisers([p.frontend for p in planned_runs], settings.weights)
    counts = {"runs_run": 0, "runs_reused": 0, "sequences_rendered": 0, "sequences_reused": 0, "interrupted": False}
    quiet = tqdm(total=len(planned_runs), disable=True)  # the parent's bar counts the runs
    return execute(settings, planned_runs, preprocessing, skipped, counts, quiet), counts


def execute_parallel(settings: Settings, jobs: int, counts: dict) -> list[RunRecord]:
    """Every planned run, one sequence per worker process at a time (`jobs` of them), in the plan's order; Ctrl-C
    lets the workers keep what they finished."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    runs = plan(settings)
    by_sequence: dict[Sequence, list[PlannedRun]] = {}
    for planned in runs:
        by_sequence.setdefault(planned.sequence, []).append(planned)
    done: dict[Sequence, list[RunRecord]] = {}
    bar = tqdm(total=len(runs), desc=f"bench ({jobs} jobs)", unit="run", disable=None, file=sys.stderr)
    pool = ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn"))
    futures = {}
    try:
        futures = {pool.submit(_execute_sequence, settings, group): seq for seq, group in by_sequence.items()}
        for future in as_completed(futures):
            records, worker_counts = future.result()
            done[futures[future]] = records
            for key, value in worker_counts.items():
                counts[key] = (counts[key] or value) if key == "interrupted" else counts[key] + value
            bar.update(len(records))
    except KeyboardInterrupt:
        counts["interrupted"] = True
        pool.shutdown(wait=True, cancel_futures=True)
        for future, seq in futures.items():
            if future.done() and not future.cancelled() and future.exception() is None and seq not in done:
                done[seq] = future.result()[0]
    finally:
        pool.shutdown(wait=True)
        bar.close()
    return [r for seq in by_sequence if seq in done for r in done[seq]]


def run(args: argparse.Namespace) -> int:
    from slam.cli import option_words

    settings = settings_from(args)
    argv = option_words(args)
    started, load = time.perf_counter(), os.getloadavg()
    import torch

    torch.set_num_threads(settings.run.threads)
    settings.out.mkdir(parents=True, exist_ok=True)
    preprocessing, skipped = build_denoisers(settings.frontends + ([ORACLE_FRONTEND] if settings.oracle else [])
                                             + ([settings.ablation_frontend] if settings.ablation_lights else []),
                                             settings.weights)
    counts = {"runs_run": 0, "runs_reused": 0, "sequences_rendered": 0, "sequences_reused": 0, "interrupted": False}
    if args.jobs > 1:
        records = execute_parallel(settings, args.jobs, counts)
    else:
        records = execute(settings, plan(settings), preprocessing, skipped, counts)
    if not records:
        print("slam bench: interrupted before any run finished", file=sys.stderr)
        return 130
    cells = make_cells(records)
    plots = write_plots(settings, records)
    wall = time.perf_counter() - started
    weights = {f: p.weights_sha256 for f, p in preprocessing.items() if p.weights_sha256}
    bench = {"argv": argv, "wall_s": wall, "cpu_count": os.cpu_count(), "load_average_at_start": load[0],
             "load_average_15min_at_end": os.getloadavg()[2], **counts, "weights_sha256": weights,
             "settings": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(settings).items() if k != "run"}
             | {"run": asdict(settings.run)}}
    text = markdown(cells, _header(settings, argv, wall, counts, load, weights), settings.seqs, settings.lights,
                    ablation_frontends(settings), plots)
    atomic_write_text(settings.out / "table.md", text)
    atomic_write_text(settings.out / "table.csv", csv_text(cells))
    atomic_write_text(settings.out / "results.json", results_json(bench, records, cells, ablation_frontends(settings)))
    print(f"bench: {counts['runs_run']} runs run, {counts['runs_reused']} reused, "
          f"{sum(r.status == 'skipped' for r in records)} skipped in {wall / 60:.1f} min; "
          f"tables in {settings.out}/ (table.md, table.csv, results.json), plots in {settings.out / 'plots'}/")
    return 130 if counts["interrupted"] else 0
