"""What `slam bench` runs: its settings, the sequences (scene × sequence × light × seed, and for a sweep the
condition they are rendered under) and the planned runs on them, frontend rows and ablations, in the order they run;
rendering is sequences.py, running runs.py, the sweep's conditions sweep.py.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from slam.frontends import FRONTENDS
from slam.pipeline import ORACLE_FRONTEND
from slam.run_options import RunOptions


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
    protocol: str = "table2"  # "table2" (the quick/full bench), "paper" (the paper's sequences) or "robustness"
    with_rgbd: bool = False  # each IR frontend also runs in RGB-D (variant "rgbd"): --mode both
    conditions: list[str] = field(default_factory=list)  # robustness: slam.bench.sweep.CONDITIONS names


@dataclass(frozen=True)
class Sequence:
    scene: str
    seq: str
    light: str
    seed: int
    decimate: int | None = None  # `slam sim --decimate`; None: the bench's
    depth_noise: float = 1.0  # `slam sim --depth-noise`
    speed: float | None = None  # `slam sim --speed`; None: the simulator's
    condition: str = ""  # the robustness sweep's condition it serves ("" outside a sweep)

    @property
    def name(self) -> str:
        """The cache folder: what it was rendered with (two conditions rendered alike share one)."""
        name = f"{self.scene}_{self.seq}_{self.light}_seed{self.seed}"
        if self.decimate is not None:
            name += f"_{30 / self.decimate:g}hz"
        if self.depth_noise != 1.0:
            name += f"_depthx{self.depth_noise:g}"
        return name + (f"_{self.speed:g}mps" if self.speed is not None else "")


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


def frontend_runs(s: Sequence, settings: Settings) -> list[PlannedRun]:
    """A sequence's frontend rows (and the oracle's): each as configured and, with --mode both, each IR one in RGB-D
    too."""
    frontends = settings.frontends + ([ORACLE_FRONTEND] if settings.oracle else [])
    runs = [PlannedRun(s, f, "main") for f in frontends]
    if settings.with_rgbd:
        runs += [PlannedRun(s, f, "rgbd") for f in frontends if frontend_choice(f).stream == "ir"]
    return runs


def paper_plan(settings: Settings) -> list[PlannedRun]:
    """The paper's protocol: its recordings' paths at 30 Hz (`--seq paper-*`), every frontend in each mode."""
    return [run for scene in settings.scenes for seq in settings.seqs for light in settings.lights
            for seed in range(settings.seeds)
            for run in frontend_runs(Sequence(scene, f"paper-{seq}", light, seed, decimate=1), settings)]


def plan(settings: Settings) -> list[PlannedRun]:
    """Every run, grouped by sequence so each sequence is rendered just before its first run."""
    if settings.protocol == "paper":
        return paper_plan(settings)
    if settings.protocol == "robustness":
        from slam.bench.sweep import sweep_plan

        return sweep_plan(settings)
    runs = []
    for scene in settings.scenes:
        for seq in settings.seqs:
            for light in settings.lights:
                for seed in range(settings.seeds):
                    s = Sequence(scene, seq, light, seed)
                    runs += frontend_runs(s, settings)
                    if light in settings.ablation_lights:
                        for f in ablation_frontends(settings):
                            if seq == "sq2":
                                runs.append(PlannedRun(s, f, "no-loop"))
                            if seq in ("sq1", "sq2") and settings.run.mode != "rgbd":
                                if PlannedRun(s, f, "rgbd") not in runs:  # --mode both has it already
                                    runs.append(PlannedRun(s, f, "rgbd"))
                                if seq == "sq2":
                                    runs.append(PlannedRun(s, f, "rgbd-no-loop"))
    return runs
