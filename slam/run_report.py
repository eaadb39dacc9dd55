"""The report of one `slam run`: what happened (initialisation or DNI, tracking, loops, latency) and, with ground
truth, how accurate it was. Written as JSON (for tables and scripts) and Markdown (for people)."""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

from datasets.atomic import atomic_write_text


STILL_SHARE = 0.25  # of the true path: an aligned estimate that covers less held still
STILL_RMSE_SHARE = 0.3  # of a standing-still estimate's RMSE: an estimate that scores worse explains little motion
MIN_PATH_M = 0.01  # a true path shorter than this: the camera stood still


@dataclass
class Accuracy:
    """ATE after alignment ('sim3' for monocular, 'se3' for RGB-D) and RPE over consecutive frames, metres."""

    alignment: str
    ate_rmse: float
    ate_mean: float
    ate_std: float
    rpe_rmse: float
    scale: float
    n_poses: int
    path_length: float
    estimated_path_length: float  # of the aligned estimate: near zero when the tracker held still
    still_rmse: float = float("nan")  # ATE of an estimate standing at the centre of the true positions

    @property
    def held_still(self) -> bool:
        """The estimate explains little of the motion, however many frames it called tracked: it covers under a
        quarter of the true path (it followed features fixed to the camera: projector dots, or their residue), or
        its RMSE is over 0.3 of an estimate's that stood at the path's centre (a monocular map that collapsed, whose
        scale shrank along the run until the one Sim(3) alignment inflated its jitter into a path)."""
        return not self.stood_still and (self.estimated_path_length < STILL_SHARE * self.path_length
                                         or self.ate_rmse > STILL_RMSE_SHARE * self.still_rmse)

    @property
    def stood_still(self) -> bool:
        """The true camera did not move (a recording of a camera on a stand): there is no path to share the error
        with, nor one to have held still against."""
        return self.path_length < MIN_PATH_M


@dataclass
class LoopRecord:
    """One verified loop: the two keyframes' timestamps, its inliers, whether the pose graph kept it and, with ground
    truth, how far its relative pose is from the true one (translation only in RGB-D: monocular units are not metres)."""

    query_t: float
    match_t: float
    n_inliers: int
    accepted: bool
    external: bool = False
    rotation_error_deg: float | None = None
    translation_error_m: float | None = None


