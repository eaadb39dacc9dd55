"""The tables of `slam bench`: per-run records pooled over seeds into cells, written as Markdown, CSV and JSON.

A cell is one (scene, sequence, light, frontend, variant) over its seeds. Failures stay visible: DNI when no seed
initialised, "k/N DNI" when some did not, a † when the runs tracked under half of their frames, and frontends that
could not run (no weights) as "skipped" with the reason, never as a number.
"""
from __future__ import annotations

import csv
import io
import json
from dataclasses import asdict, dataclass, field

import numpy as np

from denoise.colour_models import COLOUR_MODELS
from slam.run_report import STILL_RMSE_SHARE, STILL_SHARE, Accuracy

LOST_SHARE = 0.5  # a run that tracked fewer than this share of its frames counts as lost (a failure)


@dataclass
class RunRecord:
    """One planned run: what it was, whether it ran, and its report.json (None when skipped)."""

    scene: str
    seq: str
    light: str
    seed: int
    frontend: str
    variant: str  # "main" (as configured), "no-loop" (the same without loop closure), "rgbd" (the same in RGB-D)
    # or "rgbd-no-loop" (RGB-D without loop closure)
    mode: str  # "mono" or "rgbd"
    status: str  # "done" or "skipped"
    reason: str = ""  # why it was skipped
    run_dir: str = ""  # relative to the bench folder
    report: dict | None = None
    condition: str = ""  # the robustness sweep's condition (slam.bench.sweep.CONDITIONS), "" outside a sweep

    @property
    def key(self) -> tuple[str, str, str, str, str, str, str]:
        return self.scene, self.seq, self.light, self.frontend, self.variant, self.mode, self.condition


@dataclass
class Cell:
    scene: str
    seq: str
    light: str
    frontend: str
    variant: str
    mode: str
    condition: str  # as RunRecord.condition
    status: str  # "ok", "dni" (no seed initialised), "no-ate" (initialised, too few poses to score), "skipped"
    reason: str
    seeds: list[int] = field(default_factory=list)
    runs: int = 0
    frames: int = 0  # over all seeds
    dni_runs: int = 0
    lost_runs: int = 0  # initialised runs that tracked under LOST_SHARE of the frames
    ate_rmse_mean: float | None = None  # metres, over the seeds that initialised and could be scored
    ate_rmse_std: float | None = None  # sample std over those seeds (None with one)
    ate_percent_of_path: float | None = None  # mean of RMSE / ground-truth path length, percent
    tracked_share: float | None = None  # mean over all seeds, DNI counting as 0
    preprocess_ms_mean: float | None = None  # pooled over every frame of every seed
    preprocess_ms_std: float | None = None
    track_ms_mean: float | None = None  # the tracker's own work per tracked frame (TRACKER_STAGES), pooled
    frame_ms_mean: float | None = None  # all SLAM work per frame: tracking plus keyframe mapping and loop closure
    loops_accepted: int = 0
    loops_rejected: int = 0
    still_runs: int = 0  # runs whose estimate held still (slam.run_report.Accuracy.held_still)

    @property
    def failed(self) -> bool:
        """DNI, lost for most of the run, or held still (in every seed that ran)."""
        return self.status == "dni" or (self.runs > 0 and self.dni_runs + self.lost_runs + self.still_runs
                                        >= self.runs)

    def text(self) -> str:
        """The Markdown table entry."""
        if self.status == "skipped":
            return f"skipped ({self.reason.split(':')[0]})"  # reasons read "no weights: ...", "n/a: ..."
        if self.status == "dni":
            return "DNI"
        share = f"{self.tracked_share:.0%}" + ("†" if self.tracked_share < LOST_SHARE else "")
        dni = f", {self.dni_runs}/{self.runs} DNI" if self.dni_runs else ""
        if self.status == "no-ate":
            return f"no ATE ({share} tracked{dni})"
        spread = f" ± {self.ate_rmse_std:.3f}" if self.ate_rmse_std is not None else ""
        still = f", {self.still_runs}/{self.runs} held still‡" if self.still_runs else ""
        return f"{self.ate_rmse_mean:.3f}{spread} ({share}{dni}{still})"


def with_percent(cell: Cell) -> str:
    """The entry with the share of the path in front, as the paper gives both (metres alone where unscored)."""
    if cell.status != "ok":
        return cell.text()
    return f"{cell.ate_percent_of_path:.1f} % · {cell.text().replace(' (', ' m (', 1)}"


