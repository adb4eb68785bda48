"""TUM RGB-D reading on a fixture written here, with rgb, depth and poses at unaligned times."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from mononav_core.camera import KINECT
from mononav_core.datasets import detect_format, read_recording
from mononav_core.datasets.recording import DatasetWarning
from mononav_core.datasets.tum import read_tum
from mononav_core.errors import InputError
from mononav_core.frames import T_BODY_CAMERA_FORWARD
from mononav_core.geometry import invert
from tum_fixture import H, RGB_PERIOD, SMALL, T0, W, depth_value, true_pose_tum, write_tum  # noqa: E402,F401


def test_association_depth_and_interpolated_poses(tmp_path):
    write_tum(tmp_path)
    assert detect_format(tmp_path) == "tum"
    rec = read_recording(tmp_path, world="tum")
    assert rec.format == "tum" and len(rec) == 6
    assert rec.camera == SMALL  # from the folder's intrinsics.json
    for i, frame in enumerate(rec):
        assert frame.timestamp_s == pytest.approx(i * RGB_PERIOD, abs=1e-6)
        # Interpolated between 10 ms ground-truth samples: within mm of the true pose.
        T_true = true_pose_tum(T0 + i * RGB_PERIOD)
        np.testing.assert_allclose(frame.T_world_camera[:3, 3], T_true[:3, 3], atol=2e-4)
        np.testing.assert_allclose(frame.T_world_camera[:3, :3], T_true[:3, :3], atol=2e-4)
        depth = frame.load_depth()
        assert depth.dtype == np.float32 and np.isnan(depth[0, 0])
        assert depth[5, 5] == pytest.approx(depth_value(i), abs=1e-4)  # the matching depth image
        image = frame.load_image()
        assert tuple(image[0, 0]) == (200, 20, 10 * i)  # RGB order
    assert rec.has_depth and rec.depth_camera == rec.camera


def test_default_camera_is_the_ros_default(tmp_path):
    write_tum(tmp_path, intrinsics=False)
    assert read_tum(tmp_path).camera == KINECT


def test_first_camera_world(tmp_path):
    write_tum(tmp_path)
    rec = read_tum(tmp_path)
    np.testing.assert_allclose(rec[0].T_world_camera, T_BODY_CAMERA_FORWARD, atol=1e-9)
    # Relative motion is the mocap's, expressed from the first camera.
    T_rel_true = invert(true_pose_tum(T0)) @ true_pose_tum(T0 + 3 * RGB_PERIOD)
    T_rel = invert(rec[0].T_world_camera) @ rec[3].T_world_camera
    np.testing.assert_allclose(T_rel, T_rel_true, atol=3e-4)


def test_frames_outside_the_max_difference_are_dropped(tmp_path):
    write_tum(tmp_path, depth_offset_s=0.016)
    rec = read_tum(tmp_path)
    assert len(rec) == 6 and rec[2].load_depth()[5, 5] == pytest.approx(depth_value(2), abs=1e-4)
    with pytest.raises(InputError, match=r"no frame could be associated \(0 without a pose and 6 without depth within 0.01 s\)"):
        read_tum(tmp_path, max_difference_s=0.01)


def test_one_depth_image_never_serves_two_frames(tmp_path):
    # Depth 30 ms after each colour frame: the previous depth image (3 ms before) is nearer.
    write_tum(tmp_path, depth_offset_s=0.03)
    rec = read_tum(tmp_path)
    # Frame 0 has no unused depth within 20 ms; frames 1.. get the depth image before them.
    assert len(rec) == 5 and rec.info["dropped_no_depth"] == 1
    assert [round(float(f.load_depth()[5, 5]), 3) for f in rec] == [depth_value(i) for i in range(5)]


def test_frames_without_ground_truth_are_dropped(tmp_path):
    write_tum(tmp_path, n=4)
    lines = (tmp_path / "groundtruth.txt").read_text().splitlines()
    keep = [l for l in lines if l.startswith("#") or float(l.split()[0]) < T0 + 1.5 * RGB_PERIOD]
    (tmp_path / "groundtruth.txt").write_text("\n".join(keep) + "\n")
    rec = read_tum(tmp_path)
    assert len(rec) == 2 and rec.info["dropped_no_pose"] == 2


@pytest.mark.parametrize(
    "file, bad_line, message",
    [
        ("rgb.txt", "1305031102.5 rgb/a.png extra\n", r"rgb\.txt:\d+: expected 2 fields, got 3"),
        ("rgb.txt", "soon rgb/a.png\n", r"rgb\.txt:\d+: could not convert string to float"),
        ("groundtruth.txt", "1305031102.3 1 2 3 0 0 0\n", r"groundtruth\.txt:\d+: expected 8 fields, got 7"),
        ("groundtruth.txt", "1305031102.3 1 2 3 0 0 0 0.5\n", r"groundtruth\.txt: pose at t=1305031102.300000: quaternion .* not unit length"),
    ],
)
def test_malformed_lines(tmp_path, file, bad_line, message):
    write_tum(tmp_path)
    with open(tmp_path / file, "a") as f:
        f.write(bad_line)
    with pytest.raises(InputError, match=message):
        read_tum(tmp_path)
    with pytest.warns(DatasetWarning):
        assert len(read_tum(tmp_path, lenient=True)) == 6


def test_missing_and_unreadable_files(tmp_path):
    write_tum(tmp_path)
    first_rgb = sorted((tmp_path / "rgb").iterdir())[2]
    first_rgb.unlink()
    with pytest.raises(InputError, match=rf"rgb\.txt: t=\d+\.\d+: image .*{first_rgb.name} missing"):
        read_tum(tmp_path)
    with pytest.warns(DatasetWarning):
        assert len(read_tum(tmp_path, lenient=True)) == 5
    first_rgb.write_bytes(b"garbage")
    with pytest.warns(DatasetWarning, match="unreadable"):
        assert len(read_tum(tmp_path, lenient=True)) == 5
    with pytest.raises(InputError, match="unreadable image"):
        read_tum(tmp_path)[2].load_image()
    depth_file = sorted((tmp_path / "depth").iterdir())[1]
    depth_file.write_bytes(b"garbage")
    with pytest.raises(InputError, match=rf"{depth_file.name}: unreadable depth image"):
        read_tum(tmp_path)[1].load_depth()
    cv2.imwrite(str(depth_file), np.zeros((H, W, 3), np.uint8))
    with pytest.raises(InputError, match="expected a single-channel 16-bit depth PNG"):
        read_tum(tmp_path)[1].load_depth()
    (tmp_path / "groundtruth.txt").unlink()
    with pytest.raises(InputError, match=r"groundtruth\.txt: missing"):
        read_tum(tmp_path)
