"""A fixed RGB camera on a PyBullet client (TinyRenderer, no shadows, no segmentation)."""

from __future__ import annotations

import numpy as np

from eil.config import CameraConfig
from eil.sim.quiet import quiet_stdout

with quiet_stdout():
    import pybullet as p


__all__ = ["Camera", "CameraConfig"]


class Camera:
    """Renders (size, size, 3) uint8 images of the scene seen from ``CameraConfig``.

    With ``background`` (an image of the static scene, e.g. the table, from the same
    camera), the static bodies are left out of the per-frame render and the background shows
    wherever nothing was drawn (depth buffer at the far plane). The table fills most of the
    image, so this halves TinyRenderer's per-pixel work; the result is the same image.
    """

    def __init__(
        self,
        client,
        size: int = 84,
        config: CameraConfig | None = None,
        background: np.ndarray | None = None,
    ):
        self.client = client
        self.size = int(size)
        self.config = config or CameraConfig()
        c = self.config
        self._view = client.computeViewMatrix(c.eye, c.target, c.up)
        self._proj = client.computeProjectionMatrixFOV(c.fov_deg, 1.0, c.near, c.far)
        self.background = background

    def render(self) -> np.ndarray:
        rgb, depth = self._render()
        if self.background is not None:
            empty = depth > 0.99999  # far plane (stored as float32 0.99999994)
            rgb[empty] = self.background[empty]
        return rgb

    def _render(self) -> tuple[np.ndarray, np.ndarray]:
        _, _, rgba, depth, _ = self.client.getCameraImage(
            self.size,
            self.size,
            self._view,
            self._proj,
            shadow=0,
            renderer=p.ER_TINY_RENDERER,
            flags=p.ER_NO_SEGMENTATION_MASK,
        )
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(self.size, self.size, 4)
        depth = np.asarray(depth).reshape(self.size, self.size)
        return np.ascontiguousarray(rgba[:, :, :3]), depth
