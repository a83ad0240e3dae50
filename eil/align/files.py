"""Embedding and selection files, checked against the dataset they belong to.

Both are one .npz (``eil.data.dataset.save_demo_arrays``): plain arrays ``demo_0`` ..
``demo_<K-1>``, one per demo of the dataset, beside the strings ``dataset_path`` and
``dataset_sha256`` (and ``encoder`` / ``method``; a selection's label-free ``quality`` as
JSON text). ``read_demo_arrays`` is the one check of that container; ``load_embeddings``
and ``load_selection`` add what their arrays must be.
"""

from __future__ import annotations

import json
import re
import zipfile
import zlib
from pathlib import Path

import numpy as np

from eil import EilError
from eil.align.uva import check_embeddings
from eil.data.dataset import Dataset, save_demo_arrays
from eil.files import checksum

DEMO_KEY = re.compile(r"demo_(0|[1-9][0-9]*)")
# what reading a member of a damaged zip raises
_DAMAGED = (OSError, EOFError, ValueError, zipfile.BadZipFile, zlib.error)


def read_demo_arrays(path: Path) -> tuple[list[np.ndarray], dict[str, str]]:
    """The ``demo_<i>`` arrays of the .npz at ``path`` in order, and its other entries as
    strings; refused (one line naming the file and the entry) when the file is missing,
    empty, truncated or no zip, holds pickled objects, arrays whose header declares more
    data than the zip holds, or demos not numbered 0 .. K-1."""
    path = Path(path)
    try:
        z = np.load(path, allow_pickle=False)
    except (FileNotFoundError, IsADirectoryError):
        raise EilError(f"{path}: no such file") from None
    except EOFError:  # np.load of 0 bytes (click would report it as an interruption)
        raise EilError(f"{path}: empty file, expected an .npz of demo arrays") from None
    except (OSError, ValueError, zipfile.BadZipFile) as err:
        raise EilError(f"{path}: not a readable .npz file ({err})") from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise EilError(f"{path}: a single .npy array, expected an .npz of demo arrays")
    with z:
        entries = {key: _read_entry(z, key, path) for key in z.files}
    numbers, meta = {}, {}
    for key, value in entries.items():
        match = DEMO_KEY.fullmatch(key)
        if match is not None:
            numbers[int(match[1])] = value
        elif key.startswith("demo_"):
            raise EilError(f"{path}: entry {key!r} is not named demo_<N>")
        else:
            meta[key] = str(value)
    if not numbers:
        raise EilError(f"{path}: no demo_<i> arrays (entries: {', '.join(entries) or 'none'})")
    if sorted(numbers) != list(range(len(numbers))):
        gap = min(set(range(len(numbers))) - set(numbers))
        raise EilError(
            f"{path}: holds demo_{max(numbers)} but no demo_{gap}: demos must be numbered "
            f"0 .. {len(numbers) - 1}"
        )
    return [numbers[i] for i in range(len(numbers))], meta


def _read_entry(z: np.lib.npyio.NpzFile, key: str, path: Path) -> np.ndarray:
    """One array of the zip, its header checked before anything is allocated."""
    try:
        info = z.zip.getinfo(f"{key}.npy")
        with z.zip.open(info) as f:
            version = np.lib.format.read_magic(f)
            read_header = (
                np.lib.format.read_array_header_1_0
                if version == (1, 0)
                else np.lib.format.read_array_header_2_0
            )
            shape, _, dtype = read_header(f)
        if dtype.hasobject:
            raise EilError(
                f"{path}: {key} holds Python objects (dtype {dtype}), expected a plain array"
            )
        declared = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
        if declared > info.file_size:
            raise EilError(
                f"{path}: {key} declares {shape} {dtype} ({declared} bytes), but the file "
                f"holds {info.file_size} bytes of it"
            )
        return z[key]
    except (KeyError, *_DAMAGED) as err:
        raise EilError(f"{path}: {key} is truncated or corrupt ({err})") from None


def _check_against(path: Path, meta: dict, arrays: list[np.ndarray], dataset: Path, what: str):
    """Refuse ``arrays`` unless they belong to ``dataset``: its checksum, demo count and
    per-demo lengths."""
    with Dataset(dataset) as ds:
        lengths = [len(ds[i]) for i in range(len(ds))]
    if "dataset_sha256" not in meta:
        raise EilError(
            f"{path}: no dataset_sha256, so nothing shows that it belongs to {dataset} "
            "(eil writes that checksum into every embeddings and selection file)"
        )
    if meta["dataset_sha256"] != checksum(dataset):
        raise EilError(
            f"{path}: {what} belong to another dataset ({meta.get('dataset_path')}), "
            f"not {dataset} (checksums differ)"
        )
    if len(arrays) != len(lengths):
        raise EilError(f"{path}: {len(arrays)} demos, but {dataset} has {len(lengths)}")
    for i, (a, n) in enumerate(zip(arrays, lengths, strict=True)):
        if len(a) != n:
            raise EilError(f"{path}: demo_{i} has {len(a)} frames, {dataset} has {n}")


def load_embeddings(path: Path, dataset: Path | None = None) -> list[np.ndarray]:
    """``demo_<i>`` arrays from an ``eil embed encode`` file; with ``dataset``, checked
    against it (checksum, demo count, lengths); always refused unless every demo is a
    (T > 0, D) float array, finite, not constant, of the same D (``check_embeddings``)."""
    path = Path(path)
    arrays, meta = read_demo_arrays(path)
    for i, a in enumerate(arrays):
        if a.ndim != 2 or not np.issubdtype(a.dtype, np.floating):
            raise EilError(f"{path}: demo_{i} is {a.shape} {a.dtype}, expected (T, D) float")
    arrays = check_embeddings(arrays, str(path))
    if dataset is not None:
        _check_against(path, meta, arrays, Path(dataset), "embeddings")
    return arrays


def save_selection(
    path: Path, keep: list[np.ndarray], dataset: Path, method: str, quality: dict | None = None
) -> Path:
    """Per demo the keep mask (``demo_<i>``), the dataset's path and checksum, and the
    selection's label-free quality (``quality``, JSON text), atomically."""
    meta = {"method": method}
    if quality is not None:
        meta["quality"] = json.dumps(quality)
    return save_demo_arrays(path, [k.astype(bool) for k in keep], dataset, **meta)


def selection_quality_of(path: Path) -> dict | None:
    """The label-free quality a selection file records (None: written without it)."""
    _, meta = read_demo_arrays(path)
    if "quality" not in meta:
        return None
    try:
        quality = json.loads(meta["quality"])
    except json.JSONDecodeError as err:
        raise EilError(f"{path}: its quality entry is not JSON ({err})") from None
    if not isinstance(quality, dict):
        raise EilError(f"{path}: its quality entry is {type(quality).__name__}, expected a dict")
    return quality


def load_selection(path: Path, dataset: Path) -> list[np.ndarray]:
    """Keep masks of a ``selection.npz``: one (T,) bool array per demo (a float or integer
    mask is refused, not cast), refused unless it belongs to ``dataset``."""
    path = Path(path)
    masks, meta = read_demo_arrays(path)
    for i, m in enumerate(masks):
        if m.ndim != 1 or m.dtype != np.bool_:
            raise EilError(
                f"{path}: demo_{i} is {m.shape} {m.dtype}, expected a (T,) bool keep mask"
            )
    _check_against(path, meta, masks, Path(dataset), "the selection")
    return masks
