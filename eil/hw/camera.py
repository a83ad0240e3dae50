"""The RealSense D435i through pyrealsense2, as a ``Camera`` (``eil/robots/camera.py``) for
the real arm: square (S, S, 3) uint8 RGB, centre-cropped, then resized. (The sim mirror
camera, which renders the PyBullet scene with the arm at the measured joints, is
``eil/sim/mirror.py``.)"""

from __future__ import annotations

import contextlib
import time

import cv2
import numpy as np

from eil.robots.camera import Camera, CameraError

__all__ = ["Camera", "CameraError", "RealSenseCamera", "square_resize"]


def square_resize(rgb: np.ndarray, size: int) -> np.ndarray:
    """(H, W, 3) -> (size, size, 3): centre crop to a square, then area-resize."""
    h, w = rgb.shape[:2]
    s = min(h, w)
    top, left = (h - s) // 2, (w - s) // 2
    crop = rgb[top : top + s, left : left + s]
    if s == size:
        return np.ascontiguousarray(crop)
    return cv2.resize(crop, (size, size), interpolation=cv2.INTER_AREA)


class RealSenseCamera(Camera):
    """Colour frames of a RealSense (by serial, or the first found), or of a recorded .bag
    (``bag``: played through the same SDK pipeline, which is how tests exercise this path
    without a camera). Warm-up frames are dropped (auto-exposure settles); a frame that does
    not come within ``timeout_s`` is a ``CameraError``; ``reconnects`` restarts are tried
    first."""

    def __init__(
        self,
        image_size: int = 84,
        serial: str | None = None,
        width: int = 640,
        height: int = 480,
        fps: int = 30,
        warmup_frames: int = 15,
        timeout_s: float = 1.0,
        reconnects: int = 1,
        bag: str | None = None,
    ):
        super().__init__(image_size)
        self.serial, self.width, self.height, self.fps = serial, width, height, fps
        self.warmup, self.timeout_s, self.reconnects, self.bag = (
            warmup_frames,
            timeout_s,
            reconnects,
            bag,
        )
        self.pipeline = None

    @staticmethod
    def _sdk():
        try:
            import pyrealsense2 as rs
        except ImportError as err:  # the SDK, or libusb-1.0 under it, is missing
            raise CameraError(f"pyrealsense2 cannot be imported ({err})") from None
        return rs

    def start(self) -> None:
        rs = self._sdk()
        config = rs.config()
        if self.bag is not None:
            config.enable_device_from_file(self.bag, repeat_playback=False)
        else:
            devices = rs.context().query_devices()
            serials = [d.get_info(rs.camera_info.serial_number) for d in devices]
            if not serials:
                raise CameraError("no RealSense found (is the camera plugged in, on USB 3?)")
            if self.serial is not None and self.serial not in serials:
                raise CameraError(f"no RealSense with serial {self.serial} (found {serials})")
            if self.serial is not None:
                config.enable_device(self.serial)
            config.enable_stream(rs.stream.color, self.width, self.height, rs.format.rgb8, self.fps)
        self.pipeline = rs.pipeline()
        try:
            self.pipeline.start(config)
        except RuntimeError as err:
            self.pipeline = None
            raise CameraError(f"cannot start the RealSense stream: {err}") from None
        for _ in range(self.warmup if self.bag is None else 0):
            self._frame()

    def _frame(self) -> np.ndarray:
        try:
            frames = self.pipeline.wait_for_frames(int(1000 * self.timeout_s))
        except RuntimeError:
            raise CameraError(f"no camera frame within {self.timeout_s} s") from None
        color = frames.get_color_frame()
        if not color:
            raise CameraError("the RealSense delivered no colour frame")
        return np.asanyarray(color.get_data())

    def read(self, joints: np.ndarray | None = None) -> np.ndarray:
        if self.pipeline is None:
            raise CameraError("camera not started")
        for attempt in range(self.reconnects + 1):
            try:
                return square_resize(self._frame(), self.image_size)
            except CameraError:
                if attempt == self.reconnects or self.bag is not None:
                    raise
                self.stop()
                time.sleep(0.5)
                self.start()
        raise AssertionError("unreachable")

    def stop(self) -> None:
        if self.pipeline is not None:
            with contextlib.suppress(RuntimeError):
                self.pipeline.stop()
            self.pipeline = None
