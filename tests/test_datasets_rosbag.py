"""Reading ROS bags (mononav_core.datasets.rosbag): bags written here with ``rosbags`` from
generated flights read back into the frames and poses the MonoNav-layout reader gives, and
every malformed bag fails in one line."""

from __future__ import annotations

import hashlib
import json
import os
import pickle
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags", reason="the rosbag extra is not installed (pip install 'mononav[rosbag]')")

import mononav_fixture  # noqa: E402
import rosbag_fixture as rf  # noqa: E402
from mononav_core.camera import FisheyeCamera, PinholeCamera, RadTanCamera  # noqa: E402
from mononav_core.cli import main  # noqa: E402
from mononav_core.datasets import detect_format, read_recording  # noqa: E402
from mononav_core.datasets.mononav import read_mononav  # noqa: E402
from mononav_core.datasets.rosbag import (  # noqa: E402
    RosbagOptions,
    camera_from_camera_info,
    choose_topics,
    is_rosbag,
    read_rosbag,
)
from mononav_core.errors import InputError  # noqa: E402
from mononav_core.frames import camera_mount  # noqa: E402
from mononav_core.geometry import pose_2d  # noqa: E402

SHARED = Path(__file__).resolve().parents[2] / "shared" / "datasets" / "mononav-demo-hallway"
BAG_NAME = {"sqlite3": "flight", "mcap": "flight", "ros1": "flight.bag"}


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """A generated MonoNav recording (6 frames, yawing, with depth) and its reading."""
    folder = tmp_path_factory.mktemp("flight") / "mononav"
    mononav_fixture.write_sample(folder, n=6)
    return read_mononav(folder)


def _bag(recording, tmp_path, storage="sqlite3", **kwargs):
    return rf.write_bag(recording, tmp_path / BAG_NAME[storage], storage=storage, **kwargs)


def _same_frames(a, b, pose_atol=1e-12):
    assert len(a) == len(b)
    for fa, fb in zip(a, b):
        assert fb.timestamp_s == pytest.approx(fa.timestamp_s, abs=1e-9)
        np.testing.assert_allclose(fb.T_world_camera, fa.T_world_camera, atol=pose_atol)
        np.testing.assert_array_equal(fb.load_image(), fa.load_image())
        if fa.has_depth:
            np.testing.assert_array_equal(fb.load_depth(), fa.load_depth())


def _one_line_error(capsys, argv) -> str:
    status = main(argv)
    err = capsys.readouterr().err.strip()
    assert status == 2, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


# -- reading back -----------------------------------------------------------------------------------


@pytest.mark.parametrize("storage,image,pose", [
    ("sqlite3", "raw", "odometry"),
    ("mcap", "compressed", "pose"),
    ("ros1", "raw", "tf"),
])
def test_bag_reads_back_the_frames_poses_and_depth_of_the_recording(flight, tmp_path, storage, image, pose):
    bag = _bag(flight, tmp_path, storage, image=image, pose=pose)
    assert is_rosbag(bag) and detect_format(bag) == "rosbag"
    options = RosbagOptions(tf_frames=("odom", "base_link")) if pose == "tf" else None
    rec = read_recording(bag, options=options)
    assert rec.format == "rosbag" and rec.camera == flight.camera and rec.depth_camera == flight.camera
    _same_frames(flight, rec)
    assert rec.info["camera_mount"] == "/tf_static base_link -> camera_color_optical_frame"
    assert rec.info["topics"]["depth"] == rf.DEPTH_TOPIC


@pytest.mark.parametrize("storage,suffix", [("mcap", ".mcap"), ("sqlite3", ".db3")])
def test_a_single_rosbag2_storage_file_reads_like_its_folder(flight, tmp_path, storage, suffix):
    bag = _bag(flight, tmp_path, storage)
    single = next(bag.glob(f"*{suffix}"))
    _same_frames(read_rosbag(bag), read_rosbag(single))


def test_the_index_holds_no_pixels_and_frames_load_lazily(tmp_path):
    """The recording keeps where each message is, not its data: the index is a small fraction of
    the bag, and a frame's image is read from the bag when it is loaded."""
    folder = tmp_path / "big"
    mononav_fixture.write_sample(folder, n=30, camera=PinholeCamera(160, 120, 100.0, 100.0, 79.5, 59.5), kinect=False)
    bag = _bag(read_mononav(folder), tmp_path)
    rec = read_rosbag(bag)
    bag_bytes = sum(p.stat().st_size for p in bag.iterdir())
    assert len(pickle.dumps(rec)) < bag_bytes / 10
    assert rec[17].load_image().shape == (120, 160, 3)
    reloaded = pickle.loads(pickle.dumps(rec))  # a copy in another process reopens the bag
    np.testing.assert_array_equal(reloaded[3].load_image(), rec[3].load_image())


