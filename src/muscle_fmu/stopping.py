"""Stopping cleanly: a command stopped by SIGTERM (timeout, a batch scheduler, a supervising
script), SIGINT (Ctrl-C) or SIGHUP (its terminal gone) ends its workers before it exits, and
a worker whose parent is gone ends itself.

The command's process turns each of the three signals into `Stopped` (a BaseException, so no
`except Exception` swallows it), raised wherever the main thread is; the `with parallel.Pool`
blocks then terminate their worker processes on the way out (parallel.Pool.close), files.py's
writes leave no half-written file, and cli.main prints one line and exits 128 + the signal's
number, as a shell reports a process a signal ended. A second signal during that clean-up is
not raised again: it would cut the clean-up short.

A worker ignores SIGINT and SIGHUP (a Ctrl-C reaches the whole process group: the parent
decides) and watches its parent: once the parent is gone (killed with SIGKILL, say), the worker
is adopted by another process and exits within WATCH seconds.
"""
from __future__ import annotations

import contextlib
import os
import signal
import threading
import time

SIGNALS = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGINT", "SIGHUP") if hasattr(signal, n))
WATCH = 0.5          # s between a worker's looks at its parent


class Stopped(BaseException):
    """The command was stopped by a signal."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name

    @property
    def status(self) -> int:
        return 128 + self.signum


_state = {"raised": False}


def _raise(signum, frame):
    if _state["raised"]:
        return              # already stopping: let the clean-up finish
    _state["raised"] = True
    raise Stopped(signum)


@contextlib.contextmanager
def handled():
    """For the block (a command, in the main thread): each signal of SIGNALS raises Stopped
    once; the handlers before it are restored after it (a test calling cli.main in-process
    keeps its own)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _state["raised"] = False
    before = {sig: signal.signal(sig, _raise) for sig in SIGNALS}
    try:
        yield
    finally:
        for sig, handler in before.items():
            signal.signal(sig, handler)


def worker_init(parent: int) -> None:
    """In a pool worker: leave SIGINT and SIGHUP to the parent, end on SIGTERM, and exit when
    `parent` (the command's pid) is no longer this process's parent."""
    for name in ("SIGINT", "SIGHUP"):
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if os.getppid() != parent:
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True, name="watch-parent").start()


def _watch_parent(parent: int) -> None:
    while True:
        time.sleep(WATCH)
        if os.getppid() != parent:
            os._exit(1)     # no parent to return results to; nothing of ours to flush
