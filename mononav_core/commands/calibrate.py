"""``mononav calibrate``: camera calibration from chessboard images, written as intrinsics.json.

OpenCV calibration with the radial-tangential model (cv2.calibrateCamera: k1 k2 p1 p2 k3, the
MonoNav default) or the fisheye model (cv2.fisheye.calibrate: k1..k4). ``--check`` repeats the
procedure of the original's transform step on the result: the images are retargeted
(undistorted and re-projected) to the target camera the depth network expects, calibrated
again, and the recovered intrinsics are compared with the target's. A good calibration gives
back the target focal length and principal point and near-zero distortion.
"""

from __future__ import annotations

import argparse
import glob
import logging
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Optional, Sequence, TypeVar

import numpy as np

from ..errors import InputError

if TYPE_CHECKING:
    from ..camera import CameraModel, FisheyeCamera, PinholeCamera, RadTanCamera
    from ..cli import CommandSet

_T = TypeVar("_T", int, float)

log = logging.getLogger(__name__)

MIN_VIEWS = 3  # fewer views leave the intrinsics under-determined
_SUBPIX_CRITERIA = (3, 100, 1e-4)  # cv2.TERM_CRITERIA_EPS | MAX_ITER, 100 iterations, 1e-4 px


@dataclass(frozen=True)
class CalibrationResult:
    camera: RadTanCamera | FisheyeCamera
    rms_px: float
    used: tuple[str, ...]  # images where the board was found
    rejected: tuple[str, ...]  # images without a detected board


def board_points(cols: int, rows: int, square_m: float) -> np.ndarray:
    """(cols*rows, 3) float32 inner-corner positions on the board plane (z = 0), OpenCV order."""
    grid = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2)
    return np.hstack([grid * square_m, np.zeros((len(grid), 1))]).astype(np.float32)


def detect_corners(image_rgb_or_gray: np.ndarray, cols: int, rows: int) -> Optional[np.ndarray]:
    """(cols*rows, 1, 2) float32 sub-pixel inner corners, or None when the board is not found."""
    import cv2

    gray = image_rgb_or_gray if image_rgb_or_gray.ndim == 2 else cv2.cvtColor(image_rgb_or_gray, cv2.COLOR_RGB2GRAY)
    found, corners = cv2.findChessboardCorners(
        gray, (cols, rows), flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    )
    if not found:
        return None
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_MAX_ITER, _SUBPIX_CRITERIA[1], _SUBPIX_CRITERIA[2])
    refined = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1), criteria)
    return np.asarray(refined, dtype=np.float32).reshape(-1, 1, 2)


def calibrate_images(
    images: Sequence[np.ndarray],
    names: Sequence[str],
    cols: int,
    rows: int,
    square_m: float,
    model: str = "radtan",
) -> CalibrationResult:
    """Detect the board in every image and calibrate ``model`` from the views where it was found."""
    import cv2

    from ..camera import FisheyeCamera, RadTanCamera

    if model not in ("radtan", "fisheye"):
        raise ValueError(f"--model: expected radtan or fisheye, got {model!r}")
    shapes = {im.shape[:2] for im in images}
    if len(shapes) != 1:
        raise InputError(f"calibration images differ in size: {sorted(shapes)}; use images of one camera mode")
    height, width = shapes.pop()
    objp = board_points(cols, rows, square_m)
    object_points, image_points, used, rejected = [], [], [], []
    for image, name in zip(images, names):
        corners = detect_corners(image, cols, rows)
        if corners is None:
            rejected.append(name)
            continue
        object_points.append(objp)
        image_points.append(corners)
        used.append(name)
    if len(used) < MIN_VIEWS:
        raise InputError(
            f"chessboard with {cols}x{rows} inner corners found in {len(used)} of {len(images)} images; "
            f"need at least {MIN_VIEWS} (check --cols/--rows: they count inner corners)"
        )
    if model == "radtan":
        rms, K, dist, _, _ = cv2.calibrateCamera(object_points, image_points, (width, height), None, None)
        d = np.ravel(dist)
        camera: RadTanCamera | FisheyeCamera = RadTanCamera(width, height, K[0, 0], K[1, 1], K[0, 2], K[1, 2], k1=d[0], k2=d[1], p1=d[2], p2=d[3], k3=d[4])
    else:
        flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
        criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-9)
        obj = [o.reshape(-1, 1, 3).astype(np.float64) for o in object_points]
        img = [p.reshape(-1, 1, 2).astype(np.float64) for p in image_points]
        try:
            rms, K, D, _, _ = cv2.fisheye.calibrate(obj, img, (width, height), np.eye(3), np.zeros((4, 1)), flags=flags, criteria=criteria)
        except cv2.error as exc:
            raise InputError(f"fisheye calibration failed (ill-conditioned views; use more varied board poses): {str(exc).splitlines()[-1]}") from None
        d = np.ravel(D)
        camera = FisheyeCamera(width, height, K[0, 0], K[1, 1], K[0, 2], K[1, 2], k1=d[0], k2=d[1], k3=d[2], k4=d[3])
    return CalibrationResult(camera, float(rms), tuple(used), tuple(rejected))


