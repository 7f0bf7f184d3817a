"""The camera frame every perception function consumes, and the camera model behind it."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from perception.task import WORKSPACE_HALF_EXTENT

BACKGROUND_ID = 0
"""Instance id of every pixel that shows no object (table, floor, nothing)."""


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels (OpenCV convention: x right, y down, z forward)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def scaled(self, width: int, height: int) -> CameraIntrinsics:
        """The same lens at another image size (for cheap, low-resolution virtual views)."""
        sx, sy = width / self.width, height / self.height
        return CameraIntrinsics(width, height, self.fx * sx, self.fy * sy,
                                (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5)


# RealSense D435 colour stream at 640x480 (about 55 x 43 degrees field of view).
REALSENSE_D435 = CameraIntrinsics(width=640, height=480, fx=615.0, fy=615.0, cx=319.5, cy=239.5)


@dataclass(frozen=True)
class Frame:
    """One RGB-D observation with instance segmentation.

    `depth` is z-depth in metres along the optical axis, 0 where the sensor got no return.
    `instance` holds object ids (>0) or BACKGROUND_ID. `cam_to_world` is the 4x4 pose of the
    optical frame in the world (OpenCV axes). `target_id` names the object being searched for;
    its pixels may be absent (fully occluded).
    """

    rgb: np.ndarray
    depth: np.ndarray
    instance: np.ndarray
    intrinsics: CameraIntrinsics
    cam_to_world: np.ndarray
    target_id: int
    meta: dict = field(default_factory=dict, compare=False)

    def target_mask(self) -> np.ndarray:
        """Boolean mask of the target's visible pixels."""
        return self.instance == self.target_id

    def visible_ids(self) -> list[int]:
        """Ids of the objects with at least one visible pixel, ascending."""
        ids = np.unique(self.instance)
        return [int(i) for i in ids if i != BACKGROUND_ID]

    def camera_position(self) -> np.ndarray:
        """The optical centre in world coordinates."""
        return self.cam_to_world[:3, 3].copy()

    def subsampled(self, step: int) -> Frame:
        """Every `step`-th pixel in each direction, with the intrinsics that match exactly."""
        if step == 1:
            return self
        k = self.intrinsics
        h, w = self.depth[::step, ::step].shape
        lens = CameraIntrinsics(w, h, k.fx / step, k.fy / step, k.cx / step, k.cy / step)
        return Frame(self.rgb[::step, ::step], self.depth[::step, ::step], self.instance[::step, ::step], lens,
                     self.cam_to_world, self.target_id, dict(self.meta))

    def pixel_rays(self) -> np.ndarray:
        """(H, W, 3) camera-frame ray directions with z = 1, so depth * ray is the camera-frame point."""
        return pixel_rays(self.intrinsics)

    def points_world(self, mask: np.ndarray | None = None, stride: int = 1) -> np.ndarray:
        """World points (N, 3, float32) of every `stride`-th pixel (each way) with a depth return, and inside
        `mask` (full size) if given, in row-major pixel order: the one back-projection of the package."""
        depth = self.depth[::stride, ::stride]
        valid = depth > 0
        if mask is not None:
            valid &= mask[::stride, ::stride]
        rays = self.pixel_rays()[::stride, ::stride][valid].astype(np.float32)
        d = depth[valid].astype(np.float32)
        rot, trans = self.cam_to_world[:3, :3], self.cam_to_world[:3, 3]
        # float32 halves the memory traffic of every later test; mm precision needs far less.
        # Elementwise instead of an (N, 3) @ (3, 3) product: BLAS threads cost more than they save here.
        return np.stack([trans[i] + d * (rot[i, 0] * rays[:, 0] + rot[i, 1] * rays[:, 1] + rot[i, 2])
                         for i in range(3)], axis=1).astype(np.float32)


_RAY_CACHE: dict[CameraIntrinsics, np.ndarray] = {}


def rays_to_table(origin: np.ndarray, directions: np.ndarray,
                  half_width: float = WORKSPACE_HALF_EXTENT) -> tuple[np.ndarray, np.ndarray]:
    """Where rays from `origin` along (N, 3) world `directions` meet the table plane z = 0: (N, 2) x, y,
    and whether each meets it ahead of the origin inside the workspace."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t = -origin[2] / directions[:, 2]
        xy = origin[:2] + t[:, None] * directions[:, :2]
    return xy, (t > 0) & np.all(np.abs(xy) <= half_width, axis=1)


def pixel_rays(intrinsics: CameraIntrinsics) -> np.ndarray:
    """(H, W, 3) camera-frame directions through each pixel centre, z component 1 (cached per lens)."""
    rays = _RAY_CACHE.get(intrinsics)
    if rays is None:
        u, v = np.meshgrid(np.arange(intrinsics.width, dtype=np.float64),
                           np.arange(intrinsics.height, dtype=np.float64))
        rays = np.stack([(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy,
                         np.ones_like(u)], axis=-1)
        rays.setflags(write=False)
        _RAY_CACHE[intrinsics] = rays
    return rays


def ring_view(centre: np.ndarray, azimuth: float, elevation: float, distance: float) -> np.ndarray:
    """4x4 cam_to_world of a camera `distance` from `centre`, at `azimuth` (radians from +x) and `elevation`
    (radians above the horizontal), looking at `centre`."""
    centre = np.asarray(centre, dtype=np.float64)
    eye = centre + distance * np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                                        np.sin(elevation)])
    return look_at(eye, centre)


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = np.array([0.0, 0.0, 1.0])) -> np.ndarray:
    """4x4 cam_to_world (OpenCV axes) of a camera at `eye` whose optical axis points at `target`."""
    eye, target = np.asarray(eye, dtype=np.float64), np.asarray(target, dtype=np.float64)
    z = target - eye
    z /= np.linalg.norm(z)
    up = np.asarray(up, dtype=np.float64)
    if abs(float(np.dot(z, up))) > 0.999:  # looking straight down: any horizontal up works
        up = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(z, up)  # image x (right); y = z × x points image-down, toward -up
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, y, z, eye
    return pose
