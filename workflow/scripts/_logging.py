"""Route a Snakemake script's logging (and warnings, tracebacks) to the rule's log file, and its errors
to the terminal too.

Log records go to the log file and to the terminal (stderr); tqdm progress and tracebacks go to the
log file only. An uncaught error is written in full to the log and as one line to the terminal:
``[rule] input error: <file>, line <n>: <problem> (expected ...)`` for a bad input
(:class:`~preprocessing.core.errors.LSSInputError`), ``[rule] <Type>: <message>`` for anything else,
with the log file named, so a named input error reaches the terminal of ``make report`` as well.
"""
from __future__ import annotations

import logging
import sys
import traceback

from preprocessing.core.errors import LSSInputError


def setup(snakemake) -> logging.Logger:  # noqa: ANN001 - the Snakemake object
    log_path = snakemake.log[0] if len(snakemake.log) else None
    terminal = sys.stderr
    handlers: list[logging.Handler] = [logging.StreamHandler(terminal)]
    if log_path:
        handlers.append(logging.FileHandler(log_path, mode="w"))
        sys.stderr = open(log_path, "a", buffering=1)  # tqdm progress and tracebacks land in the log too
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s: %(message)s",
                        handlers=handlers, force=True)
    logging.captureWarnings(True)
    rule = snakemake.rule

    def excepthook(exc_type, exc, tb) -> None:
        traceback.print_exception(exc_type, exc, tb, file=sys.stderr)
        sys.stderr.flush()
        if issubclass(exc_type, LSSInputError):
            line = f"[{rule}] input error: {exc}"
        else:
            line = f"[{rule}] {exc_type.__name__}: {exc}"
        if log_path:
            line += f" (traceback in {log_path})"
        print(line, file=terminal, flush=True)

    sys.excepthook = excepthook
    return logging.getLogger(f"lss.{rule}")
