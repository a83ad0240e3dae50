"""Atomic outputs and output locks (eil/files.py): nothing half-written or stale survives an
exception or a kill, and a second writer of the same output is refused with the holder's pid."""

import errno
import os
import signal
import subprocess
import sys
import textwrap
import time

import h5py
import pytest

from eil import EilError
from eil import files as files_mod
from eil.data.dataset import DatasetWriter
from eil.files import atomic_output, output_lock


def _child(code: str) -> subprocess.Popen:
    """A Python child running ``code``; it prints "ready" once it is where the test wants it
    (and may wait for its stdin to close)."""
    return subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(code)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_ready(proc: subprocess.Popen) -> None:
    line = proc.stdout.readline()
    assert line.strip() == "ready", proc.stderr.read()


def test_second_writer_is_refused_naming_the_holder_pid(tmp_path):
    out = tmp_path / "run"
    with output_lock(out):
        r = subprocess.run(
            [
                sys.executable,
                "-c",
                f"from eil.files import output_lock\nwith output_lock({str(out)!r}): pass",
            ],
            capture_output=True,
            text=True,
            timeout=30,
        )
        assert r.returncode != 0
        assert f"pid {os.getpid()}" in r.stderr and str(out) in r.stderr
        # the same output by another spelling is the same lock
        again = output_lock(tmp_path / "." / "run")
        with pytest.raises(EilError, match="already being written"), again:
            pass
    with output_lock(out):  # released at the end of the block
        pass
    assert list(tmp_path.iterdir()) == []  # a lock is never a file


def test_lock_is_released_when_its_holder_is_killed(tmp_path):
    out = tmp_path / "data.h5"
    proc = _child(
        f"""
        import time
        from eil.files import output_lock
        with output_lock({str(out)!r}):
            print("ready", flush=True)
            time.sleep(60)
        """
    )
    try:
        _wait_ready(proc)
        with pytest.raises(EilError, match=f"pid {proc.pid}"), output_lock(out):
            pass
    finally:
        proc.kill()
        proc.wait(10)
    with output_lock(out):  # kill -9 left no stale lock behind
        pass
    assert list(tmp_path.iterdir()) == []


def test_atomic_output_commits_only_on_success(tmp_path):
    out = tmp_path / "x.bin"
    with pytest.raises(RuntimeError), atomic_output(out, replace=False) as f:
        f.write(b"half")
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []
    with atomic_output(out, replace=False) as f:
        f.write(b"first")
        assert list(tmp_path.iterdir()) == []  # no name until it is complete
    assert out.read_bytes() == b"first"
    with atomic_output(out, replace=True) as f:
        f.write(b"second")
    assert out.read_bytes() == b"second" and list(tmp_path.iterdir()) == [out]
    late = atomic_output(out, replace=False)
    with pytest.raises(EilError, match="appeared while it was being written"), late as f:
        f.write(b"third")
    assert out.read_bytes() == b"second"


def test_target_that_appears_meanwhile_is_not_overwritten(tmp_path):
    out = tmp_path / "x.bin"
    raced = atomic_output(out, replace=False)
    with pytest.raises(EilError, match="appeared while it was being written"), raced as f:
        f.write(b"ours")
        out.write_bytes(b"someone else's")
    assert out.read_bytes() == b"someone else's"
    assert list(tmp_path.iterdir()) == [out]


def test_atomic_output_leaves_nothing_after_kill_9_mid_write(tmp_path):
    out = tmp_path / "big.bin"
    proc = _child(
        f"""
        import time
        from eil.files import atomic_output
        with atomic_output({str(out)!r}, replace=True) as f:
            f.write(b"x" * (1 << 20))
            f.flush()
            print("ready", flush=True)
            time.sleep(60)
        """
    )
    try:
        _wait_ready(proc)
        assert list(tmp_path.iterdir()) == []
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    assert proc.returncode == -signal.SIGKILL
    time.sleep(0.1)
    assert list(tmp_path.iterdir()) == []


def test_named_fallback_without_o_tmpfile(tmp_path, monkeypatch):
    real_open = os.open

    def no_tmpfile(path, flags, *args, **kw):
        if flags & os.O_TMPFILE == os.O_TMPFILE:
            raise OSError(errno.EOPNOTSUPP, "Operation not supported")
        return real_open(path, flags, *args, **kw)

    monkeypatch.setattr(files_mod.os, "open", no_tmpfile)
    out = tmp_path / "x.bin"
    with pytest.raises(RuntimeError), atomic_output(out, replace=False) as f:
        f.write(b"half")
        raise RuntimeError
    assert list(tmp_path.iterdir()) == []
    with atomic_output(out, replace=False) as f:
        f.write(b"one")
    with atomic_output(out, replace=True) as f:
        f.write(b"two")
    with pytest.raises(EilError, match="appeared"), atomic_output(out, replace=False) as f:
        f.write(b"three")
    assert out.read_bytes() == b"two" and list(tmp_path.iterdir()) == [out]


def test_unwritable_or_missing_folder_is_a_clear_error(tmp_path):
    with (
        pytest.raises(EilError, match="does not exist"),
        atomic_output(tmp_path / "no" / "x", replace=False),
    ):
        pass
    with pytest.raises(EilError, match="is a directory"), atomic_output(tmp_path, replace=True):
        pass


def test_second_dataset_writer_is_refused_and_the_first_completes(tmp_path):
    """Two `eil collect --out same.h5` at once: the second is refused (naming the first's
    pid) instead of both exiting 0 and the second overwriting the first."""
    out = tmp_path / "same.h5"
    proc = _child(
        f"""
        import sys
        import numpy as np
        from eil.data.dataset import DatasetWriter, EpisodeData
        with DatasetWriter({str(out)!r}, {{"task": "first"}}) as w:
            print("ready", flush=True)
            sys.stdin.read()  # until the test is done with its checks
            w.add(EpisodeData(
                obs={{"rgb": np.zeros((2, 8, 8, 3), np.uint8)}},
                actions=np.zeros((2, 3), np.float32),
                extraneous=np.zeros(2, bool),
            ))
        """
    )
    try:
        _wait_ready(proc)
        with pytest.raises(EilError, match=f"already being written.*pid {proc.pid}"):
            DatasetWriter(out, {"task": "second"})
        with pytest.raises(EilError, match=f"pid {proc.pid}"):
            DatasetWriter(out, {"task": "second"}, force=True)  # --force does not break in
    finally:
        proc.stdin.close()
        assert proc.wait(30) == 0, proc.stderr.read()
    with h5py.File(out, "r") as f:  # the first writer's dataset, whole
        assert f.attrs["task"] == "first" and f.attrs["n_episodes"] == 1
