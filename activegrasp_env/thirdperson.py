"""A third-person picture of the scene with the wrist camera's frustum and the candidate views."""
from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw

from .camera import Camera
from .config import CameraConfig
from .geometry import grasp_sketch_points, look_at

_EYE = np.array([1.25, -0.75, 0.85])
_AT = np.array([0.4, 0.0, 0.15])


def _project(K: np.ndarray, cam_from_world: np.ndarray, pts: np.ndarray) -> np.ndarray:
    pc = pts @ cam_from_world[:3, :3].T + cam_from_world[:3, 3]
    z = np.maximum(pc[:, 2:3], 1e-6)
    return (pc[:, :2] / z) @ K[:2, :2].T + K[:2, 2]


def render_third_person(world, candidates: np.ndarray | None = None, size: tuple[int, int] = (480, 360),
                        grasp: np.ndarray | None = None) -> np.ndarray:
    """(H, W, 3) uint8 image of the world from a fixed viewpoint, with frustum and candidate positions drawn, and
    ``grasp`` (a grasp row ``[x y z qx qy qz qw width]``) sketched in yellow: fingertips joined, approach line."""
    cam = Camera(world.client, CameraConfig(width=size[0], height=size[1], fov_y_deg=45.0, renderer="tiny"))
    pose = look_at(_EYE, _AT)
    view = cam.render(pose)
    img = Image.fromarray(view.rgb)
    draw = ImageDraw.Draw(img)
    K, inv = view.intrinsics.K, np.linalg.inv(pose)
    if candidates is not None and len(candidates):
        for uv in _project(K, inv, np.asarray(candidates)[:, :3, 3]):
            draw.ellipse([uv[0] - 2, uv[1] - 2, uv[0] + 2, uv[1] + 2], fill=(90, 90, 255))
    wk = world.camera.intrinsics
    T = world.camera_pose()
    d = 0.12
    corners = np.array([[(u - wk.cx) / wk.fx * d, (v - wk.cy) / wk.fy * d, d] for u, v in ((0, 0), (wk.width, 0), (wk.width, wk.height), (0, wk.height))])
    pts = np.vstack([T[:3, 3], corners @ T[:3, :3].T + T[:3, 3]])
    uv = [tuple(x) for x in _project(K, inv, pts)]
    for i in range(1, 5):
        draw.line([uv[0], uv[i]], fill=(255, 40, 40), width=2)
        draw.line([uv[i], uv[1 + i % 4]], fill=(255, 40, 40), width=2)
    if grasp is not None:
        a, b, c, back = (tuple(map(float, x)) for x in _project(K, inv, grasp_sketch_points(grasp)))
        for (p, q), width in (((back, c), 2), ((a, b), 3)):
            draw.line([p, q], fill=(0, 0, 0), width=width + 2)
            draw.line([p, q], fill=(255, 200, 0), width=width)
    return np.asarray(img)
