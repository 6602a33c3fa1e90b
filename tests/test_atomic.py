"""``spartn.atomic``: a write is all or nothing, and only the temp files of dead writers are swept."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from spartn.atomic import atomic_path, sweep_stale, temp_path, write_text

ROOT = Path(__file__).resolve().parents[1]


def dead_pid() -> int:
    """The PID of a process that has exited (and been reaped)."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_the_target_appears_whole_or_not_at_all(tmp_path):
    target = tmp_path / "x.json"
    with atomic_path(target) as tmp:
        tmp.write_text("half")
        assert not target.exists()  # a reader during the write sees no file
    assert target.read_text() == "half" and list(tmp_path.iterdir()) == [target]
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("new but unfinished")
        raise RuntimeError("killed mid-write")
    assert target.read_text() == "half" and list(tmp_path.iterdir()) == [target]  # old file kept, temp gone
    write_text(tmp_path / "sub" / "y.txt", "ok")  # the folder is created
    assert (tmp_path / "sub" / "y.txt").read_text() == "ok"
    assert temp_path(target, ".npz").name.endswith(f"-{os.getpid()}.npz")


def test_sweep_removes_only_dead_writers_temp_files_of_its_target(tmp_path):
    target = tmp_path / "demos.hdf5"
    gone, me = dead_pid(), os.getpid()
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        here = temp_path(target).name.rsplit("-", 1)[0]  # "demos.hdf5.tmp-<host>"
        stale = [tmp_path / f"{here}-{gone}", tmp_path / f"demos.hdf5.tmp-{gone}",  # this host; name without one
                 tmp_path / f"{here}-{gone}.npz"]
        kept = [tmp_path / f"{here}-{me}", tmp_path / f"{here}-{live.pid}",  # writers still running
                tmp_path / f"demos.hdf5.tmp-otherhost-{gone}",  # another node's writer: its PID means nothing here
                tmp_path / f"other.hdf5.tmp-{gone}",  # another file's
                tmp_path / "demos.hdf5.tmp-notes"]  # a user's file that only looks alike
        for p in stale + kept:
            p.write_bytes(b"x")
        assert sorted(sweep_stale(target=target)) == sorted(stale)
        assert sorted(tmp_path.iterdir()) == sorted(kept)
        # A folder spartn owns is swept recursively, with the same rule.
        (tmp_path / "cache" / "grasps").mkdir(parents=True)
        deep = tmp_path / "cache" / "grasps" / f"a.npz.tmp-{gone}.npz"
        deep.write_bytes(b"x")
        (tmp_path / "cache" / f"b.png.tmp-{me}.png").write_bytes(b"x")
        assert sweep_stale(folder=tmp_path / "cache") == [deep]
        # The temp folder of a killed atomic_dir export goes too; a live writer's stays.
        dead_dir, live_dir = tmp_path / f"export.tmp-{gone}", tmp_path / f"{temp_path(tmp_path / 'export').name}"
        for d in (dead_dir, live_dir):
            (d / "images").mkdir(parents=True)
            (d / "images" / "0.png").write_bytes(b"x")
        assert sweep_stale(target=tmp_path / "export") == [dead_dir]
        assert live_dir.exists() and not dead_dir.exists()
    finally:
        live.kill()
        live.wait()


def test_sigterm_unwinds_and_removes_the_temp_file(tmp_path):
    """SIGTERM (a pre-empted node) runs the same cleanup as Ctrl-C: exit 143, no temp file, no target."""
    code = textwrap.dedent(f"""
        import sys, time
        from spartn.atomic import atomic_path, exit_on_sigterm
        exit_on_sigterm()
        with atomic_path({str(tmp_path / "out.bin")!r}) as tmp:
            tmp.write_bytes(b"partial")
            print("writing", flush=True)
            time.sleep(30)
    """)
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.stdout.readline().strip() == "writing"
    assert len(list(tmp_path.iterdir())) == 1  # the temp file exists mid-write
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=30) == 128 + signal.SIGTERM
    assert list(tmp_path.iterdir()) == []


def _slow_write(path: str) -> None:
    """A pool job that is still writing its output when the main process gets SIGTERM."""
    import time

    from spartn.atomic import atomic_path

    with atomic_path(Path(path)) as tmp:
        tmp.write_bytes(b"partial")
        time.sleep(300)