def new_camera_matrix(camera: RadTanCamera | FisheyeCamera, alpha: float = 1.0) -> tuple[np.ndarray, list[int]]:
    """The MonoNav file's NewCameraMatrix and ROI (cv2.getOptimalNewCameraMatrix, all pixels kept)."""
    import cv2

    size = (camera.width, camera.height)
    if camera.model == "fisheye":
        K_new = cv2.fisheye.estimateNewCameraMatrixForUndistortRectify(camera.K, camera.distortion, size, np.eye(3), balance=alpha)
        return K_new, [0, 0, camera.width, camera.height]
    K_new, roi = cv2.getOptimalNewCameraMatrix(camera.K, camera.distortion, size, alpha, size)
    return K_new, [int(v) for v in roi]


def check_against_target(
    images: Sequence[np.ndarray], names: Sequence[str], camera: CameraModel, target: PinholeCamera, cols: int, rows: int, square_m: float
) -> dict[str, Any]:
    """Retarget the images to ``target`` and calibrate them again (radtan): how close they come."""
    from ..retarget import Retargeter

    retargeter = Retargeter(camera, target)
    views = [retargeter.remap(im) for im in images]
    again = calibrate_images(views, names, cols, rows, square_m, model="radtan")
    cam = again.camera
    return {
        "target": {"fx": target.fx, "fy": target.fy, "cx": target.cx, "cy": target.cy, "width": target.width, "height": target.height},
        "recovered": {"fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy, "distortion": [float(v) for v in cam.distortion]},
        "fx_error_pct": 100.0 * (cam.fx - target.fx) / target.fx,
        "fy_error_pct": 100.0 * (cam.fy - target.fy) / target.fy,
        "cx_error_px": cam.cx - target.cx,
        "cy_error_px": cam.cy - target.cy,
        "rms_px": again.rms_px,
        "views_used": len(again.used),
    }


# -- command ---------------------------------------------------------------------------------------


def _expand(patterns: Sequence[str]) -> list[Path]:
    files: list[Path] = []
    for pattern in patterns:
        matches = sorted(glob.glob(pattern)) if any(c in pattern for c in "*?[") else [pattern]
        if not matches:
            raise InputError(f"{pattern}: no files match")
        for m in matches:
            p = Path(m)
            if p.is_dir():
                files += sorted(q for q in p.iterdir() if q.suffix.lower() in (".jpg", ".jpeg", ".png", ".bmp"))
            else:
                files.append(p)
    return files


def _target_camera(name: str) -> PinholeCamera:
    from ..camera import camera_from_spec, camera_names, load_intrinsics_json

    path = Path(name)
    if path.suffix == ".json":
        try:
            return load_intrinsics_json(path).pinhole()
        except ValueError as exc:
            raise InputError(str(exc)) from None
    try:
        return camera_from_spec(name, "--target").pinhole()
    except ValueError as exc:
        raise InputError(f"{exc} or an intrinsics .json file (named: {', '.join(camera_names())})") from None


def _positive(kind: type[_T]) -> Callable[[str], _T]:
    def parse(text: str) -> _T:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a positive {kind.__name__}, got {text!r}") from None
        if not value > 0:
            raise argparse.ArgumentTypeError(f"expected a positive {kind.__name__}, got {text!r}")
        return value

    return parse


def run_calibrate(args: argparse.Namespace) -> int:
    from ..camera import save_intrinsics_json
    from ..datasets.recording import read_rgb

    if args.cols < 2 or args.rows < 2:
        raise InputError(f"--cols/--rows: a chessboard needs at least 2x2 inner corners, got {args.cols}x{args.rows}")
    files = _expand(args.images)
    if not files:
        raise InputError("no calibration images given")
    images = [read_rgb(f) for f in files]
    names = [str(f) for f in files]
    square_m = args.square_mm / 1000.0
    result = calibrate_images(images, names, args.cols, args.rows, square_m, model=args.model)
    for name in result.rejected:
        log.warning("%s: chessboard not found, image not used", name)
    cam = result.camera
    K_new, roi = new_camera_matrix(cam)
    output = Path(args.output)
    output.parent.mkdir(parents=True, exist_ok=True)
    extra: dict[str, Any] = {"NewCameraMatrix": K_new.tolist(), "ROI": roi, "Images": len(result.used)}
    report = None
    if args.check:
        report = check_against_target(images, names, cam, _target_camera(args.target), args.cols, args.rows, square_m)
        extra["Check"] = report
    save_intrinsics_json(cam, output, rms=result.rms_px, extra=extra)
    dist = " ".join(f"{v:.5f}" for v in cam.distortion)
    print(
        f"{cam.model}: fx={cam.fx:.3f} fy={cam.fy:.3f} cx={cam.cx:.3f} cy={cam.cy:.3f} distortion=[{dist}] "
        f"RMS={result.rms_px:.4f} px from {len(result.used)}/{len(files)} images"
    )
    if report is not None:
        rec = report["recovered"]
        print(
            f"check ({args.target}): retargeted images calibrate to fx={rec['fx']:.3f} ({report['fx_error_pct']:+.3f}%) "
            f"fy={rec['fy']:.3f} ({report['fy_error_pct']:+.3f}%) cx={rec['cx']:.3f} ({report['cx_error_px']:+.3f} px) "
            f"cy={rec['cy']:.3f} ({report['cy_error_px']:+.3f} px) k1={rec['distortion'][0]:+.4f} "
            f"RMS={report['rms_px']:.4f} px from {report['views_used']} images"
        )
    print(f"wrote {output}")
    return 0


def add_command(subparsers: CommandSet) -> None:
    p = subparsers.add_parser(
        "calibrate",
        help="calibrate a camera from chessboard images and write intrinsics.json",
        description="OpenCV chessboard calibration written in the MonoNav intrinsics.json format.",
    )
    p.add_argument("images", nargs="+", help="image files, folders or glob patterns")
    p.add_argument("--board", choices=["chessboard"], default="chessboard", help="calibration target (chessboard)")
    p.add_argument("--cols", type=int, required=True, help="inner corners along a row (OpenCV patternSize width)")
    p.add_argument("--rows", type=int, required=True, help="inner corners along a column (OpenCV patternSize height)")
    p.add_argument("--square-mm", type=_positive(float), required=True, help="side of one square in millimetres")
    p.add_argument("--model", choices=["radtan", "fisheye"], default="radtan", help="distortion model (default radtan)")
    p.add_argument("--output", default="intrinsics.json", help="file to write (default intrinsics.json)")
    p.add_argument("--check", action="store_true", help="retarget the images to --target and calibrate again")
    p.add_argument("--target", default="kinect", help="camera for --check: a named camera (kinect) or an intrinsics .json")
    p.set_defaults(func=run_calibrate)
