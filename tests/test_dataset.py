import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import h5py
import numpy as np
import pytest

from eil.data.dataset import Dataset, DatasetError, DatasetWriter, EpisodeData


def _episode(t=5, seed=0):
    rng = np.random.default_rng(seed)
    return EpisodeData(
        obs={
            "rgb": rng.integers(0, 255, (t, 8, 8, 3), dtype=np.uint8),
            "ee_pos": rng.normal(size=(t, 3)).astype(np.float32),
            "ee_vel": rng.normal(size=(t, 3)).astype(np.float32),
            "joint_pos": rng.normal(size=(t, 7)).astype(np.float32),
        },
        actions=rng.normal(size=(t, 3)).astype(np.float32),
        extraneous=np.arange(t) % 2 == 0,
        attrs={"seed": seed, "success": True, "goal": [1.0, 2.0, 3.0], "metrics": {"a": 1}},
        privileged={"object_pos": np.zeros((t, 3), np.float32)},
    )


ATTRS = {"task": "reach", "action_space": "continuous", "image_size": 8}


def test_round_trip(tmp_path):
    path = tmp_path / "d.h5"
    eps = [_episode(5, 0), _episode(7, 1)]
    with DatasetWriter(path, {**ATTRS, "config": {"x": 1}}) as w:
        for e in eps:
            w.add(e)
    with Dataset(path) as ds:
        assert len(ds) == 2 and ds.attrs["task"] == "reach" and ds.attrs["config"] == {"x": 1}
        for e, r in zip(eps, ds, strict=True):
            np.testing.assert_array_equal(r.rgb[()], e.obs["rgb"])
            np.testing.assert_array_equal(r.actions, e.actions)
            np.testing.assert_array_equal(r.extraneous, e.extraneous)
            assert r.attrs["goal"] == [1.0, 2.0, 3.0] and r.attrs["metrics"] == {"a": 1}
            assert r.privileged("object_pos").shape == (len(e), 3)
        s = ds.summary()
        assert s["frames"] == 12 and s["extraneous_frames"] == 3 + 4
        with pytest.raises(DatasetError, match="episode 5 does not exist"):
            ds[5]
    with h5py.File(path) as f:
        assert f["data/demo_0/obs/rgb"].compression is not None
        assert f["data/demo_0/obs/rgb"].chunks is not None


def test_interrupted_write_leaves_nothing(tmp_path):
    path = tmp_path / "d.h5"
    with pytest.raises(KeyboardInterrupt), DatasetWriter(path, {}) as w:
        w.add(_episode())
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_at_any_moment_of_a_write(tmp_path):
    """A Ctrl-C raised inside h5py's file-object callbacks crashed the interpreter (seen in
    CI as a segfault of an interrupted `eil collect`). Interrupt 300 writes, each at another
    moment, with eil's own handler: every one must stop cleanly and leave nothing behind."""
    script = textwrap.dedent(
        f"""
        import signal
        import numpy as np
        from eil import interrupts
        from eil.data.dataset import DatasetWriter, EpisodeData

        interrupts.install()
        signal.signal(signal.SIGALRM, interrupts.on_signal)
        rgb = np.random.default_rng(0).integers(0, 255, (40, 64, 64, 3), dtype=np.uint8)
        ep = EpisodeData(obs={{"rgb": rgb}}, actions=np.zeros((40, 3), np.float32),
                         extraneous=np.zeros(40, bool))
        stopped = 0
        for i in range(300):
            try:  # writes until the alarm stops it, however fast this machine writes
                signal.setitimer(signal.ITIMER_REAL, 0.001 + (i % 50) * 0.0007)
                with DatasetWriter({str(tmp_path / "d.h5")!r}, {{}}) as w:
                    while True:
                        w.add(ep)
            except KeyboardInterrupt:
                stopped += 1
            signal.setitimer(signal.ITIMER_REAL, 0)
            interrupts.install()
        print("stopped", stopped)
        """
    )
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "Exception ignored" not in r.stderr, r.stderr[-2000:]
    assert int(r.stdout.split()[-1]) == 300
    assert list(tmp_path.iterdir()) == []


def test_a_writer_dropped_unclosed_aborts_without_crashing(tmp_path):
    """An interruption between a writer's constructor and its ``with`` (one write in
    thousands of the test above) leaves a writer nobody closes. Left to Python's teardown,
    its file object closes before HDF5 and HDF5's late close crashes the interpreter.
    Dropped by reference count or by the cycle collector, it must abort cleanly and release
    the lock."""
    script = textwrap.dedent(
        f"""
        import gc
        import numpy as np
        from eil.data.dataset import AtomicH5File, DatasetWriter, EpisodeData

        path = {str(tmp_path / "d.h5")!r}
        ep = EpisodeData(obs={{"rgb": np.zeros((3, 8, 8, 3), np.uint8)}},
                         actions=np.zeros((3, 3), np.float32), extraneous=np.zeros(3, bool))
        w = DatasetWriter(path, {{}})
        w.add(ep)
        del w
        w = DatasetWriter(path, {{}})  # the lock went with it
        w.add(ep)
        w.cycle = w
        del w
        gc.collect()
        DatasetWriter(path, {{}}).abort()  # the cycle collector's released it too
        h5 = AtomicH5File(path, replace=False)
        h5.file.create_group("x")
        del h5
        print("done")
        """
    )
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.split() == ["done"], r.stderr[-2000:]
    assert r.stderr == ""
    assert list(tmp_path.iterdir()) == []


def test_existing_target_refused_unless_forced(tmp_path):
    path = tmp_path / "d.h5"
    path.write_text("precious")
    with pytest.raises(DatasetError, match="already exists"):
        DatasetWriter(path, {})
    assert path.read_text() == "precious"
    with DatasetWriter(path, ATTRS, force=True) as w:
        w.add(_episode())
    assert len(Dataset(path)) == 1


def test_unwritable_or_missing_folder(tmp_path):
    with pytest.raises(DatasetError, match="does not exist"):
        DatasetWriter(tmp_path / "nope" / "d.h5", {})
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        targets = [ro / "d.h5", Path("/sys/eil-test.h5")]
        refused = 0
        for target in targets:
            try:
                with tempfile.TemporaryFile(dir=target.parent):
                    continue  # writable here (root ignores modes): nothing to check
            except OSError:
                pass
            refused += 1
            with pytest.raises(DatasetError, match="not writable"):
                DatasetWriter(target, {})
            assert not target.exists()
        assert refused >= 1, "no unwritable folder found to test against"
    finally:
        ro.chmod(0o700)


def test_reader_rejects_missing_non_hdf5_and_foreign(tmp_path):
    with pytest.raises(DatasetError, match="no such file"):
        Dataset(tmp_path / "missing.h5")
    text = tmp_path / "t.h5"
    text.write_text("hello")
    with pytest.raises(DatasetError, match="not an HDF5 file"):
        Dataset(text)
    foreign = tmp_path / "f.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = np.zeros(3)
    with pytest.raises(DatasetError, match="not an eil dataset"):
        Dataset(foreign)
