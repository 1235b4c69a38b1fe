"""SIGTERM to a stage ends its pool's worker processes too (preprocessing.core.signals)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path


from preprocessing.core.signals import terminate_pool_on_sigterm

ROOT = Path(__file__).resolve().parents[2]

#: a stage in miniature: a fork pool of two workers busy on long tasks; prints the worker pids once both
#: workers run a task (an idle worker blocked on the task queue would end by itself with the parent)
STAGE = textwrap.dedent("""
    import multiprocessing as mp, os, sys, time
    from pathlib import Path
    from preprocessing.core.signals import terminate_pool_on_sigterm

    MARK = Path(sys.argv[1])

    def work(i):
        (MARK / str(os.getpid())).touch()
        time.sleep(600)

    if __name__ == "__main__":
        with mp.get_context("fork").Pool(2) as pool, {guard}:
            res = pool.map_async(work, range(2), chunksize=1)
            while len(list(MARK.iterdir())) < 2:
                time.sleep(0.02)
            print(" ".join(str(p.pid) for p in pool._pool), flush=True)
            res.get()
""")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


def _run_stage(tmp_path: Path, guard: str) -> tuple[int, list[int]]:
    script = tmp_path / "stage.py"
    script.write_text(STAGE.format(guard=guard))
    marks = tmp_path / "started"
    marks.mkdir()
    proc = subprocess.Popen([sys.executable, str(script), str(marks)], stdout=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    workers = [int(x) for x in proc.stdout.readline().split()]
    assert len(workers) == 2 and all(_alive(w) for w in workers)
    proc.send_signal(signal.SIGTERM)
    return proc.wait(timeout=60), workers


def _wait_gone(pids, deadline_s: float = 30.0) -> list[int]:
    end = time.monotonic() + deadline_s
    while time.monotonic() < end and any(_alive(p) for p in pids):
        time.sleep(0.05)
    return [p for p in pids if _alive(p)]


def test_sigterm_ends_the_pool_workers_and_the_stage(tmp_path):
    rc, workers = _run_stage(tmp_path, "terminate_pool_on_sigterm(pool)")
    assert rc == -signal.SIGTERM                      # the stage still ends as SIGTERM ends it
    assert _wait_gone(workers) == []


def test_without_the_guard_the_workers_outlive_the_stage(tmp_path):
    """The failure the guard prevents (the workers of the default SIGTERM action keep running)."""
    rc, workers = _run_stage(tmp_path, "open(os.devnull)")
    try:
        assert rc == -signal.SIGTERM
        assert all(_alive(w) for w in workers)
    finally:
        for w in workers:                             # the orphans this test started
            if _alive(w):
                os.kill(w, signal.SIGKILL)


class _Pool:
    def __init__(self):
        self.terminated = 0

    def terminate(self):
        self.terminated += 1


def test_previous_handler_runs_after_the_pool_and_is_restored():
    calls = []
    before = signal.signal(signal.SIGTERM, lambda s, f: calls.append(s))
    try:
        pool = _Pool()
        with terminate_pool_on_sigterm(pool):
            os.kill(os.getpid(), signal.SIGTERM)
        assert pool.terminated == 1 and calls == [signal.SIGTERM]
        os.kill(os.getpid(), signal.SIGTERM)          # after the block: only the previous handler
        assert pool.terminated == 1 and calls == [signal.SIGTERM] * 2
    finally:
        signal.signal(signal.SIGTERM, before)


def test_ignored_sigterm_stays_ignored():
    before = signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        pool = _Pool()
        with terminate_pool_on_sigterm(pool):
            os.kill(os.getpid(), signal.SIGTERM)
        assert pool.terminated == 0
    finally:
        signal.signal(signal.SIGTERM, before)
