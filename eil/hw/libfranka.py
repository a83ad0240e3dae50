"""The libfranka side of the real arm that eil checks itself, so that nothing waits on the
arm for ever: the TCP reachability check, the libfranka handshake probe (libfranka waits for
ever on a host that accepts TCP and never answers), the deadline of a joint motion from the
arm's limits, and a call run off the main thread with a deadline. ``FrankaRobot``
(``franka.py``) uses them around franky.
"""

from __future__ import annotations

import contextlib
import socket
import struct
import threading
import time
from collections.abc import Callable

import numpy as np

from eil import EilError

FCI_PORT = 1337  # libfranka's command connection
# The libfranka wire format (research_interface, little-endian): every TCP message starts
# with (command uint32, command id uint32, size uint32, header included); Connect (command 0)
# carries (protocol version uint16, UDP port uint16). Version 10 is what the libfranka in
# franky-control 2.0 (libfranka 0.21.2) sends, read off its Connect request.
LIBFRANKA_VERSION = 10
CONNECT_COMMAND = 0
_HEADER = struct.Struct("<III")
_CONNECT = struct.Struct("<HH")
# Panda / FR3 joint limits (rad/s, rad/s^2, rad/s^3; what franky reports), scaled by the
# dynamics factor for the motion deadline
JOINT_VEL_LIMIT = (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61)
JOINT_ACC_LIMIT = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
JOINT_JERK_LIMIT = (7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0)


class FrankaError(EilError):
    """The arm refused, faulted or cannot be reached; the message says what to do."""


def _open_fci(host: str, timeout_s: float) -> socket.socket:
    try:
        return socket.create_connection((host, FCI_PORT), timeout=timeout_s)
    except OSError as err:
        raise FrankaError(
            f"cannot reach a Franka controller at {host}:{FCI_PORT} ({err.strerror or err}); "
            "check the IP, the network cable and that FCI is enabled in Desk"
        ) from None


def check_reachable(host: str, timeout_s: float = 3.0) -> None:
    """Fail fast (instead of libfranka's long connect timeout) when nothing listens."""
    _open_fci(host, timeout_s).close()


def connect_request(udp_port: int, command_id: int = 0, version: int = LIBFRANKA_VERSION) -> bytes:
    """libfranka's Connect request: header, then protocol version and our UDP port."""
    size = _HEADER.size + _CONNECT.size
    return _HEADER.pack(CONNECT_COMMAND, command_id, size) + _CONNECT.pack(version, udp_port)


def check_reply_header(data: bytes, command_id: int, where: str) -> None:
    """Refuse a reply header that is not the answer to our Connect request."""
    command, reply_id, size = _HEADER.unpack(data)
    if command != CONNECT_COMMAND or reply_id != command_id or size < _HEADER.size:
        raise FrankaError(
            f"{where} answered the libfranka handshake with something else (command "
            f"{command}, id {reply_id}, size {size}; expected command {CONNECT_COMMAND}, id "
            f"{command_id}); is it a Franka controller?"
        )


def check_handshake(
    host: str, connect_timeout_s: float = 3.0, handshake_timeout_s: float = 5.0
) -> float:
    """Connect to ``host``'s FCI port, send libfranka's Connect request and require the
    reply's header within ``handshake_timeout_s``; returns the seconds the reply took.

    libfranka waits for that reply without a deadline, so a host that accepts TCP and never
    answers (another program on the port, a hung controller) would hang franky for ever.
    """
    where = f"{host}:{FCI_PORT}"
    tcp = _open_fci(host, connect_timeout_s)
    with tcp, socket.socket(tcp.family, socket.SOCK_DGRAM) as udp:
        udp.bind((tcp.getsockname()[0], 0))  # where a controller would stream the state
        start = time.monotonic()
        try:
            tcp.settimeout(handshake_timeout_s)
            tcp.sendall(connect_request(udp.getsockname()[1]))
            reply = _recv_exactly(tcp, _HEADER.size, start + handshake_timeout_s)
        except TimeoutError:
            raise FrankaError(
                f"{where} accepted TCP but did not answer the libfranka handshake within "
                f"{handshake_timeout_s:g} s; is it a Franka controller with FCI enabled (and "
                "not another program listening on that port)?"
            ) from None
        except ConnectionError as err:
            raise FrankaError(
                f"{where} accepted TCP but closed the connection without answering the "
                f"libfranka handshake ({err.strerror or err}); is it a Franka controller with "
                "FCI enabled, and is no other program connected to it?"
            ) from None
        except OSError as err:
            raise FrankaError(
                f"{where}: the libfranka handshake failed ({err.strerror or err})"
            ) from None
        check_reply_header(reply, 0, where)
        return time.monotonic() - start


def _recv_exactly(sock: socket.socket, n: int, deadline: float) -> bytes:
    """``n`` bytes from ``sock`` before the monotonic ``deadline`` (else TimeoutError)."""
    data = b""
    while len(data) < n:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError
        sock.settimeout(left)
        chunk = sock.recv(n - len(data))
        if not chunk:
            raise ConnectionError("connection closed")
        data += chunk
    return data


def motion_deadline_s(
    q_from: np.ndarray,
    q_to: np.ndarray,
    dynamics_factor: float,
    slack: float = 3.0,
    margin_s: float = 10.0,  # a loaded machine or a slow simulator, not a hang
) -> float:
    """The longest a rest-to-rest joint motion from ``q_from`` to ``q_to`` may take: the
    slowest joint's time-optimal duration under the arm's velocity, acceleration and jerk
    limits scaled by ``dynamics_factor`` (trapezoid, or triangle when the move is too short
    to reach full speed, plus the jerk ramps), times ``slack``, plus ``margin_s``."""
    d = np.abs(np.asarray(q_to, np.float64) - np.asarray(q_from, np.float64))
    v = np.array(JOINT_VEL_LIMIT) * dynamics_factor
    a = np.array(JOINT_ACC_LIMIT) * dynamics_factor
    j = np.array(JOINT_JERK_LIMIT) * dynamics_factor
    ramps = 2 * a / j
    t = np.where(d >= v * v / a, d / v + v / a, 2 * np.sqrt(d / a)) + ramps
    return slack * float(t.max()) + margin_s


def call_with_deadline(fn: Callable, timeout_s: float, what: str, release=None):
    """``fn()`` run on a helper thread, its result or its exception; TimeoutError when it
    takes longer than ``timeout_s``. The calling (main) thread waits interruptibly, so that
    Ctrl-C and SIGTERM act at once even while a blocking C++ call runs; a result that comes
    after the caller gave up is handed to ``release`` (e.g. to drop a late connection)."""
    done = threading.Event()
    box: dict = {}
    lock = threading.Lock()

    def run() -> None:
        try:
            box["value"] = fn()
        except BaseException as err:  # handed to the caller
            box["error"] = err
        with lock:
            done.set()
            late = box.get("abandoned", False)
        if late and release is not None and "value" in box:
            with contextlib.suppress(Exception):
                release(box.pop("value"))

    threading.Thread(target=run, name=f"eil-{what}", daemon=True).start()
    interrupted = True
    try:
        done.wait(timeout_s)  # interruptible: signal handlers run meanwhile
        interrupted = False
    finally:
        with lock:
            finished = done.is_set()
            box["abandoned"] = interrupted or not finished
        if interrupted and finished and release is not None and "value" in box:
            with contextlib.suppress(Exception):
                release(box.pop("value"))
    if not finished:
        raise TimeoutError(f"{what} took longer than {timeout_s:g} s")
    if "error" in box:
        raise box["error"]
    return box["value"]