def _pool(n: np.ndarray, mean: np.ndarray, std: np.ndarray) -> tuple[float, float | None]:
    """Mean and std of samples pooled from groups of n samples with the given means and stds (std NaN: unknown)."""
    total = float((n * mean).sum() / n.sum())
    var = float((n * (std**2 + mean**2)).sum() / n.sum() - total**2)
    return total, (float(np.sqrt(max(var, 0.0))) if np.isfinite(var) else None)


def _pooled(records: list[RunRecord], stage: str) -> tuple[float | None, float | None]:
    """A stage's per-frame latency over several runs, from each run's mean, std and frame count."""
    stats = [(r.report["frames"], r.report["latency_ms"][stage]) for r in records if stage in r.report["latency_ms"]]
    if not stats:
        return None, None
    return _pool(np.array([n for n, _ in stats], float), np.array([st["mean"] for _, st in stats]),
                 np.array([st.get("std", np.nan) for _, st in stats]))


def make_cell(records: list[RunRecord]) -> Cell:
    """Pool the seeds of one (scene, seq, light, frontend, variant)."""
    first = records[0]
    cell = Cell(*first.key, status="skipped", reason=first.reason, seeds=sorted(r.seed for r in records))
    done = [r for r in records if r.status == "done"]
    if not done:
        return cell
    reports = [r.report for r in done]
    cell.runs = len(done)
    cell.frames = sum(rep["frames"] for rep in reports)
    cell.dni_runs = sum(rep["dni"] for rep in reports)
    cell.lost_runs = sum(not rep["dni"] and rep["tracked_share"] < LOST_SHARE for rep in reports)
    cell.tracked_share = float(np.mean([rep["tracked_share"] for rep in reports]))
    cell.loops_accepted = sum(rep["loops_accepted"] for rep in reports)
    cell.loops_rejected = sum(rep["loops_rejected"] for rep in reports)
    cell.preprocess_ms_mean, cell.preprocess_ms_std = _pooled(done, "preprocess")
    initialised = [r for r in done if not r.report["dni"]]
    cell.track_ms_mean, _ = _pooled(initialised, "tracker")
    cell.frame_ms_mean, _ = _pooled(initialised, "track_total")
    scored = [rep["accuracy"] for rep in reports if not rep["dni"] and rep["accuracy"] is not None]
    if cell.dni_runs == cell.runs:
        cell.status, cell.reason = "dni", "did not initialise"
    elif not scored:
        cell.status, cell.reason = "no-ate", "initialised but fewer than 3 poses matched the ground truth"
    else:
        rmse = np.array([a["ate_rmse"] for a in scored])
        cell.status, cell.reason = "ok", ""
        cell.ate_rmse_mean = float(rmse.mean())
        cell.ate_rmse_std = float(rmse.std(ddof=1)) if len(rmse) > 1 else None
        cell.ate_percent_of_path = float(np.mean([100 * a["ate_rmse"] / a["path_length"] for a in scored]))
        cell.still_runs = sum(Accuracy(**a).held_still for a in scored)
    return cell


def make_cells(records: list[RunRecord]) -> list[Cell]:
    groups: dict[tuple, list[RunRecord]] = {}
    for r in records:
        groups.setdefault(r.key, []).append(r)
    return [make_cell(g) for g in groups.values()]


@dataclass
class Target:
    """One of issue 5's targets, checked on this bench's cells."""

    claim: str
    verdict: str  # "met", "not met" or "not measured"
    detail: str


def _verdict(checks: list[bool]) -> str:
    return "not measured" if not checks else ("met" if all(checks) else "not met")


def _loop_target(label: str, pairs: list[tuple[Cell, Cell]]) -> Target:
    """SQ2 with loop closure against --no-loop; a pair without an accepted loop differs only by chance (RANSAC
    draws), and one where either side failed (lost, or held still) has no trajectory to correct: shown, not
    scored."""
    def why_not(on: Cell, off: Cell) -> str:
        if not on.loops_accepted:
            return " (not scored)"
        return " (not scored: a side failed)" if on.failed or off.failed else ""

    scored = [on.ate_rmse_mean < off.ate_rmse_mean for on, off in pairs if not why_not(on, off)]
    return Target(f"loop closure lowers SQ2's RMSE against --no-loop ({label})", _verdict(scored),
                  "; ".join(f"{on.scene} {on.light.upper()}: {on.ate_rmse_mean:.3f} vs {off.ate_rmse_mean:.3f} m, "
                            f"{on.loops_accepted} loops accepted{why_not(on, off)}" for on, off in pairs)
                  or "no scored pair")


