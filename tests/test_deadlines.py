"""Nothing hangs and nothing outlives a kill: the libfranka handshake deadline (a host that
accepts TCP and never answers), Ctrl-C / SIGTERM while connecting, motion deadlines, and
collect workers that end with their parent. Every address is a 127.x loopback one."""

import os
import random
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from cli_runner import EIL, alive, children, started_workers, writing_into
from test_hil import FRANKY_SIM, FrankySim

from eil.hw import FrankaRobot, franka, libfranka
from eil.hw.libfranka import (
    FrankaError,
    call_with_deadline,
    check_handshake,
    connect_request,
    motion_deadline_s,
)
from eil.sim.mirror import SimCamera

HANDSHAKE_ERROR = "accepted TCP but did not answer the libfranka handshake"


class Listener:
    """A TCP listener on the libfranka port of a fresh 127.x address; ``answer`` decides what
    it does with a connection (default: accept and never say a word)."""

    def __init__(self, answer=None):
        self.sock = socket.socket()
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        for _ in range(50):
            self.host = f"127.0.{random.randint(1, 250)}.{random.randint(2, 250)}"
            try:
                self.sock.bind((self.host, libfranka.FCI_PORT))
                break
            except OSError:
                continue
        self.sock.listen(8)
        self.accepted = threading.Event()
        self.conns: list[socket.socket] = []
        self.answer = answer
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(conn)
            self.accepted.set()
            if self.answer is not None:
                threading.Thread(target=self.answer, args=(conn,), daemon=True).start()

    def close(self):
        self.sock.close()
        for c in self.conns:
            c.close()


@pytest.fixture
def bare():
    listener = Listener()
    yield listener
    listener.close()


