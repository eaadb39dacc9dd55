"""rerun recording of a SLAM run: images with keypoints and matches, camera, trajectories, map, loops, latencies.

With ground truth, the end of the run adds it in the estimate's frame, carried by the same alignment as the ATE
(SE(3) for RGB-D, Sim(3) for monocular), and the position error over time: drawn in its own frame, the truth and
an accurate estimate lie apart, which reads as a failure.

Everything is logged on the `frame` sequence timeline (and `time`, seconds since the first logged frame) so the
viewer scrubs frame by frame.
The recording streams to a temporary file that becomes FILE.rrd on close, so a crash never leaves a torn file while
an interrupted run (closed in a `finally`) keeps what it logged.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from datasets.camera import Camera
from datasets.trajectory import Trajectory

APPLICATION_ID = "clear_ir_slam"  # rerun application ids may not contain dots
ESTIMATE, OPTIMISED, GROUND_TRUTH = (230, 80, 60), (60, 120, 230), (80, 200, 80)
MAP, LOOPS, KEYPOINTS, MATCHES = (180, 180, 180), (200, 60, 220), (255, 200, 0), (0, 200, 255)
LEGEND = """**map and trajectory**

- red `world/estimate`: each frame's pose as it was tracked
- blue `world/optimised`: the trajectory after the back end (end of the run)
- green `world/ground_truth`: the truth in the estimate's frame, by the alignment the ATE uses (end of the run)
- grey `world/map`: map points; purple `world/loops`: accepted loop closures

**images**: yellow keypoints, cyan matches to the frame before. **position error**: each pose's distance from the
aligned truth, metres.
"""


def blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(name="map and trajectory", origin="world"),
                rrb.TextDocumentView(name="legend", origin="legend"),
                row_shares=[4, 1],
            ),
            rrb.Vertical(
                rrb.Spatial2DView(name="raw IR", origin="images/raw"),
                rrb.Spatial2DView(name="preprocessed + keypoints", origin="images/preprocessed"),
                rrb.TimeSeriesView(name="position error (m)", origin="error"),
                rrb.TimeSeriesView(name="latency (ms)", origin="latency"),
                rrb.TimeSeriesView(name="tracking", origin="tracking"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


class RunLogger:
    """Logs one run into an .rrd file; use as a context manager."""

    def __init__(self, path: str | Path, camera: Camera, name: str = "run"):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = self.path.with_name(f".{self.path.name}.tmp.rrd")
        self.camera = camera
        self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=name)
        self.rec.save(str(self._tmp))
        self.rec.send_blueprint(blueprint())
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self.rec.log("legend", rr.TextDocument(LEGEND, media_type=rr.MediaType.MARKDOWN), static=True)
        self._positions: list[np.ndarray] = []
        self._frames: list[tuple[float, int]] = []  # (t, index) of every logged frame
        self._t0: float | None = None

    def _time(self, index: int, t: float) -> None:
        if self._t0 is None:
            self._t0 = float(t)
        self.rec.set_time("frame", sequence=index)
        self.rec.set_time("time", duration=float(t) - self._t0)

    def log_ground_truth(self, positions: np.ndarray) -> None:
        """The true positions, already in the estimate's frame (slam.evaluation.Alignment.to_estimate_frame)."""
        self.rec.log("world/ground_truth", rr.LineStrips3D([positions], colors=[GROUND_TRUTH]), static=True)

    def log_errors(self, t: np.ndarray, errors_m: np.ndarray) -> None:
        """Each aligned pose's distance from the truth, on the frame it was tracked at."""
        if not self._frames:
            return
        frame_t = np.array([ft for ft, _ in self._frames])
        for ti, e in zip(t, errors_m):
            self._time(self._frames[int(np.argmin(np.abs(frame_t - ti)))][1], float(ti))
            self.rec.log("error/position", rr.Scalars(float(e)))

    def log_frame(
        self,
        index: int,
        t: float,
        raw: np.ndarray,
        preprocessed: np.ndarray,
        keypoints: np.ndarray,
        T_world_cam: np.ndarray | None,
        state: str,
        latencies_ms: dict[str, float],
        matches: tuple[np.ndarray, np.ndarray] | None = None,
        n_inliers: int = 0,
    ) -> None:
        """One frame; `matches` is (previous-frame pixels M×2, current pixels M×2) drawn as flow lines."""
        self._time(index, t)
        self._frames.append((float(t), index))
        rec = self.rec
        rec.log("images/raw", rr.Image(raw))
        rec.log("images/preprocessed", rr.Image(preprocessed))
        rec.log("images/preprocessed/keypoints", rr.Points2D(keypoints, radii=1.5, colors=[KEYPOINTS]))
        if matches is not None and len(matches[0]):
            strips = np.stack([matches[0], matches[1]], axis=1)
            rec.log("images/preprocessed/matches", rr.LineStrips2D(strips, colors=[MATCHES], radii=0.5))
        else:
            rec.log("images/preprocessed/matches", rr.Clear(recursive=False))
        for stage, ms in latencies_ms.items():
            rec.log(f"latency/{stage}", rr.Scalars(ms))
        rec.log("tracking/inliers", rr.Scalars(n_inliers))
        rec.log("tracking/state", rr.TextLog(state))
        if T_world_cam is not None:
            c = self.camera
            rec.log("world/camera", rr.Transform3D(translation=T_world_cam[:3, 3], mat3x3=T_world_cam[:3, :3]))
            rec.log("world/camera", rr.Pinhole(focal_length=[c.fx, c.fy], principal_point=[c.cx, c.cy],
                                               width=c.width, height=c.height, camera_xyz=rr.ViewCoordinates.RDF,
                                               image_plane_distance=0.3))
            rec.log("world/camera/image", rr.Image(preprocessed))
            self._positions.append(T_world_cam[:3, 3].copy())
            rec.log("world/estimate", rr.LineStrips3D([np.array(self._positions)], colors=[ESTIMATE]))

    def log_map(self, index: int, t: float, points: np.ndarray) -> None:
        self._time(index, t)
        self.rec.log("world/map", rr.Points3D(points, radii=0.01, colors=[MAP]))

    def log_loop(self, index: int, t: float, edges: list[tuple[np.ndarray, np.ndarray]]) -> None:
        """Accepted loop-closure edges between keyframe positions."""
        self._time(index, t)
        self.rec.log("world/loops", rr.LineStrips3D([np.stack(e) for e in edges], colors=[LOOPS]))

    def log_final_trajectory(self, traj: Trajectory) -> None:
        """The optimised trajectory after the back end, static so it shows at every time."""
        self.rec.log("world/optimised", rr.LineStrips3D([traj.positions], colors=[OPTIMISED]), static=True)

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()
        os.replace(self._tmp, self.path)

    def __enter__(self) -> "RunLogger":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
