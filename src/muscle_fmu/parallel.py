"""Many model runs at once: in this process, on a local process pool, or on a Dask cluster.

`Pool(shared, workers, scheduler).map(fn, items)` returns [fn(shared, item) for item in
items] in order, whatever runs them: `shared` (the trials, the batch library's bytes, ...)
reaches each worker once, `fn` must be a module-level function. Results do not depend on
where they were computed: every task is a pure function of its inputs.
"""
from __future__ import annotations

import hashlib
import os
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from muscle_fmu import files
from muscle_fmu.model.equations import ModelError

_SHARED = None          # in a pool worker: the shared object, installed once
_NATIVE: dict = {}      # per process: batch library bytes' hash -> NativeModel
TERMINATE_WAIT = 2.0    # s a terminated worker has to end before it is killed


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def library_bytes(fmu) -> bytes:
    """The batch library beside an FMU, as bytes a remote worker can load."""
    from muscle_fmu.fmu.build import batch_library_beside
    path = batch_library_beside(Path(fmu))
    if not path.is_file():
        raise ModelError(f"no batch library at {path}: run `muscle-fmu build`")
    return path.read_bytes()


def native_for(lib: bytes):
    """This process's model instance for the batch library `lib` (written to a temporary
    file once per process, so a worker on another machine needs no build)."""
    key = hashlib.sha256(lib).hexdigest()
    if key not in _NATIVE:
        from muscle_fmu.fmu.native import NativeModel
        path = Path(tempfile.gettempdir()) / f"muscle_batch_{key[:16]}_{os.getpid()}.so"
        if not path.exists():
            files.write_bytes(path, lib)      # atomic: a crashed write leaves no broken library
        _NATIVE[key] = NativeModel(library=path)
    return _NATIVE[key]


def _install(shared, parent: int):
    global _SHARED
    _SHARED = shared
    from muscle_fmu import stopping
    stopping.worker_init(parent)


def _call(fn, item):
    return fn(_SHARED, item)


class Progress:
    """A progress bar on stderr, stepped as tasks finish (tqdm: it draws only on a
    terminal, so a captured log gets no carriage-return bars)."""

    def __init__(self, label: str, total: int, on: bool):
        from tqdm import tqdm
        self.bar = tqdm(total=total, desc=label, file=sys.stderr, disable=None if on else True,
                        leave=True, dynamic_ncols=True)

    def step(self, n: int = 1):
        self.bar.update(n)

    def close(self):
        self.bar.close()


class Pool:
    def __init__(self, shared, workers: int | None = None, scheduler: str | None = None):
        self.shared, self.scheduler = shared, scheduler
        self.workers = default_workers() if workers is None else workers
        if self.workers < 1:
            raise ModelError(f"--workers {self.workers}: expected 1 or more")
        self._executor = self._client = self._remote = None
        self._pending: list = []        # the Dask futures of the map under way
        if scheduler:
            try:
                from distributed import Client
            except ImportError:
                raise ModelError("--scheduler needs dask: pip install 'dask[distributed]'") from None
            try:
                self._client = Client(scheduler, timeout=10)
            except (OSError, TimeoutError, ValueError) as e:
                raise ModelError(f"--scheduler {scheduler}: cannot reach the Dask scheduler ({e})") from None
            self._remote = self._client.scatter(shared, broadcast=True)
            self.workers = max(1, sum(self._client.nthreads().values()))
        elif self.workers > 1:
            self._executor = ProcessPoolExecutor(self.workers, initializer=_install, initargs=(shared, os.getpid()))

    @property
    def parallel(self) -> bool:
        return self._client is not None or self._executor is not None

    def map(self, fn, items, progress: Progress | None = None) -> list:
        items = list(items)
        if self._client is not None:
            from distributed import as_completed as dask_completed
            futures = self._client.map(fn, [self._remote] * len(items), items, pure=False)
            self._pending = futures
            index = {f.key: k for k, f in enumerate(futures)}
            out = [None] * len(items)
            for f in dask_completed(futures):
                out[index[f.key]] = f.result()
                progress and progress.step()
            return out
        if self._executor is None:
            out = []
            for item in items:
                out.append(fn(self.shared, item))
                progress and progress.step()
            return out
        futures = {self._executor.submit(_call, fn, item): k for k, item in enumerate(items)}
        out = [None] * len(items)
        for f in as_completed(futures):
            out[futures[f]] = f.result()
            progress and progress.step()
        return out

    def close(self, abort: bool = False):
        """Shut the workers down; with `abort` (the block raised: an error, a stop by a
        signal) without waiting for their tasks: queued ones are cancelled and the worker
        processes terminated (killed if they do not end within TERMINATE_WAIT s)."""
        if self._executor is not None:
            if abort:
                self._terminate()
            else:
                self._executor.shutdown()
            self._executor = None
        if self._client is not None:
            if abort:
                self._client.cancel(self._pending, force=True)
            self._client.close()
            self._client = None

    def _terminate(self):
        processes = list((getattr(self._executor, "_processes", None) or {}).values())
        results = getattr(self._executor, "_result_queue", None)
        self._executor.shutdown(wait=False, cancel_futures=True)
        for p in processes:
            p.terminate()
        for p in processes:
            p.join(TERMINATE_WAIT)
            if p.is_alive():
                p.kill()
                p.join(TERMINATE_WAIT)
        # A worker ended while it sent a result (one larger than a pipe's buffer, as a force
        # trace is) leaves half a message in the result pipe: the executor's manager thread
        # would wait for the rest for ever, and the interpreter, which joins that thread at
        # exit, with it. With the workers gone, this process holds the pipe's last write end:
        # closing it ends the wait (EOF; the executor counts itself broken and winds down).
        writer = getattr(results, "_writer", None)
        if writer is not None:
            writer.close()

    def __enter__(self):
        return self

    def __exit__(self, kind, value, tb):
        self.close(abort=kind is not None)