def _deploy(host: str, out: Path, *extra) -> subprocess.Popen:
    return subprocess.Popen(
        [*EIL, "deploy", "--robot", "franka", "--host", host, "--camera", "sim"]
        + ["--policy", "random", "--out", str(out), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@pytest.mark.parametrize("dry_run", [False, True], ids=["live", "dry-run"])
def test_bare_listener_is_refused_within_15_s(tmp_path, bare, dry_run):
    # live: the default handshake deadline; dry-run: a shorter one, given
    extra = ["--dry-run", "--handshake-timeout", "1"] if dry_run else []
    proc = _deploy(bare.host, tmp_path / "run", *extra)
    try:
        assert bare.accepted.wait(120), "eil deploy never connected"
        start = time.monotonic()
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    elapsed = time.monotonic() - start
    assert proc.returncode == 2, err
    lines = err.strip().splitlines()
    assert lines[-1].startswith("error:") and HANDSHAKE_ERROR in lines[-1], err
    assert f"{bare.host}:1337" in lines[-1] and "Traceback" not in err
    assert elapsed < 15, f"refused only after {elapsed:.1f} s"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_while_connecting_stops_at_once(tmp_path, bare, sig):
    """A signal during the handshake wait stops deploy then, not at the wait's end (30 s
    here: the bound below leaves a loaded machine room to unwind and close the camera)."""
    proc = _deploy(bare.host, tmp_path / "run", "--handshake-timeout", "30")
    try:
        assert bare.accepted.wait(120), "eil deploy never connected"
        time.sleep(0.5)  # well inside the handshake wait
        start = time.monotonic()
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    elapsed = time.monotonic() - start
    assert proc.returncode == 128 + sig, err
    assert "interrupted" in err and "Traceback" not in err
    assert elapsed < 5.0, f"stopped {elapsed:.2f} s after {sig.name}"


def test_handshake_probe_unit(bare):
    """The probe itself: the wire format, a silent host, a host that closes, a host that
    answers something else, and one that answers as libfranka does."""
    request = connect_request(40000, command_id=7)
    assert struct.unpack("<IIIHH", request) == (0, 7, 16, libfranka.LIBFRANKA_VERSION, 40000)
    start = time.monotonic()
    with pytest.raises(FrankaError, match=HANDSHAKE_ERROR):
        check_handshake(bare.host, handshake_timeout_s=0.5)
    assert time.monotonic() - start < 3

    def close(conn):
        conn.recv(16)
        conn.close()

    def garbage(conn):
        conn.recv(16)
        conn.sendall(b"HTTP/1.1 400 Bad\r\n")

    def like_libfranka(conn):
        command, command_id, _ = struct.unpack("<III", conn.recv(16)[:12])
        conn.sendall(struct.pack("<III", command, command_id, 20) + bytes(8))

    for answer, message in [
        (close, "closed the connection without answering"),
        (garbage, "answered the libfranka handshake with something else"),
        (like_libfranka, None),
    ]:
        server = Listener(answer)
        try:
            if message is None:
                assert check_handshake(server.host, handshake_timeout_s=2.0) < 2.0
            else:
                with pytest.raises(FrankaError, match=message):
                    check_handshake(server.host, handshake_timeout_s=2.0)
        finally:
            server.close()


def test_installed_libfranka_speaks_the_probed_version(bare):
    """The probe sends libfranka's Connect request as the installed libfranka does: read
    franky's own request off the wire (a library upgrade that changes it fails here)."""
    pytest.importorskip("franky")
    code = (
        "import franky\n"
        "try:\n"
        f"    franky.Robot({bare.host!r}, realtime_config=franky.RealtimeConfig.Ignore)\n"
        "except Exception:\n"
        "    pass\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code])
    try:
        assert bare.accepted.wait(60)
        conn = bare.conns[0]
        conn.settimeout(10)
        data = b""
        while len(data) < 16:
            chunk = conn.recv(16 - len(data))
            assert chunk, f"franky closed the connection after {len(data)} bytes"
            data += chunk
    finally:
        proc.kill()
        proc.wait(10)
    command, _, size, version, _ = struct.unpack("<IIIHH", data)
    assert (command, size, version) == (0, 16, libfranka.LIBFRANKA_VERSION)


def test_motion_deadline_and_call_deadline():
    q = np.zeros(7)
    step = motion_deadline_s(q, q + 0.1, 0.3)
    # franky-sim took 0.6 s for a 0.1 rad joint move at dynamics factor 0.3: the bound is
    # above what a healthy arm needs, and grows with distance and slower dynamics
    assert 0.6 < step < 20  # a bound against a hang, with room for a loaded machine
    assert motion_deadline_s(q, q + 1.0, 0.3) > step
    assert motion_deadline_s(q, q + 0.1, 0.05) > step
    assert motion_deadline_s(q, q, 0.1) >= 10.0  # the margin alone

    released = []
    start = time.monotonic()
    with pytest.raises(TimeoutError):
        call_with_deadline(lambda: time.sleep(2.0) or "late", 0.1, "test", released.append)
    assert time.monotonic() - start < 1.5  # at the deadline, not when the call ends
    wait = time.monotonic() + 10  # a loaded machine may run the late call's thread late
    while not released and time.monotonic() < wait:
        time.sleep(0.05)
    assert released == ["late"]  # a result that came after the deadline is released
    assert call_with_deadline(lambda: 3, 1.0, "test") == 3
    with pytest.raises(ZeroDivisionError):
        call_with_deadline(lambda: 1 / 0, 1.0, "test")


def _interrupt_after(delay_s: float) -> threading.Timer:
    """A Ctrl-C (as the CLI's handler raises it, here on SIGUSR1 so that a late one cannot
    stop pytest) delivered to this process after ``delay_s``."""
    timer = threading.Timer(delay_s, os.kill, (os.getpid(), signal.SIGUSR1))
    timer.start()
    return timer


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


@pytest.mark.hil
def test_probe_passes_franky_sim_and_motions_are_bounded(monkeypatch):
    """Against a real libfranka server the probe passes and franky connects after it; a
    Ctrl-C during a motion stops the arm at once (not retried as a reflex); a motion that
    outlasts its deadline is an error and the arm is stopped."""
    pytest.importorskip("franky")
    if not Path(FRANKY_SIM).exists():
        pytest.skip("franky-sim is not installed")

    sim = FrankySim()
    try:
        assert check_handshake(sim.host) < 5.0
        robot = FrankaRobot(
            host=sim.host, camera=SimCamera("reach", 32), image_size=32, dynamics_factor=0.3
        )
        with robot:
            robot.reset(seed=0)
            q = robot._measured_joints()
            robot.dynamics_factor = 0.05  # a slow motion, several seconds long
            robot.arm.relative_dynamics_factor = 0.05
            sent = len(robot.sent)
            previous = signal.signal(signal.SIGUSR1, _raise_interrupt)
            start = time.monotonic()
            timer = _interrupt_after(1.0)
            try:
                with pytest.raises(KeyboardInterrupt):
                    robot._move(q + np.array([0.5, 0, 0, 0, 0, 0, 0]))  # ~5 s at 0.05
                stopped = time.monotonic() - start
            finally:
                timer.cancel()
                signal.signal(signal.SIGUSR1, previous)
            assert stopped < 2.0, f"the motion ran on for {stopped - 1:.1f} s after Ctrl-C"
            assert len(robot.sent) == sent + 1  # stopped, not retried as a reflex
            time.sleep(0.5)
            assert np.abs(np.array(robot._state().dq)).max() < 0.05  # stopped
            robot.arm.recover_from_errors()
            q = robot._measured_joints()
            robot.dynamics_factor = robot.arm.relative_dynamics_factor = 0.3
            monkeypatch.setattr(franka, "motion_deadline_s", lambda *a, **k: 0.05)
            start = time.monotonic()
            with pytest.raises(FrankaError, match="did not finish within 0.1 s"):
                robot._move(q + np.array([0.3, 0, 0, 0, 0, 0, 0]))
            assert time.monotonic() - start < 2.0
            time.sleep(0.5)
            assert np.abs(np.array(robot._state().dq)).max() < 0.05  # stopped, not moving
    finally:
        sim.stop()


# ---- collect workers ----------------------------------------------------------------------


def _collecting(tmp_path: Path) -> tuple[subprocess.Popen, list[int]]:
    """``eil collect --workers 2 --episodes 400`` a few episodes in; (process, its workers)."""
    proc = subprocess.Popen(
        [*EIL, "collect", "--episodes", "400", "--workers", "2"]
        + ["--out", str(tmp_path / "big.h5")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if len(started_workers(proc.pid)) >= 2 and writing_into(proc.pid, tmp_path):
            break
        assert proc.poll() is None, proc.communicate()[1]
        time.sleep(0.2)
    else:
        proc.kill()
        pytest.fail("collection did not start")
    time.sleep(3.0)  # episodes in flight, some written
    return proc, children(proc.pid)


def test_sigterm_of_collect_leaves_no_worker_and_no_file(tmp_path):
    proc, children = _collecting(tmp_path)
    proc.send_signal(signal.SIGTERM)  # the parent alone, as `kill PID` does
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 143, err
    assert "interrupted" in err and "Traceback" not in err
    deadline = time.monotonic() + 5
    while any(alive(p) for p in children) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(alive(p) for p in children), "a worker outlived its parent"
    assert list(tmp_path.iterdir()) == []


def test_sigkill_of_collect_takes_its_workers_along(tmp_path):
    proc, children = _collecting(tmp_path)
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    deadline = time.monotonic() + 5
    while any(alive(p) for p in children) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(alive(p) for p in children), "a worker outlived its killed parent"
    assert list(tmp_path.iterdir()) == []  # no hidden temporary file either