def test_reading_never_writes_into_the_bag(flight, tmp_path, capsys):
    bag = _bag(flight, tmp_path)

    def snapshot():
        return {p.name: (p.stat().st_mtime_ns, hashlib.sha256(p.read_bytes()).hexdigest()) for p in bag.iterdir()}

    before = snapshot()
    os.chmod(bag, 0o555)
    try:
        rec = read_rosbag(bag)
        rec[0].load_image()
        cwd = os.getcwd()
        os.chdir(tmp_path)
        try:
            assert main(["reconstruct", str(bag), "--use-recorded-depth", "--no-derived"]) == 0
        finally:
            os.chdir(cwd)
    finally:
        os.chmod(bag, 0o755)
    assert snapshot() == before
    out = capsys.readouterr().out
    written = Path(tmp_path, out.split("outputs: ", 1)[1].strip())  # a new folder in ./runs, not in the bag
    assert written.parent == tmp_path / "runs" and written.name.endswith("-reconstruct-flight"), out
    assert (written / "reconstruct.json").is_file()
    cwd = os.getcwd()
    os.chdir(bag)  # from inside the bag the default output would land in it: refused
    try:
        err = _one_line_error(capsys, ["replay", ".", "--no-draw"])
    finally:
        os.chdir(cwd)
    assert "lies inside the input" in err and "read-only" in err
    assert snapshot() == before


def test_without_the_rosbag_extra_reading_a_bag_says_what_to_install(flight, tmp_path, monkeypatch):
    bag = _bag(flight, tmp_path)
    for name in ("rosbags", "rosbags.highlevel", "rosbags.typesys"):
        monkeypatch.setitem(__import__("sys").modules, name, None)  # import fails as when not installed
    with pytest.raises(InputError, match=r"reading ROS bags needs the rosbags package; install it with: pip install 'mononav\[rosbag\]'"):
        read_rosbag(bag)


# -- frame conventions ---------------------------------------------------------------------------------


def test_first_pose_world_removes_the_bag_worlds_heading_and_position_but_keeps_height(flight, tmp_path):
    """REP 105 odom/map frames are z up with any heading and origin: ``first_pose`` puts our x
    along the first body heading (the recording's own world here), ``ros`` keeps the bag's."""
    T_odom_world = pose_2d(3.0, -2.0, 0.5, 1.2)
    bag = _bag(flight, tmp_path, T_odom_world=T_odom_world)
    anchored = read_rosbag(bag)
    for fa, fb in zip(flight, anchored):
        expected = fa.T_world_camera.copy()
        expected[2, 3] += 0.5  # heights are kept relative to the bag world's origin
        np.testing.assert_allclose(fb.T_world_camera, expected, atol=1e-9)
    kept = read_rosbag(bag, options=RosbagOptions(world="ros"))
    for fa, fb in zip(flight, kept):
        np.testing.assert_allclose(fb.T_world_camera, T_odom_world @ fa.T_world_camera, atol=1e-9)


def test_camera_mount_comes_from_tf_static_else_from_the_given_mount(flight, tmp_path):
    pitched = camera_mount(np.radians(20.0), (0.05, 0.0, 0.02))
    ros_world = RosbagOptions(world="ros")  # the body is not at the world origin: keep the bag's world
    with_tf = _bag(flight, tmp_path / "a", T_body_camera=pitched)
    _same_frames(flight, read_rosbag(with_tf, options=ros_world), pose_atol=1e-9)
    without = _bag(flight, tmp_path / "b", T_body_camera=pitched, static_tf=False)
    rec = read_rosbag(without, options=ros_world, T_body_camera=pitched)
    assert rec.info["camera_mount"].startswith("default mount")
    _same_frames(flight, rec, pose_atol=1e-9)
    level = read_rosbag(without, options=ros_world)  # a level forward camera assumed: a different pose
    assert not np.allclose(level[2].T_world_camera, flight[2].T_world_camera, atol=1e-3)


