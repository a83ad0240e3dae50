"""Output files that a crash, an error or a kill never leaves half-written, and a lock that
makes one eil process the only writer of an output (a file or a run folder).

``atomic_output`` writes into an anonymous file (``O_TMPFILE``) in the target's folder and
links it into place only once it is complete and on disk; until then there is no name to
clean up, so even kill -9 leaves nothing behind. ``output_lock`` is an abstract-namespace
Unix socket: the kernel drops it with its process, so no lock file outlives a kill either.
Both are Linux mechanisms.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import hashlib
import os
import secrets
import socket
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

from eil import EilError

LOCK_PREFIX = b"\0eil-output-"  # + sha256 of the real path; leading NUL: abstract namespace
LOCK_PROBE_S = 1.0  # how long a refused writer waits to learn the holder's pid
# O_TMPFILE refused: the filesystem (EOPNOTSUPP), or a kernel without it (EISDIR / EINVAL)
_NO_TMPFILE = (errno.EOPNOTSUPP, errno.EISDIR, errno.EINVAL)


class OutputError(EilError):
    """An output that cannot be written, or that another eil process is writing."""


def output_folder(path: Path) -> Path:
    """The existing folder that ``path`` will be written in, or an error saying why not."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise OutputError(f"{path} is a directory")
    if not folder.is_dir():
        raise OutputError(f"folder {folder} does not exist")
    return folder


def _not_writable(folder: Path, err: OSError) -> OutputError:
    return OutputError(f"folder {folder} is not writable ({err.strerror or err})")


def check_folder_writable(path: Path) -> Path:
    """Really create (and drop) an anonymous file next to ``path``: ``os.access`` says yes to
    root on read-only mounts such as /sys. Returns the folder."""
    folder = output_folder(path)
    fd, tmp = _open_anonymous(folder, Path(path).name)
    os.close(fd)
    if tmp is not None:
        tmp.unlink(missing_ok=True)
    return folder


def _umask() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    return 0o022


def _open_anonymous(folder: Path, name: str) -> tuple[int, Path | None]:
    """(fd, None) of an anonymous file in ``folder``; where the filesystem refuses
    ``O_TMPFILE``, (fd, path) of a hidden named one instead. Read-write, not write-only:
    HDF5 reads back what it wrote."""
    try:
        return os.open(folder, os.O_TMPFILE | os.O_RDWR | os.O_CLOEXEC, 0o666), None
    except OSError as err:
        if err.errno not in _NO_TMPFILE:
            raise _not_writable(folder, err) from None
    tmp = folder / f".{name}.{secrets.token_hex(4)}.tmp"
    try:
        fd = os.open(tmp, os.O_RDWR | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o666)
    except OSError as err:
        raise _not_writable(folder, err) from None
    return fd, tmp


