"""Independent simulations in forked worker processes: one frozen runner, handed to each worker once
through the pool initializer (fork start method: nothing is pickled but the items and results),
results in the order of the items, a SIGTERM to the stage ends the workers too."""
from __future__ import annotations

import multiprocessing
from typing import Callable, Iterator, Sequence, TypeVar

from preprocessing.core.signals import terminate_pool_on_sigterm

T = TypeVar("T")
R = TypeVar("R")

_RUNNER: Callable | None = None          # set once per worker process by _init_worker


def _init_worker(runner: Callable) -> None:
    global _RUNNER
    _RUNNER = runner


def _call(item):
    return _RUNNER(item)


def run_each(runner: Callable[[T], R], items: Sequence[T], workers: int = 1) -> Iterator[tuple[T, R]]:
    """(item, runner(item)) for every item, in order; ``workers`` > 1 with more than one item runs them
    in that many forked processes (the results are the same as in the serial run)."""
    if workers > 1 and len(items) > 1:
        with multiprocessing.get_context("fork").Pool(min(workers, len(items)), initializer=_init_worker,
                                                      initargs=(runner,)) as pool, \
                terminate_pool_on_sigterm(pool):
            yield from zip(items, pool.imap(_call, items))
    else:
        for item in items:
            yield item, runner(item)
