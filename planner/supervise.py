"""Run planner work in a killable child process tree that never outlives its caller.

`Supervised` forks a child that leads its own process group; every planner process it starts
stays in that group (goalscene starts Fast Downward itself, without a new session). The tree ends:

* when the caller is done with it or its deadline passes (`Supervised.kill`: the tree is frozen
  with SIGSTOP while /proc is walked, then SIGKILLed, group and every descendant);
* on SIGTERM, SIGHUP or SIGINT to the caller (handlers installed while the child lives, from the
  main thread): the tree is killed first, then SIGINT raises KeyboardInterrupt and SIGTERM/SIGHUP
  end the caller by that signal, as if no handler were installed;
* when the caller dies without cleaning up (SIGKILL): a watcher thread in the child sees its
  parent change and kills the group; it also kills the group a little after the deadline, should
  the caller hang.

`time_limit(deadline)` bounds the caller's own work (reading, parsing) with SIGALRM.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import select
import signal
import threading
import time
import weakref
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

HANDLED_SIGNALS = (signal.SIGTERM, signal.SIGHUP, signal.SIGINT)
WATCH_PERIOD = 0.05  # [s] how often the child checks its parent
GRACE = 1.0  # [s] after the deadline, the child's watcher kills its own group


@dataclass(frozen=True)
class Deadline:
    """An end time on the monotonic clock [s]."""

    end: float

    @classmethod
    def after(cls, seconds: float) -> Deadline:
        return cls(time.monotonic() + seconds)

    def remaining(self) -> float:
        """Seconds left (never negative)."""
        return max(0.0, self.end - time.monotonic())


class Expired(Exception):
    """The deadline passed during the caller's own work (raised by `time_limit`)."""


RETRY_S = 0.05  # [s] how often `time_limit` raises again once the deadline has passed


