"""Bag I/O: what BagWriter writes, open_recording reads back exactly, in every layout and format; foreign bags
(realsense-ros tf trees, odd encodings, interleaved streams) decode and synchronise as the recordings mean them."""
from __future__ import annotations


import numpy as np
import pytest

import slam.cli
from datasets.bag_reader import open_recording
from datasets.bag_writer import BagWriter
from datasets.errors import InputError
from datasets.frame import Frame
from datasets.image_msgs import image_array, parse_image, serialize_image
from datasets.layouts import LIBREALSENSE, REALSENSE_ROS, detect_layout, resolve_layout
from datasets.trajectory import Trajectory

IMAGE = "sensor_msgs/msg/Image"
INFO = "sensor_msgs/msg/CameraInfo"


def _bag_path(tmp_path, fmt, name="rec"):
    return tmp_path / (f"{name}.bag" if fmt == "ros1" else name)


def _poses(n, seed=1):
    rng = np.random.default_rng(seed)
    poses = np.tile(np.eye(4), (n, 1, 1))
    for i in range(n):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        x, y, z, w = q
        poses[i, :3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
        poses[i, :3, 3] = rng.normal(size=3)
    return poses


def _write(path, rig, frames, poses=None, **kw):
    with BagWriter(path, rig, **kw) as w:
        for i, f in enumerate(frames):
            w.write(f)
            if poses is not None:
                w.write_ground_truth(f.t, poses[i])


@pytest.mark.parametrize("layout,fmt,trailer", [
    (REALSENSE_ROS, "ros1", False), (REALSENSE_ROS, "ros2", False),
    (LIBREALSENSE, "ros1", True), (LIBREALSENSE, "ros1", False), (LIBREALSENSE, "ros2", True),
])
def test_round_trip_reads_back_what_was_written(tmp_path, bag_rig, bag_make_frames, layout, fmt, trailer):
    frames = bag_make_frames(bag_rig, 7)
    poses = _poses(7)
    path = _bag_path(tmp_path, fmt)
    _write(path, bag_rig, frames, poses, layout=layout, fmt=fmt, depth_units_trailer=trailer)
    with open_recording(path) as rec:
        assert rec.layout.name == layout and rec.fmt == fmt
        rig = rec.rig
        assert rig.ir1 == bag_rig.ir1 and rig.ir2.fx == bag_rig.ir2.fx
        assert rig.color.distortion_model == "plumb_bob"
        assert np.allclose(rig.color.distortion, bag_rig.color.distortion)
        assert np.allclose(rig.T_ir1_color, bag_rig.T_ir1_color, atol=1e-9)
        assert np.allclose(rig.T_ir1_ir2, bag_rig.T_ir1_ir2, atol=1e-9)
        assert rig.depth_scale == 0.001
        got = list(rec.frames())
        gt = rec.ground_truth
    assert [f.index for f in got] == list(range(7))
    for want, have in zip(frames, got):
        assert abs(have.t - want.t) < 1e-9
        assert np.array_equal(have.ir, want.ir) and have.ir.dtype == np.uint8
        assert np.array_equal(have.depth, want.depth) and have.depth.dtype == np.uint16
        assert np.array_equal(have.color, want.color)
        assert np.array_equal(have.ir2, want.ir2)
        assert have.emitter_on == want.emitter_on
    assert isinstance(gt, Trajectory) and len(gt) == 7
    assert np.allclose(gt.t, [f.t for f in frames], atol=1e-9)
    assert np.allclose(gt.poses, poses, atol=1e-9)


def test_librealsense_trailer_is_what_strict_readers_reject_and_ours_reads(tmp_path, bag_rig, bag_make_frames):
    from rosbags.highlevel import AnyReader

    from datasets.realsense_msgs import typestore_for

    frames = bag_make_frames(bag_rig, 3)
    path = tmp_path / "viewer.bag"
    _write(path, bag_rig, frames, layout=LIBREALSENSE, depth_units_trailer=True)
    with AnyReader([path], default_typestore=typestore_for("ros1")) as reader:
        conn = next(c for c in reader.connections if c.topic.endswith("Depth_0/image/data"))
        raw = next(reader.messages(connections=[conn]))[2]
        with pytest.raises(Exception, match="size mismatch"):
            reader.deserialize(raw, conn.msgtype)
    msg = parse_image(raw, cdr=False, topic="depth")
    assert msg.frame_id == "1" and msg.depth_units == pytest.approx(0.001)
    with open_recording(path) as rec:
        assert np.array_equal(next(rec.frames()).depth, frames[0].depth)


def test_depth_in_other_units_comes_back_in_millimetres(tmp_path, bag_rig, bag_make_frames):
    """A D405-like 0.1 mm depth unit: the bag stores 10× the millimetres, Frames still carry millimetres."""
    from dataclasses import replace

    rig = replace(bag_rig, depth_scale=0.0001)
    frames = bag_make_frames(rig, 2)
    path = tmp_path / "d405.bag"
    _write(path, rig, frames, layout=LIBREALSENSE)
    with open_recording(path) as rec:
        assert rec.rig.depth_scale == pytest.approx(0.0001)
        got = list(rec.frames())
        conn = next(c for c in rec._reader.connections if c.topic.endswith("Depth_0/image/data"))
        stored = image_array(parse_image(next(rec._reader.messages(connections=[conn]))[2], False, "d"), "d")
    assert np.array_equal(stored, frames[0].depth * 10)
    assert np.array_equal(got[0].depth, frames[0].depth)


def test_decoding_is_a_view_of_the_message_bytes():
    ir = np.arange(480 * 640, dtype=np.uint32).astype(np.uint8).reshape(480, 640)
    raw = serialize_image(ir, 5, "f", "mono8", cdr=False)
    pixels = image_array(parse_image(raw, False, "ir"), "ir")
    assert np.array_equal(pixels, ir)
    assert np.shares_memory(pixels, np.frombuffer(raw, np.uint8)) and not pixels.flags.writeable


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "rgba8", "bgra8"])
@pytest.mark.parametrize("pad", [0, 5])
def test_colour_encodings_decode_to_rgb(bag_msgs, encoding, pad):
    from datasets.realsense_msgs import typestore_for

    rng = np.random.default_rng(3)
    rgb = rng.integers(0, 256, (6, 7, 3), dtype=np.uint8)
    stored = {"rgb8": rgb, "bgr8": rgb[..., ::-1],
              "rgba8": np.dstack([rgb, np.full((6, 7), 9, np.uint8)]),
              "bgra8": np.dstack([rgb[..., ::-1], np.full((6, 7), 9, np.uint8)])}[encoding]
    msg = bag_msgs("ros1").image(stored, 1, encoding, pad=pad)
    raw = bytes(typestore_for("ros1").serialize_ros1(msg, IMAGE))
    assert np.array_equal(image_array(parse_image(raw, False, "c"), "c"), rgb)


