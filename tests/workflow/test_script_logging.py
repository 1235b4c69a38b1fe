"""workflow/scripts/_logging.py: an error inside a rule's script reaches the terminal as one line (named
input errors with file and line), the full traceback lands in the rule's log."""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

SCRIPT = textwrap.dedent("""
    import sys, types
    sys.path.insert(0, {scripts!r})
    import _logging
    from preprocessing.core.errors import LSSInputError

    log = _logging.setup(types.SimpleNamespace(log=[{log!r}], rule="muscle_completion"))
    log.info("started")
    {raise_}
""")


def _run(tmp_path: Path, raise_: str) -> tuple[subprocess.CompletedProcess, str]:
    log = tmp_path / "rule.log"
    script = tmp_path / "script.py"
    script.write_text(SCRIPT.format(scripts=str(ROOT / "workflow" / "scripts"), log=str(log), raise_=raise_))
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=120)
    return proc, log.read_text()


def test_input_error_reaches_the_terminal_with_file_and_line(tmp_path):
    proc, log = _run(tmp_path, 'raise LSSInputError("data/auxiliary_bodies.csv", "tx_m = 13.9", line=3, '
                               'location="column tx_m", expected="a finite number >= -2 and <= 2 m")')
    assert proc.returncode == 1
    err = proc.stderr.strip().splitlines()
    assert err[-1].startswith("[muscle_completion] input error: data/auxiliary_bodies.csv, line 3, column tx_m: "
                              "tx_m = 13.9 (expected a finite number >= -2 and <= 2 m)")
    assert str(tmp_path / "rule.log") in err[-1]
    assert "Traceback" not in proc.stderr                   # one line on the terminal ...
    assert "Traceback" in log and "LSSInputError" in log    # ... the traceback in the log
    assert "started" in log and "started" in proc.stderr    # log records go to both


@pytest.mark.parametrize("raise_, want", [("1 / 0", "[muscle_completion] ZeroDivisionError: division by zero"),
                                          ("raise KeyError('L6')", "[muscle_completion] KeyError: 'L6'")])
def test_other_errors_reach_the_terminal_as_one_line(tmp_path, raise_, want):
    proc, log = _run(tmp_path, raise_)
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines()[-1].startswith(want)
    assert "Traceback" in log
