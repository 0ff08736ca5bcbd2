"""Front RGB-D camera on the chassis (PyBullet's TinyRenderer, so it works headless).

Camera frame (OpenCV convention): x right, y down, z forward along the optical
axis. ``intrinsics()`` is the pinhole matrix K for that frame and
``pose()`` the camera -> world transform, so a pixel (u, v) with depth z
(metres along the optical axis) is the world point
``pose() @ [z * K^-1 @ (u + 0.5, v + 0.5, 1), 1]``; ``unproject`` does that.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ado_gym.config import CameraConfig


@dataclasses.dataclass(frozen=True)
class Frame:
    """One capture.

    Attributes:
        rgb: (H, W, 3) uint8.
        depth: (H, W) float32, metres along the optical axis; ``far`` where
            nothing was hit.
        pose: (4, 4) camera -> world transform at capture time.
        intrinsics: (3, 3) pinhole matrix.
        time: simulation time of the capture, s.
    """

    rgb: np.ndarray
    depth: np.ndarray
    pose: np.ndarray
    intrinsics: np.ndarray
    time: float


class Camera:
    """RGB-D camera rigidly mounted on the vehicle chassis."""

    def __init__(self, client, vehicle, config: CameraConfig) -> None:
        self.client = client
        self.vehicle = vehicle
        self.config = config
        aspect = config.width / config.height
        self._projection = client.computeProjectionMatrixFOV(
            config.fov_deg, aspect, config.near, config.far
        )
        pitch = np.deg2rad(config.pitch_down_deg)
        # Camera axes in the chassis frame (columns: x right, y down, z forward).
        forward = np.array([np.cos(pitch), 0.0, -np.sin(pitch)])
        down = np.array([-np.sin(pitch), 0.0, -np.cos(pitch)])
        right = np.cross(down, forward)
        self._mount = np.eye(4)
        self._mount[:3, :3] = np.stack([right, down, forward], axis=1)
        self._mount[:3, 3] = config.mount_xyz

    def intrinsics(self) -> np.ndarray:
        """(3, 3) pinhole matrix in pixels (square pixels, principal point at the centre)."""
        c = self.config
        f = 0.5 * c.height / np.tan(np.deg2rad(c.fov_deg) / 2)
        return np.array([[f, 0.0, c.width / 2], [0.0, f, c.height / 2], [0.0, 0.0, 1.0]])

    def pose(self) -> np.ndarray:
        """(4, 4) camera -> world transform at the current vehicle pose."""
        pos, rot = self.vehicle.pose()
        chassis = np.eye(4)
        chassis[:3, :3], chassis[:3, 3] = rot, pos
        return chassis @ self._mount

    def capture(self, time: float = 0.0) -> Frame:
        """Render the current view: RGB and metric depth."""
        c = self.config
        pose = self.pose()
        eye = pose[:3, 3]
        target = eye + pose[:3, 2]
        up = -pose[:3, 1]
        view = self.client.computeViewMatrix(eye.tolist(), target.tolist(), up.tolist())
        _, _, rgba, zbuf, _ = self.client.getCameraImage(
            c.width,
            c.height,
            view,
            self._projection,
            renderer=self.client.ER_TINY_RENDERER,
            shadow=0,
            flags=self.client.ER_NO_SEGMENTATION_MASK,
        )
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(c.height, c.width, 4)[..., :3]
        zbuf = np.asarray(zbuf, dtype=np.float64).reshape(c.height, c.width)
        depth = c.far * c.near / (c.far - (c.far - c.near) * zbuf)
        return Frame(
            rgb=np.ascontiguousarray(rgb),
            depth=depth.astype(np.float32),
            pose=pose,
            intrinsics=self.intrinsics(),
            time=time,
        )


def unproject(frame: Frame) -> np.ndarray:
    """(H, W, 3) world coordinates (m) of every pixel of a frame."""
    h, w = frame.depth.shape
    v, u = np.mgrid[0:h, 0:w]
    pix = np.stack([u + 0.5, v + 0.5, np.ones_like(u, dtype=np.float64)], axis=-1)
    rays = pix @ np.linalg.inv(frame.intrinsics).T
    pts_cam = rays * frame.depth[..., None]
    return pts_cam @ frame.pose[:3, :3].T + frame.pose[:3, 3]
