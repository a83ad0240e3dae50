"""Episode pictures: an MP4 of the frames and a PNG contact sheet, extraneous frames
framed in red (the ground-truth label) and, given a selection, the frames it dropped washed
out towards white (so a red frame left bright is an extraneous frame the selection kept, a
washed-out one without red a task frame it dropped)."""

from __future__ import annotations

import os
from pathlib import Path

import imageio.v3 as iio
import imageio_ffmpeg
import numpy as np

from eil import EilError
from eil.files import atomic_output

RED = np.array([220, 30, 30], dtype=np.uint8)


WASH = 0.65  # how far a dropped frame is blended towards white


def mark_frames(
    rgb: np.ndarray,
    extraneous: np.ndarray | None,
    scale: int = 4,
    border: int = 3,
    dropped: np.ndarray | None = None,
) -> np.ndarray:
    """(T, H, W, 3) frames upscaled by ``scale`` with a red border on extraneous ones and
    the ``dropped`` ones washed out."""
    frames = rgb.repeat(scale, axis=1).repeat(scale, axis=2)
    if dropped is not None:
        out = np.asarray(dropped, dtype=bool)
        frames[out] = (frames[out] * (1 - WASH) + 255 * WASH).astype(np.uint8)
    frames = np.pad(
        frames, ((0, 0), (border, border), (border, border), (0, 0)), constant_values=255
    )
    b = border
    labels = np.zeros(len(rgb), bool) if extraneous is None else np.asarray(extraneous, bool)
    for i in np.flatnonzero(labels):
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
    rgb: np.ndarray,
    extraneous: np.ndarray | None,
    out: Path,
    fps: int = 10,
    scale: int = 4,
    dropped: np.ndarray | None = None,
) -> Path:
    """MP4 (or GIF) when ``out`` ends in .mp4/.gif, a contact sheet when it ends in .png;
    written atomically (``eil.files.atomic_output``: all of it or nothing, even on a kill)."""
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in (".mp4", ".gif", ".png"):
        raise EilError(f"{out}: output must end in .mp4, .gif or .png")
    if suffix == ".png":
        frames = contact_sheet(
            mark_frames(rgb, extraneous, scale=max(1, scale // 2), dropped=dropped)
        )
    else:
        frames = mark_frames(rgb, extraneous, scale=scale, dropped=dropped)
    with atomic_output(out, replace=True) as f:
        if suffix == ".png":
            f.write(iio.imwrite("<bytes>", frames, extension=".png"))
        elif suffix == ".gif":
            f.write(iio.imwrite("<bytes>", frames, extension=".gif", duration=1000 / fps, loop=0))
        else:
            _write_mp4(f, frames, fps)
    return out


def _write_mp4(f, frames: np.ndarray, fps: int) -> None:
    """H.264 into the open file ``f``: ffmpeg (a child process) writes through our /proc
    link to it, so the encoded video lands in the atomic output too."""
    frames = np.pad(  # H.264 wants even sizes
        frames,
        ((0, 0), (0, frames.shape[1] % 2), (0, frames.shape[2] % 2), (0, 0)),
        constant_values=255,
    )
    f.flush()
    writer = imageio_ffmpeg.write_frames(
        f"/proc/{os.getpid()}/fd/{f.fileno()}",
        (frames.shape[2], frames.shape[1]),
        fps=fps,
        codec="libx264",
        quality=8,
        macro_block_size=1,
        output_params=["-f", "mp4"],  # the path has no .mp4 to tell ffmpeg the container
    )
    writer.send(None)  # starts ffmpeg
    try:
        for frame in frames:
            writer.send(np.ascontiguousarray(frame))
    finally:
        writer.close()  # waits for ffmpeg to finish the file
