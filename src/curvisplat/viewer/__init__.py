"""The interactive viewer: ``curvisplat view`` in the browser, :func:`view` in Jupyter.

It needs the ``view`` extra (``pip install 'curvisplat[view]'``: trame, trame-vuetify,
trame-rca, trame-color-opacity-editor). :mod:`.navigation` and :mod:`.session` are
plain Python and numpy; :mod:`.stream` and :mod:`.app` are the web part.
"""

from __future__ import annotations

from .session import ViewerMessageError, ViewerSession

__all__ = ["ViewerMessageError", "ViewerSession", "require_trame"]


def require_trame() -> None:
    """Raise :class:`~curvisplat.errors.ParameterError` with the install line unless
    the viewer's packages can be imported."""
    from ..errors import ParameterError

    missing = []
    for module in ("trame", "trame_vuetify", "trame_rca", "trame_color_opacity_editor"):
        try:
            __import__(module)
        except ImportError:
            missing.append(module.replace("_", "-"))
    if missing:
        raise ParameterError(
            f"the viewer needs {', '.join(missing)}: pip install 'curvisplat[view]'"
        )
