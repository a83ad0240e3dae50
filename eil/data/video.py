"""Episode pictures: an MP4 of the frames and a PNG contact sheet, extraneous frames
framed in red (the ground-truth label)."""

from __future__ import annotations

from pathlib import Path

import imageio.v3 as iio
import numpy as np

from eil import EilError

RED = np.array([220, 30, 30], dtype=np.uint8)


def mark_frames(
    rgb: np.ndarray, extraneous: np.ndarray, scale: int = 4, border: int = 3
) -> np.ndarray:
    """(T, H, W, 3) frames upscaled by ``scale`` with a red border on extraneous ones."""
    frames = rgb.repeat(scale, axis=1).repeat(scale, axis=2)
    frames = np.pad(
        frames, ((0, 0), (border, border), (border, border), (0, 0)), constant_values=255
    )
    b = border
    for i in np.flatnonzero(np.asarray(extraneous, dtype=bool)):
        f = frames[i]  # a view: the edits land in ``frames``
        f[:b], f[-b:], f[:, :b], f[:, -b:] = RED, RED, RED, RED
    return frames


def contact_sheet(frames: np.ndarray, columns: int = 10) -> np.ndarray:
    """Tile (T, H, W, 3) frames into one image, ``columns`` per row."""
    t, h, w, _ = frames.shape
    rows = -(-t // columns)
    sheet = np.full((rows * h, columns * w, 3), 255, dtype=np.uint8)
    for i, f in enumerate(frames):
        r, c = divmod(i, columns)
        sheet[r * h : (r + 1) * h, c * w : (c + 1) * w] = f
    return sheet


def write_episode_video(
    rgb: np.ndarray, extraneous: np.ndarray, out: Path, fps: int = 10, scale: int = 4
) -> Path:
    """MP4 (or GIF) when ``out`` ends in .mp4/.gif, a contact sheet when it ends in .png."""
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix == ".png":
        iio.imwrite(out, contact_sheet(mark_frames(rgb, extraneous, scale=max(1, scale // 2))))
    elif suffix in (".mp4", ".gif"):
        frames = mark_frames(rgb, extraneous, scale=scale)
        if suffix == ".mp4":  # H.264 wants even sizes
            frames = np.pad(
                frames,
                ((0, 0), (0, frames.shape[1] % 2), (0, frames.shape[2] % 2), (0, 0)),
                constant_values=255,
            )
            _write_mp4(out, frames, fps)
        else:
            iio.imwrite(out, frames, duration=1000 / fps, loop=0)
    else:
        raise EilError(f"{out}: output must end in .mp4, .gif or .png")
    return out


def _write_mp4(out: Path, frames: np.ndarray, fps: int) -> None:
    import imageio.v2 as iio2

    with iio2.get_writer(out, fps=fps, codec="libx264", quality=8, macro_block_size=1) as w:
        for f in frames:
            w.append_data(f)
