"""MonoNav dataset layout: write -> read round trip and every malformed-input message."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mononav_core.camera import KINECT
from mononav_vehicles.cameras import WOLFWHOOP_WT05  # the vehicles plugin's named camera
from mononav_core.datasets import detect_format, read_recording
from mononav_core.datasets.mononav import (
    MonoNavWriter,
    depth_to_millimetres,
    read_mononav,
    read_pose_file,
)
from mononav_core.datasets.recording import DatasetWarning
from mononav_core.errors import InputError
from mononav_core.frames import mononav_pose_to_T_world_camera

SHARED = Path(__file__).resolve().parents[2] / "shared" / "datasets" / "mononav-demo-hallway"
from mononav_fixture import SMALL, _poses, write_sample  # noqa: E402,F401


def test_round_trip(tmp_path):
    images, depths = write_sample(tmp_path)
    assert detect_format(tmp_path) == "mononav"
    rec = read_mononav(tmp_path)
    assert rec.format == "mononav" and len(rec) == 4
    assert rec.camera == SMALL
    assert rec.depth_camera == SMALL  # not the Kinect default: read back from kinect-intrinsics.json
    for frame, T, image, depth in zip(rec, _poses(4), images, depths):
        np.testing.assert_allclose(frame.T_world_camera, T, atol=1e-12)
        got = frame.load_image()
        assert got.dtype == np.uint8 and got.shape == (48, 64, 3)
        assert np.abs(got.astype(int) - image.astype(int)).mean() < 3  # JPEG, RGB order kept
        d = frame.load_depth()
        assert d.dtype == np.float32
        assert np.all(np.isnan(d[0, :5]))
        ok = np.isfinite(depth)
        np.testing.assert_allclose(d[ok], depth[ok], atol=0.0006)  # millimetre quantisation
    assert [f.timestamp_s for f in rec] == [0.0, 0.25, 0.5, 0.75]


def test_written_files_follow_the_original_layout(tmp_path):
    import cv2

    images, _ = write_sample(tmp_path, n=1, camera=KINECT.scaled(64, 48))
    jpg = tmp_path / "crazyflie-rgb-images" / "crazyflie_frame-000000.rgb.jpg"
    bgr = cv2.imread(str(jpg))
    assert np.abs(bgr[..., ::-1].astype(int) - images[0].astype(int)).mean() < 3  # stored BGR
    pose = np.loadtxt(tmp_path / "crazyflie-poses" / "crazyflie_frame-000000.pose.txt")
    np.testing.assert_allclose(mononav_pose_to_T_world_camera(pose), _poses(1)[0], atol=1e-12)
    # The camera of a level, forward-looking body: optical axis along world x, i.e. RDF z.
    np.testing.assert_allclose(pose[:3, 2], [0, 0, 1], atol=1e-12)
    depth = np.load(tmp_path / "kinect-depth-images" / "kinect_frame-000000.depth.npy")
    assert depth.dtype == np.uint16 and depth[0, 0] == 0
    data = json.loads((tmp_path / "intrinsics.json").read_text())
    assert {"CameraMatrix", "DistortionCoefficients", "RMS"} <= set(data)


def test_kinect_default_camera_needs_no_extra_file(tmp_path):
    writer = MonoNavWriter(tmp_path)
    writer.write_intrinsics(WOLFWHOOP_WT05)
    writer.write_frame(0, np.zeros((480, 640, 3), np.uint8), np.eye(4))
    writer.write_kinect(0, np.zeros((480, 640, 3), np.uint8), np.ones((480, 640), np.float32), camera=KINECT)
    assert not (tmp_path / "kinect-intrinsics.json").exists()
    rec = read_mononav(tmp_path)
    assert rec.depth_camera == KINECT and rec.camera == WOLFWHOOP_WT05
    assert rec[0].timestamp_s == 0.0


def test_depth_to_millimetres_clips_and_marks_invalid():
    mm = depth_to_millimetres(np.array([[np.nan, -1.0, 0.0, 1.2345, 100.0]]))
    assert mm.tolist() == [[0, 0, 0, 1234, 65535]] or mm.tolist() == [[0, 0, 0, 1235, 65535]]


# -- malformed input ----------------------------------------------------------------------------


def _pose_path(folder, i=1):
    return folder / "crazyflie-poses" / f"crazyflie_frame-{i:06d}.pose.txt"


def _image_path(folder, i=1):
    return folder / "crazyflie-rgb-images" / f"crazyflie_frame-{i:06d}.rgb.jpg"


@pytest.mark.parametrize(
    "text, message",
    [
        ("1 0 0 0\n0 1 0 0\n0 0 1 x\n0 0 0 1\n", r"pose\.txt:3: expected 4 numbers, got '0 0 1 x'"),
        ("1 0 0 0\n0 1 0\n0 0 1 0\n0 0 0 1\n", r"pose\.txt:2: expected 4 numbers, got 3"),
        ("1 0 0 0\n0 1 0 0\n0 0 1 0\n", r"pose\.txt: expected a 4x4 matrix \(4 rows\), got 3 rows"),
        ("1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 2\n", r"pose\.txt:4: last row must be 0 0 0 1"),
        ("2 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n", r"rotation part is not orthonormal"),
        ("1 0 0 0\n0 1 0 0\n0 0 1 nan\n0 0 0 1\n", r"pose\.txt:3: NaN or inf"),
        ("", r"got 0 rows"),
    ],
)
def test_malformed_pose_names_file_and_line(tmp_path, text, message):
    write_sample(tmp_path, n=3, kinect=False)
    _pose_path(tmp_path).write_text(text)
    with pytest.raises(InputError, match=message) as info:
        read_mononav(tmp_path)
    assert "crazyflie_frame-000001.pose.txt" in str(info.value)
    with pytest.warns(DatasetWarning, match="crazyflie_frame-000001.pose.txt"):
        rec = read_mononav(tmp_path, lenient=True)
    assert [f.index for f in rec] == [0, 2] and len(rec.skipped) == 1


def test_read_pose_file_accepts_the_real_format(tmp_path):
    path = tmp_path / "p.txt"
    np.savetxt(path, np.eye(4), fmt="%.18e")
    np.testing.assert_array_equal(read_pose_file(path), np.eye(4))


def test_image_without_pose(tmp_path):
    write_sample(tmp_path, n=3, kinect=False)
    _pose_path(tmp_path).unlink()
    with pytest.raises(InputError, match=r"crazyflie_frame-000001\.rgb\.jpg: image without pose \(expected .*crazyflie_frame-000001\.pose\.txt\)"):
        read_mononav(tmp_path)
    with pytest.warns(DatasetWarning):
        assert [f.index for f in read_mononav(tmp_path, lenient=True)] == [0, 2]


def test_pose_without_image(tmp_path):
    write_sample(tmp_path, n=3, kinect=False)
    _image_path(tmp_path, 2).unlink()
    with pytest.raises(InputError, match=r"crazyflie_frame-000002\.pose\.txt: pose without image"):
        read_mononav(tmp_path)
    with pytest.warns(DatasetWarning):
        assert [f.index for f in read_mononav(tmp_path, lenient=True)] == [0, 1]


def test_unreadable_image_strict_on_load_lenient_skipped(tmp_path):
    write_sample(tmp_path, n=3, kinect=False)
    _image_path(tmp_path).write_bytes(b"not a jpeg")
    rec = read_mononav(tmp_path)  # strict: images load lazily
    with pytest.raises(InputError, match=r"crazyflie_frame-000001\.rgb\.jpg: unreadable image"):
        rec[1].load_image()
    with pytest.raises(InputError, match=r"crazyflie_frame-000001\.rgb\.jpg: unreadable image"):
        read_mononav(tmp_path, check_images=True)
    with pytest.warns(DatasetWarning, match="unreadable"):
        assert [f.index for f in read_mononav(tmp_path, lenient=True)] == [0, 2]


def test_missing_folders_and_intrinsics(tmp_path):
    with pytest.raises(InputError, match="dataset folder not found"):
        read_mononav(tmp_path / "nope")
    with pytest.raises(InputError, match=r"not a MonoNav dataset \(no crazyflie-rgb-images/ folder\)"):
        read_mononav(tmp_path)
    with pytest.raises(InputError, match="not a recognised dataset"):
        read_recording(tmp_path)
    write_sample(tmp_path, n=2, kinect=False)
    (tmp_path / "intrinsics.json").unlink()
    with pytest.raises(InputError, match=r"intrinsics\.json: missing"):
        read_mononav(tmp_path)
    (tmp_path / "intrinsics.json").write_text("{not json")
    with pytest.raises(InputError, match=r"intrinsics\.json: not a MonoNav intrinsics\.json"):
        read_mononav(tmp_path)


def test_malformed_depth_and_timestamps(tmp_path):
    write_sample(tmp_path, n=2)
    np.save(tmp_path / "kinect-depth-images" / "kinect_frame-000001.depth.npy", np.zeros((4, 4, 2), np.float32))
    rec = read_mononav(tmp_path)
    with pytest.raises(InputError, match=r"kinect_frame-000001\.depth\.npy: expected a 2-D integer array of millimetres"):
        rec[1].load_depth()
    (tmp_path / "crazyflie-timestamps.txt").write_text("000000 0.0\n000001 zero\n")
    with pytest.raises(InputError, match=r"crazyflie-timestamps\.txt:2: expected 'INDEX SECONDS'"):
        read_mononav(tmp_path)


def test_frames_sorted_by_index_and_gaps_reported(tmp_path):
    writer = MonoNavWriter(tmp_path)
    writer.write_intrinsics(SMALL)
    for i in (7, 2, 3):
        writer.write_frame(i, np.zeros((48, 64, 3), np.uint8), np.eye(4))
    rec = read_mononav(tmp_path, frame_period_s=0.5)
    assert [f.index for f in rec] == [2, 3, 7]
    assert [f.timestamp_s for f in rec] == [1.0, 1.5, 3.5]
    assert rec.info["index_gaps"] == [7]
    assert not rec.has_depth


def test_writer_rejects_bad_input(tmp_path):
    writer = MonoNavWriter(tmp_path)
    with pytest.raises(ValueError, match="HxWx3 uint8"):
        writer.write_frame(0, np.zeros((4, 4), np.uint8), np.eye(4))
    with pytest.raises(ValueError, match="rigid"):
        writer.write_frame(0, np.zeros((4, 4, 3), np.uint8), np.ones((4, 4)))


@pytest.mark.shared_data
def test_demo_hallway_reads():
    if not SHARED.is_dir():
        pytest.skip(f"shared dataset not present at {SHARED}")
    rec = read_mononav(SHARED)
    assert len(rec) == 91 and rec.camera == WOLFWHOOP_WT05
    p = rec.positions_world_m()
    # README: height about 1.0 m, about 6 m forward, then a left turn (left = +y in our world).
    assert np.all(np.abs(p[:, 2] - 1.0) < 0.2)
    assert 5.0 < p[-1, 0] < 7.0 and p[-1, 1] > 3.5
    assert rec[0].load_image().shape == (480, 640, 3)