@contextmanager
def _two_writers(code: str, tmp_path: Path) -> Iterator[subprocess.Popen]:
    """Run ``code`` (a pool of two workers on :func:`_slow_write`-like jobs) in its own session, yield it once both
    workers are mid-write, and SIGKILL whatever of its session is left at the end."""
    proc = subprocess.Popen([sys.executable, "-c", code], env={**os.environ, "PYTHONPATH": str(ROOT)},
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while len(list(tmp_path.glob("*.tmp-*"))) < 2:
            assert time.monotonic() < deadline and proc.poll() is None, \
                f"the two workers were not both mid-write (exit {proc.poll()})"
            time.sleep(0.2)
        yield proc
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def test_sigterm_stops_a_pools_workers_at_once_and_they_remove_their_temp_files(tmp_path):
    """A pool's shutdown waits for the jobs its workers run (a cold episode, a field fit: minutes), so SIGTERM used
    to leave the main process waiting past a pre-empted node's grace period. Now it stops them within seconds."""
    code = textwrap.dedent(f"""
        import time
        from spartn.atomic import exit_on_sigterm
        from spartn.distributed import map_jobs
        from tests.test_atomic import _slow_write
        exit_on_sigterm()
        map_jobs(_slow_write, [{str(tmp_path / "a.bin")!r}, {str(tmp_path / "b.bin")!r}], workers=2, quiet=True)
    """)
    with _two_writers(code, tmp_path) as proc:
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == 128 + signal.SIGTERM
        assert time.monotonic() - t0 < 30
        assert list(tmp_path.iterdir()) == []  # the workers unwound: no temp file, no half-written target
        # No worker outlives the main process (multiprocessing's resource tracker, also in the session, exits
        # when it sees the main process's pipe close, so give it a moment).
        for _ in range(50):
            left = subprocess.run(["ps", "-o", "pid=,args=", "-s", str(proc.pid)], capture_output=True,
                                  text=True).stdout.strip().splitlines()
            if not left:
                break
            time.sleep(0.1)
        assert left == []


def _marked_slow_write(path: str) -> None:
    """:func:`_slow_write`, leaving a ``<path>.started`` marker first (which jobs a worker began)."""
    Path(path + ".started").write_text("")
    _slow_write(path)


@pytest.mark.parametrize("fresh_process", [False, True])
def test_sigterm_to_the_group_starts_no_queued_job(tmp_path, fresh_process):
    """``kill -- -PGID`` reaches the workers too. A pool worker reports its job's SystemExit as a failure and takes
    the next queued job, and a ``fresh_process`` pool starts new workers for the jobs left, so the stop used to go
    on starting jobs (stop 45's train stage left ``started.json`` in policy folders it had not reached; its eval
    stage, fresh workers, kept evaluating until SIGKILL). Now no job starts after the SIGTERM."""
    names = [str(tmp_path / f"{c}.bin") for c in "abcdef"]
    code = textwrap.dedent(f"""
        from spartn.atomic import exit_on_sigterm
        from spartn.distributed import map_jobs
        from tests.test_atomic import _marked_slow_write
        exit_on_sigterm()
        map_jobs(_marked_slow_write, {names!r}, workers=2, quiet=True, fresh_process={fresh_process!r})
    """)
    with _two_writers(code, tmp_path) as proc:
        os.killpg(proc.pid, signal.SIGTERM)
        assert proc.wait(timeout=60) == 128 + signal.SIGTERM
        assert sorted(p.name for p in tmp_path.glob("*.started")) == ["a.bin.started", "b.bin.started"]
        assert [p for p in tmp_path.iterdir() if p.suffix != ".started"] == []  # no temp file, no target


def test_call_unless_stopped_runs_nothing_after_sigterm():
    code = textwrap.dedent("""
        import os, signal
        from spartn.atomic import call_unless_stopped, exit_on_sigterm
        exit_on_sigterm()
        assert call_unless_stopped(lambda j: j + 1, 1) == 2
        try:
            os.kill(os.getpid(), signal.SIGTERM)
        except SystemExit:
            pass
        ran = []
        try:
            call_unless_stopped(ran.append, 1)
        except SystemExit as e:
            assert e.code == 143 and ran == [], (e.code, ran)
            print("stopped")
    """)
    out = subprocess.run([sys.executable, "-c", code], env={**os.environ, "PYTHONPATH": str(ROOT)},
                         capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "stopped", out.stderr
