"""Typed exceptions: every error curvisplat raises on bad input is a CurvisplatError.

The command-line tool turns any of these into one line on stderr and exit status 2.
"""

from __future__ import annotations


class CurvisplatError(ValueError):
    """Base class of every error curvisplat raises for bad input or bad use.

    It is a ``ValueError`` too, so that code catching ``ValueError`` for bad values
    keeps working."""


class ParameterError(CurvisplatError):
    """A parameter of a function or an option is out of its range or of the wrong kind."""


class FileFormatError(CurvisplatError):
    """A file is truncated, malformed, or not of the format it was read as."""


class GridError(CurvisplatError):
    """A grid is not valid: non-finite coordinates, shapes that disagree, a flat dimension."""


class FieldError(CurvisplatError):
    """An unknown field name, or a field that cannot be derived from what the file holds."""


class SplatFileError(CurvisplatError):
    """A saved splat set is malformed: missing keys, wrong shapes, non-finite values."""


class CameraError(CurvisplatError):
    """A camera file or camera parameters are invalid."""


class TransferFunctionError(CurvisplatError):
    """A transfer-function file or its parameters are invalid."""


class ImageError(CurvisplatError):
    """An image given for comparison cannot be read or has the wrong shape."""


class OutputError(CurvisplatError):
    """An output file cannot be written: a missing folder, a folder in its place, no
    permission, a full disk."""


def require(value: object, kinds: type | tuple[type, ...], name: str, what: str) -> None:
    """Raise :class:`ParameterError` ("``name`` must be ``what``, got ...") unless
    ``value`` is an instance of ``kinds``: the API's check of an argument's kind."""
    if not isinstance(value, kinds):
        raise ParameterError(f"{name} must be {what}, got {type(value).__name__} {value!r:.60}")


def located(path: object, message: str) -> str:
    """Return ``"path: message"``, the one-line form of every file error."""
    return f"{path}: {message}"


def read_json(path: object, error: type[CurvisplatError]) -> object:
    """The JSON document in file ``path``; an unreadable file or bad JSON raises
    ``error`` with the one-line located message."""
    import json
    from pathlib import Path

    p = Path(str(path))
    try:
        return json.loads(p.read_text())
    except OSError as exc:
        raise error(located(p, f"cannot read: {exc.strerror or exc}")) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise error(located(p, f"not JSON ({exc})")) from None
