"""Embedding and selection files, checked against the dataset they belong to."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from eil import EilError
from eil.align.uva import check_embeddings
from eil.data.dataset import Dataset, checksum, save_demo_arrays


def _demo_arrays(z, path: Path) -> list[np.ndarray]:
    keys = sorted((k for k in z.files if k.startswith("demo_")), key=lambda k: int(k[5:]))
    if [int(k[5:]) for k in keys] != list(range(len(keys))):
        raise EilError(f"{path}: demo keys are not demo_0 .. demo_{len(keys) - 1}")
    return [z[k] for k in keys]


def _open_npz(path: Path):
    try:
        return np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise EilError(f"{path}: no such file") from None
    except (OSError, ValueError) as err:
        raise EilError(f"{path}: not a readable .npz file ({err})") from None


def _check_against(path: Path, z, arrays: list[np.ndarray], dataset: Path, what: str) -> None:
    if "dataset_sha256" in z.files and str(z["dataset_sha256"]) != checksum(dataset):
        raise EilError(
            f"{path}: {what} belong to another dataset ({z['dataset_path']}), not {dataset} "
            "(checksums differ)"
        )
    with Dataset(dataset) as ds:
        lengths = [len(ds[i]) for i in range(len(ds))]
    if len(arrays) != len(lengths):
        raise EilError(f"{path}: {len(arrays)} demos, but {dataset} has {len(lengths)}")
    for i, (a, n) in enumerate(zip(arrays, lengths, strict=True)):
        if len(a) != n:
            raise EilError(f"{path}: demo_{i} has {len(a)} frames, {dataset} has {n}")


def load_embeddings(path: Path, dataset: Path | None = None) -> list[np.ndarray]:
    """``demo_<i>`` arrays from an ``eil embed encode`` file; with ``dataset``, checked
    against it (checksum, demo count, lengths); always checked for NaN and empty arrays."""
    path = Path(path)
    with _open_npz(path) as z:
        arrays = check_embeddings(_demo_arrays(z, path), str(path))
        if dataset is not None:
            _check_against(path, z, arrays, Path(dataset), "embeddings")
    return arrays


def save_selection(path: Path, keep: list[np.ndarray], dataset: Path, method: str) -> Path:
    """Per demo the keep mask (``demo_<i>``), the dataset's path and checksum (atomic)."""
    return save_demo_arrays(path, [k.astype(bool) for k in keep], dataset, method=method)


def load_selection(path: Path, dataset: Path) -> list[np.ndarray]:
    """Keep masks of a ``selection.npz``, refused unless it belongs to ``dataset``."""
    path = Path(path)
    with _open_npz(path) as z:
        if "dataset_sha256" not in z.files:
            raise EilError(f"{path}: not a selection file (no dataset checksum)")
        masks = [m.astype(bool) for m in _demo_arrays(z, path)]
        _check_against(path, z, masks, Path(dataset), "the selection")
    return masks