def targets(cells: list[Cell], ablation_frontends: list[str]) -> list[Target]:
    """The issue's targets; the loop-closure one once per ablation frontend (the oracle's says whether the SLAM
    itself gains from loop closure, the clear-ir one whether it does on denoised IR)."""
    ran = [c for c in cells if c.status != "skipped"]
    main = [c for c in ran if c.variant == "main"]

    def at(pred) -> list[Cell]:
        return [c for c in main if pred(c)]

    def where(cs: list[Cell]) -> str:
        return ", ".join(f"{c.scene} {c.seq.upper()} {c.light.upper()}" for c in cs) or "none"

    raw = at(lambda c: c.frontend == "raw-ir" and c.light == "ell")
    rgb = at(lambda c: c.frontend in ("rgb", "clahe", "retinex", *COLOUR_MODELS) and c.light == "ell")
    clear = at(lambda c: c.frontend == "clear-ir")
    rgb_tracks = ", ".join(f"{c.frontend} {c.scene} {c.seq.upper()}" for c in rgb if not c.failed) or "none"
    out = [
        Target("raw IR fails (DNI or lost) on every ELL sequence", _verdict([c.failed for c in raw]),
               f"tracks on: {where([c for c in raw if not c.failed])}" if raw else "no raw-ir ELL run"),
        Target("RGB frontends fail at ELL", _verdict([c.failed for c in rgb]),
               f"tracks on: {rgb_tracks}" if rgb else "no RGB-frontend ELL run"),
        Target("CLEAR-IR initialises and tracks on every sequence", _verdict([not c.failed for c in clear]),
               f"fails on: {where([c for c in clear if c.failed])}" if clear else "no clear-ir run"),
    ]
    loop_variant = {"no-loop": "main", "rgbd-no-loop": "rgbd"}  # each --no-loop run and its run with loops
    for frontend in ablation_frontends:
        for mode in dict.fromkeys(c.mode for c in ran if c.variant in loop_variant and c.frontend == frontend):
            pairs = []
            for c in ran:
                if c.variant in loop_variant and c.frontend == frontend and c.seq == "sq2" and c.mode == mode:
                    on = next((m for m in ran if m.variant == loop_variant[c.variant] and
                               (m.scene, m.seq, m.light, m.frontend, m.mode)
                               == (c.scene, c.seq, c.light, c.frontend, c.mode)), None)
                    if on is not None and on.status == "ok" and c.status == "ok":
                        pairs.append((on, c))
            out.append(_loop_target(f"{frontend}, {mode}", pairs))
        if not any(c.variant in loop_variant and c.frontend == frontend for c in ran):
            out.append(_loop_target(frontend, []))
    rgbd = [c for c in ran if c.frontend == "clear-ir" and c.seq == "sq1" and c.light == "ell" and c.mode == "rgbd"]
    out.append(Target("RGB-D RMSE <= 1% of path length on SQ1 ELL with CLEAR-IR",
                      _verdict([c.status == "ok" and c.ate_percent_of_path <= 1.0 for c in rgbd]),
                      "; ".join(f"{c.scene}: {c.text()}"
                                + (f", {c.ate_percent_of_path:.1f}% of path" if c.status == "ok" else "") for c in rgbd)
                      or "no RGB-D run"))
    tracker = [c.track_ms_mean for c in ran if c.track_ms_mean is not None]
    frame = [c.frame_ms_mean for c in ran if c.frame_ms_mean is not None]
    out.append(Target("the tracker's own work (without the networks) <= 30 ms per frame",
                      _verdict([max(tracker) <= 30.0] if tracker else []),
                      f"mean per cell {min(tracker):.1f}–{max(tracker):.1f} ms; with the local mapping and loop "
                      f"closure that run in the same thread on keyframes {min(frame):.1f}–{max(frame):.1f} ms"
                      if tracker else "no initialised run"))
    return out


def _column(seq: str, light: str) -> str:
    return f"{seq.upper()} {light.upper()}"