def test_a_pose_of_the_optical_frame_is_the_camera_pose(flight, tmp_path):
    """TF straight to the *_optical frame (REP 103 RDF = our camera): no mount is applied."""
    def optical_tf(w, n, f, t_ns):
        w.write("/tf", "tf2_msgs/msg/TFMessage", t_ns, w.m.tf(t_ns, [("odom", rf.CAMERA_FRAME, f.T_world_camera)]))

    bag = _bag(flight, tmp_path, pose="none", static_tf=False, frame_hook=optical_tf)
    rec = read_rosbag(bag, options=RosbagOptions(tf_frames=("odom", rf.CAMERA_FRAME)))
    assert rec.info["camera_mount"] == "the pose is the optical camera's"
    _same_frames(flight, rec, pose_atol=1e-9)


def test_tf_chains_compose_map_odom_base_link(flight, tmp_path):
    T_map_odom = pose_2d(1.0, 2.0, 0.0, 0.3)
    bag = _bag(flight, tmp_path, pose="tf", T_odom_world=np.eye(4),
               frame_hook=lambda w, n, f, t: w.write("/tf", "tf2_msgs/msg/TFMessage", t, w.m.tf(t, [("map", "odom", T_map_odom)])))
    rec = read_rosbag(bag, options=RosbagOptions(tf_frames=("map", "base_link"), world="ros"))
    for fa, fb in zip(flight, rec):
        np.testing.assert_allclose(fb.T_world_camera, T_map_odom @ fa.T_world_camera, atol=1e-9)


def test_poses_are_interpolated_between_samples_within_the_tolerance(flight, tmp_path):
    """Odometry sampled 20 ms before and after each frame, never at it: the frame's pose is the
    interpolation (exact for the straight steps of the fixture between samples)."""
    def odometry_around(w, n, f, t_ns):
        T_body = f.T_world_camera @ np.linalg.inv(rf.T_BODY_CAMERA_FORWARD)
        for dt_ns in (-20_000_000, 20_000_000):
            w.write(rf.ODOM_TOPIC, "nav_msgs/msg/Odometry", t_ns + dt_ns, w.m.odometry(t_ns + dt_ns, T_body))

    bag = _bag(flight, tmp_path, pose="none", frame_hook=odometry_around)
    _same_frames(flight, read_rosbag(bag), pose_atol=1e-9)
    with pytest.raises(InputError, match=r"no camera frame has a pose within max_difference_s = 0.01 s"):
        read_rosbag(bag, options=RosbagOptions(max_difference_s=0.01))


# -- CameraInfo ----------------------------------------------------------------------------------------


def _info(model, D, K=(200.0, 0, 160.0, 0, 201.0, 120.0, 0, 0, 1), binning=0, roi=(0, 0)):
    from types import SimpleNamespace

    return SimpleNamespace(width=320, height=240, distortion_model=model, d=list(D), k=list(K), binning_x=binning,
                           binning_y=binning, roi=SimpleNamespace(x_offset=0, y_offset=0, width=roi[0], height=roi[1]))


def test_camera_info_models_map_to_our_camera_models():
    radtan = camera_from_camera_info(_info("plumb_bob", [0.1, -0.2, 0.001, 0.002, 0.03]))
    assert radtan == RadTanCamera(320, 240, 200.0, 201.0, 160.0, 120.0, k1=0.1, k2=-0.2, p1=0.001, p2=0.002, k3=0.03)
    fisheye = camera_from_camera_info(_info("equidistant", [0.1, 0.01, -0.002, 0.0005]))
    assert fisheye == FisheyeCamera(320, 240, 200.0, 201.0, 160.0, 120.0, k1=0.1, k2=0.01, k3=-0.002, k4=0.0005)
    assert camera_from_camera_info(_info("plumb_bob", [0, 0, 0, 0, 0])) == PinholeCamera(320, 240, 200.0, 201.0, 160.0, 120.0)
    assert isinstance(camera_from_camera_info(_info("rational_polynomial", [0.1, 0, 0, 0, 0, 0, 0, 0])), RadTanCamera)


