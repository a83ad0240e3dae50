"""HDF5 demonstration datasets: an atomic writer and a lazy reader.

Layout (one file per dataset)::

    /                      attrs: eil_format, eil_version, task, robot, action_space, step_m,
                                  image_size, n_episodes, config (JSON of the resolved config)
    /data/demo_<i>/obs/rgb        (T, H, W, 3) uint8, chunked + compressed
    /data/demo_<i>/obs/ee_pos     (T, 3) float32   gripper position, base frame, m
    /data/demo_<i>/obs/ee_vel     (T, 3) float32   gripper velocity, m/s
    /data/demo_<i>/obs/joint_pos  (T, 7) float32   arm joints, rad
    /data/demo_<i>/actions        (T, 3) float32 (continuous) or (T,) int64 (discrete)
    /data/demo_<i>/extraneous     (T,) bool        ground-truth label of injected frames
    /data/demo_<i>/privileged/*   task state a policy never sees (e.g. object_pos (T, 3))
    /data/demo_<i>                attrs: seed, success, metrics (JSON), goal, object_start, ...

Frame t pairs observation t with the action taken from it.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from eil import EilError, __version__

FORMAT = "eil-dataset/1"


class DatasetError(EilError):
    pass


@dataclass
class EpisodeData:
    """One demonstration in memory, as produced by collection."""

    obs: dict[str, np.ndarray]
    actions: np.ndarray
    extraneous: np.ndarray
    attrs: dict = field(default_factory=dict)
    privileged: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.actions)


def _attr(value):
    if isinstance(value, dict | list | tuple) and not isinstance(value, np.ndarray):
        return json.dumps(value)
    return value


class DatasetWriter:
    """Writes episodes to ``<out>.tmp-<pid>`` and renames it to ``out`` on ``close``.

    An exception or Ctrl-C inside the ``with`` block removes the temporary file, so the
    target path only ever holds a complete dataset.
    """

    def __init__(self, path: Path, attrs: dict, force: bool = False, compression: str = "lzf"):
        self.path = Path(path)
        check_writable(self.path, force)
        self.tmp = self.path.with_name(f".{self.path.name}.tmp-{os.getpid()}")
        self.file = h5py.File(self.tmp, "w")
        self.compression = compression
        self.count = 0
        self.file.attrs["eil_format"] = FORMAT
        self.file.attrs["eil_version"] = __version__
        for k, v in attrs.items():
            self.file.attrs[k] = _attr(v)
        self.group = self.file.create_group("data")

    def add(self, ep: EpisodeData) -> None:
        g = self.group.create_group(f"demo_{self.count}")
        obs = g.create_group("obs")
        for key, arr in ep.obs.items():
            if key == "rgb":
                chunk = (min(len(arr), 16), *arr.shape[1:])
                obs.create_dataset(key, data=arr, chunks=chunk, compression=self.compression)
            else:
                obs.create_dataset(key, data=arr)
        g.create_dataset("actions", data=ep.actions)
        g.create_dataset("extraneous", data=ep.extraneous.astype(bool))
        if ep.privileged:
            priv = g.create_group("privileged")
            for key, arr in ep.privileged.items():
                priv.create_dataset(key, data=arr)
        for k, v in ep.attrs.items():
            g.attrs[k] = _attr(v)
        self.count += 1

    def close(self) -> Path:
        self.file.attrs["n_episodes"] = self.count
        self.file.close()
        os.replace(self.tmp, self.path)
        return self.path

    def abort(self) -> None:
        try:
            self.file.close()
        finally:
            self.tmp.unlink(missing_ok=True)

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def check_writable(path: Path, force: bool) -> None:
    """Refuse an existing target without ``force`` and a folder we cannot write to."""
    path = Path(path)
    if path.exists() and not force:
        raise DatasetError(f"{path} already exists (use --force to overwrite)")
    if path.is_dir():
        raise DatasetError(f"{path} is a directory")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise DatasetError(f"folder {parent} does not exist")
    try:  # really try: os.access says yes to root on read-only mounts like /sys
        with tempfile.TemporaryFile(dir=parent):
            pass
    except OSError as err:
        raise DatasetError(f"folder {parent} is not writable ({err.strerror})") from None


def _decode(value):
    if isinstance(value, bytes):
        value = value.decode()
    if isinstance(value, str) and value[:1] in "[{":
        try:
            return json.loads(value)
        except json.JSONDecodeError:
            return value
    if isinstance(value, np.generic):
        return value.item()
    return value


class Episode:
    """A lazy view of one demo: arrays are read from the file only when accessed."""

    def __init__(self, group: h5py.Group, index: int):
        self._g = group
        self.index = index

    def __len__(self) -> int:
        return int(self._g["obs"]["rgb"].shape[0])

    def has(self, name: str) -> bool:
        """Whether the demo holds ``name`` (e.g. "actions", "extraneous")."""
        return name in self._g

    @property
    def attrs(self) -> dict:
        return {k: _decode(v) for k, v in self._g.attrs.items()}

    def obs(self, key: str) -> np.ndarray:
        return self._g["obs"][key][()]

    @property
    def rgb(self) -> h5py.Dataset:
        """The image dataset itself (slice it to read frames)."""
        return self._g["obs"]["rgb"]

    @property
    def actions(self) -> np.ndarray:
        return self._g["actions"][()]

    @property
    def extraneous(self) -> np.ndarray:
        return self._g["extraneous"][()]

    def privileged(self, key: str) -> np.ndarray | None:
        priv = self._g.get("privileged")
        return None if priv is None or key not in priv else priv[key][()]


class Dataset:
    """Read-only access to an eil HDF5 dataset; use as a context manager or call close()."""

    def __init__(self, path: Path):
        self.path = Path(path)
        if not self.path.is_file():
            raise DatasetError(f"{self.path}: no such file")
        try:
            self.file = h5py.File(self.path, "r")
        except OSError:
            raise DatasetError(f"{self.path}: not an HDF5 file") from None
        if self.file.attrs.get("eil_format") != FORMAT or "data" not in self.file:
            self.file.close()
            raise DatasetError(f"{self.path}: not an eil dataset (no '{FORMAT}' format marker)")
        self._names = sorted(self.file["data"].keys(), key=lambda n: int(n.split("_")[1]))

    @property
    def attrs(self) -> dict:
        return {k: _decode(v) for k, v in self.file.attrs.items()}

    def __len__(self) -> int:
        return len(self._names)

    def __getitem__(self, i: int) -> Episode:
        if not -len(self) <= i < len(self):
            raise DatasetError(f"{self.path}: episode {i} does not exist (0..{len(self) - 1})")
        i %= len(self)
        return Episode(self.file["data"][self._names[i]], i)

    def __iter__(self):
        return (self[i] for i in range(len(self)))

    def close(self) -> None:
        self.file.close()

    def __enter__(self) -> Dataset:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def summary(self) -> dict:
        """Episodes, frames, extraneous share, expert success, action space, image size."""
        lengths, extraneous, success = [], 0, 0
        for ep in self:
            lengths.append(len(ep))
            extraneous += int(ep.extraneous.sum())
            success += bool(ep.attrs.get("success", False))
        a = self.attrs
        frames = int(sum(lengths))
        return {
            "path": str(self.path),
            "task": a.get("task"),
            "robot": a.get("robot"),
            "episodes": len(self),
            "frames": frames,
            "length_min": int(min(lengths)) if lengths else 0,
            "length_max": int(max(lengths)) if lengths else 0,
            "extraneous_frames": extraneous,
            "extraneous_share": extraneous / frames if frames else 0.0,
            "expert_success": success / len(self) if len(self) else 0.0,
            "action_space": a.get("action_space"),
            "step_m": a.get("step_m"),
            "image_size": a.get("image_size"),
        }


def checksum(path: Path) -> str:
    """SHA-256 of the file bytes (alignment results name the dataset they belong to)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def save_demo_arrays(path: Path, arrays: list[np.ndarray], dataset: Path, **meta) -> Path:
    """Per-demo arrays of ``dataset`` (keys ``demo_<i>``) with the dataset's path and
    checksum and ``meta``, as one .npz written atomically (embeddings, selections)."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp.npz")
    np.savez(
        tmp,
        **{f"demo_{i}": a for i, a in enumerate(arrays)},
        dataset_path=str(dataset),
        dataset_sha256=checksum(dataset),
        **meta,
    )
    tmp.replace(path)
    return path
