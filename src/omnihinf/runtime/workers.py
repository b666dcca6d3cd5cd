"""Worker processes that never outlive their command, and clean stops on signals.

Two guarantees for every study that starts processes:

1. **No orphans.** Each worker of :class:`WorkerPool` runs a watcher thread that polls
   ``os.getppid()`` every :data:`WATCH_INTERVAL` s. When the parent dies (any cause,
   ``SIGKILL`` included) the worker is re-parented, the watcher sees its parent pid
   change and stops the worker: first with ``SIGTERM`` to itself (the running case
   unwinds, so :mod:`omnihinf.io`'s atomic writers remove their temporary files), then,
   after :data:`GRACE` s, with ``os._exit``. A worker blocked forever on its task pipe
   (which it holds both ends of, so it would never see end-of-file) exits too.
2. **Clean stops.** :func:`stop_signals` turns ``SIGTERM`` in the parent into
   :class:`StudyInterrupted` (``SIGINT`` already raises :class:`KeyboardInterrupt`).
   When either leaves a ``with WorkerPool(...)`` block, the queued work is cancelled and
   the workers are stopped (``SIGTERM``, then ``SIGKILL`` after :data:`GRACE` s) before
   the exception goes on; finished results are already on disk (each task writes its own
   file atomically) and a rerun resumes. Workers ignore ``SIGINT`` (a terminal's Ctrl-C
   reaches the whole process group; the parent decides).

:func:`remove_partial` deletes the temporary files an atomic write leaves behind when
its process is killed between creating and renaming them (``SIGKILL``).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor
from pathlib import Path

#: Seconds between two parent checks of a worker's watcher thread.
WATCH_INTERVAL = 0.2
#: Seconds a stopping worker gets to unwind before it is killed.
GRACE = 3.0


class StudyInterrupted(KeyboardInterrupt):
    """Raised in the parent when a stop signal (``SIGTERM``) arrives.

    Attributes
    ----------
    signum : int
        The signal's number (``128 + signum`` is the conventional exit status).
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class _WorkerStop(SystemExit):
    """Raised inside a worker by ``SIGTERM``; ends the worker quietly."""


def _on_worker_term(signum, frame):  # pragma: no cover - runs in the worker
    raise _WorkerStop(128 + signum)


def _watch_parent(ppid: int) -> None:  # pragma: no cover - runs in the worker
    while os.getppid() == ppid:
        time.sleep(WATCH_INTERVAL)
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(GRACE)
    os._exit(128 + signal.SIGTERM)


def _worker_init(
    ppid: int, user_init: Callable | None, init_args: tuple
) -> None:  # pragma: no cover - runs in the worker
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _on_worker_term)
    threading.Thread(
        target=_watch_parent, args=(ppid,), daemon=True, name="omnihinf-parent-watch"
    ).start()
    if os.getppid() != ppid:  # the parent died before the watcher started
        os._exit(128 + signal.SIGTERM)
    if user_init is not None:
        user_init(*init_args)


def _guarded(fn: Callable, args: tuple, kwargs: dict):  # pragma: no cover - in the worker
    """Run one task.

    A stop request ends the whole worker once the task has unwound (so the executor never starts a
    queued task after a stop).
    """
    try:
        return fn(*args, **kwargs)
    except _WorkerStop as exc:
        os._exit(exc.code if isinstance(exc.code, int) else 1)


def _stop_processes(procs, grace: float = GRACE) -> None:
    """``SIGTERM`` each live process, wait up to ``grace`` s, ``SIGKILL`` the rest."""
    procs = [p for p in procs if p.is_alive()]
    for p in procs:
        with contextlib.suppress(OSError, ValueError):
            p.terminate()
    end = time.monotonic() + grace
    for p in procs:
        p.join(max(0.0, end - time.monotonic()))
    for p in procs:
        if p.is_alive():
            with contextlib.suppress(OSError, ValueError):
                p.kill()
            p.join(1.0)


class WorkerPool:
    """A process pool whose workers exit with their parent (module docstring).

    Use as a context manager; :meth:`submit` like
    :meth:`concurrent.futures.Executor.submit`. Leaving the block normally waits for
    the submitted tasks; leaving it with an exception (``KeyboardInterrupt``,
    :class:`StudyInterrupted`, an error) cancels the queued tasks and stops the workers
    within :data:`GRACE` s.

    Parameters
    ----------
    max_workers : int
        Worker processes.
    initializer : callable, optional
        Run in each worker after the watcher has started, with ``initargs``.
    """

    def __init__(
        self, max_workers: int, initializer: Callable | None = None, initargs: tuple = ()
    ) -> None:
        self._before = set(multiprocessing.active_children())
        self._pool = ProcessPoolExecutor(
            max_workers=max_workers,
            initializer=_worker_init,
            initargs=(os.getpid(), initializer, tuple(initargs)),
        )
        self._procs: set = set()

    def submit(self, fn: Callable, /, *args, **kwargs) -> Future:
        """Schedule ``fn(*args, **kwargs)`` in a worker; returns its future."""
        fut = self._pool.submit(_guarded, fn, args, kwargs)
        self._procs |= set(multiprocessing.active_children()) - self._before
        return fut

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self._pool.shutdown(wait=True)
            return
        self.terminate()

    def terminate(self) -> None:
        """Cancel the queued tasks and stop every worker now."""
        self._procs |= set(multiprocessing.active_children()) - self._before
        self._pool.shutdown(wait=False, cancel_futures=True)
        _stop_processes(self._procs)


@contextlib.contextmanager
def stop_signals() -> Iterator[None]:
    """Context manager: ``SIGTERM`` raises :class:`StudyInterrupted` inside the block.

    Inside the block, ``SIGTERM`` raises :class:`StudyInterrupted` in the main thread (as ``SIGINT``
    raises :class:`KeyboardInterrupt`); the old handler comes back after. Does nothing outside the
    main thread.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise StudyInterrupted(signum)

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def exit_status(exc: BaseException) -> int:
    """Conventional exit status of a command stopped by ``exc``.

    130 for ``SIGINT``, ``128 + signum`` for a :class:`StudyInterrupted`.
    """
    if isinstance(exc, StudyInterrupted):
        return 128 + exc.signum
    return 128 + signal.SIGINT


def remove_partial(folder: str | Path) -> list[Path]:
    """Delete the temporary files that killed atomic writers leave under ``folder``.

    Delete the temporary files (``.<name>.*.tmp``) that :mod:`omnihinf.io`'s atomic writers leave
    when their process is killed mid-write, anywhere under ``folder``; returns the removed paths.
    """
    removed: list[Path] = []
    folder = Path(folder)
    if not folder.is_dir():
        return removed
    for f in folder.rglob(".*.tmp"):
        if f.is_file():
            with contextlib.suppress(OSError):
                f.unlink()
                removed.append(f)
    return removed
