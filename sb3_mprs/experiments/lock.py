"""Claims on runs: one lock file per run, so several runners can share an ``out_dir``.

A runner claims a run by creating ``runs/<run_id>.lock`` *before* it touches the run's folder, and
removes the lock after the folder has been renamed to ``runs/<run_id>``.  The lock is a small JSON
file: the owner's ``pid``, ``host``, start time (``started``, seconds since the epoch) and a random
``token`` that tells this claim from any later one.

Creating it is atomic: the content is written to a temporary file which is then hard-linked onto the
lock's name (``os.link`` fails if the name exists, on local filesystems and on NFS alike), so a
reader never sees a half-written lock; where a filesystem has no hard links it falls back to
``open(O_CREAT | O_EXCL)``.

While the run works, a heartbeat thread touches the lock (its modification time) every
:data:`HEARTBEAT_S` seconds.  A lock is *stale*, and another runner may take the run over, when

- its owner ran on this host and its process is gone (``os.kill(pid, 0)`` fails, or it is a zombie), or
- its heartbeat is older than :data:`STALE_AFTER_S` (an owner on another host that died, or a
  recycled pid).

A lock file that cannot be read (its permissions, or a folder in its place) or does not parse as a lock (binary,
not JSON, other fields) is not a live runner's: this module writes every lock whole (an empty one is being written
for at most :data:`WRITING_S`).  It is no evidence that a runner holds the run, and no proof that none does (the
file was made or damaged by something else): :class:`RunLock` raises :class:`UnreadableLock` at once, naming the
file and what to do, instead of waiting :data:`STALE_AFTER_S` for it.  One that parses but whose heartbeat is older
than that is stale as any other, and taken over.

Taking over a stale lock is serialised by a second, short-lived lock (``<lock>.break``): the breaker
re-reads the lock under it and deletes it only if it still holds the same stale claim, so two
runners that both find a lock stale cannot delete each other's fresh claims.

>>> import tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "run.lock"
>>> with RunLock(path) as lock:
...     read_owner(path) == lock.owner
True
>>> path.exists()
False
"""

from __future__ import annotations

import dataclasses
import errno
import json
import os
import secrets
import socket
import threading
import time
from pathlib import Path
from typing import Any

from sb3_mprs._validation import check_real

LOCK_SUFFIX = ".lock"
"""Suffix of a run's lock file beside its folder: ``runs/<run_id>.lock``."""
HEARTBEAT_S = 30.0
"""Seconds between two heartbeats (touches of the lock's modification time) of a working owner."""
STALE_AFTER_S = 600.0
"""A lock whose heartbeat is older than this (seconds) is stale, whoever holds it."""
WRITING_S = 5.0
"""An empty lock younger than this (seconds) is being written (``O_EXCL`` creates it before its content, where a
filesystem has no hard links): its owner counts as live."""
BREAK_STALE_S = 30.0
"""A ``.break`` lock older than this (seconds) is left over by a breaker that died, and is removed."""


@dataclasses.dataclass(frozen=True)
class Owner:
    """Who holds a lock.

    :param pid: the owner's process id
    :param host: the owner's host name (``socket.gethostname()``)
    :param started: when it claimed the lock, seconds since the epoch
    :param token: random text unique to this claim
    """

    pid: int
    host: str
    started: float
    token: str

    @classmethod
    def me(cls) -> Owner:
        """A new claim by this process."""
        return cls(pid=os.getpid(), host=socket.gethostname(), started=time.time(), token=secrets.token_hex(8))

    def describe(self) -> str:
        """``pid 123 on host, since 2025-01-01 12:00:00``."""
        since = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(self.started))
        return f"pid {self.pid} on {self.host}, since {since}"


class Claimed(RuntimeError):
    """The lock is held by a live owner (another runner works on the run).

    :param path: the lock file
    :param owner: its holder (``None`` or ``pid=-1``: the lock file is still being written)
    """

    def __init__(self, path: Path, owner: Owner | None) -> None:
        self.path = path
        self.owner = owner
        # (None or pid -1: an empty lock of an instant, see WRITING_S)
        who = owner.describe() if owner is not None and owner.pid >= 0 else "an owner whose lock is still being written"
        super().__init__(f"{path.name} is held by {who}")


