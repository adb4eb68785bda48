"""Camera models: pinhole, OpenCV radial-tangential (k1 k2 p1 p2 k3), OpenCV fisheye (equidistant).

Pixel convention (OpenCV): integer pixel coordinates are pixel centres, so the centre of a
640x480 image is (319.5, 239.5). Points are in the optical camera frame (RDF: x right,
y down, z forward). ``unproject`` returns unit rays; ``project`` returns NaN pixels for
points the model cannot image (behind the camera, or past the radius where the distortion
polynomial stops being monotonic and the mapping folds over).

This module is the public entry point; the code lives in one module per concept:
``camera_models`` (the models, their projection and distortion, KINECT), ``camera_specs``
(named cameras, the ``mononav.cameras`` entry points, cameras given in a config) and
``camera_intrinsics`` (MonoNav ``intrinsics.json`` files).
"""

from __future__ import annotations

from .camera_intrinsics import load_intrinsics_json, save_intrinsics_json
from .camera_models import (KINECT, KINECT_HALF, MAX_CAMERA_PIXELS, MAX_CAMERA_SIDE_PX, MAX_DISTORTION,  # noqa: F401
                            MAX_FOCAL_PX, MAX_PRINCIPAL_POINT_PX, CameraModel, FisheyeCamera, PinholeCamera,
                            RadTanCamera)
from .camera_specs import (CAMERA_GROUP, NAMED_CAMERAS, CameraSpec, camera_from_dict, camera_from_spec, camera_names,
                           named_camera)

__all__ = ["PinholeCamera", "RadTanCamera", "FisheyeCamera", "CameraModel", "KINECT", "KINECT_HALF",
           "NAMED_CAMERAS", "CAMERA_GROUP", "CameraSpec", "camera_names", "named_camera", "camera_from_spec",
           "camera_from_dict", "load_intrinsics_json", "save_intrinsics_json"]