@contextlib.contextmanager
def time_limit(deadline: Deadline) -> Iterator[None]:
    """Raise `Expired` in the block once `deadline` passes (main thread only; elsewhere a no-op).

    A timer the caller had set is restored afterwards, less the time spent in the block.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    if deadline.remaining() <= 0:
        raise Expired()

    def expire(signum, frame):
        if frame is not None and (frame.f_code.co_name == "__del__" or frame.f_code.co_filename == weakref.__file__):
            return  # a finalizer's exception is swallowed (and printed): the next alarm raises instead
        raise Expired()

    previous = signal.signal(signal.SIGALRM, expire)
    start = time.monotonic()
    # The alarm repeats every RETRY_S after the deadline: one that arrives while Python runs a
    # weakref callback or a __del__ (the garbage collector's) is let pass, so one alarm is not enough.
    outer, interval = signal.setitimer(signal.ITIMER_REAL, deadline.remaining(), RETRY_S)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        if outer > 0:  # a caller's own timer keeps running
            signal.setitimer(signal.ITIMER_REAL, max(1e-6, outer - (time.monotonic() - start)), interval)


@dataclass
class Supervised:
    """A forked child running `work()`; its pickled return value is read back with `result`."""

    work: Callable[[], Any]
    deadline: Deadline
    pid: int = 0
    _read_fd: int = -1
    _previous: dict = field(default_factory=dict)

    def start(self) -> Supervised:
        parent = os.getpid()
        read_fd, write_fd = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child
            os.close(read_fd)
            _child(self.work, write_fd, parent, self.deadline)
        os.close(write_fd)
        self.pid, self._read_fd = pid, read_fd
        self._install_handlers()
        return self

    def result(self) -> tuple[bool, Any]:
        """(True, value) once the child has sent it; (False, None) at the deadline or if it died."""
        chunks = []
        while True:
            ready, _, _ = select.select([self._read_fd], [], [], self.deadline.remaining())
            if not ready:
                return False, None
            chunk = os.read(self._read_fd, 1 << 16)
            if not chunk:
                break
            chunks.append(chunk)
        try:
            return True, pickle.loads(b"".join(chunks))
        except Exception:  # the child died before it sent everything
            return False, None

    def kill(self) -> None:
        """End the child's whole tree and reap the child; idempotent."""
        if self.pid:
            kill_tree(self.pid)
            with contextlib.suppress(ChildProcessError):
                os.waitpid(self.pid, 0)
            self.pid = 0
        if self._read_fd >= 0:
            os.close(self._read_fd)
            self._read_fd = -1
        self._restore_handlers()

    def __enter__(self) -> Supervised:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.kill()

    def _install_handlers(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in HANDLED_SIGNALS:
            self._previous[sig] = signal.signal(sig, self._on_signal)

    def _restore_handlers(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    def _on_signal(self, signum, frame) -> None:
        previous = self._previous.get(signum, signal.SIG_DFL)
        self.kill()
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        if callable(previous):
            previous(signum, frame)
            return
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)


def _child(work: Callable[[], Any], write_fd: int, parent: int, deadline: Deadline) -> None:
    """The forked child's whole life: own group, default signals, watcher, work, send, exit."""
    code = 0
    try:
        os.setpgrp()
        _detach_stdio()
        for sig in (*HANDLED_SIGNALS, signal.SIGALRM):
            signal.signal(sig, signal.SIG_DFL)
        signal.setitimer(signal.ITIMER_REAL, 0)
        threading.Thread(target=_watch, args=(parent, deadline.end + GRACE), daemon=True).start()
        payload = pickle.dumps(work())
        with os.fdopen(write_fd, "wb") as pipe:
            pipe.write(payload)
    except BaseException:
        code = 1
    finally:
        os._exit(code)


def _detach_stdio() -> None:
    """Point the child's stdin, stdout and stderr at /dev/null: no planner process holds the
    caller's pipes open (a caller reading them would wait for the whole tree otherwise)."""
    null = os.open(os.devnull, os.O_RDWR)
    for fd in (0, 1, 2):
        os.dup2(null, fd)
    os.close(null)


def _watch(parent: int, hard_end: float) -> None:
    """In the child: kill the whole group once the parent is gone or the deadline is long past."""
    while os.getppid() == parent and time.monotonic() < hard_end:
        time.sleep(WATCH_PERIOD)
    os.killpg(0, signal.SIGKILL)


def descendants(pid: int) -> list[int]:
    """Every process below `pid` (Linux /proc)."""
    found, todo = [], [pid]
    while todo:
        parent = todo.pop()
        try:
            tasks = list(Path(f"/proc/{parent}/task").iterdir())
        except OSError:  # the process is gone (or going) while we look
            continue
        for task in tasks:
            try:
                kids = [int(k) for k in (task / "children").read_text().split()]
            except OSError:
                continue
            found += kids
            todo += kids
    return found


def kill_tree(pid: int) -> None:
    """SIGKILL `pid`, its process group (if it leads one) and all its descendants; wait until gone.

    The tree is frozen with SIGSTOP while it is walked, so nothing in it can start another
    process meanwhile (a planner may start its next stage, translate -> search, at any moment);
    processes that left the group (a new session) are still found through /proc.
    """
    victims = {pid}
    _signal(pid, signal.SIGSTOP)
    for _ in range(50):
        found = {d for p in victims for d in descendants(p)} - victims
        if not found:
            break
        for p in found:
            _signal(p, signal.SIGSTOP)
        victims |= found
    with contextlib.suppress(ProcessLookupError, PermissionError):
        if os.getpgid(pid) == pid:
            os.killpg(pid, signal.SIGKILL)
    for p in victims:
        _signal(p, signal.SIGKILL)
    end = time.monotonic() + 2.0
    others = victims - {pid}
    while others and time.monotonic() < end:
        others = {p for p in others if running(p)}
        if others:
            time.sleep(0.01)


def _signal(pid: int, sig: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.kill(pid, sig)


def running(pid: int) -> bool:
    """Whether `pid` still exists and is not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rindex(")") + 2] != "Z"