@pytest.mark.parametrize("fmt", ["ros1", "ros2"])
@pytest.mark.parametrize("bigendian", [False, True])
def test_mono16_respects_step_and_endianness(bag_msgs, fmt, bigendian):
    from datasets.realsense_msgs import typestore_for

    depth = np.arange(6 * 7, dtype=np.uint16).reshape(6, 7) * 1000 + 7
    msg = bag_msgs(fmt).image(depth, 1, "16UC1", pad=6, bigendian=bigendian)
    store = typestore_for(fmt)
    raw = bytes(store.serialize_ros1(msg, IMAGE) if fmt == "ros1" else store.serialize_cdr(msg, IMAGE))
    out = image_array(parse_image(raw, fmt == "ros2", "d"), "d")
    assert out.dtype == np.uint16 and np.array_equal(out, depth)


def test_yuyv_colour_is_converted(bag_msgs):
    import cv2

    from datasets.realsense_msgs import typestore_for

    yuyv = np.random.default_rng(4).integers(16, 235, (6, 8, 2), dtype=np.uint8)
    raw = bytes(typestore_for("ros1").serialize_ros1(bag_msgs("ros1").image(yuyv, 1, "yuyv"), IMAGE))
    out = image_array(parse_image(raw, False, "c"), "c")
    assert out.shape == (6, 8, 3) and np.array_equal(out, cv2.cvtColor(yuyv, cv2.COLOR_YUV2RGB_YUY2))


