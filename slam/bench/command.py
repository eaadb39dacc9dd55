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
--jobs N runs N sequences at a time in worker processes (each with --threads torch threads); --executor ray runs each
sequence's runs as a Ray task, on this machine or a cluster (--address); a run's result does not depend on which
process or node ran it (executors.py).

--protocol paper: the paper's Table 2 on its recordings' paths (`slam sim --seq paper-fb|paper-sq1|paper-sq2`, 30 Hz;
docs/simulator-paper-sequences.md) in test-lab, every frontend monocular and every IR one in RGB-D too, three seeds;
a frontend that runs twice on a sequence denoises it once (slam.bench.preprocessed). --sweep robustness: the quick
sequences under other frame rates, depth noise and a faster SQ2 (slam.bench.sweep). Both resume like the bench, so
they run in parts: `--seqs fb --lights ell` now, the whole selection later reuses it.

--quick: test-office only, one seed, frontends raw-ir, ir-classical, clear-ir and rgb, images at half size,
sequences at 5 fps (--decimate 6), the ablations at ELL only. The full bench (defaults) is all three test scenes,
every frontend, three seeds, each frontend at its own scale, 10 fps; hours on a 2-core machine, so run it where there
are cores to spare, with --jobs.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path

from datasets.atomic import atomic_write_text
from datasets.errors import InputError
from datasets.sim.lighting import PRESETS
from datasets.sim.scenes import TEST_SCENES
from datasets.sim.trajectories import SEQUENCES
from datasets.trajectory import read_tum
from slam.bench.plan import Settings, ablation_frontends, frontend_choice
from slam.bench.executors import EXECUTORS, RAY_EXTRA, check_flags, make_executor, new_counts
from slam.bench.runs import build_denoisers
from slam.bench.sweep import CONDITIONS, sweep_markdown
from slam.bench.table import RunRecord, csv_text, make_cells, markdown, paper_markdown, results_json
from slam.frontends import FRONTENDS, frontend_scales
from slam.pipeline import ORACLE_FRONTEND
from slam.run_options import FEATURES, RunOptions, check_options

# resize None: every frontend at its own default image scale (slam.frontends.FrontendChoice.scale)
QUICK = {"scenes": ["test-office"], "seeds": 1, "frontends": ["raw-ir", "ir-classical", "clear-ir", "rgb"],
         "resize": None, "decimate": 6, "ablation_lights": ["ell"]}
FULL = {"scenes": list(TEST_SCENES), "seeds": 3, "frontends": list(FRONTENDS), "resize": None, "decimate": 3,
        "ablation_lights": None}  # None: every selected light
