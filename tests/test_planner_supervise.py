"""planner.supervise: the deadline alarm, the supervised child's answer, and killing a tree whose
members left its process group."""

from __future__ import annotations

import os
import signal
import subprocess
import time

import pytest

from goalscene.planner.supervise import Deadline, Expired, Supervised, descendants, kill_tree, running, time_limit


def test_time_limit_expires_and_restores_an_outer_timer():
    fired = []
    previous = signal.signal(signal.SIGALRM, lambda *_: fired.append(True))
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.4)
        with pytest.raises(Expired), time_limit(Deadline.after(0.05)):
            time.sleep(2)
        assert not fired
        time.sleep(0.6)
        assert fired  # the caller's own timer still went off
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def test_time_limit_raises_after_an_alarm_that_lands_in_a_finalizer(monkeypatch):
    """An exception raised inside a __del__ (or a weakref callback) is swallowed and printed (CI once
    parsed a whole file past its limit, and printed the lost Expired): the alarm lets a finalizer
    be and raises at the next one, once the caller's code runs again."""
    import sys

    lost: list = []
    monkeypatch.setattr(sys, "unraisablehook", lost.append)

    class SlowFinalizer:
        def __del__(self):
            end = time.monotonic() + 0.3
            while time.monotonic() < end:  # the deadline passes in here
                pass

    finished = False
    with pytest.raises(Expired), time_limit(Deadline.after(0.05)):
        obj = SlowFinalizer()
        del obj
        end = time.monotonic() + 5.0
        while time.monotonic() < end:
            pass
        finished = True
    assert not finished and not lost, lost


def test_supervised_returns_the_childs_value_and_leaves_no_child():
    with Supervised(lambda: (os.getpid(), os.getpgid(0)), Deadline.after(30)) as child:
        pid = child.pid
        done, (child_pid, group) = child.result()
    assert done and child_pid == pid == group != os.getpid()  # it led its own group
    assert not running(pid)


def test_supervised_gives_up_at_the_deadline():
    start = time.monotonic()
    with Supervised(lambda: time.sleep(30), Deadline.after(0.3)) as child:
        pid = child.pid
        done, value = child.result()
    assert not done and value is None and time.monotonic() - start < 10
    assert not running(pid)


def test_kill_tree_finds_processes_in_a_new_session():
    """A grandchild in its own session (as UP starts Fast Downward) is found through /proc."""
    script = "import subprocess, time; subprocess.Popen(['sleep', '60'], start_new_session=True); time.sleep(60)"
    parent = subprocess.Popen(["python3", "-c", script])
    end = time.monotonic() + 20
    while not any(_sid(p) not in (None, os.getsid(parent.pid)) for p in descendants(parent.pid)):
        assert time.monotonic() < end
        time.sleep(0.02)
    tree = descendants(parent.pid)
    kill_tree(parent.pid)
    parent.wait(timeout=10)
    assert not any(running(p) for p in tree)


def _sid(pid: int) -> int | None:
    try:
        return os.getsid(pid)
    except ProcessLookupError:
        return None