def _ros_bag(bag_msgs, rig, n, fmt="ros1", ns="/camera", ir_encoding="mono8", ir_dtype=np.uint8, color=None,
             depth=None, tf=None, extra=()):
    """realsense-ros style messages: IR every 1/30 s; colour/depth given as {frame: (stamp offset ns, bag delay)}."""
    m = bag_msgs(fmt)
    messages = []
    cam = rig.ir1
    rng = np.random.default_rng(7)
    irs = []
    for i in range(n):
        stamp = 1_000_000_000 + i * 33_333_333
        if ir_dtype == np.uint16:
            ir = rng.integers(0, 65536, (cam.height, cam.width), dtype=np.uint16)
        else:
            ir = rng.integers(0, 256, (cam.height, cam.width), dtype=np.uint8)
        irs.append(ir)
        messages.append((f"{ns}/infra1/image_rect_raw", IMAGE, stamp, m.image(ir, stamp, ir_encoding,
                                                                              "camera_infra1_optical_frame")))
        messages.append((f"{ns}/infra1/camera_info", INFO, stamp,
                         m.camera_info(cam, stamp, "camera_infra1_optical_frame")))
        for kind, plan in (("color", color), ("depth", depth)):
            if plan is None or i not in plan:
                continue
            offset, delay = plan[i]
            if kind == "color":
                img = np.full((rig.color.height, rig.color.width, 3), i, np.uint8)
                topic, enc, info_cam = f"{ns}/color/image_raw", "rgb8", rig.color
            else:
                img = np.full((cam.height, cam.width), 100 + i, np.uint16)
                topic, enc, info_cam = f"{ns}/depth/image_rect_raw", "16UC1", cam
            frame = f"camera_{kind}_optical_frame"
            messages.append((topic, IMAGE, stamp + delay, m.image(img, stamp + offset, enc, frame)))
            messages.append((topic.rsplit("/", 1)[0] + "/camera_info", INFO, stamp + delay,
                             m.camera_info(info_cam, stamp + offset, frame)))
    if tf is not None:
        messages.append(("/tf_static", "tf2_msgs/msg/TFMessage", 1_000_000_000, tf))
    messages.extend(extra)
    return sorted(messages, key=lambda x: x[2]), irs


def test_streams_sync_by_stamp_within_tolerance(tmp_path, bag_msgs, bag_rig, bag_write_raw):
    """IR is the master; colour 5 ms late is attached, 25 ms late is not, missing depth is None; colour that
    arrives in the bag 60 ms after its IR frame is still attached (the reader waits for it)."""
    color = {i: (5_000_000, 60_000_000) for i in range(8)}
    color[5] = (25_000_000, 60_000_000)
    depth = {i: (0, 0) for i in range(8) if i != 3}
    messages, irs = _ros_bag(bag_msgs, bag_rig, 8, color=color, depth=depth)
    path = bag_write_raw(tmp_path / "sync.bag", messages)
    with open_recording(path) as rec:
        frames = list(rec.frames())
    assert len(frames) == 8
    assert [f.color is not None for f in frames] == [i != 5 for i in range(8)]
    assert [f.depth is not None for f in frames] == [i != 3 for i in range(8)]
    for i, f in enumerate(frames):
        assert np.array_equal(f.ir, irs[i])
        if f.color is not None:
            assert (f.color == i).all()
        if f.depth is not None:
            assert (f.depth == 100 + i).all()
        assert f.emitter_on is None  # realsense-ros without a metadata topic


def test_sync_tolerance_is_a_parameter_and_the_nearest_partner_wins(tmp_path, bag_msgs, bag_rig, bag_write_raw):
    """Colour 17 ms after each IR frame (16.3 ms before the next): nothing within 15 ms; within 18 ms each IR
    frame takes the nearer colour frame, which is the previous frame's."""
    messages, _ = _ros_bag(bag_msgs, bag_rig, 4, color={i: (17_000_000, 0) for i in range(4)})
    path = bag_write_raw(tmp_path / "tol.bag", messages)
    with open_recording(path) as rec:
        assert all(f.color is None for f in rec.frames())
    with open_recording(path, sync_tolerance=0.018) as rec:
        assert [int(f.color[0, 0, 0]) for f in rec.frames()] == [0, 0, 1, 2]


def test_mono16_ir_is_reduced_to_uint8(tmp_path, bag_msgs, bag_rig, bag_write_raw):
    messages, irs = _ros_bag(bag_msgs, bag_rig, 2, ir_encoding="mono16", ir_dtype=np.uint16)
    with open_recording(bag_write_raw(tmp_path / "y16.bag", messages)) as rec:
        frames = list(rec.frames())
    assert frames[0].ir.dtype == np.uint8 and np.array_equal(frames[0].ir, (irs[0] >> 8).astype(np.uint8))


