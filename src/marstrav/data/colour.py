"""Point colours from the time-nearest camera frame, and the image as stored.

The paper's points are (x, y, z, r, g, b). A point gets the colour of the pixel it
projects to in the camera frame nearest in time to its scan; the rover moves between
the scan stamp t0 and the image stamp t_c, so the point goes through the camera pose
at t_c seen from the base at t0:

    p_optical = (T_b(t0)_b(tc) T_base_optical)^-1 p_base(t0)

then the pinhole model of CameraInfo (K, and D where it is not zero). Pixel (row, col)
is centred at (v, u) = (row, col) (the ROS/OpenCV convention: cx = (W - 1) / 2 for a
centred principal point), so a point colours from pixel round(u), round(v) when
-0.5 <= u < W - 0.5 and -0.5 <= v < H - 0.5 and it lies in front of the camera. Every
other point gets zero colour and colour_valid 0 (ARCHITECTURE: points outside the camera).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from marstrav.errors import InputError
from marstrav.io.bags import CameraFrame, CameraInfo
from marstrav.odometry.trajectory import invert_transforms

# Distortion models cv2.projectPoints evaluates (plumb_bob: k1 k2 p1 p2 k3).
POLYNOMIAL_MODELS = ("plumb_bob", "rational_polynomial")
# A distortion polynomial folds back far outside its calibrated field: points whose
# undistorted pixel lies more than this fraction of the image beyond its border stay uncoloured.
_DISTORTION_MARGIN = 0.5


@dataclass(frozen=True)
class Camera:
    """Intrinsics (CameraInfo) and mount (T_base_optical from /tf_static) of one camera."""

    K: np.ndarray  # (3, 3)
    D: np.ndarray  # (n,) distortion coefficients; all zero for a rectified / ideal camera
    distortion_model: str
    width_px: int
    height_px: int
    T_base_optical: np.ndarray  # (4, 4); optical frame: z forward, x right, y down

    @classmethod
    def from_info(cls, info: CameraInfo, T_base_optical: np.ndarray, source=None) -> Camera:
        D = np.asarray(info.D, dtype=np.float64)
        if np.any(D != 0) and info.distortion_model not in POLYNOMIAL_MODELS:
            raise InputError(
                source,
                f"camera distortion model {info.distortion_model!r} with non-zero D is not "
                f"supported (supported: {', '.join(POLYNOMIAL_MODELS)}, or D = 0)",
            )
        return cls(
            np.asarray(info.K, dtype=np.float64),
            D,
            info.distortion_model,
            int(info.width),
            int(info.height),
            np.asarray(T_base_optical, dtype=np.float64),
        )

    @property
    def distorted(self) -> bool:
        return bool(np.any(self.D != 0))


def to_optical(points_base: np.ndarray, T_base_optical: np.ndarray) -> np.ndarray:
    """(n, 3) points in the optical frame of a camera whose pose in the base frame is given."""
    T = invert_transforms(np.asarray(T_base_optical, dtype=np.float64))
    return np.asarray(points_base, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]


def pinhole_pixels(points_optical: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(u, v) = (fx x / z + cx, fy y / z + cy); callers keep only z > 0."""
    z = points_optical[:, 2]
    safe_z = np.where(z > 0, z, 1.0)  # the values at z <= 0 are discarded by the caller
    u = K[0, 0] * points_optical[:, 0] / safe_z + K[0, 1] * points_optical[:, 1] / safe_z + K[0, 2]
    v = K[1, 1] * points_optical[:, 1] / safe_z + K[1, 2]
    return u, v


def distorted_pixels(points_optical: np.ndarray, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """(u, v) through the camera's polynomial distortion (cv2.projectPoints)."""
    import cv2

    if len(points_optical) == 0:
        return np.zeros(0), np.zeros(0)
    uv, _ = cv2.projectPoints(points_optical.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), camera.K, camera.D)
    return uv[:, 0, 0], uv[:, 0, 1]


def _inside(u: np.ndarray, v: np.ndarray, width: int, height: int, margin: float = 0.0) -> np.ndarray:
    mu, mv = margin * width, margin * height
    return (u >= -0.5 - mu) & (u < width - 0.5 + mu) & (v >= -0.5 - mv) & (v < height - 0.5 + mv)


def project_points(
    points_base: np.ndarray, camera: Camera, T_base_optical: np.ndarray, min_depth_m: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(row, col, valid) of each point: its pixel in the camera at pose T_base_optical.

    valid: in front of the camera (depth > min_depth_m) and inside the image. row and col
    are 0 where not valid.
    """
    optical = to_optical(points_base, T_base_optical)
    in_front = optical[:, 2] > min_depth_m
    u, v = pinhole_pixels(optical, camera.K)
    if camera.distorted:
        near_image = in_front & _inside(u, v, camera.width_px, camera.height_px, _DISTORTION_MARGIN)
        u, v = distorted_pixels(optical, camera)
        in_front = near_image
    valid = in_front & _inside(u, v, camera.width_px, camera.height_px)
    col = np.where(valid, np.floor(u + 0.5), 0).astype(np.intp)
    row = np.where(valid, np.floor(v + 0.5), 0).astype(np.intp)
    return row, col, valid


def point_colours(
    points_base: np.ndarray, rgb: np.ndarray, camera: Camera, T_b0_bc: np.ndarray, min_depth_m: float
) -> np.ndarray:
    """(n, 4) float32 r, g, b in [0, 1] and colour_valid (1 or 0) of points in base_link at t0.

    rgb: the image (H, W, 3) uint8 at t_c; T_b0_bc: the base at t_c seen from the base at
    t0 (`frames.motion_since`), the rover's motion between scan and image.
    """
    row, col, valid = project_points(points_base, camera, T_b0_bc @ camera.T_base_optical, min_depth_m)
    colours = np.zeros((len(valid), 4), dtype=np.float32)
    colours[valid, :3] = rgb[row[valid], col[valid]].astype(np.float32) / np.float32(255.0)
    colours[valid, 3] = 1.0
    return colours


class TimeNearest:
    """From a time-ordered stream, the item nearest in time to each of rising query stamps.

    Holds two items (the last at or before the query, the first after it), so a long
    camera stream is decoded once and never kept whole in memory. Ties go to the earlier.
    """

    def __init__(self, items: Iterable[CameraFrame]) -> None:
        self._items: Iterator[CameraFrame] = iter(items)
        self._before: CameraFrame | None = None
        self._after: CameraFrame | None = next(self._items, None)
        self.empty = self._after is None

    def nearest(self, stamp_ns: int) -> CameraFrame | None:
        while self._after is not None and self._after.stamp_ns <= stamp_ns:
            self._before, self._after = self._after, next(self._items, None)
        candidates = [item for item in (self._before, self._after) if item is not None]
        if not candidates:
            return None
        return min(candidates, key=lambda item: abs(item.stamp_ns - stamp_ns))


def stored_image(rgb: np.ndarray, image_hw: tuple[int, int]) -> np.ndarray:
    """The image as the dataset stores it: resized to image_hw (cv2 INTER_AREA) if it differs."""
    if rgb.shape[:2] == tuple(image_hw):
        return np.ascontiguousarray(rgb, dtype=np.uint8)
    import cv2

    return cv2.resize(rgb, (int(image_hw[1]), int(image_hw[0])), interpolation=cv2.INTER_AREA)
