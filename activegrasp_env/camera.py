"""Rendering an RGB-D view (colour, metric depth, target mask) from an OpenCV camera pose."""
from __future__ import annotations

import numpy as np
import pybullet as p

from .config import CameraConfig
from .geometry import invert
from .types import CameraIntrinsics, RGBDView

# OpenCV camera (x right, y down, z forward) -> OpenGL camera (x right, y up, z backward).
_CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


def view_matrix(world_from_camera: np.ndarray) -> list[float]:
    """PyBullet (OpenGL, column-major) view matrix of an OpenCV world-from-camera pose."""
    gl_from_world = _CV_TO_GL @ invert(world_from_camera)
    return gl_from_world.T.reshape(-1).tolist()


def projection_matrix(k: CameraIntrinsics, near: float, far: float) -> list[float]:
    """PyBullet (OpenGL, column-major) projection matrix of pinhole intrinsics."""
    w, h = k.width, k.height
    P = np.zeros((4, 4))
    P[0, 0] = 2.0 * k.fx / w
    P[0, 2] = 1.0 - 2.0 * k.cx / w
    P[1, 1] = 2.0 * k.fy / h
    P[1, 2] = 2.0 * k.cy / h - 1.0
    P[2, 2] = -(far + near) / (far - near)
    P[2, 3] = -2.0 * far * near / (far - near)
    P[3, 2] = -1.0
    return P.T.reshape(-1).tolist()


def linearize_depth(buffer: np.ndarray, near: float, far: float) -> np.ndarray:
    """Metric z-depth (float32, inf at the far plane) from an OpenGL depth buffer in [0, 1]."""
    b = np.asarray(buffer, dtype=np.float64)
    with np.errstate(divide="ignore"):
        d = far * near / (far - (far - near) * b)
    d[b >= 1.0 - 1e-7] = np.inf
    return d.astype(np.float32)


def validate_pose(pose: np.ndarray, what: str = "camera pose") -> np.ndarray:
    """The pose as a float64 4x4 rigid transform, or ValueError saying what is wrong with it."""
    T = np.asarray(pose, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"{what} must be a 4x4 matrix, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise ValueError(f"{what} contains NaN or inf: {T.tolist()}")
    R = T[:3, :3]
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-4 or np.linalg.det(R) < 0:
        raise ValueError(f"{what} rotation is not orthonormal with det +1")
    if np.abs(T[3] - [0, 0, 0, 1]).max() > 1e-9:
        raise ValueError(f"{what} last row must be [0, 0, 0, 1], got {T[3].tolist()}")
    return T


class Camera:
    """A pinhole RGB-D camera rendered by PyBullet in one physics client."""

    def __init__(self, client: int, config: CameraConfig):
        self.client = client
        self.config = config
        self.intrinsics = CameraIntrinsics.from_fov(config.width, config.height, config.fov_y_deg)
        self._proj = projection_matrix(self.intrinsics, config.near, config.far)
        self._egl_plugin: int | None = None
        if config.renderer == "egl":
            self._egl_plugin = load_egl(client)

    def render(self, world_from_camera: np.ndarray, target_id: int | None = None) -> RGBDView:
        """Render colour, depth and the mask of body ``target_id`` from the given OpenCV pose."""
        T = validate_pose(world_from_camera)
        c, k = self.config, self.intrinsics
        renderer = p.ER_BULLET_HARDWARE_OPENGL if c.renderer == "egl" else p.ER_TINY_RENDERER
        _, _, rgba, depth_buf, seg = p.getCameraImage(
            k.width,
            k.height,
            viewMatrix=view_matrix(T),
            projectionMatrix=self._proj,
            renderer=renderer,
            lightDirection=list(c.light_direction),
            shadow=1,
            flags=p.ER_NO_SEGMENTATION_MASK if target_id is None else 0,
            physicsClientId=self.client,
        )
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(k.height, k.width, 4)
        depth = linearize_depth(np.asarray(depth_buf).reshape(k.height, k.width), c.near, c.far)
        if target_id is None:
            mask = np.zeros((k.height, k.width), dtype=bool)
        else:
            mask = np.asarray(seg).reshape(k.height, k.width) == target_id
        return RGBDView(
            rgb=np.ascontiguousarray(rgba[..., :3]),
            depth=depth,
            target_mask=mask,
            pose=T.copy(),
            intrinsics=k,
            renderer=c.renderer,
        )

    def close(self) -> None:
        """Unload the EGL plugin if this camera loaded it."""
        if self._egl_plugin is not None:
            try:
                p.unloadPlugin(self._egl_plugin, physicsClientId=self.client)
            except p.error:
                pass
            self._egl_plugin = None


def load_egl(client: int) -> int:
    """Load PyBullet's EGL renderer plugin into a client; RuntimeError if it is not available."""
    import pkgutil

    loader = pkgutil.get_loader("eglRenderer")
    if loader is None:
        raise RuntimeError("renderer='egl' needs pybullet's eglRenderer plugin, which is not installed")
    plugin = p.loadPlugin(loader.get_filename(), "_eglRendererPlugin", physicsClientId=client)
    if plugin < 0:
        raise RuntimeError("could not load pybullet's EGL renderer plugin (no EGL device?); use renderer='tiny'")
    return plugin
