"""What `slam bench` runs: its settings, the sequences (scene × sequence × light × seed) and the planned runs on
them, frontend rows and ablations, in the order they run; rendering is sequences.py, running runs.py.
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