# the paper's sequences fit test-lab's and test-warehouse's floors at both light levels (test-office: not the ELL laps)
PAPER = FULL | {"scenes": ["test-lab"], "decimate": 1, "ablation_lights": []}
SWEEP = FULL | {"scenes": ["test-office"], "seeds": 1, "frontends": ["raw-ir", "clear-ir"], "ablation_lights": []}


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, type=Path, help="bench folder: tables, plots, runs (and sequences)")
    p.add_argument("--quick", action="store_true",
                   help="a few minutes: test-office, 1 seed, raw-ir/ir-classical/clear-ir/rgb, "
                        "--decimate 6, ablations at ELL only (flags given explicitly still win)")
    p.add_argument("--protocol", choices=["table2", "paper"], default="table2",
                   help="paper: Table 2 on the paper's FB/SQ1/SQ2 paths at 30 Hz, in test-lab, monocular and RGB-D")
    p.add_argument("--sweep", choices=["robustness"], default=None,
                   help="robustness: the quick sequences under the --conditions, RGB-D and monocular, ATE as %% of "
                        "path")
    p.add_argument("--conditions", nargs="+", choices=list(CONDITIONS), default=None, metavar="NAME",
                   help=f"--sweep robustness: which ({', '.join(CONDITIONS)}; default all)")
    p.add_argument("--scenes", nargs="+", choices=TEST_SCENES, default=None, help="default: all reserved test scenes")
    p.add_argument("--seqs", nargs="+", choices=SEQUENCES, default=list(SEQUENCES), help="sequences")
    p.add_argument("--lights", nargs="+", choices=list(PRESETS), default=["ll", "ell"], help="room lighting")
    p.add_argument("--frontends", nargs="+", choices=list(FRONTENDS), default=None, metavar="NAME",
                   help=f"frontends of the rows: {', '.join(FRONTENDS)} (default: all)")
    p.add_argument("--seeds", type=int, default=None, metavar="N", help="runs per cell: sim seeds 0..N-1 (default 3)")
    p.add_argument("--features", default="orb", choices=FEATURES, help="keypoint extractor")
    p.add_argument("--mode", default=None, choices=["mono", "rgbd", "both"],
                   help="SLAM mode of the frontend rows; both: monocular and, for IR frontends, RGB-D too "
                        "(default: mono; both with --protocol paper or --sweep)")
    p.add_argument("--resize", type=float, default=None, metavar="S", help=f"image scale for SLAM (default: each frontend's own, {frontend_scales()})")
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads (per job)")
    p.add_argument("--jobs", type=int, default=1, metavar="N",
                   help="worker processes, one sequence each at a time (the full bench on a many-core machine: "
                        "--jobs 8 --threads 2 on 16 cores)")
    p.add_argument("--executor", default="local", choices=EXECUTORS,
                   help="local: this machine (in this process, or --jobs worker processes); ray: each sequence's runs "
                        "a Ray task, on a local Ray instance of --jobs × --threads CPUs or the cluster at --address "
                        f"(needs {RAY_EXTRA})")
    p.add_argument("--address", default=None, metavar="HOST:PORT",
                   help="with --executor ray: join the Ray cluster whose head is there (`ray start --head`); every "
                        "node must see the bench folder at the same path")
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
    if args.protocol == "paper" and (args.sweep or args.quick):
        raise InputError("--protocol paper runs its own sequences: leave out --quick and --sweep")
    if args.sweep and args.quick:
        raise InputError("--sweep robustness renders its own conditions: leave out --quick")
    if args.conditions and not args.sweep:
        raise InputError("--conditions needs --sweep robustness")
    protocol = args.sweep or args.protocol
    preset = {"paper": PAPER, "robustness": SWEEP}.get(protocol, QUICK if args.quick else FULL)
    mode = args.mode or ("mono" if protocol == "table2" else "both")
    ablation_lights = args.lights if preset["ablation_lights"] is None else preset["ablation_lights"]

    def pick(name: str):
        value = getattr(args, name)
        return preset[name] if value is None else value

    settings = Settings(
        out=args.out, sequences=args.sequences or args.out / "sequences", scenes=pick("scenes"), seqs=args.seqs,
        lights=args.lights, frontends=list(dict.fromkeys(pick("frontends"))), seeds=pick("seeds"),
        decimate=pick("decimate"), max_frames=args.max_frames, ablation_frontend=args.ablation_frontend,
        ablation_lights=[] if args.no_ablations else [l for l in ablation_lights if l in args.lights],
        oracle=not args.no_oracle,
        run=RunOptions(features=args.features, mode="mono" if mode == "both" else mode, resize=pick("resize"),
                       threads=args.threads),
        quick=args.quick, weights=parse_weights(args.weights), protocol=protocol, with_rgbd=mode == "both",
        conditions=list(dict.fromkeys(args.conditions or CONDITIONS)) if protocol == "robustness" else [])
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
    check_flags(args.executor, args.jobs, args.address)
    check_options(replace(settings.run, frontend="raw-ir"))
    if settings.out.exists() and not settings.out.is_dir():
        raise InputError(f"--out {settings.out} exists and is not a folder")
    return settings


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
    rate = ("sequences at each condition's rate" if settings.conditions
            else f"sequences at {30.0 / settings.decimate:g} fps (`slam sim --decimate {settings.decimate}`)")
    rate += f", at most {settings.max_frames} frames" if settings.max_frames else ""
    r = settings.run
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
            f"Settings: features `{r.features}`, mode `{r.mode}`" + (" and RGB-D" if settings.with_rgbd else "")
            + f", images {images}, {rate}, seeds 0..{settings.seeds - 1} (`slam sim --seed`: "
            f"dot pattern, frame noise and vibration), torch threads {r.threads}."
            + "".join(f" {f} weights sha256 {sha[:12]}"
                      + (f" ({settings.weights[frontend_choice(f).denoiser]}, not the shipped file)."
                         if frontend_choice(f).denoiser in settings.weights else ".") for f, sha in weights.items())]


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
    counts = new_counts()
    executor = make_executor(args.executor, args.jobs, settings.run.threads, args.address, preprocessing, skipped)
    records = executor.run(settings, counts)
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
    header = _header(settings, argv, wall, counts, load, weights)
    if settings.protocol == "robustness":
        text = sweep_markdown(cells, header, settings.seqs, settings.lights)
    elif settings.protocol == "paper":
        text = paper_markdown(cells, header, settings.seqs, settings.lights, plots)
    else:
        text = markdown(cells, header, settings.seqs, settings.lights, ablation_frontends(settings), plots,
                        settings.with_rgbd)
    atomic_write_text(settings.out / "table.md", text)
    atomic_write_text(settings.out / "table.csv", csv_text(cells))
    atomic_write_text(settings.out / "results.json", results_json(bench, records, cells, ablation_frontends(settings)))
    print(f"bench: {counts['runs_run']} runs run, {counts['runs_reused']} reused, "
          f"{sum(r.status == 'skipped' for r in records)} skipped in {wall / 60:.1f} min; "
          f"tables in {settings.out}/ (table.md, table.csv, results.json), plots in {settings.out / 'plots'}/")
    return 130 if counts["interrupted"] else 0