def markdown(cells: list[Cell], header: list[str], seqs: list[str], lights: list[str],
             ablation_frontends: list[str], plots: list[str], with_rgbd: bool = False) -> str:
    """table.md: the header lines, one Table-2 layout per scene (with_rgbd: each IR frontend's RGB-D row too), the
    ablations, the targets and the plots."""
    lines = ["# slam bench: Table 2 on simulator sequences", "", *header, "",
             "Entries: ATE RMSE in metres (Sim(3)-aligned for monocular, SE(3) for RGB-D), mean ± sample std over "
             "the seeds that initialised; in brackets the share of frames tracked (mean over seeds, DNI as 0), "
             f"† when under {LOST_SHARE:.0%} (lost for most of the run); ‡ held still: the estimate covers under "
             f"{STILL_SHARE:.0%} of the true path (it followed features fixed to the camera), or its RMSE is over "
             f"{STILL_RMSE_SHARE:.0%} of that of an estimate standing at the path's centre (a monocular map that "
             "collapsed); DNI: no seed initialised; k/N DNI: k of N "
             "seeds did not (RMSE over the rest). Preprocess: per-frame inference latency of the frontend's "
             "preprocessing, mean ± std over every frame.", ""]
    columns = [(s, l) for s in seqs for l in lights]
    scenes = list(dict.fromkeys(c.scene for c in cells))
    for scene in scenes:
        # the rows as configured, then with --mode both each IR frontend's RGB-D row
        variants = ("main", "rgbd") if with_rgbd else ("main",)
        main = {(c.seq, c.light, (c.frontend, c.variant)): c for c in cells
                if c.scene == scene and c.variant in variants}
        frontends = list(dict.fromkeys(f for *_, f in sorted(main, key=lambda k: k[2][1] == "rgbd")))
        lines += [f"## {scene}", "",
                  "| frontend | " + " | ".join(_column(s, l) for s, l in columns) + " | preprocess ms |",
                  "| --- |" + " --- |" * (len(columns) + 1)]
        notes = []
        for f in frontends:
            row = [main[(s, l, f)].text() if (s, l, f) in main else "" for s, l in columns]
            pooled = [c for c in main.values() if (c.frontend, c.variant) == f and c.preprocess_ms_mean is not None]
            latency = ""
            if pooled:
                mean, std = _pool(np.array([c.frames for c in pooled], float),
                                  np.array([c.preprocess_ms_mean for c in pooled]),
                                  np.array([np.nan if c.preprocess_ms_std is None else c.preprocess_ms_std
                                            for c in pooled]))
                latency = f"{mean:.1f}" + (f" ± {std:.1f}" if std is not None else "")
            name = f[0] + (" RGB-D" if f[1] == "rgbd" else "")
            lines.append(f"| {name} | " + " | ".join(row) + f" | {latency} |")
            skipped = {c.reason for c in main.values() if (c.frontend, c.variant) == f and c.status == "skipped"}
            notes += [f"- {name} skipped: {reason}" for reason in sorted(skipped)]
        lines += ["", *notes, ""] if notes else [""]
    ablations = [c for c in cells if c.frontend in ablation_frontends and c.variant != "main"]
    if ablations:
        lines += [f"## Loop closure and RGB-D ({', '.join(ablation_frontends)})", "",
                  "| scene | sequence | frontend | variant | ATE RMSE (m) | % of path | loops accepted / rejected |",
                  "| --- | --- | --- | --- | --- | --- | --- |"]
        by_key = {(c.scene, c.seq, c.light, c.frontend, c.variant): c for c in cells if c.frontend in ablation_frontends}
        shown = set()
        for a in ablations:
            base = by_key.get((a.scene, a.seq, a.light, a.frontend, "rgbd" if a.variant == "rgbd-no-loop" else "main"))
            for c in (base, a):
                if c is None or (c.scene, c.seq, c.light, c.frontend, c.variant) in shown:
                    continue
                shown.add((c.scene, c.seq, c.light, c.frontend, c.variant))
                label = c.mode + (", --no-loop" if c.variant.endswith("no-loop") else "")
                seeds = f"{len(c.seeds)} seed" + ("s" if len(c.seeds) > 1 else "")
                pct = f"{c.ate_percent_of_path:.1f}%" if c.ate_percent_of_path is not None else ""
                lines.append(f"| {c.scene} | {_column(c.seq, c.light)} | {c.frontend} | {label} ({seeds}) | "
                             f"{c.text()} | {pct} | {c.loops_accepted} / {c.loops_rejected} |")
        lines.append("")
    lines += ["## Targets (issue 5)", ""]
    lines += [f"- **{t.verdict}**: {t.claim} ({t.detail})" for t in targets(cells, ablation_frontends)]
    if plots:
        lines += ["", "## Trajectories (top view, x-z of the first ground-truth camera)", ""]
        lines += [f"![{p}]({p})" for p in plots]
    return "\n".join(lines) + "\n"


