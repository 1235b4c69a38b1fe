"""Atomic output: data reach the disk before the rename, and leftovers of killed writers are removed."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from preprocessing.core import fileio


def test_atomic_write_fsyncs_before_rename(tmp_path, monkeypatch):
    events = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(os, "fsync", lambda fd: (events.append("fsync"), real_fsync(fd))[1])
    monkeypatch.setattr(os, "replace", lambda a, b: (events.append("replace"), real_replace(a, b))[1])
    fileio.write_text(tmp_path / "a.txt", "x")
    assert events[:2] == ["fsync", "replace"] and "fsync" in events[2:]   # the file, then the folder
    assert (tmp_path / "a.txt").read_text() == "x"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_failed_write_leaves_old_file_and_no_temporary(tmp_path):
    fileio.write_text(tmp_path / "a.txt", "old")
    with pytest.raises(RuntimeError):
        with fileio.atomic_path(tmp_path / "a.txt") as tmp:
            tmp.write_text("half")
            raise RuntimeError("interrupted")
    assert (tmp_path / "a.txt").read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_temporary_of_killed_writer_is_removed_on_next_write(tmp_path):
    """A writer killed by SIGKILL inside atomic_path leaves its temporary; the next write removes it."""
    code = ("import time, sys\n"
            "from preprocessing.core.fileio import atomic_path\n"
            f"with atomic_path({str(tmp_path / 'r.csv')!r}) as t:\n"
            "    t.write_text('partial'); print(t, flush=True); time.sleep(60)\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                            cwd=Path(__file__).resolve().parents[2],
                            env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])})
    leftover = Path(proc.stdout.readline().strip())
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert leftover.is_file() and leftover.name.startswith(".r.csv.") and leftover.suffix == ".csv"
    mine = tmp_path / f".other.csv.{os.getpid()}.abcdefgh{fileio.TMP_MARK}.csv"   # a running process's file
    mine.write_text("in use")
    unrelated = tmp_path / ".notes.txt"
    unrelated.write_text("keep")
    fileio.write_text(tmp_path / "b.txt", "new")
    assert not leftover.exists()
    assert mine.exists() and unrelated.exists() and not (tmp_path / "r.csv").exists()


def test_remove_stale_temporaries_recursive(tmp_path):
    sub = tmp_path / "a" / "b"
    sub.mkdir(parents=True)
    proc = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    dead = int(proc.stdout)                  # that process has exited
    stale = sub / f".x.json.{dead}.k2j4h5g6{fileio.TMP_MARK}.json"
    stale.write_text("{")
    assert fileio.remove_stale_temporaries(tmp_path) == [stale]
    assert not stale.exists()