def _fsync_folder(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _link_anonymous(fd: int, folder: Path, path: Path, replace: bool) -> None:
    """Give the anonymous file ``fd`` the name ``path`` (then fsync the folder). A dir fd
    makes ``os.link`` call linkat with AT_SYMLINK_FOLLOW, which the /proc link needs."""
    source = f"/proc/self/fd/{fd}"
    dfd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    try:
        if replace:
            hidden = f".{path.name}.{secrets.token_hex(4)}.tmp"
            os.link(source, hidden, dst_dir_fd=dfd)  # the narrowest window a kill could hit
            os.replace(hidden, path.name, src_dir_fd=dfd, dst_dir_fd=dfd)
        else:
            try:
                os.link(source, path.name, dst_dir_fd=dfd)
            except FileExistsError:
                raise _appeared(path) from None
        os.fsync(dfd)
    finally:
        os.close(dfd)


def _appeared(path: Path) -> OutputError:
    return OutputError(f"{path} appeared while it was being written; not overwriting it")


@contextlib.contextmanager
def atomic_output(path: Path, *, replace: bool) -> Iterator[BinaryIO]:
    """A binary file (readable, writable, seekable) that becomes ``path`` when the ``with``
    block ends without an exception, complete and fsynced; nothing is left otherwise.

    ``replace``: an existing ``path`` is replaced in one step; without it ``path`` must not
    exist when the data is linked in (a target that appeared meanwhile is refused, never
    overwritten). The data lives in an anonymous file that vanishes with the process until
    then; where the filesystem has no ``O_TMPFILE``, in a hidden ``.NAME.XXXX.tmp`` that an
    exception removes (a kill can leave that one behind). Other programs may write into the
    file through ``f"/proc/{os.getpid()}/fd/{f.fileno()}"``.
    """
    path = Path(path)
    folder = output_folder(path)
    fd, tmp = _open_anonymous(folder, path.name)
    try:
        if tmp is not None:
            os.fchmod(fd, 0o666 & ~_umask())  # as a plain open() would have created it
        with open(fd, "w+b", closefd=False) as f:
            yield f
            if not f.closed:  # a writer may close it itself
                f.flush()
        os.fsync(fd)
        if tmp is None:
            _link_anonymous(fd, folder, path, replace)
        elif replace:
            os.replace(tmp, path)
            tmp = None
            _fsync_folder(folder)
        else:
            try:
                os.link(tmp, path)
            except FileExistsError:
                raise _appeared(path) from None
            _fsync_folder(folder)
    finally:
        os.close(fd)
        if tmp is not None:
            tmp.unlink(missing_ok=True)


def lock_name(path: Path) -> bytes:
    """The abstract socket name that stands for the lock on ``path``."""
    real = os.path.realpath(path)
    return LOCK_PREFIX + hashlib.sha256(real.encode()).hexdigest().encode()


def _holder_pid(name: bytes) -> int | None:
    """The pid of the process listening on ``name`` (``SO_PEERCRED``), None if it is gone or
    does not answer in time."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as probe:
        probe.settimeout(LOCK_PROBE_S)
        try:
            probe.connect(name)
            creds = probe.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, 12)
        except OSError:
            return None
    pid, _uid, _gid = struct.unpack("3i", creds)
    return pid or None


@contextlib.contextmanager
def output_lock(path: Path) -> Iterator[None]:
    """Be the only eil writer of ``path`` (a file or a run folder, by its real path) while
    the ``with`` block runs; a second writer is refused at once, with the holder's pid.

    Linux only: the lock is an abstract-namespace Unix socket, which the kernel removes with
    the process (kill -9 included), so there is never a stale lock to clean up. Its fd is not
    inherited across exec; a child made by a bare ``fork`` would hold it too. Processes in
    different network namespaces (containers) do not see each other's locks.
    """
    name = lock_name(path)
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)  # close-on-exec (PEP 446)
    try:
        sock.bind(name)
    except OSError as err:
        sock.close()
        if err.errno != errno.EADDRINUSE:
            raise
        pid = _holder_pid(name)
        if pid == os.getpid():
            raise OutputError(
                f"{path} is already being written by this process (pid {pid})"
            ) from None
        who = f"pid {pid}" if pid else "its pid unknown"
        raise OutputError(
            f"{path} is already being written by another eil command ({who}); wait for it "
            "to finish or stop it"
        ) from None
    try:
        # so that a refused writer can connect and learn our pid; never accepted, so each
        # refused writer takes a backlog place until we are done (then: "pid unknown")
        sock.listen(64)
        yield
    finally:
        sock.close()


def checksum(path: Path) -> str:
    """SHA-256 of the file bytes (alignment results name the dataset they belong to). A
    file is read once per process while it stays the same file (device, inode, size,
    modification time): a training run names its dataset in several places."""
    st = os.stat(path)
    return _checksum(os.path.realpath(path), st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)


@functools.lru_cache(maxsize=64)
def _checksum(path: str, dev: int, ino: int, size: int, mtime_ns: int) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
