"""Atomic file output: nothing already produced is overwritten or left half-written.

Write to a temporary file in the destination folder, flush it to disk (``fsync``), then rename it over
the target (and ``fsync`` the folder, so the rename survives a power loss). A failure while writing
leaves the previous file (if any) untouched and removes the temporary file.

Temporary names are ``.<target name>.<pid>.<random>.lss-tmp<suffix>``. A process killed with SIGKILL
cannot remove its temporary file; the next write into the same folder removes every such leftover
whose process no longer runs (:func:`remove_stale_temporaries`; the pid in the name tells). Files of
running processes and files of any other name are never touched.
"""
from __future__ import annotations

import contextlib
import json
import os
import re
import tempfile
from pathlib import Path
from typing import Any, Iterator


@contextlib.contextmanager
def atomic_path(target: str | Path, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path next to ``target``; on success rename it to ``target``.

    ``suffix`` defaults to the target's suffix so libraries that infer the format from the file
    name (matplotlib, pandas, meshio) keep working.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(target.parent, recursive=False)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.{os.getpid()}.",
                               suffix=TMP_MARK + (suffix if suffix is not None else target.suffix), dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp makes 0600; results should be as readable as any file
    try:
        yield tmp_path
        _fsync(tmp_path)
        os.replace(tmp_path, target)
        _fsync_dir(target.parent)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


#: marker in the names of this module's temporary files
TMP_MARK = ".lss-tmp"
_TMP_RE = re.compile(r"^\..+\.(?P<pid>\d+)\.[A-Za-z0-9_]+" + re.escape(TMP_MARK) + r"(\.[^/]*)?$")


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:                      # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:                      # pragma: no cover - file systems that refuse directory fsync
        pass
    finally:
        os.close(fd)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:              # exists, owned by someone else
        return True
    return True


def remove_stale_temporaries(folder: str | Path, recursive: bool = True) -> list[Path]:
    """Remove this module's temporary files in ``folder`` whose writing process no longer runs.

    Returns the removed paths. Only names of the form ``.<name>.<pid>.<random>.lss-tmp<suffix>`` are
    considered; temporaries of running processes (including this one) are kept.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return []
    removed = []
    for p in (folder.rglob(f".*{TMP_MARK}*") if recursive else folder.glob(f".*{TMP_MARK}*")):
        m = _TMP_RE.match(p.name)
        if m is None or not p.is_file() or _alive(int(m.group("pid"))):
            continue
        with contextlib.suppress(FileNotFoundError):
            p.unlink()
            removed.append(p)
    return removed


def save_figure(fig, target: str | Path, dpi: float = 120) -> Path:
    """Atomically save a matplotlib figure (format from the suffix) and close it."""
    import matplotlib.pyplot as plt

    try:
        with atomic_path(target) as tmp:
            fig.savefig(tmp, dpi=dpi)
    finally:
        plt.close(fig)
    return Path(target)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text(target: str | Path, text: str) -> Path:
    """Atomically write ``text`` (UTF-8) to ``target``."""
    with atomic_path(target) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(target)


def write_json(target: str | Path, obj: Any) -> Path:
    """Atomically write ``obj`` as indented, key-sorted JSON."""
    return write_text(target, json.dumps(obj, indent=2, sort_keys=True, default=_json_default) + "\n")


def _json_default(o: Any) -> Any:
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