def test_ros2_namespace_and_tf_static_extrinsics(tmp_path, bag_msgs, bag_rig, bag_write_raw):
    """A realsense-ros ROS2 bag with no extrinsics topic: T_ir1_color comes from chaining the /tf_static tree."""
    from datasets.trajectory import rotation_to_quaternion

    m = bag_msgs("ros2")
    t = m.types

    def tf(parent, child, T):
        q = rotation_to_quaternion(T[:3, :3])[0]
        return t["geometry_msgs/msg/TransformStamped"](
            m.header(0, parent), child,
            t["geometry_msgs/msg/Transform"](t["geometry_msgs/msg/Vector3"](*T[:3, 3]),
                                             t["geometry_msgs/msg/Quaternion"](*q)))

    optical = np.array([[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 0, 1]], float)  # T_frame_optical
    T_link_color = np.eye(4)
    T_link_color[:3, 3] = (0.0, -0.059, 0.0)
    T_link_color[:3, :3] = np.array([[1, 0, 0], [0, np.cos(0.02), -np.sin(0.02)], [0, np.sin(0.02), np.cos(0.02)]])
    tree = t["tf2_msgs/msg/TFMessage"]([
        tf("camera_link", "camera_infra1_frame", np.eye(4)),
        tf("camera_infra1_frame", "camera_infra1_optical_frame", optical),
        tf("camera_link", "camera_color_frame", T_link_color),
        tf("camera_color_frame", "camera_color_optical_frame", optical),
    ])
    messages, _ = _ros_bag(bag_msgs, bag_rig, 3, fmt="ros2", ns="/camera/camera",
                           color={i: (0, 0) for i in range(3)}, tf=tree)
    path = bag_write_raw(tmp_path / "ros2tf", messages, fmt="ros2")
    with open_recording(path) as rec:
        assert rec.layout.name == REALSENSE_ROS and rec.layout.namespace == "/camera/camera"
        expected = np.linalg.inv(optical) @ T_link_color @ optical
        assert np.allclose(rec.rig.T_ir1_color, expected, atol=1e-9)
        assert len(list(rec.frames())) == 3


def test_ros2_sqlite3_bag_reads_like_mcap(tmp_path, bag_msgs, bag_rig, bag_write_raw):
    messages, irs = _ros_bag(bag_msgs, bag_rig, 3, fmt="ros2", ns="/camera/camera",
                             depth={i: (0, 0) for i in range(3)})
    path = bag_write_raw(tmp_path / "sqlite", messages, fmt="ros2", storage="sqlite3")
    assert list(path.glob("*.db3"))
    with open_recording(path) as rec:
        frames = list(rec.frames())
    assert [np.array_equal(f.ir, ir) for f, ir in zip(frames, irs)] == [True] * 3
    assert [int(f.depth[0, 0]) for f in frames] == [100, 101, 102]


def test_layout_detection_and_overrides():
    ros1 = {"/camera/infra1/image_rect_raw": IMAGE, "/camera/infra1/camera_info": INFO,
            "/camera/depth/image_rect_raw": IMAGE, "/camera/color/image_raw": IMAGE, "/tf_static": "tf2_msgs/msg/TFMessage",
            "/camera/infra1/image_denoised": IMAGE}
    layout = detect_layout(ros1)
    assert layout.name == REALSENSE_ROS and layout.namespace == "/camera"
    assert layout.ir.camera_info == "/camera/infra1/camera_info" and layout.depth.camera_info is None
    assert layout.color.image == "/camera/color/image_raw" and layout.ir2 is None
    lrs = {"/file_version": "std_msgs/msg/UInt32", "/device_0/sensor_2/Infrared_1/image/data": IMAGE,
           "/device_0/sensor_2/Infrared_1/info/camera_info": INFO, "/device_0/sensor_5/Color_0/image/data": IMAGE}
    layout = detect_layout(lrs)
    assert layout.name == LIBREALSENSE
    assert layout.ir.camera_info == "/device_0/sensor_2/Infrared_1/info/camera_info"
    assert layout.color.image == "/device_0/sensor_5/Color_0/image/data" and layout.depth is None
    assert detect_layout({"/chatter": "std_msgs/msg/String"}) is None
    # an overridden IR topic without camera_info of its own keeps IR1's intrinsics
    over = resolve_layout(ros1, ir_topic="/camera/infra1/image_denoised")
    assert over.ir.image == "/camera/infra1/image_denoised"
    assert over.ir.camera_info == "/camera/infra1/camera_info"
    with pytest.raises(InputError, match=r"--depth-topic /nope.*/camera/color/image_raw"):
        resolve_layout(ros1, depth_topic="/nope")
    custom = resolve_layout({"/cam/ir": IMAGE, "/cam/camera_info": INFO}, ir_topic="/cam/ir")
    assert custom.name == "custom" and custom.ir.camera_info == "/cam/camera_info"


