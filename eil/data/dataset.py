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
import weakref
from dataclasses import dataclass, field
from pathlib import Path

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


@dataclass
class _OpenH5:
    """What an ``AtomicH5File`` holds open, apart from the object itself, so that its
    finalizer can close it without keeping the object alive."""

    output: contextlib.ExitStack
    file: h5py.File | None = None

    def close_file(self) -> None:
        with interrupts.deferred():
            try:
                if self.file is not None:
                    self.file.close()
            finally:
                self.file = None  # no h5py object of this file outlives the deferral

    def abort(self, reason: BaseException | None = None) -> None:
        try:
            self.close_file()
        finally:
            reason = reason or DatasetError("writing aborted")
            self.output.__exit__(type(reason), reason, None)


class AtomicH5File:
    """An h5py file written into ``eil.files.atomic_output``: ``path`` appears, complete, on
    ``commit``; ``abort``, an exception, Ctrl-C or a kill leave nothing.

    h5py writes the anonymous file through a Python file object and calls back into Python
    for every write, so two rules hold here, the one place eil opens HDF5 for writing:
    - a Ctrl-C is deferred (``eil.interrupts.deferred``) while h5py runs;
    - HDF5 closes before that file object does. An interruption can land after this object
      is made and before anyone could abort it (between a constructor and its ``with``);
      a finalizer then aborts it in that order. Left to Python's teardown, the file object
      may go first, and HDF5's late close then crashes the interpreter. The finalizer is a
      ``weakref.finalize``, detached once the file is committed or aborted, not a
      ``__del__``: Python code that runs at every release is a place where a Ctrl-C is lost.
    """

    def __init__(self, path: Path, *, replace: bool):
        self._open = _OpenH5(contextlib.ExitStack())
        self._finalizer = weakref.finalize(self, self._open.abort)
        try:
            sink = self._open.output.enter_context(atomic_output(Path(path), replace=replace))
            with interrupts.deferred():
                self._open.file = h5py.File(sink, "w")
        except BaseException:
            self.abort()
            raise

    @property
    def file(self) -> h5py.File | None:
        """The open h5py file; None once committed or aborted."""
        return self._open.file

    def commit(self) -> None:
        """Close the HDF5 file, then link the data into place (fsynced)."""
        try:
            interrupts.raise_if_interrupted()  # one that Python swallowed: not complete
            self._open.close_file()
        except BaseException:
            self.abort()
            raise
        self._finalizer.detach()
        self._open.output.close()

    def abort(self, reason: BaseException | None = None) -> None:
        """Drop everything written: close HDF5, then let the anonymous file vanish."""
        self._finalizer.detach()
        self._open.abort(reason)

    def __enter__(self) -> AtomicH5File:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.abort(exc)


class DatasetWriter:
    """Writes episodes into an ``AtomicH5File`` that becomes ``out`` on ``close``, holding
    ``output_lock(out)`` from start to end.

    An exception, Ctrl-C or a kill before ``close`` leaves nothing behind, so the target path
    only ever holds a complete dataset; a second writer of the same ``out`` is refused.
    """

    def __init__(self, path: Path, attrs: dict, force: bool = False, compression: str = "lzf"):
        self.path = Path(path)
        self._lock = contextlib.ExitStack()
        self._h5: AtomicH5File | None = None
        try:
            self._lock.enter_context(output_lock(self.path))
            check_writable(self.path, force)
            self._h5 = AtomicH5File(self.path, replace=force)
            with interrupts.deferred():
                self._open(self._h5.file, attrs)
        except BaseException:
            self.abort()
            raise
        self.compression = compression
        self.count = 0

    @staticmethod
    def _open(file: h5py.File, attrs: dict) -> None:
        file.attrs["eil_format"] = FORMAT
        file.attrs["eil_version"] = __version__
        for k, v in attrs.items():
            file.attrs[k] = _attr(v)
        file.create_group("data")

    def add(self, ep: EpisodeData) -> None:
        with interrupts.deferred():
            self._add(ep)

    def _add(self, ep: EpisodeData) -> None:
        # its h5py objects are released when this returns, still inside ``deferred``
        g = self._h5.file["data"].create_group(f"demo_{self.count}")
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
            with interrupts.deferred():
                self._h5.file.attrs["n_episodes"] = self.count
            self._h5.commit()  # fsync, link into place
        except BaseException:
            self.abort()
            raise
        self._lock.close()
        return self.path

    def abort(self) -> None:
        """Drop everything written (the anonymous file vanishes) and release the lock."""
        try:
            if self._h5 is not None:
                self._h5.abort(DatasetError(f"{self.path}: writing aborted"))
        finally:
            self._lock.close()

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