@dataclass
class RunReport:
    bag: str
    frontend: str
    features: str
    mode: str
    frames: int
    tracked: int
    keyframes: int
    map_points: int
    initialised_at_frame: int | None  # None: did not initialise (DNI)
    lost: int
    relocalisations: int
    loops_accepted: int
    loops_rejected: int
    loop_closure: str  # "on", or why it is off
    interrupted: bool
    keyframes_culled: int = 0  # taken out as redundant (`keyframes` counts those left)
    reinitialisations: int = 0  # mapping restarted after a loss that relocalisation could not mend
    init_failure: str = ""  # DNI: why the last initialisation attempt failed (too few keypoints, matches, parallax)
    image_scale: float = 1.0  # images resized by this before preprocessing (--resize or the frontend's default)
    mode_choice: str = ""  # why this mode: "--mode rgbd", or what `--mode auto` found in the recording
    depth_odometry: str = "off"  # "on", "off (--no-depth-odometry)" or "off (monocular)"
    depth_posed: int = 0  # tracked frames whose pose came from depth odometry
    frames_dropped: int | None = None  # live camera: framesets it delivered while the run was busy (None: a bag)
    latency_ms: dict[str, dict[str, float]] = field(default_factory=dict)  # stage -> mean / median / p95
    stages: str = "serial"  # "threaded": reading, preprocessing, extraction and mapping overlap (slam/stages.py)
    wall_s: float | None = None  # from the first frame read to the last one tracked (models already loaded)
    wall_fps: float | None = None  # frames tracked per second of wall_s
    accuracy: Accuracy | None = None
    loops: list[LoopRecord] = field(default_factory=list)

    @property
    def dni(self) -> bool:
        return self.initialised_at_frame is None

    @property
    def tracked_share(self) -> float:
        return self.tracked / self.frames if self.frames else 0.0

    @property
    def held_still(self) -> bool | None:
        """The estimate explains little of the motion (Accuracy.held_still); None without ground truth to tell."""
        return None if self.accuracy is None else self.accuracy.held_still

    def verdict(self) -> str:
        """The run in a few words: DNI, held still, tracked, or tracked with no ground truth to judge by."""
        if self.dni:
            return "DNI (did not initialise)"
        if self.held_still:
            return "held still: the estimate explains little of the true motion; its RMSE is not a result"
        return "tracked" if self.accuracy is not None else "tracked (no ground truth to judge it by)"

    def headline(self) -> str:
        """One line for the terminal."""
        cut = f" (interrupted after {self.frames} frames)" if self.interrupted else ""
        if self.frames_dropped:
            cut += f" ({self.frames_dropped} camera frames dropped while busy)"
        if self.dni:
            why = f"; last attempt: {self.init_failure}" if self.init_failure else ""
            return f"{self.frontend}, {self.mode}{cut}: DNI (did not initialise in {self.frames} frames{why})"
        text = (f"{self.frontend}, {self.mode}{cut}: initialised at frame {self.initialised_at_frame}, "
                f"tracked {self.tracked_share:.0%}")
        if self.accuracy is not None:
            a = self.accuracy
            if a.stood_still:
                text += f", ATE RMSE {a.ate_rmse:.3f} m ({a.alignment}; the true camera stood still)"
                return text
            text += f", ATE RMSE {a.ate_rmse:.3f} m ({a.alignment}, {a.ate_rmse / a.path_length:.1%} of path)"
            if a.estimated_path_length < STILL_SHARE * a.path_length:
                text += (f"; but the estimate moved {a.estimated_path_length:.2f} m of the true {a.path_length:.2f} m: "
                         "it held still on features fixed to the camera")
            elif a.held_still:
                text += (f"; but an estimate standing at the path's centre scores {a.still_rmse:.3f} m: this one "
                         "explains little of the motion (a collapsed map)")
        return text

    def to_json(self) -> str:
        d = {}
        for key, value in asdict(self).items():  # re-initialisations listed beside the other ways of losing track
            if key != "reinitialisations":
                d[key] = value
            if key == "relocalisations":
                d["reinitialisations"] = self.reinitialisations
        d["dni"], d["held_still"], d["tracked_share"] = self.dni, self.held_still, self.tracked_share
        d["verdict"] = self.verdict()
        return json.dumps(d, indent=2) + "\n"

    def _initialisation(self) -> str:
        if not self.dni:
            return f"frame {self.initialised_at_frame}"
        return f"DNI (last attempt: {self.init_failure})" if self.init_failure else "DNI"

    def to_markdown(self) -> str:
        lines = [f"# slam run: {Path(self.bag).name}", "",
                 f"frontend `{self.frontend}`, features `{self.features}`, mode `{self.mode}`, "
                 f"images x{self.image_scale:g}"
                 + (" (interrupted: partial run)" if self.interrupted else ""), "",
                 "| | |", "| --- | --- |",
                 f"| verdict | {self.verdict()} |",
                 f"| mode | {self.mode}" + (f" ({self.mode_choice})" if self.mode_choice else "") + " |",
                 f"| interrupted | {'yes: Ctrl-C stopped it; the figures cover the frames before' if self.interrupted else 'no'} |",
                 f"| frames | {self.frames} |",
                 *([] if self.frames_dropped is None else
                   [f"| frames dropped (the camera outran the run) | {self.frames_dropped} |"]),
                 f"| initialisation | {self._initialisation()} |",
                 f"| tracked | {self.tracked} ({self.tracked_share:.1%}) |",
                 f"| keyframes (culled) / map points | {self.keyframes} ({self.keyframes_culled}) / {self.map_points} |",
                 f"| lost / relocalised / re-initialised | {self.lost} / {self.relocalisations} / "
                 f"{self.reinitialisations} |",
                 f"| loop closure | {self.loop_closure}: {self.loops_accepted} accepted, {self.loops_rejected} rejected |",
                 *([] if self.wall_fps is None else
                   [f"| frames per second (wall) | {self.wall_fps:.2f} ({self.frames} in {self.wall_s:.1f} s, "
                    f"{self.stages} stages) |"])]
        if self.mode == "rgbd":
            lines.append(f"| depth odometry | {self.depth_odometry}: {self.depth_posed} of {self.tracked} tracked frames "
                         "posed by it |")
        if self.accuracy is not None and not self.dni:
            a = self.accuracy
            lines += [f"| ATE RMSE / mean / std ({a.alignment}) | {a.ate_rmse:.4f} / {a.ate_mean:.4f} / {a.ate_std:.4f} m |",
                      f"| RPE RMSE (frame to frame) | {a.rpe_rmse:.4f} m |",
                      f"| path length | {a.path_length:.2f} m ({a.n_poses} poses) |"]
        if self.loops:
            lines += ["", "| loop: query t | match t | inliers | kept | rotation error (deg) | translation error (m) |",
                      "| --- | --- | --- | --- | --- | --- |"]
            lines += [f"| {lc.query_t:.3f} | {lc.match_t:.3f} | {lc.n_inliers} | {'yes' if lc.accepted else 'no'} | "
                      f"{_optional(lc.rotation_error_deg, 2)} | {_optional(lc.translation_error_m, 3)} |"
                      for lc in self.loops]
        lines += ["", "| stage | mean ms | median ms | p95 ms |", "| --- | --- | --- | --- |"]
        lines += [f"| {k} | {v['mean']:.1f} | {v['median']:.1f} | {v['p95']:.1f} |" for k, v in self.latency_ms.items()]
        return "\n".join(lines) + "\n"

    def write(self, out_dir: Path) -> None:
        atomic_write_text(out_dir / "report.json", self.to_json())
        atomic_write_text(out_dir / "report.md", self.to_markdown())


def _optional(value: float | None, digits: int) -> str:
    return "" if value is None else f"{value:.{digits}f}"
