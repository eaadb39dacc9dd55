"""A librealsense-layout bag we write plays back in pyrealsense2 (librealsense's own reader) without a camera:
the real check that BagWriter produces what realsense-viewer produces.

CI needs: `apt-get install -y libusb-1.0-0` and `pip install pyrealsense2`.
"""
from __future__ import annotations

import numpy as np
import pytest

from datasets.bag_writer import BagWriter
from datasets.layouts import LIBREALSENSE

try:
    import pyrealsense2 as rs
except ImportError as err:  # the wheel needs Debian's libusb-1.0-0 at import time
    pytest.skip(f"pyrealsense2 cannot be imported ({err}); CI installs it with `apt-get install -y libusb-1.0-0` "
                f"and `pip install pyrealsense2`", allow_module_level=True)


def _play(pipeline, expected: int):
    """(frames, profile): every frameset of a started playback pipeline (rs_paced_pipeline), decoded by
    librealsense, as plain numpy/python values (after `expected` frames it waits only briefly for any surplus one),
    and what the active profile says of the streams."""
    profile = pipeline.get_active_profile()
    out = {"frames": [], "profile": {}}
    try:  # read frames at once: queries of the profile here cost enough under load to matter
        while True:
            ok, frames = pipeline.try_wait_for_frames(3000 if len(out["frames"]) < expected else 300)
            if not ok:
                break
            ir = frames.get_infrared_frame(1)
            depth = frames.get_depth_frame()
            mode = rs.frame_metadata_value.frame_emitter_mode
            out["frames"].append({
                "number": ir.get_frame_number(),
                "timestamp_ms": ir.get_timestamp(),
                "ir": np.asanyarray(ir.get_data()).copy(),
                "depth": np.asanyarray(depth.get_data()).copy() if depth else None,
                "emitter": ir.get_frame_metadata(mode) if ir.supports_frame_metadata(mode) else None,
            })
        depth_profile = profile.get_stream(rs.stream.depth)
        color_profile = profile.get_stream(rs.stream.color)
        ir_profile = profile.get_stream(rs.stream.infrared, 1).as_video_stream_profile()
        ext = depth_profile.get_extrinsics_to(color_profile)
        intr = ir_profile.get_intrinsics()
        out["profile"] = {
            "depth_to_color_R": np.array(ext.rotation).reshape(3, 3).T,  # rs2 rotation is column-major
            "depth_to_color_t": np.array(ext.translation),
            "ir_intrinsics": (intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy),
            "depth_scale": profile.get_device().first_depth_sensor().get_depth_scale(),
            "name": profile.get_device().get_info(rs.camera_info.name),
        }
    finally:
        pipeline.stop()
    return out["frames"], out["profile"]


@pytest.mark.parametrize("trailer", [True, False], ids=["librealsense>=2.49", "older"])
def test_pyrealsense2_plays_our_bag_back(tmp_path, bag_rig, bag_make_frames, rs_paced_pipeline, rs_complete_playback,
                                         trailer):
    frames = bag_make_frames(bag_rig, 6)
    path = tmp_path / "viewer.bag"
    with BagWriter(path, bag_rig, layout=LIBREALSENSE, depth_units_trailer=trailer) as w:
        for f in frames:
            w.write(f)
    got, profile = rs_complete_playback(lambda: _play(rs_paced_pipeline(path), len(frames)), len(frames))
    assert [g["number"] for g in got] == [f.index for f in frames]
    for want, have in zip(frames, got):
        assert np.array_equal(have["ir"], want.ir)
        assert np.array_equal(have["depth"], want.depth)
        assert have["emitter"] == int(want.emitter_on)
        assert have["timestamp_ms"] == pytest.approx(want.t * 1e3, abs=1e-3)
    T_color_ir1 = np.linalg.inv(bag_rig.T_ir1_color)
    assert np.allclose(profile["depth_to_color_R"], T_color_ir1[:3, :3], atol=1e-6)
    assert np.allclose(profile["depth_to_color_t"], T_color_ir1[:3, 3], atol=1e-6)
    cam = bag_rig.ir1
    assert profile["ir_intrinsics"] == pytest.approx((cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy),
                                                     abs=1e-4)
    assert profile["depth_scale"] == pytest.approx(0.001)
    assert profile["name"] == "Intel RealSense D455"


def test_streams_the_frames_lack_are_not_described(tmp_path, bag_rig, bag_make_frames, rs_paced_pipeline,
                                                   rs_complete_playback):
    """The rig has IR2 and colour but the frames carry only IR1 and depth: a described stream that never delivers
    would stall librealsense's pipeline, so the bag must describe only what it holds."""
    from dataclasses import replace

    frames = [replace(f, ir2=None, color=None) for f in bag_make_frames(bag_rig, 4)]
    path = tmp_path / "ir_depth.bag"
    with BagWriter(path, bag_rig, layout=LIBREALSENSE) as w:
        for f in frames:
            w.write(f)

    def play():
        pipeline = rs_paced_pipeline(path)
        profile = pipeline.get_active_profile()
        try:
            kinds = sorted((s.stream_type().name, s.stream_index()) for s in profile.get_streams())
            got = []
            while len(got) < len(frames):
                ok, fs = pipeline.try_wait_for_frames(3000)
                if not ok:
                    break
                got.append(np.asanyarray(fs.get_infrared_frame(1).get_data()).copy())
        finally:
            pipeline.stop()
        return got, kinds

    got, kinds = rs_complete_playback(play, len(frames))
    assert kinds == [("depth", 0), ("infrared", 1)]
    assert len(got) == len(frames) and all(np.array_equal(g, f.ir) for g, f in zip(got, frames))
