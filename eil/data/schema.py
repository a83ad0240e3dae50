"""The one check of the dataset layout (``eil.data.dataset``'s docstring): ``Dataset``
refuses a file in which ``dataset_problems`` finds anything wrong, and ``eil info`` lists all
it finds."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import h5py
import numpy as np

from eil import EilError
from eil.robots.actions import DISCRETE_MOVES

FORMAT = "eil-dataset/1"


class DatasetError(EilError):
    pass


def decode_attr(value):
    if isinstance(value, bytes):
        value = value.decode(errors="replace")
    if isinstance(value, str) and value[:1] in "[{":
        try:
            return json.loads(value)
        except json.JSONDecodeError:
            return value
    if isinstance(value, np.generic):
        return value.item()
    return value


# The schema: what ``dataset_problems`` holds every file to (the layout above).
DEMO_NAME = re.compile(r"demo_(0|[1-9][0-9]*)")
ACTION_SPACES = ("continuous", "discrete")
# per-frame arrays of a demo besides obs/rgb: trailing shape and element kind; those of
# kind "float" are read whole when the file is opened (small), to refuse NaN and inf
PER_FRAME = {
    "obs/ee_pos": ((3,), "float"),
    "obs/ee_vel": ((3,), "float"),
    "obs/joint_pos": ((7,), "float"),
    "extraneous": ((), "bool"),
}
ACTIONS = {"continuous": ((3,), "float"), "discrete": ((), "integer")}
# a user's own demos may carry no extraneous labels (labels only score, where they exist)
OPTIONAL = ("extraneous",)


def dataset_problems(path: Path) -> list[str]:
    """Everything wrong with the dataset at ``path``, one line each naming the file, the
    demo and key, the value found and what was expected; [] for a sound dataset.

    Looks at the structure only (names, attributes, shapes, dtypes, how much data each
    array really stores) and reads the small float arrays and the actions, never the
    frames, so it costs the same for a dataset of any size."""
    path = Path(path)
    try:
        f = open_hdf5(path)
    except DatasetError as err:
        return [str(err)]
    with f:
        return file_problems(f, path)


def open_hdf5(path: Path) -> h5py.File:
    if not path.is_file():
        raise DatasetError(f"{path}: no such file")
    try:
        return h5py.File(path, "r")
    except OSError:
        raise DatasetError(f"{path}: not an HDF5 file") from None


def file_problems(f: h5py.File, path: Path) -> list[str]:
    try:
        if decode_attr(f.attrs.get("eil_format")) != FORMAT or not isinstance(
            f.get("data"), h5py.Group
        ):
            return [f"{path}: not an eil dataset (no '{FORMAT}' format marker)"]
        keys = ("action_space", "image_size", "n_episodes")
        attrs = {k: decode_attr(f.attrs[k]) for k in keys if k in f.attrs}
    except (OSError, RuntimeError) as err:  # metadata h5py cannot parse
        return [f"{path}: unreadable HDF5 metadata ({err})"]
    try:
        problems = _attr_problems(attrs)
        numbers, naming = _demo_numbers(f["data"])
        problems += naming
        count = attrs.get("n_episodes")
        if _is_whole(count) and count != len(numbers):
            problems.append(f"attr n_episodes is {count}, but /data holds {len(numbers)} demos")
        space = attrs.get("action_space")
        space = space if space in ACTION_SPACES else None
        size = attrs.get("image_size") if _is_whole(attrs.get("image_size")) else None
        for i in numbers:
            problems += _demo_problems(f["data"][f"demo_{i}"], f"demo_{i}", space, size)
        labelled = [i for i in numbers if "extraneous" in f["data"][f"demo_{i}"]]
        if labelled and len(labelled) < len(numbers):  # labels are all or nothing
            bare = min(set(numbers) - set(labelled))
            problems.append(
                f"demo_{bare} has no extraneous labels, but demo_{labelled[0]} has them"
            )
    except (OSError, RuntimeError) as err:  # a corrupt chunk or header
        problems.append(f"unreadable HDF5 data ({err})")
    return [f"{path}: {p}" for p in problems]


def _is_whole(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _attr_problems(attrs: dict) -> list[str]:
    """The file attributes a reader relies on: action space, image size, demo count."""
    problems = []
    space = attrs.get("action_space")
    if space not in ACTION_SPACES:
        found = "missing" if space is None else repr(space)
        problems.append(f"attr action_space is {found}, expected continuous or discrete")
    size = attrs.get("image_size")
    if not (_is_whole(size) and size > 0):
        found = "missing" if size is None else repr(size)
        problems.append(f"attr image_size is {found}, expected the frames' side in pixels")
    count = attrs.get("n_episodes")
    if not (_is_whole(count) and count >= 0):
        found = "missing (a write that never finished?)" if count is None else repr(count)
        problems.append(f"attr n_episodes is {found}, expected the number of demos")
    return problems


def _demo_numbers(data: h5py.Group) -> tuple[list[int], list[str]]:
    """The N of every ``/data/demo_<N>`` group, sorted, and what is wrong with the names:
    anything else under /data, or numbers that are not 0 .. K-1."""
    numbers, problems = [], []
    for name in data:
        match = DEMO_NAME.fullmatch(name)
        if match is None:
            problems.append(f"/data/{name} is not named demo_<N>")
        elif not isinstance(data.get(name, getlink=True), h5py.HardLink) or not isinstance(
            data[name], h5py.Group
        ):
            problems.append(f"/data/{name} is not a group stored in this file")
        else:
            numbers.append(int(match[1]))
    numbers.sort()
    if not numbers:
        problems.append("no demos under /data")
    elif numbers != list(range(len(numbers))):
        gap = min(set(range(len(numbers))) - set(numbers))
        problems.append(
            f"/data holds demo_{numbers[-1]} but no demo_{gap}: "
            f"demos must be numbered 0 .. {len(numbers) - 1}"
        )
    return numbers, problems


def _demo_problems(g: h5py.Group, name: str, space: str | None, size: int | None) -> list[str]:
    """One demo against the schema; ``space`` / ``size``: the file's action space and image
    size (None where the attribute is itself wrong, so the arrays cannot be held to it)."""
    problems = []
    rgb, problem = _array(g, "obs/rgb", name)
    t = None
    if problem is None:
        t, problem = _rgb_problem(rgb, f"{name}/obs/rgb", size)
    if problem is not None:
        problems.append(problem)
    # actions of an unknown space: only their length can be checked
    specs = {**PER_FRAME, "actions": ACTIONS[space] if space else (None, None)}
    for key, (trailing, kind) in specs.items():
        if key in OPTIONAL and key not in g:
            continue
        ds, problem = _array(g, key, name)
        if problem is None:
            problem = _shape_problem(ds, f"{name}/{key}", trailing, kind, t)
        if problem is None and kind in ("float", "integer"):
            problem = _value_problem(ds[()], f"{name}/{key}")
        if problem is not None:
            problems.append(problem)
    if g.get("privileged", getlink=True) is not None:
        problems += _privileged_problems(g, name, t)
    return problems


def _array(g: h5py.Group, key: str, name: str) -> tuple[h5py.Dataset | None, str | None]:
    """``g[key]`` when it is an array stored in this file and holding the data it declares,
    else (None, the problem)."""
    where = f"{name}/{key}"
    try:  # one C call per key: the link, not the object (h5py's get() costs ten times more)
        link = g.id.links.get_info(key.encode())
    except (KeyError, RuntimeError):  # no such link, or a path through an array
        return None, f"{name} has no {key}"
    if link.type != h5py.h5l.TYPE_HARD:
        return None, f"{where} is a link, expected data stored in this file"
    node = g[key]
    if not isinstance(node, h5py.Dataset):
        return None, f"{where} is a {type(node).__name__}, expected an array"
    return node, _storage_problem(node, where)


def _storage_problem(ds: h5py.Dataset, key: str) -> str | None:
    """Whether the file holds the data ``ds`` declares. HDF5 allocates lazily: a file of a
    few KB can declare a million frames, and reading them would allocate every byte."""
    if ds.size == 0:
        return None
    if ds.chunks is None:
        held, declared = ds.id.get_storage_size(), ds.nbytes
        if held < declared:
            return (
                f"{key} declares {ds.shape} {ds.dtype} ({declared} bytes), but the file "
                f"stores {held} bytes of it"
            )
        return None
    declared = math.prod(-(-n // c) for n, c in zip(ds.shape, ds.chunks, strict=True))
    held = ds.id.get_num_chunks()
    if held < declared:
        return (
            f"{key} declares {ds.shape} {ds.dtype} in {declared} chunks, but the file stores "
            f"{held} of them"
        )
    return None


def _rgb_problem(rgb: h5py.Dataset, key: str, size: int | None) -> tuple[int | None, str | None]:
    """(T, the problem) of the frames: (T, S, S, 3) uint8 with S the image size, T >= 1."""
    t = int(rgb.shape[0]) if rgb.ndim >= 1 else None
    side = size if size is not None else "S"
    if rgb.dtype != np.uint8:
        return t, f"{key} is {rgb.dtype}, expected uint8 (8-bit colour frames)"
    if rgb.ndim != 4 or rgb.shape[3] != 3 or rgb.shape[1] != rgb.shape[2]:
        return t, f"{key} is {rgb.shape}, expected (T, {side}, {side}, 3) (square RGB frames)"
    if size is not None and rgb.shape[1] != size:
        return t, f"{key} is {rgb.shape}, expected (T, {size}, {size}, 3) (attr image_size)"
    if t == 0:
        return t, f"{key} has 0 frames, expected at least 1"
    return t, None


def _shape_problem(ds: h5py.Dataset, key: str, trailing, kind, t: int | None) -> str | None:
    """A per-frame array against its (T, *trailing) shape and element ``kind`` (None: only
    the length is known)."""
    dims = [str(t) if t is not None else "T", *map(str, trailing or ())]
    expected = f"({', '.join(dims)}{',' if len(dims) == 1 else ''}) {kind or ''}".rstrip()
    if ds.ndim == 0:
        return f"{key} is a scalar {ds.dtype}, expected {expected}"
    if kind is not None and (ds.shape[1:] != tuple(trailing) or not _is_kind(ds.dtype, kind)):
        return f"{key} is {ds.shape} {ds.dtype}, expected {expected}"
    if t is not None and ds.shape[0] != t:
        return f"{key} has {ds.shape[0]} frames, obs/rgb has {t}"
    return None


def _is_kind(dtype: np.dtype, kind: str) -> bool:
    if kind == "float":
        return np.issubdtype(dtype, np.floating)
    if kind == "integer":
        return np.issubdtype(dtype, np.integer)
    return dtype == np.bool_


def _value_problem(a: np.ndarray, key: str) -> str | None:
    """NaN / inf in a float array, or a discrete action that is not one of the moves."""
    if np.issubdtype(a.dtype, np.floating):
        bad = ~np.isfinite(a)
        if bad.any():
            frame = int(np.argwhere(bad)[0][0])
            return (
                f"{key} has {int(bad.sum())} non-finite value(s) (the first, {a[bad][0]}, "
                f"at frame {frame}), expected finite numbers"
            )
        return None
    bad = (a < 0) | (a >= len(DISCRETE_MOVES))
    if bad.any():
        frame = int(np.flatnonzero(bad)[0])
        return (
            f"{key} is {a[frame]} at frame {frame}, expected a move 0..{len(DISCRETE_MOVES) - 1} "
            f"({', '.join(DISCRETE_MOVES)})"
        )
    return None


def _privileged_problems(g: h5py.Group, name: str, t: int | None) -> list[str]:
    """Task state kept beside the demo: per-frame arrays of the demo's length (one more
    in datasets collected before that state was trimmed; no reader uses it per frame)."""
    link = g.get("privileged", getlink=True)
    if not isinstance(link, h5py.HardLink) or not isinstance(g["privileged"], h5py.Group):
        return [f"{name}/privileged is not a group stored in this file"]
    problems = []
    for key in g["privileged"]:
        ds, problem = _array(g, f"privileged/{key}", name)
        if problem is None and t is not None and len(ds.shape) >= 1 and ds.shape[0] == t + 1:
            continue  # collected before eil trimmed the state the expert ended in: harmless
        if problem is None:
            problem = _shape_problem(ds, f"{name}/privileged/{key}", None, None, t)
        if problem is not None:
            problems.append(problem)
    return problems
