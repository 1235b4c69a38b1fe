"""Worker processes end with their stage: a SIGTERM (what Snakemake sends to a job it cancels, e.g. on
Ctrl-C or a failing sibling job) terminates a stage's process pool before the stage itself ends.

Without it, a ``multiprocessing`` pool's workers outlive a parent killed by SIGTERM (the default action
ends the parent at once, so the pool's own clean-up never runs) and keep computing, holding cores and
memory. Use::

    with mp.get_context("fork").Pool(n) as pool, terminate_pool_on_sigterm(pool):
        for result in pool.imap(work, cases):
            ...

The process's response to SIGTERM is otherwise unchanged: the handler terminates the pool's workers
(``pool.terminate()``, which also joins them), restores the previous handler and delivers the signal
again, so the default action (end the process with status -15) or a previous Python handler runs as
before. A SIGTERM that was ignored stays ignored. Worker processes forked while the handler is
installed inherit it; there it does nothing but the previous behaviour (the pool belongs to the
parent). Signal handlers can only be installed from the main thread; elsewhere the context manager
installs nothing.
"""
from __future__ import annotations

import contextlib
import os
import signal
import threading
from typing import Iterator, Protocol


class Terminable(Protocol):
    def terminate(self) -> None: ...


@contextlib.contextmanager
def terminate_pool_on_sigterm(pool: Terminable) -> Iterator[Terminable]:
    """Within the block a SIGTERM first terminates ``pool`` (any object with ``terminate()``, e.g.
    ``multiprocessing.Pool``), then acts as it did before (see the module doc)."""
    if threading.current_thread() is not threading.main_thread():
        yield pool
        return
    owner = os.getpid()
    previous = signal.getsignal(signal.SIGTERM)
    if previous is None:                        # installed outside Python: treated as the default action
        previous = signal.SIG_DFL

    def _handler(signum, frame):
        signal.signal(signal.SIGTERM, previous)
        if os.getpid() == owner:
            pool.terminate()
        if callable(previous):
            previous(signum, frame)
        else:                                   # SIG_DFL: deliver again, the process ends with -15
            os.kill(os.getpid(), signum)

    if previous == signal.SIG_IGN:
        yield pool
        return
    signal.signal(signal.SIGTERM, _handler)
    try:
        yield pool
    finally:
        if signal.getsignal(signal.SIGTERM) is _handler:
            signal.signal(signal.SIGTERM, previous)
