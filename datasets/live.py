"""A connected RealSense D455 as a recording, through pyrealsense2: IR1 + depth (+ colour) at 640×480 and 30 Hz with
the emitter on.

The D455 computes depth in IR1's frame, so at IR1's resolution it is aligned to IR1 as the pipeline needs. Framesets
pass through a queue of one: when processing is slower than the camera, older framesets are dropped instead of
queued without bound, and `dropped` counts them from the frame numbers. Streaming starts when `frames()` is first
asked, so the seconds a run spends loading its models before the first frame drop nothing. A librealsense bag can stand in for the
camera (`playback`, played in real time like a camera), which is how the tests drive this path; `record_to` writes
what the camera saw to a bag.
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterator

import numpy as np

from datasets.bag_reader import StreamFormat
from datasets.bag_rig import rs2_extrinsics_matrix
from datasets.camera import Camera, Rig
from datasets.errors import InputError
from datasets.frame import Frame

WIDTH, HEIGHT, FPS = 640, 480, 30
LASER_POWER_RANGE = (0.0, 360.0)  # mW, the D455's emitter


def _pyrealsense():
    try:
        import pyrealsense2 as rs
    except ImportError as err:
        raise InputError(f"the live camera needs pyrealsense2 (`pip install pyrealsense2`; it needs libusb-1.0): "
                         f"{err}") from None
    return rs


def _camera(profile) -> Camera:
    i = profile.as_video_stream_profile().get_intrinsics()
    coeffs = tuple(float(c) for c in i.coeffs)
    model = "plumb_bob" if any(coeffs) else "none"
    return Camera(i.width, i.height, i.fx, i.fy, i.ppx, i.ppy, model, coeffs if any(coeffs) else ())


class LiveCamera:
    """`.rig`, `.streams`, `.frames()`, `.dropped` like a Recording's; no ground truth. Close it (or use `with`)."""

    ground_truth = None
    ir1_calibration = "camera"
    frame_count = None  # a camera has no end

    def __init__(self, laser_power: float = 150.0, color: bool = False, record_to: Path | None = None,
                 playback: Path | None = None, timeout_s: float = 5.0):
        rs = self._rs = _pyrealsense()
        if not LASER_POWER_RANGE[0] <= laser_power <= LASER_POWER_RANGE[1]:
            raise InputError(f"--laser-power {laser_power:g}: expected {LASER_POWER_RANGE[0]:g}-"
                             f"{LASER_POWER_RANGE[1]:g} mW")
        self.path = Path(playback) if playback is not None else Path("camera")
        self.timeout_ms = int(timeout_s * 1000)
        self.dropped = 0
        self._pipeline, config = rs.pipeline(), rs.config()
        if playback is not None:
            config.enable_device_from_file(str(playback), repeat_playback=False)
        elif len(rs.context().query_devices()) == 0:  # asked at once; starting a pipeline waits 15 s to say so
            raise InputError("no RealSense camera is connected (check the USB 3 cable, and `rs-enumerate-devices`)")
        else:
            config.enable_stream(rs.stream.infrared, 1, WIDTH, HEIGHT, rs.format.y8, FPS)
            config.enable_stream(rs.stream.depth, WIDTH, HEIGHT, rs.format.z16, FPS)
            if color:
                config.enable_stream(rs.stream.color, WIDTH, HEIGHT, rs.format.rgb8, FPS)
            if record_to is not None:
                config.enable_record_to_file(str(record_to))
        self._queue = rs.frame_queue(1)  # the newest frameset only: a slow consumer drops, never piles up
        self._config, self._started = config, False
        try:
            profile = config.resolve(rs.pipeline_wrapper(self._pipeline))
        except RuntimeError as err:
            raise InputError(f"cannot open the RealSense camera: {err}") from None
        device = profile.get_device()
        if playback is None:
            sensor = device.first_depth_sensor()
            sensor.set_option(rs.option.emitter_enabled, 1)
            sensor.set_option(rs.option.laser_power, float(laser_power))
        self.rig = self._rig(profile, device)
        self.streams = {role: StreamFormat(f"camera:{role}", cam.width, cam.height, enc) for role, cam, enc in (
            ("ir", self.rig.ir1, "mono8"), ("depth", self.rig.ir1, "16UC1"), ("color", self.rig.color, "rgb8"))
            if cam is not None and (role != "color" or color)}

    def _rig(self, profile, device) -> Rig:
        rs = self._rs
        ir1 = profile.get_stream(rs.stream.infrared, 1)
        rig = Rig(ir1=_camera(ir1))
        try:
            color = profile.get_stream(rs.stream.color)
        except RuntimeError:
            color = None
        if color is not None:
            rig.color = _camera(color)
            to_color = ir1.get_extrinsics_to(color)
            rig.T_ir1_color = np.linalg.inv(rs2_extrinsics_matrix(to_color.rotation, to_color.translation))
        rig.depth_scale = float(device.first_depth_sensor().get_depth_scale())
        return rig

    def frames(self, depth: bool = True, color: bool = True, ir2: bool = False) -> Iterator[Frame]:
        """Framesets as they come, the newest each time; ends when none arrives within the timeout."""
        rs, last, index = self._rs, None, 0
        mode = rs.frame_metadata_value.frame_emitter_mode
        if not self._started:
            try:
                self._pipeline.start(self._config, self._queue)
            except RuntimeError as err:
                raise InputError(f"cannot start the RealSense camera: {err}") from None
            self._started = True
        while True:
            ok, frame = self._queue.try_wait_for_frame(self.timeout_ms)
            if not ok:
                return
            frames = frame.as_frameset()
            ir = frames.get_infrared_frame(1)
            number = ir.get_frame_number()
            if last is not None and number > last + 1:
                self.dropped += number - last - 1
            last = number
            d = frames.get_depth_frame() if depth else None
            c = frames.get_color_frame() if color and "color" in self.streams else None
            depth_mm = None
            if d:
                depth_mm = np.asanyarray(d.get_data()).copy()
                if not np.isclose(self.rig.depth_scale, 0.001):
                    depth_mm = np.clip(np.rint(depth_mm * (self.rig.depth_scale * 1000)), 0, 65535).astype(np.uint16)
            yield Frame(t=ir.get_timestamp() / 1e3, ir=np.asanyarray(ir.get_data()).copy(), depth=depth_mm,
                        color=np.asanyarray(c.get_data()).copy() if c else None,
                        emitter_on=bool(ir.get_frame_metadata(mode)) if ir.supports_frame_metadata(mode) else None,
                        index=index)
            index += 1

    def close(self) -> None:
        if self._started:
            self._started = False
            self._pipeline.stop()

    def __enter__(self) -> "LiveCamera":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