def test_extra_image_topic_can_be_read_as_the_ir_stream(tmp_path, bag_rig, bag_make_frames):
    frames = bag_make_frames(bag_rig, 3)
    clean = [255 - f.ir for f in frames]
    path = tmp_path / "denoised.bag"
    topic = "/camera/infra1/image_denoised"
    with BagWriter(path, bag_rig, extra_image_topics=[topic]) as w:
        for f, c in zip(frames, clean):
            w.write(f, extra_images={topic: c})
        with pytest.raises(ValueError, match="not declared"):
            w.write(frames[0], extra_images={"/undeclared": clean[0]})
    with open_recording(path, ir_topic=topic) as rec:
        got = list(rec.frames())
        assert rec.rig.ir1 == bag_rig.ir1
    assert all(np.array_equal(g.ir, c) for g, c in zip(got, clean))
    assert [g.emitter_on for g in got] == [f.emitter_on for f in frames]
    assert all(np.array_equal(g.depth, f.depth) for g, f in zip(got, frames))


def test_laser_power_metadata_alone_gives_the_emitter_state(tmp_path, bag_rig, bag_make_frames):
    """Older firmware reports only "Frame Laser Power": a zero power means the emitter was off."""
    frames = bag_make_frames(bag_rig, 4, emitter=lambda i: None)
    path = tmp_path / "power.bag"
    with BagWriter(path, bag_rig, layout=LIBREALSENSE) as w:
        for f in frames:
            w.write(f, metadata={"Frame Laser Power": 150 if f.index < 2 else 0, "Actual Exposure": 8500})
    with open_recording(path) as rec:
        assert [f.emitter_on for f in rec.frames()] == [True, True, False, False]


def test_writer_leaves_nothing_behind_on_error_and_replaces_on_success(tmp_path, bag_rig, bag_make_frames):
    frames = bag_make_frames(bag_rig, 2)
    for fmt in ("ros1", "ros2"):
        path = _bag_path(tmp_path, fmt, "atomic")
        with pytest.raises(RuntimeError, match="boom"):
            with BagWriter(path, bag_rig, fmt=fmt) as w:
                w.write(frames[0])
                raise RuntimeError("boom")
        assert not path.exists()
        assert not any(p.name.startswith(".") for p in tmp_path.iterdir())
        _write(path, bag_rig, frames[:1], fmt=fmt)
        _write(path, bag_rig, frames, fmt=fmt)  # overwrite an existing recording
        with open_recording(path) as rec:
            assert len(list(rec.frames())) == 2
        assert not any(p.name.startswith(".") for p in tmp_path.iterdir())


def test_ros2_storage_file_path_opens_its_folder(tmp_path, bag_rig, bag_make_frames):
    path = tmp_path / "r2"
    _write(path, bag_rig, bag_make_frames(bag_rig, 2), fmt="ros2")
    mcap = next(path.glob("*.mcap"))
    with open_recording(mcap) as rec:
        assert rec.path == mcap and len(list(rec.frames())) == 2


def _cli(monkeypatch, capsys, *argv):
    code = slam.cli.main(["info", *map(str, argv)])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_info_reports_layout_rates_emitter_and_ground_truth(tmp_path, monkeypatch, capsys, bag_rig,
                                                            bag_make_frames):
    frames = bag_make_frames(bag_rig, 10)
    path = tmp_path / "viewer.bag"
    _write(path, bag_rig, frames, _poses(10), layout=LIBREALSENSE)
    code, out, err = _cli(monkeypatch, capsys, path)
    assert code == 0, err
    assert "layout:       librealsense" in out
    assert "emitter:      alternating (5 on, 5 off)" in out
    assert "ground truth: yes, 10 poses from topic /ground_truth/pose" in out
    assert "duration:     0.300 s (10 IR frames)" in out
    ir_line = next(l for l in out.splitlines() if l.startswith("IR1:"))
    assert "/device_0/sensor_0/Infrared_1/image/data" in ir_line and "64x48 8UC1" in ir_line
    assert "10 frames" in ir_line and "30.00 Hz" in ir_line
    assert "realsense_msgs/msg/StreamInfo" in out and "resolution:   64x48" in out


