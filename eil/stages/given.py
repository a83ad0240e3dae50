"""Demos a user brings to ``eil run --data DIR``: the arm's own, in place of the sim's.

A real-robot run cannot collect in the sim: its demos come from the arm (``eil collect
--robot franka --teleop ...``), and the pipeline then embeds, aligns, trains and evaluates
as it does for the sim's. ``DIR`` holds the three files a run's ``data/`` holds
(``DATA_FILES``); each must be a dataset of the run's task, action space, action step and
image size, and of the right kind (extraneous demos, or perfect ones), or the run stops
before any stage with one line naming the file, the attribute and both values. The files
are copied into the run folder, so the run stays whole when ``DIR`` changes.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from eil import EilError
from eil.data.dataset import Dataset
from eil.files import atomic_output

# a run's data/ files and whether each holds perfect demos
DATA_FILES = {"extraneous": False, "perfect": True, "heldout": True}


def expected_attrs(task: str, action_space: str, step_m: float, image_size: int) -> dict:
    """What every given file must say of itself (its attrs), as a run would collect it."""
    return {
        "task": task,
        "action_space": action_space,
        "step_m": step_m,
        "image_size": image_size,
    }


def attr_mismatches(path: Path, attrs: dict, expected: dict, perfect: bool) -> list[str]:
    """One line per attribute of the dataset at ``path`` that differs from the run's."""
    wrong = []
    for key, want in expected.items():
        have = attrs.get(key)
        if isinstance(want, float):  # a step in metres, as stored (a float or a number)
            number = isinstance(have, int | float) and not isinstance(have, bool)
            same = number and abs(float(have) - want) < 1e-9
        else:
            same = have == want
        if not same:
            wrong.append(f"{path}: attr {key} is {have!r}, the run needs {want!r}")
    if bool(attrs.get("perfect")) != perfect:
        kind = "perfect demos" if perfect else "demos with extraneous segments"
        wrong.append(f"{path}: attr perfect is {attrs.get('perfect')!r}, this file holds {kind}")
    return wrong


def check_given(folder: Path, expected: dict) -> dict[str, Path]:
    """The run's data files in ``folder``, each checked (schema and ``expected`` attrs);
    refused in one line, the first problem found."""
    folder = Path(folder)
    if not folder.is_dir():
        raise EilError(f"--data {folder}: no such folder")
    files = {}
    for name, perfect in DATA_FILES.items():
        path = folder / f"{name}.h5"
        if not path.is_file():
            names = ", ".join(f"{n}.h5" for n in DATA_FILES)
            raise EilError(f"--data {folder}: no {name}.h5 (a run's data is {names})")
        with Dataset(path) as ds:  # the schema check, with its own one-line refusal
            problems = attr_mismatches(path, ds.attrs, expected, perfect)
        if problems:
            raise EilError(problems[0])
        files[name] = path
    return files


def copy_dataset(source: Path, out: Path) -> Path:
    """``source`` copied to ``out``, atomically (a copy cut short leaves nothing)."""
    with open(source, "rb") as src, atomic_output(out, replace=False) as dst:
        shutil.copyfileobj(src, dst, length=1 << 20)
    return out