@pytest.mark.parametrize("info,match", [
    (_info("rational_polynomial", [0.1, 0, 0, 0, 0, 0.2, 0, 0]), "distortion_model 'rational_polynomial'"),
    (_info("plumb_bob", [0] * 5, K=[0.0] * 9), "uncalibrated camera"),
    (_info("plumb_bob", [0] * 5, binning=2), "binning 2x2 is not supported"),
    (_info("plumb_bob", [0] * 5, roi=(100, 80)), "region of interest"),
])
def test_unusable_camera_info_is_refused_in_one_line(info, match):
    with pytest.raises(InputError, match=match):
        camera_from_camera_info(info, "bag: /cam/camera_info")


# -- topic choice ----------------------------------------------------------------------------------------


def test_topics_are_detected_and_ambiguity_lists_the_candidates():
    topics = {rf.IMAGE_TOPIC: "sensor_msgs/msg/Image", rf.COMPRESSED_TOPIC: "sensor_msgs/msg/CompressedImage",
              rf.INFO_TOPIC: "sensor_msgs/msg/CameraInfo", "/odom": "nav_msgs/msg/Odometry",
              rf.DEPTH_TOPIC: "sensor_msgs/msg/Image", "/camera/aligned_depth_to_color/camera_info": "sensor_msgs/msg/CameraInfo"}
    with pytest.raises(InputError, match=r"several camera topics \(/camera/color/image_raw, /camera/color/image_raw/compressed\)"):
        choose_topics(topics, RosbagOptions(), "bag")
    chosen = choose_topics(topics, RosbagOptions(image_topic=rf.COMPRESSED_TOPIC), "bag")
    assert (chosen.image, chosen.camera_info, chosen.pose, chosen.depth) == (rf.COMPRESSED_TOPIC, rf.INFO_TOPIC, "/odom", rf.DEPTH_TOPIC)
    assert choose_topics(topics, RosbagOptions(image_topic=rf.IMAGE_TOPIC, depth_topic=None), "bag").depth is None
    with pytest.raises(InputError, match=r"pose_topic '/gps' is not in the bag; topics in the bag: .*/odom \(nav_msgs/Odometry\)"):
        choose_topics(topics, RosbagOptions(image_topic=rf.IMAGE_TOPIC, pose_topic="/gps"), "bag")
    with pytest.raises(InputError, match=r"image_topic '/odom' is a nav_msgs/msg/Odometry, expected"):
        choose_topics(topics, RosbagOptions(image_topic="/odom"), "bag")


def test_cli_topic_flags_choose_among_several_cameras(flight, tmp_path, capsys):
    def second_camera(w, n, f, t_ns):
        w.write("/downward/image_raw", "sensor_msgs/msg/Image", t_ns, w.m.image(t_ns, f.load_image()))

    bag = _bag(flight, tmp_path, frame_hook=second_camera)
    err = _one_line_error(capsys, ["reconstruct", str(bag), "--output", str(tmp_path / "x")])
    assert "several camera topics (/camera/color/image_raw, /downward/image_raw)" in err and "--image-topic" in err
    assert main(["reconstruct", str(bag), "--image-topic", rf.IMAGE_TOPIC, "--use-recorded-depth",
                 "--output", str(tmp_path / "ok")]) == 0
    assert json.loads((tmp_path / "ok" / "reconstruct.json").read_text())["frames"] == len(flight)
    err = _one_line_error(capsys, ["reconstruct", str(bag), "--tf-frames", "odom", "--output", str(tmp_path / "y")])
    assert "--tf-frames: expected PARENT,CHILD" in err


# -- malformed bags: one line each, exit 2 ------------------------------------------------------------


def _cli_error(capsys, bag, tmp_path, *extra) -> str:
    return _one_line_error(capsys, ["reconstruct", str(bag), "--output", str(tmp_path / "out"), *extra])


