"""Kill-safe files: every write goes to a temp file that is renamed over the target, and the temp files a killed
process left behind are swept at the next start.

A temp file is ``<target name>.tmp-<host>-<pid>[suffix]`` in the target's folder (the same file system, so the
rename is atomic): a reader sees either no file, the old one, or the whole new one, never half a file, even with
two processes writing the same ``$SPARTN_CACHE`` entry at once. ``os.replace`` makes the last writer win; every
cache entry is a pure function of its name, so both wrote the same bytes.

The writer's host and PID in the name tell a live writer's temp file from a dead one's: :func:`sweep_stale`
removes only those whose PID no longer runs on this host, so it never pulls a file from under a process that is
still writing it (another process here, or one on another node sharing the folder over NFS).

>>> with atomic_path(Path("x.npz"), suffix=".npz") as tmp:   # doctest: +SKIP
...     np.savez(tmp, a=a)          # x.npz appears only when this block ends without an exception
"""

from __future__ import annotations

import glob
import os
import re
import shutil
import signal
import socket
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

_TMP = re.compile(r"\.tmp-(?:(?P<host>[A-Za-z0-9]+)-)?(?P<pid>\d+)(?:\.[A-Za-z0-9]+)?$")


def _host() -> str:
    return re.sub(r"[^A-Za-z0-9]", "", socket.gethostname())[:32] or "host"


def temp_path(path, suffix: str = "") -> Path:
    """Where this process writes ``path`` before renaming it: ``<name>.tmp-<host>-<pid><suffix>`` beside it.

    ``suffix`` is for writers that pick the format from the extension (``".png"``, ``".npz"``, ``".mp4"``)."""
    path = Path(path)
    return path.with_name(f"{path.name}.tmp-{_host()}-{os.getpid()}{suffix}")