RGBD_TARGET_PERCENT = 1.0  # issue 28: RGB-D with CLEAR-IR at ELL within 1 % of the path


def dark_targets(cells: list[Cell], label) -> list[str]:
    """Issue 28's targets, one Markdown line each: CLEAR-IR RGB-D within RGBD_TARGET_PERCENT of the path on every
    ELL cell, raw IR failing on every ELL cell; `label(cell)` names a cell that misses."""
    rgbd = [c for c in cells if c.frontend == "clear-ir" and c.mode == "rgbd" and c.light == "ell"]
    over = [c for c in rgbd if c.status != "ok" or c.failed or c.ate_percent_of_path > RGBD_TARGET_PERCENT]
    raw = [c for c in cells if c.frontend == "raw-ir" and c.light == "ell"]
    return [f"- **{_verdict([c not in over for c in rgbd])}**: RGB-D with CLEAR-IR at ELL within "
            f"{RGBD_TARGET_PERCENT:g} % of the path (over it: {', '.join(map(label, over)) or 'none'})",
            f"- **{_verdict([c.failed for c in raw])}**: raw IR fails (DNI, lost or held still) at ELL (tracks on: "
            f"{', '.join(label(c) + ' ' + c.mode for c in raw if not c.failed) or 'none'})"]


def paper_markdown(cells: list[Cell], header: list[str], seqs: list[str], lights: list[str], plots: list[str]) -> str:
    """table.md of `--protocol paper`: the paper's Table 2 layout (a row per method, FB/SQ1/SQ2 × LL/ELL), one
    block per scene, RGB-D rows below the monocular ones, % of path and metres side by side."""
    lines = ["# slam bench --protocol paper: Table 2 on the paper's sequences", "", *header, "",
             "Entries: ATE RMSE as % of the true path · in metres, mean ± sample std over the seeds (Sim(3)-aligned "
             "monocular, SE(3) RGB-D), with the share of frames tracked; † tracked under half, ‡ held still, DNI: "
             "no seed initialised (as in `slam bench`'s table).", ""]
    columns = [(s, l) for s in seqs for l in lights]
    for scene in dict.fromkeys(c.scene for c in cells):
        here = {(c.seq, c.light, c.frontend, c.mode): c for c in cells if c.scene == scene}
        rows = list(dict.fromkeys((c.frontend, c.mode) for c in cells if c.scene == scene))
        rows.sort(key=lambda r: r[1] == "rgbd")
        lines += [f"## {scene}", "", "| method | " + " | ".join(_column(s, l) for s, l in columns) + " |",
                  "| --- |" + " --- |" * len(columns)]
        for frontend, mode in rows:
            entries = [here.get((f"paper-{s}", l, frontend, mode)) for s, l in columns]
            lines.append(f"| {frontend}{' RGB-D' if mode == 'rgbd' else ''} | "
                         + " | ".join(with_percent(c) if c else "" for c in entries) + " |")
        lines.append("")
    lines += ["## Targets (issue 28)", "", *dark_targets(cells, lambda c: c.seq.removeprefix("paper-").upper())]
    if plots:
        lines += ["", "## Trajectories (top view)", "", *[f"![{p}]({p})" for p in plots]]
    return "\n".join(lines) + "\n"


CSV_FIELDS = [f for f in Cell.__dataclass_fields__ if f != "seeds"] + ["seeds", "entry"]


def csv_text(cells: list[Cell]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=CSV_FIELDS, lineterminator="\n")
    writer.writeheader()
    for c in cells:
        row = asdict(c)
        row["seeds"] = " ".join(map(str, c.seeds))
        row["entry"] = c.text()
        writer.writerow({k: ("" if v is None else v) for k, v in row.items()})
    return buffer.getvalue()


def results_json(bench: dict, records: list[RunRecord], cells: list[Cell], ablation_frontends: list[str]) -> str:
    return json.dumps({"bench": bench, "cells": [asdict(c) | {"entry": c.text()} for c in cells],
                       "targets": [asdict(t) for t in targets(cells, ablation_frontends)],
                       "runs": [asdict(r) for r in records]}, indent=2) + "\n"
