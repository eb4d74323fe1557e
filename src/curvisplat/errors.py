"""Typed exceptions: every error curvisplat raises on bad input is a CurvisplatError.

The command-line tool turns any of these into one line on stderr and exit status 2.
"""

from __future__ import annotations


class CurvisplatError(Exception):
    """Base class of every error curvisplat raises for bad input or bad use."""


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


def located(path: object, message: str) -> str:
    """Return ``"path: message"``, the one-line form of every file error."""
    return f"{path}: {message}"