def test_info_emitter_on_unknown_and_ground_truth_file(tmp_path, monkeypatch, capsys, bag_rig, bag_make_frames):
    from datasets.trajectory import write_tum

    on = tmp_path / "on"
    on.mkdir()
    _write(on / "on.bag", bag_rig, bag_make_frames(bag_rig, 4, emitter=lambda i: True), layout=LIBREALSENSE)
    code, out, _ = _cli(monkeypatch, capsys, on / "on.bag")
    assert code == 0 and "emitter:      on (4 on, 0 off)" in out and "ground truth: no" in out

    plain = tmp_path / "plain"
    plain.mkdir()
    frames = bag_make_frames(bag_rig, 4, emitter=lambda i: None)
    _write(plain / "seq.bag", bag_rig, frames)
    write_tum(plain / "groundtruth.tum", Trajectory(np.array([f.t for f in frames]), _poses(4)))
    code, out, _ = _cli(monkeypatch, capsys, plain / "seq.bag")
    assert code == 0 and "layout:       realsense-ros" in out and "emitter:      unknown" in out
    assert f"ground truth: yes, 4 poses from {plain / 'groundtruth.tum'}" in out


def test_streaming_memory_does_not_hold_the_recording(tmp_path):
    """Reading 40 VGA frames (37 MB of pixels) never holds more than a few frames' worth of memory."""
    import tracemalloc

    from datasets.camera import D455_IR_640, Rig

    rig = Rig(ir1=D455_IR_640)
    path = tmp_path / "vga.bag"
    rng = np.random.default_rng(0)
    ir = rng.integers(0, 256, (480, 640), dtype=np.uint8)
    depth = rng.integers(0, 6000, (480, 640), dtype=np.uint16)
    with BagWriter(path, rig) as w:
        for i in range(40):
            w.write(Frame(t=1.0 + i / 30, ir=ir, depth=depth, index=i))
    with open_recording(path) as rec:
        tracemalloc.start()
        n = 0
        for f in rec.frames():
            n += int(f.ir[0, 0] == ir[0, 0])
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert n == 40
    assert peak < 12e6, f"peak {peak / 1e6:.1f} MB while streaming"


def test_ctrl_c_keeps_a_valid_shorter_bag(tmp_path, bag_rig, bag_make_frames):
    """`slam sim` interrupted: the frames written so far are a finished, readable recording."""
    frames = bag_make_frames(bag_rig, 5)
    path = tmp_path / "interrupted.bag"
    with pytest.raises(KeyboardInterrupt):
        with BagWriter(path, bag_rig) as w:
            for f in frames[:3]:
                w.write(f)
            raise KeyboardInterrupt
    with open_recording(path) as rec:
        assert [f.index for f in rec.frames()] == [0, 1, 2]


def test_unwritable_destination_is_an_input_error(tmp_path, bag_rig):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(InputError, match="cannot write the bag here"):
        with BagWriter(blocker / "sub" / "out.bag", bag_rig):
            pass


def test_compressed_ros1_bag_reads_back_identically(tmp_path):
    """bz2 chunks (the bundled sample's format) are transparent to the reader and much smaller on disk."""
    from datasets.camera import D455_IR_640, Rig

    rng = np.random.default_rng(0)
    frames = [Frame(t=10 + i / 30, ir=(rng.random((480, 640)) < 0.05).astype(np.uint8) * 200,
                    depth=np.full((480, 640), 1500, np.uint16), index=i) for i in range(5)]
    sizes = {}
    for compression in (None, "bz2"):
        path = tmp_path / f"{compression}.bag"
        with BagWriter(path, Rig(D455_IR_640), compression=compression) as bag:
            for f in frames:
                bag.write(f)
        sizes[compression] = path.stat().st_size
        with open_recording(path) as rec:
            back = list(rec.frames())
        assert [b.t for b in back] == pytest.approx([f.t for f in frames])
        assert all(np.array_equal(b.ir, f.ir) and np.array_equal(b.depth, f.depth) for b, f in zip(back, frames))
    assert sizes["bz2"] < sizes[None] / 3
    with pytest.raises(ValueError, match="realsense-ros bags only"):
        BagWriter(tmp_path / "x.bag", Rig(D455_IR_640), layout="librealsense", compression="bz2")