@contextmanager
def atomic_path(path, suffix: str = "") -> Iterator[Path]:
    """Yield a temp path to write; rename it over ``path`` when the block succeeds, delete it when it raises
    (KeyboardInterrupt and the SystemExit of :func:`exit_on_sigterm` included). The folder is created."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_path(path, suffix)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@contextmanager
def atomic_dir(path) -> Iterator[Path]:
    """:func:`atomic_path` for a folder: yield a fresh temp folder path (not yet created) to fill; when the block
    succeeds it replaces ``path`` (an existing folder there is removed first), when it raises it is deleted."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sweep_stale(target=path)  # the temp folders of earlier exports to the same path that were killed
    tmp = temp_path(path)
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        yield tmp
        if path.exists():
            shutil.rmtree(path)
        os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def write_bytes(path, data: bytes) -> Path:
    """``path.write_bytes(data)``, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path, text: str) -> Path:
    """``path.write_text(text)``, atomically."""
    return write_bytes(path, text.encode())


def _writer_is_dead(host: str | None, pid: int) -> bool:
    """True only when we can tell: the writer ran on this host (or the name predates hosts) and its PID is gone."""
    if host is not None and host != _host():
        return False
    if pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:  # alive, another user's
        return False
    return False


def sweep_stale(target=None, folder=None) -> list[Path]:
    """Delete the temp files (and temp folders of :func:`atomic_dir`) of writers that died (kill -9, out of memory,
    a lost node); returns what was removed.

    ``target``: only the temp files of that one file (``OUT.tmp-*`` beside ``OUT``), so a user's own files that
    happen to look alike are never touched. ``folder``: every temp file in a folder spartn owns (a shard folder,
    ``$SPARTN_CACHE`` and its sub-folders, recursively). Temp files of live writers are kept.
    """
    if (target is None) == (folder is None):
        raise ValueError("sweep_stale: give exactly one of target or folder")
    if target is not None:
        target = Path(target)
        candidates = target.parent.glob(f"{glob.escape(target.name)}.tmp-*") if target.parent.is_dir() else []
    else:
        candidates = sorted(Path(folder).rglob("*.tmp-*")) if Path(folder).is_dir() else []
    removed = []
    for p in candidates:
        m = _TMP.search(p.name)
        if m is None or not (p.is_file() or p.is_dir()) or not _writer_is_dead(m["host"], int(m["pid"])):
            continue
        try:
            if p.is_dir():
                shutil.rmtree(p)
            else:
                p.unlink()
            removed.append(p)
        except FileNotFoundError:  # another process swept it first
            pass
    return removed


#: Set by :func:`exit_on_sigterm`'s handler: this process has been asked to stop (:func:`call_unless_stopped`).
_SIGTERM_RECEIVED = False
#: A pool worker's copy of its pool's stop flag (:func:`init_pool_worker`), set by the main process when it stops.
_STOP_EVENT = None


def exit_on_sigterm() -> None:
    """Turn SIGTERM (a cluster's pre-emption, ``kill``) into ``SystemExit(143)``, so ``finally`` blocks and the
    cleanup of :func:`atomic_path` run as they do on Ctrl-C. A SIGTERM after the first is ignored (SIGKILL still
    ends the process: :func:`stop_children` sends it after its grace). A no-op outside the main thread, where
    Python allows no signal handler."""

    def _exit(signum, frame):
        global _SIGTERM_RECEIVED
        if _SIGTERM_RECEIVED:  # already unwinding: a second SystemExit could cut a pool worker's report of the first
            return             # in half on its result pipe, and the pool would wait for the rest of it forever
        _SIGTERM_RECEIVED = True
        raise SystemExit(128 + signum)

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _exit)


def init_pool_worker(stop_event=None) -> None:
    """A process pool's initializer: SIGTERM unwinds the worker (:func:`exit_on_sigterm`), and it keeps its pool's
    stop flag (a ``multiprocessing`` Event; :func:`workers_stopped_on_sigterm` sets it) for
    :func:`call_unless_stopped`."""
    global _STOP_EVENT
    _STOP_EVENT = stop_event
    exit_on_sigterm()


def call_unless_stopped(fn, job):
    """``fn(job)`` in a pool worker, unless the worker has had SIGTERM (:func:`exit_on_sigterm`) or its pool is
    stopping (:func:`init_pool_worker`'s flag): then ``SystemExit(143)`` before the job starts.

    A process pool's worker catches the ``SystemExit`` that SIGTERM raises in its job, reports it as that job's
    failure and takes the next queued job, and a pool with ``max_tasks_per_child`` starts fresh workers for the jobs
    left. So a ``kill`` of the whole process group used to go on starting jobs: a run stopped in ``train`` left
    ``started.json`` in policy folders it had not reached, and one stopped in ``eval`` (fresh workers) kept
    evaluating until SIGKILL."""
    if _SIGTERM_RECEIVED or (_STOP_EVENT is not None and _STOP_EVENT.is_set()):
        raise SystemExit(128 + signal.SIGTERM)
    return fn(job)


def stop_children(grace: float = 5.0) -> None:
    """SIGTERM every live child process of this one (a pool's workers), then SIGKILL those still running after
    ``grace`` seconds. A worker that unwinds on SIGTERM removes the temp file it was writing; one killed leaves it
    for the next start's sweep."""
    import multiprocessing as mp
    import time

    children = mp.active_children()
    for child in children:
        child.terminate()
    deadline = time.monotonic() + grace
    for child in children:
        child.join(max(0.0, deadline - time.monotonic()))
        if child.is_alive():
            child.kill()
            child.join(1.0)


@contextmanager
def workers_stopped_on_sigterm(grace: float = 5.0, stop_event=None) -> Iterator[None]:
    """Wrap a process pool's work so that a SIGTERM of the main process (:func:`exit_on_sigterm`) or Ctrl-C stops
    its workers at once instead of waiting for the jobs they run: a pre-empted node has seconds, a cold episode or
    a field fit takes minutes, and a pool's shutdown waits for them. Finished units are on disk already; the
    interrupted ones run again on the resume.

    ``stop_event``: the Event the pool's workers got from :func:`init_pool_worker`. It is set, so the jobs still
    queued, which the pool's shutdown hands out (to fresh workers under ``max_tasks_per_child``), end at once
    without starting (:func:`call_unless_stopped`). The queued futures are not cancelled through
    ``pool.shutdown(wait=False, cancel_futures=True)``: under ``max_tasks_per_child`` that call lets the pool's
    manager thread die on ``len(None)`` when a worker exits (CPython 3.11), and a stop then hung."""
    try:
        yield
    except (SystemExit, KeyboardInterrupt):
        if stop_event is not None:
            stop_event.set()
        stop_children(grace)
        raise
