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

``eil.data.schema.dataset_problems`` is the one check of this layout: ``Dataset`` refuses a
file in which it finds anything wrong, and ``eil info`` lists all it finds.
"""

from __future__ import annotations

import contextlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import h5py
import numpy as np

from eil import EilError, __version__, interrupts
from eil.data.schema import FORMAT, DatasetError, decode_attr, file_problems, open_hdf5
from eil.files import atomic_output, check_folder_writable, checksum, output_lock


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
    """Writes episodes into an anonymous file (``eil.files.atomic_output``) that becomes
    ``out`` on ``close``, holding ``output_lock(out)`` from start to end.

    An exception, Ctrl-C or a kill before ``close`` leaves nothing behind, so the target path
    only ever holds a complete dataset; a second writer of the same ``out`` is refused.
    h5py writes the anonymous file through a Python file object, calling back into Python
    for every write, so a Ctrl-C is deferred (``eil.interrupts.deferred``) while h5py runs.
    """

    def __init__(self, path: Path, attrs: dict, force: bool = False, compression: str = "lzf"):
        self.path = Path(path)
        self._output = contextlib.ExitStack()
        self.file: h5py.File | None = None
        self.group: h5py.Group | None = None
        try:
            self._output.enter_context(output_lock(self.path))
            check_writable(self.path, force)
            sink = self._output.enter_context(atomic_output(self.path, replace=force))
            with interrupts.deferred():
                self._open(sink, attrs)
        except BaseException:
            self.abort()
            raise
        self.compression = compression
        self.count = 0

    def _open(self, sink: BinaryIO, attrs: dict) -> None:
        self.file = h5py.File(sink, "w")
        self.file.attrs["eil_format"] = FORMAT
        self.file.attrs["eil_version"] = __version__
        for k, v in attrs.items():
            self.file.attrs[k] = _attr(v)
        self.group = self.file.create_group("data")

    def add(self, ep: EpisodeData) -> None:
        with interrupts.deferred():
            self._add(ep)

    def _add(self, ep: EpisodeData) -> None:
        # its h5py objects are released when this returns, still inside ``deferred``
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
        try:
            interrupts.raise_if_interrupted()  # one that Python swallowed: not complete
            with interrupts.deferred():
                self.file.attrs["n_episodes"] = self.count
                self._close_file()
        except BaseException:
            self.abort()
            raise
        self._output.close()  # fsync, link into place, release the lock
        return self.path

    def _close_file(self) -> None:
        with interrupts.deferred():
            if self.file is not None:
                self.file.close()
            self.file = self.group = None  # no h5py object outlives the deferral

    def abort(self) -> None:
        """Drop everything written (the anonymous file vanishes) and release the lock."""
        try:
            self._close_file()
        finally:
            aborted = DatasetError(f"{self.path}: writing aborted")
            self._output.__exit__(DatasetError, aborted, None)

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def check_writable(path: Path, force: bool) -> None:
    """Refuse an existing target without ``force`` and a folder we cannot write to (the
    same check ``atomic_output`` makes, done before any work starts)."""
    path = Path(path)
    if path.exists() and not force:
        raise DatasetError(f"{path} already exists (use --force to overwrite)")
    try:
        check_folder_writable(path)
    except EilError as err:
        raise DatasetError(str(err)) from None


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
        return {k: decode_attr(v) for k, v in self._g.attrs.items()}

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
    def extraneous(self) -> np.ndarray | None:
        """The ground-truth labels; None for a dataset without them (a user's own demos)."""
        return self._g["extraneous"][()] if "extraneous" in self._g else None

    def privileged(self, key: str) -> np.ndarray | None:
        priv = self._g.get("privileged")
        return None if priv is None or key not in priv else priv[key][()]


class Dataset:
    """Read-only access to an eil HDF5 dataset; use as a context manager or call close().

    Opening it checks the whole file against the schema (``dataset_problems``) and refuses
    it with the first problem found."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.file = open_hdf5(self.path)
        problems = file_problems(self.file, self.path)
        if problems:
            self.file.close()
            more = len(problems) - 1
            rest = f" (and {more} more: `eil info {self.path}` lists them)" if more else ""
            raise DatasetError(problems[0] + rest)
        self._names = [f"demo_{i}" for i in range(len(self.file["data"]))]

    @property
    def attrs(self) -> dict:
        return {k: decode_attr(v) for k, v in self.file.attrs.items()}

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
            labels = ep.extraneous
            extraneous += 0 if labels is None else int(labels.sum())  # None: unlabelled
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


def save_demo_arrays(path: Path, arrays: list[np.ndarray], dataset: Path, **meta) -> Path:
    """Per-demo arrays of ``dataset`` (keys ``demo_<i>``) with the dataset's path and
    checksum and ``meta``, as one .npz written atomically (embeddings, selections)."""
    path = Path(path)
    digest = checksum(dataset)
    with atomic_output(path, replace=True) as f:
        np.savez(
            f,
            **{f"demo_{i}": a for i, a in enumerate(arrays)},
            dataset_path=str(dataset),
            dataset_sha256=digest,
            **meta,
        )
    return path
