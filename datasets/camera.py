"""Camera intrinsics and the RealSense rig (IR1, IR2, colour and their extrinsics)."""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np


@dataclass(frozen=True)
class Camera:
    """Pinhole camera with an optional distortion model (ROS camera_info naming: plumb_bob, equidistant, ...)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion_model: str = "none"
    distortion: tuple[float, ...] = ()

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def scaled(self, s: float) -> "Camera":
        """The same camera for an image resized by s (pixel-centre convention: (c + 0.5)·s − 0.5)."""
        return replace(
            self,
            width=int(round(self.width * s)),
            height=int(round(self.height * s)),
            fx=self.fx * s,
            fy=self.fy * s,
            cx=(self.cx + 0.5) * s - 0.5,
            cy=(self.cy + 0.5) * s - 0.5,
        )

    def project(self, p_cam: np.ndarray) -> np.ndarray:
        """N×3 points in the camera optical frame → N×2 pixels (no distortion)."""
        z = p_cam[:, 2:3]
        return np.hstack([self.fx * p_cam[:, 0:1] / z + self.cx, self.fy * p_cam[:, 1:2] / z + self.cy])

    def backproject(self, uv: np.ndarray, z: np.ndarray) -> np.ndarray:
        """N×2 pixels with depths N (metres) → N×3 points in the camera optical frame."""
        x = (uv[:, 0] - self.cx) / self.fx * z
        y = (uv[:, 1] - self.cy) / self.fy * z
        return np.stack([x, y, z], axis=1)


# D455 IR1 at 640×480 (a published Kalibr calibration, DESIGN.md).
D455_IR_640 = Camera(640, 480, 387.0, 387.0, 323.0, 237.0)


@dataclass
class Rig:
    """The cameras of one device; extrinsics are 4×4 `T_a_b` mapping points in frame b into frame a."""

    ir1: Camera
    color: Camera | None = None
    ir2: Camera | None = None
    T_ir1_color: np.ndarray = field(default_factory=lambda: np.eye(4))
    T_ir1_ir2: np.ndarray = field(default_factory=lambda: np.eye(4))
    depth_scale: float = 0.001
