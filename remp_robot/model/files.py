"""Writing output files: atomically, and with a clear error when the path cannot be written.

Every file the project writes (cases, plans, frames, goal photos, reports, calibration
results, session indexes) goes through :func:`atomic_path`: the data lands in a temporary
file beside the target and is renamed over it only once complete, so a crash never
leaves half a file.  A target that cannot be written (a read-only folder, ``/proc``, a
file where a folder should be) is the user's input, not a bug: :class:`OutputError`
carries one line naming the path, and the CLI turns it into exit code 2.
"""
from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from remp_robot.errors import InputError


class OutputError(InputError):
    """An output path that cannot be created or written."""


def _reason(e: OSError) -> str:
    return e.strerror or str(e)


def ensure_dir(folder: str | Path) -> Path:
    """Create ``folder`` (and its parents); :class:`OutputError` when that is impossible."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"{folder}: cannot create the output folder: {_reason(e)}") from None
    if not os.access(folder, os.W_OK):
        raise OutputError(f"{folder}: the output folder is not writable")
    return folder


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it over ``path`` when the block ends.

    The temporary file is removed when the block raises.  Errors creating the folder or
    renaming are :class:`OutputError`; so is an :class:`OSError` of the writer inside
    the block.
    """
    path = Path(path)
    ensure_dir(path.parent)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as e:
        raise OutputError(f"{path}: cannot write: {_reason(e)}") from None
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def atomic_write(path: str | Path, data: str | bytes) -> Path:
    """Write ``data`` (text as UTF-8, or bytes) to ``path`` atomically; returns ``path``."""
    path = Path(path)
    with atomic_path(path) as tmp:
        if isinstance(data, bytes):
            tmp.write_bytes(data)
        else:
            tmp.write_text(data, encoding="utf-8")
    return path


def ensure_file_target(path: str | Path) -> Path:
    """Check, before any work is done, that a file can be written at ``path``.

    Creates the parent folder; :class:`OutputError` when ``path`` is a folder or its
    parent cannot be created or written.
    """
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{path}: is a folder, expected a file path")
    ensure_dir(path.parent)
    return path