def test_corrupt_bags_fail_in_one_line(flight, tmp_path, capsys):
    mcap = next(_bag(flight, tmp_path / "m", "mcap").glob("*.mcap"))
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    assert f"{cut}: cannot read the bag" in _cli_error(capsys, cut, tmp_path)
    garbage = tmp_path / "garbage.bag"
    garbage.write_bytes(b"#ROSBAG V2.0\n" + os.urandom(4000))
    assert f"{garbage}: cannot read the bag" in _cli_error(capsys, garbage, tmp_path)
    db = tmp_path / "empty.db3"
    db.write_bytes(b"not sqlite at all" * 10)
    assert f"{db}: cannot read the bag" in _cli_error(capsys, db, tmp_path)
    folder = _bag(flight, tmp_path / "s")
    (folder / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
    assert "cannot read the bag" in _cli_error(capsys, folder, tmp_path)


def test_a_malformed_message_fails_strictly_and_is_skipped_leniently(flight, tmp_path, capsys):
    def garbage_odometry(w, n, f, t_ns):
        if n == 2:
            w.write(rf.ODOM_TOPIC, "nav_msgs/msg/Odometry", t_ns + 1000, raw=b"\x00\x01\x00\x00garbage")

    bag = _bag(flight, tmp_path, frame_hook=garbage_odometry)
    err = _cli_error(capsys, bag, tmp_path)
    assert "/odom message at" in err and "malformed message" in err
    with pytest.warns(UserWarning, match="malformed message"):
        rec = read_rosbag(bag, lenient=True)
    _same_frames(flight, rec)


def test_missing_topics_name_what_the_bag_holds(flight, tmp_path, capsys):
    bag = _bag(flight, tmp_path, pose="none")
    err = _cli_error(capsys, bag, tmp_path)
    assert "no pose topic (nav_msgs/Odometry, geometry_msgs/PoseStamped)" in err
    assert "topics in the bag: /camera/aligned_depth_to_color/image_raw (sensor_msgs/Image)" in err
    err = _cli_error(capsys, bag, tmp_path, "--pose-topic", "/vicon/drone")
    assert "pose_topic '/vicon/drone' is not in the bag" in err


def test_a_bag_without_camera_info_needs_intrinsics(flight, tmp_path, capsys):
    bag = _bag(flight, tmp_path, camera_info=False)
    err = _cli_error(capsys, bag, tmp_path)
    assert "no sensor_msgs/CameraInfo topic for /camera/color/image_raw" in err and "intrinsics" in err
    rec = read_rosbag(bag, camera=flight.camera)  # what vehicle.intrinsics gives
    _same_frames(flight, rec)
    from mononav_core.camera import save_intrinsics_json

    save_intrinsics_json(flight.camera, tmp_path / "intrinsics.json")
    assert main(["reconstruct", str(bag), "--set", f"vehicle.intrinsics={tmp_path / 'intrinsics.json'}",
                 "--use-recorded-depth", "--output", str(tmp_path / "ok")]) == 0
    assert json.loads((tmp_path / "ok" / "reconstruct.json").read_text())["frames"] == len(flight)


@pytest.mark.parametrize("encoding", ["yuv422", "bayer_rggb8"])
def test_unsupported_image_encodings_fail_in_one_line(flight, tmp_path, capsys, encoding):
    def odd_camera(w, n, f, t_ns):
        msg = w.m.image(t_ns, f.load_image())
        msg.encoding = encoding
        w.write(rf.IMAGE_TOPIC, "sensor_msgs/msg/Image", t_ns, msg)

    bag = _bag(flight, tmp_path, image="none", frame_hook=odd_camera)
    err = _cli_error(capsys, bag, tmp_path)
    assert f"unsupported image encoding '{encoding}' (expected one of rgb8, bgr8, rgba8, bgra8, mono8)" in err


def test_unsupported_compressed_formats_fail_in_one_line(flight, tmp_path, capsys):
    def h264(w, n, f, t_ns):
        w.write(rf.COMPRESSED_TOPIC, "sensor_msgs/msg/CompressedImage", t_ns, w.m.compressed(t_ns, b"\x00\x00\x01" * 50, fmt="h264"))

    bag = _bag(flight, tmp_path, image="none", frame_hook=h264)
    assert "unsupported CompressedImage format 'h264' (expected jpeg or png)" in _cli_error(capsys, bag, tmp_path)


def test_unstamped_drivers_are_told_to_use_receive_times(flight, tmp_path, capsys):
    def unstamped(w, n, f, t_ns):
        w.write(rf.IMAGE_TOPIC, "sensor_msgs/msg/Image", t_ns, w.m.image(0, f.load_image()))

    bag = _bag(flight, tmp_path, image="none", frame_hook=unstamped)
    err = _cli_error(capsys, bag, tmp_path)
    assert "(out of order or repeated)" in err and "use vehicle.ros.stamps: receive" in err
    _same_frames(flight, read_rosbag(bag, options=RosbagOptions(stamps="receive")))


def test_unsupported_depth_encoding_fails_when_depth_is_used(flight, tmp_path, capsys):
    def float_depth_as_16sc1(w, n, f, t_ns):
        msg = w.m.depth_mm(t_ns, f.load_depth())
        msg.encoding = "16SC1"
        w.write(rf.DEPTH_TOPIC, "sensor_msgs/msg/Image", t_ns, msg)

    bag = _bag(flight, tmp_path, depth=False, frame_hook=float_depth_as_16sc1)
    err = _cli_error(capsys, bag, tmp_path, "--use-recorded-depth")
    assert "unsupported depth encoding '16SC1'" in err


def test_bgr_and_mono_images_and_float_depth_decode(flight, tmp_path):
    def variants(w, n, f, t_ns):
        w.write(rf.IMAGE_TOPIC, "sensor_msgs/msg/Image", t_ns, w.m.image(t_ns, f.load_image(), encoding="bgr8"))
        depth = f.load_depth()
        msg = w.m.depth_mm(t_ns, depth)
        msg.encoding, msg.step = "32FC1", 4 * depth.shape[1]
        msg.data = np.nan_to_num(depth, nan=0.0).astype("<f4").view(np.uint8).reshape(-1)
        w.write(rf.DEPTH_TOPIC, "sensor_msgs/msg/Image", t_ns, msg)

    rec = read_rosbag(_bag(flight, tmp_path, image="none", depth=False, frame_hook=variants))
    for fa, fb in zip(flight, rec):
        np.testing.assert_array_equal(fb.load_image(), fa.load_image())
        np.testing.assert_array_equal(fb.load_depth(), fa.load_depth())


def _with_shifted_frame(flight, tmp_path, index, shift_s):
    """A bag whose frame ``index`` (image, camera_info, odometry) is stamped ``shift_s`` later."""
    def hook(w, n, f, t_ns):
        if n != index:
            return True
        t = t_ns + int(round(shift_s * 1e9))
        w.write(rf.ODOM_TOPIC, "nav_msgs/msg/Odometry", t_ns,
                w.m.odometry(t, f.T_world_camera @ np.linalg.inv(rf.T_BODY_CAMERA_FORWARD)))
        w.write(rf.INFO_TOPIC, "sensor_msgs/msg/CameraInfo", t_ns, w.m.camera_info(t, flight.camera))
        w.write(rf.IMAGE_TOPIC, "sensor_msgs/msg/Image", t_ns, w.m.image(t, f.load_image()))
        return False

    return _bag(flight, tmp_path, depth=False, frame_hook=hook)


def test_out_of_order_frames_fail_strictly_and_are_dropped_leniently(flight, tmp_path, capsys):
    bag = _with_shifted_frame(flight, tmp_path, 3, -0.6)  # stamped before frame 2
    err = _cli_error(capsys, bag, tmp_path)
    assert "/camera/color/image_raw: message stamped" in err and "(out of order or repeated)" in err
    with pytest.warns(UserWarning, match="out of order"):
        rec = read_rosbag(bag, lenient=True)
    assert len(rec) == len(flight) - 1 and len(rec.skipped) == 1


def test_a_clock_jump_fails_strictly_and_keeps_the_longest_part_leniently(flight, tmp_path, capsys):
    bag = _with_shifted_frame(flight, tmp_path, 5, 3600.0)  # the last frame an hour later
    err = _cli_error(capsys, bag, tmp_path)
    assert "the clock jumps +3600.250 s between frames" in err and "max_gap_s = 5 s" in err
    with pytest.warns(UserWarning, match="clock jumps"):
        rec = read_rosbag(bag, lenient=True)
    assert len(rec) == len(flight) - 1
    assert [f.timestamp_s for f in rec] == pytest.approx([f.timestamp_s for f in flight][:-1])


def test_camera_and_pose_on_different_clocks_say_so(flight, tmp_path, capsys):
    def late_odometry(w, n, f, t_ns):
        t = t_ns - 10**12  # odometry stamped by another clock, 1000 s behind
        w.write(rf.ODOM_TOPIC, "nav_msgs/msg/Odometry", t_ns, w.m.odometry(t, f.T_world_camera @ np.linalg.inv(rf.T_BODY_CAMERA_FORWARD)))

    bag = _bag(flight, tmp_path, pose="none", frame_hook=late_odometry)
    err = _cli_error(capsys, bag, tmp_path)
    assert "no camera frame has a pose within max_difference_s = 0.05 s" in err and "stamps: receive" in err
    rec = read_rosbag(bag, options=RosbagOptions(stamps="receive"))
    _same_frames(flight, rec)


# -- commands on bags ---------------------------------------------------------------------------------


@pytest.mark.slow
def test_reconstruct_of_a_bag_equals_that_of_the_recording_cell_for_cell(tmp_path, capsys):
    from mononav_maps.tsdf import TSDFMap
    from mononav_vehicles.dataset import synthetic_recording

    folder = synthetic_recording()
    bag = rf.write_bag(read_mononav(folder), tmp_path / "flight.bag", storage="ros1", image="compressed")
    outs = {}
    for name, source in (("mononav", folder), ("bag", bag)):
        outs[name] = tmp_path / name
        assert main(["reconstruct", str(source), "--use-recorded-depth", "--output", str(outs[name])]) == 0, capsys.readouterr().err
    reports = {k: json.loads((v / "reconstruct.json").read_text()) for k, v in outs.items()}
    assert reports["bag"]["format"] == "rosbag" and reports["bag"]["frames"] == reports["mononav"]["frames"] == 12
    maps = {k: TSDFMap.load(Path(r["artifacts"]["map"])) for k, r in reports.items()}
    a, b = (maps[k].occupied_points() for k in ("mononav", "bag"))
    assert len(a) > 1000
    np.testing.assert_array_equal(np.unique(a, axis=0), np.unique(b, axis=0))
    queries = np.random.default_rng(0).uniform([-1, -2, 0], [5, 3, 2], (300, 3))
    np.testing.assert_array_equal(maps["mononav"].clearance(queries), maps["bag"].clearance(queries))


@pytest.mark.slow
def test_replay_and_eval_depth_run_on_a_bag(flight, tmp_path, capsys):
    bag = _bag(flight, tmp_path, "mcap", image="compressed")
    assert main(["replay", str(bag), "--use-recorded-depth", "--no-draw", "--output", str(tmp_path / "replay")]) == 0
    report = json.loads((tmp_path / "replay" / "replay.json").read_text())
    assert report["steps"] == len(flight) and report["plans"] + report["stops"] == len(flight)
    capsys.readouterr()
    config = tmp_path / "eval.yaml"
    config.write_text(f"vehicle: {{type: dataset, path: {bag}}}\ndepth: {{type: oracle, noise: none}}\n"
                      "map: {type: tsdf}\nplanner: {type: primitives}\nretarget: {camera: kinect}\nrun: {goal_m: null}\n")
    assert main(["eval-depth", str(config), "--json"]) == 0, capsys.readouterr().err
    metrics = json.loads(capsys.readouterr().out)
    assert metrics["frames"] == len(flight) and metrics["views_evaluated"] == len(flight)
    assert metrics["metrics"]["delta1"] > 0.99  # the recorded depth is the ground truth the oracle returns


@pytest.mark.shared_data
@pytest.mark.slow
def test_demo_hallway_as_a_bag_reconstructs_like_the_folder(tmp_path, capsys):
    if not SHARED.is_dir():
        pytest.skip(f"shared dataset not present at {SHARED}")
    hallway = read_mononav(SHARED).select(0, 24, 3)
    bag = rf.write_bag(hallway, tmp_path / "hallway", storage="mcap", image="compressed")
    rec = read_rosbag(bag, options=RosbagOptions(world="ros"))  # the hallway's world is not at its first pose
    assert rec.camera == hallway.camera and len(rec) == 8
    _same_frames(hallway, rec, pose_atol=1e-9)
    out_folder, out_bag = tmp_path / "folder", tmp_path / "bag"
    assert main(["reconstruct", str(SHARED), "--stride", "3", "--max-frames", "24", "--output", str(out_folder)]) == 0
    assert main(["reconstruct", str(bag), "--set", "vehicle.ros.world=ros", "--output", str(out_bag)]) == 0
    a, b = (json.loads((o / "reconstruct.json").read_text()) for o in (out_folder, out_bag))
    assert a["frames"] == b["frames"] == 8 and b["format"] == "rosbag"
    assert a["occupied_points"] == b["occupied_points"] and a["valid_depth_fraction_mean"] == b["valid_depth_fraction_mean"]
    from mononav_maps.tsdf import TSDFMap

    ma, mb = (TSDFMap.load(Path(r["artifacts"]["map"])) for r in (a, b))
    np.testing.assert_array_equal(np.unique(ma.occupied_points(), axis=0), np.unique(mb.occupied_points(), axis=0))