class UnreadableLock(RuntimeError):
    """A lock file that cannot be read or does not read as a lock: not one a live runner keeps (see the module docs).

    :param path: the lock file
    :param problem: what is wrong with it
    """

    def __init__(self, path: Path, problem: str) -> None:
        self.path = path
        self.problem = problem
        super().__init__(
            f"{path}: {problem}, so it is not a lock a runner keeps (they are whole JSON); delete it if no sb3-mprs "
            f"command is running on this folder, and rerun"
        )


def _pid_alive(pid: int) -> bool:
    """Whether process ``pid`` of this host exists and is not a zombie."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    try:  # a SIGKILLed child not yet reaped is a zombie: dead for our purpose
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return True
    return stat.rpartition(")")[2].split()[:1] != ["Z"]


def _parse(text: str) -> Owner | None:
    try:
        data = json.loads(text)
        return Owner(
            pid=int(data["pid"]), host=str(data["host"]), started=float(data["started"]), token=str(data["token"])
        )
    except (ValueError, KeyError, TypeError):
        return None


def _read(path: Path) -> tuple[float, bytes] | None:
    """The lock's modification time and content, ``None`` if there is none; :class:`UnreadableLock` if it cannot be
    read."""
    if path.is_dir():  # (mkdir by hand, or a copy gone wrong): no runner's, and never taken for one being written
        raise UnreadableLock(path, "is a folder, not a lock file")
    try:
        return path.stat().st_mtime, path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as err:  # a permission, an I/O error: no owner can be read from it
        raise UnreadableLock(path, f"cannot be read ({type(err).__name__}: {err.strerror or err})") from None


def _owner(path: Path, mtime: float, data: bytes, stale_after: float) -> Owner | None:
    """The owner a lock's content names; ``None`` for a damaged lock that is stale by its age (taken over as any
    stale lock), :class:`UnreadableLock` for a younger one; an empty one being written is a live ``pid=-1``."""
    try:
        owner = _parse(data.decode("utf-8"))
    except UnicodeDecodeError:
        owner = None
    if owner is not None:
        return owner
    age = time.time() - mtime
    if not data and age < WRITING_S:
        return Owner(pid=-1, host="?", started=mtime, token="")
    if age > stale_after:
        return None
    what = "is empty" if not data else f"does not read as a lock ({len(data)} bytes, not its JSON)"
    raise UnreadableLock(path, what)


def read_owner(path: str | os.PathLike) -> Owner | None:
    """The holder of lock ``path``, or ``None`` if there is no lock (or it cannot be read or parsed)."""
    try:
        return _parse(Path(path).read_text(errors="replace"))
    except OSError:  # none, a folder, or unreadable
        return None


def stale_reason(
    owner: Owner | None, mtime: float, stale_after: float = STALE_AFTER_S, now: float | None = None
) -> str | None:
    """Why a lock is stale, or ``None`` if its owner may still be working.

    :param owner: the lock's content (``None``: unreadable, judged by its age alone)
    :param mtime: the lock's modification time (its last heartbeat)
    :param stale_after: heartbeat age (seconds) beyond which any lock is stale
    :param now: the current time (default ``time.time()``)
    """
    age = (time.time() if now is None else now) - mtime
    if owner is not None and owner.host == socket.gethostname() and not _pid_alive(owner.pid):
        return f"its owner (pid {owner.pid} on {owner.host}) is gone"
    if age > stale_after:
        return f"no heartbeat for {age:.0f} s (more than {stale_after:.0f} s)"
    return None


def holder(path: str | os.PathLike, stale_after: float = STALE_AFTER_S) -> Owner | None:
    """The live holder of lock ``path``: ``None`` if there is no lock, it is stale, or it cannot be read or parsed
    (no evidence of a live runner: claiming it raises :class:`UnreadableLock`).

    A lock being written (empty, younger than :data:`WRITING_S`) counts as live: its owner is then
    ``Owner(pid=-1, host="?", ...)``.
    """
    path = Path(path)
    try:
        found = _read(path)
        if found is None:
            return None
        owner = _owner(path, *found, stale_after)
    except UnreadableLock:
        return None
    if owner is None or stale_reason(owner, found[0], stale_after) is not None:
        return None
    return owner


def _create(path: Path, text: str) -> None:
    """Create ``path`` holding ``text`` atomically; ``FileExistsError`` if it exists."""
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(6)}.tmp")
    tmp.write_text(text)
    try:
        try:
            os.link(tmp, path)
            return
        except FileExistsError:
            raise
        except OSError as err:  # no hard links here (some FUSE/SMB mounts): O_EXCL instead
            if err.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EXDEV, errno.EMLINK):
                raise
        fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
    finally:
        tmp.unlink(missing_ok=True)


class RunLock:
    """An exclusive claim on one run (a lock file), with a heartbeat while held.

    :param path: the lock file (``runs/<run_id>.lock``)
    :param heartbeat: seconds between heartbeats (``0``: none)
    :param stale_after: heartbeat age (seconds) beyond which another holder's lock is stale
    """

    def __init__(
        self, path: str | os.PathLike, heartbeat: float = HEARTBEAT_S, stale_after: float = STALE_AFTER_S
    ) -> None:
        self.path = Path(path)
        self.heartbeat = float(check_real("RunLock.heartbeat", heartbeat, 0) or 0.0)
        self.stale_after = float(check_real("RunLock.stale_after", stale_after, 0, low_open=True) or 0.0)
        self.owner: Owner | None = None
        self.took_over: str | None = None
        """Why the previous holder's lock was stale, when this claim replaced one."""
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # ------------------------------------------------------------------ claiming
    def acquire(self) -> RunLock:
        """Claim the run; :class:`Claimed` if a live owner holds it, :class:`UnreadableLock` if the lock file cannot
        be read or parsed (at once: it is not a live runner's).

        A stale lock is removed first (see the module docs); ``took_over`` then says why it was stale.
        """
        if self.owner is not None:
            raise RuntimeError(f"{self.path} is already held by this RunLock")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        owner = Owner.me()
        text = json.dumps(dataclasses.asdict(owner), sort_keys=True) + "\n"
        for _ in range(20):
            try:
                _create(self.path, text)
            except FileExistsError:
                self._break_if_stale()
                continue
            self.owner = owner
            self._start_heartbeat()
            return self
        raise Claimed(self.path, read_owner(self.path))

    def _break_if_stale(self) -> None:
        """Remove the lock if it is stale (under the ``.break`` lock); :class:`Claimed` if it is live,
        :class:`UnreadableLock` if it cannot be read or parsed (and is not stale by its age)."""
        found = _read(self.path)
        if found is None:
            return  # released meanwhile: try again
        mtime, text = found
        owner = _owner(self.path, mtime, text, self.stale_after)
        reason = stale_reason(owner, mtime, self.stale_after)
        if reason is None:
            raise Claimed(self.path, owner)
        breaker = self.path.with_name(self.path.name + ".break")
        try:
            _create(breaker, json.dumps(dataclasses.asdict(Owner.me())))
        except FileExistsError:
            try:
                if time.time() - breaker.stat().st_mtime > BREAK_STALE_S:
                    breaker.unlink(missing_ok=True)
            except FileNotFoundError:
                pass
            time.sleep(0.05)
            return
        try:
            try:
                same = self.path.read_bytes() == text
            except OSError:  # gone meanwhile (or unreadable now): try again
                return
            if same:
                self.path.unlink(missing_ok=True)
                self.took_over = reason
        finally:
            breaker.unlink(missing_ok=True)

    def owned(self) -> bool:
        """Whether the lock file still holds this claim (nobody took it over as stale)."""
        return self.owner is not None and read_owner(self.path) == self.owner

    def release(self) -> None:
        """Stop the heartbeat and remove the lock if it still holds this claim."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        if self.owner is not None and self.owned():
            self.path.unlink(missing_ok=True)
        self.owner = None

    # ------------------------------------------------------------------ heartbeat
    def _start_heartbeat(self) -> None:
        if self.heartbeat <= 0:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._beat, name=f"heartbeat {self.path.name}", daemon=True)
        self._thread.start()

    def _beat(self) -> None:
        while not self._stop.wait(self.heartbeat):
            try:
                if self.owned():
                    os.utime(self.path)
            except OSError:
                pass

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc: Any) -> None:
        self.release()
