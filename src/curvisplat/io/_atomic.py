"""Write files atomically: to a temporary name in the target folder, then rename."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from ..errors import OutputError, located


def unwritable(path: str | os.PathLike[str]) -> str | None:
    """Why ``path`` cannot be written as a file ("no folder F", "is a folder"), or None
    when nothing shows it yet (a write may still fail: no permission, a full disk)."""
    p = Path(path)
    if not p.parent.is_dir():
        return f"no folder {p.parent}"
    if p.is_dir():
        return "is a folder"
    return None


def check_writable(path: str | os.PathLike[str]) -> None:
    """Raise :class:`~curvisplat.errors.OutputError` now if :func:`unwritable` finds a
    reason, so that a long computation does not end in a failed write."""
    reason = unwritable(path)
    if reason is not None:
        raise OutputError(located(path, f"cannot write: {reason}"))


def _cannot_write(path: Path, exc: OSError) -> OutputError:
    reason = unwritable(path) or exc.strerror or str(exc)
    return OutputError(located(path, f"cannot write: {reason}"))


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` if the block succeeds.

    An ``OSError`` while making, writing or renaming the file becomes an
    :class:`~curvisplat.errors.OutputError` naming ``path``; the temporary file is removed.

    Parameters
    ----------
    path : path-like
        The final file.
    suffix : str, optional
        Suffix for the temporary name (some writers choose the format by it); defaults to
        the final file's suffix.
    """
    final = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(
            prefix=f".{final.name}.",
            suffix=suffix if suffix is not None else final.suffix,
            dir=final.parent,
        )
    except OSError as exc:
        raise _cannot_write(final, exc) from None
    os.close(fd)
    tmp_path = Path(tmp)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)  # mkstemp makes 0600; outputs get the usual mode
    try:
        try:
            yield tmp_path
            os.replace(tmp_path, final)
        except OSError as exc:  # writing the temporary file or renaming it
            raise _cannot_write(final, exc) from None
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "wb") -> Iterator[IO]:
    """Open a temporary file beside ``path`` for writing; rename it onto ``path`` on success."""
    with atomic_path(path) as tmp, open(tmp, mode) as fh:
        yield fh
