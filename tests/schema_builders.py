"""Small files in eil's formats, written from the documented layouts (not by eil's own
writers, so that the schema tests can spoil them field by field), and eil's CLI run in
process."""

import h5py
import numpy as np
from cli_runner import run_in_process

T, SIZE = 6, 8


def write_dataset(path, demos=3, space="continuous", t=T, size=SIZE, seed=0):
    """A small dataset in the documented layout, written with h5py (not eil's writer, so
    that the bad files below are built from the format itself)."""
    rng = np.random.default_rng(seed)
    with h5py.File(path, "w") as f:
        f.attrs.update(
            eil_format="eil-dataset/1",
            eil_version="test",
            task="reach",
            robot="sim",
            action_space=space,
            step_m=0.05,
            image_size=size,
            n_episodes=demos,
        )
        data = f.create_group("data")
        for i in range(demos):
            g = data.create_group(f"demo_{i}")
            obs = g.create_group("obs")
            rgb = rng.integers(0, 255, (t, size, size, 3), dtype=np.uint8)
            obs.create_dataset("rgb", data=rgb, chunks=(min(t, 4) or 1, size, size, 3))
            for key, width in (("ee_pos", 3), ("ee_vel", 3), ("joint_pos", 7)):
                obs.create_dataset(key, data=rng.normal(size=(t, width)).astype(np.float32))
            if space == "continuous":
                actions = rng.uniform(-1, 1, (t, 3)).astype(np.float32)
            else:
                actions = rng.integers(0, 6, t).astype(np.int64)
            g.create_dataset("actions", data=actions)
            g.create_dataset("extraneous", data=np.arange(t) % 3 == 0)
            g.attrs["success"] = True
    return path


def eil(monkeypatch, capsys, *args) -> tuple[int, str, str]:
    """``eil ARGS`` in this process: exit code, stdout, stderr."""
    r = run_in_process(monkeypatch, capsys, *args)
    return r.returncode, r.stdout, r.stderr
