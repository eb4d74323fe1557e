"""The shading model both renderers share: Blinn-Phong with a headlight.

The normal is the scalar's gradient (of the trilinear interpolant, in world space: the
computational gradient through the inverse Jacobian), taken two-sided. The light sits at
the eye, so the half vector is the view direction and, with ``c = |n . l|`` (1 where the
gradient vanishes), the emitted colour per unit extinction becomes

    colour * (ambient + diffuse c) + specular c^shininess   (white highlights).

With ``gradient_opacity`` g0 > 0 the extinction is also scaled by min(1, |grad| / g0),
which fades homogeneous regions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ParameterError


@dataclass(frozen=True)
class Shading:
    """Blinn-Phong with a headlight.

    Parameters
    ----------
    ambient, diffuse, specular : float, default: 0.3, 0.7, 0.2
        Weights (>= 0) of the three terms.
    shininess : float, default: 20
        Specular exponent (> 0).
    gradient_opacity : float, default: 0 (off)
        Gradient magnitude (scalar units per world unit) at and above which the
        extinction is kept whole; below it the extinction is scaled by |grad| / it.
    """

    ambient: float = 0.3
    diffuse: float = 0.7
    specular: float = 0.2
    shininess: float = 20.0
    gradient_opacity: float = 0.0

    def __post_init__(self) -> None:
        for name in ("ambient", "diffuse", "specular", "shininess", "gradient_opacity"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float | np.number):
                raise ParameterError(f"shading {name} must be a number, got {v!r}")
            if not np.isfinite(v) or v < 0 or (name == "shininess" and v <= 0):
                raise ParameterError(f"shading {name} must be finite and >= 0 (> 0 for shininess)")
            object.__setattr__(self, name, float(v))

    @classmethod
    def parse(cls, text: str) -> Shading:
        """``"AMBIENT,DIFFUSE,SPECULAR,SHININESS"`` as the command line's ``--shading``."""
        try:
            a, d, s, p = (float(v) for v in text.split(","))
        except ValueError:
            raise ParameterError(
                f"--shading must be AMBIENT,DIFFUSE,SPECULAR,SHININESS, got {text!r}"
            ) from None
        return cls(a, d, s, p)

    def cosines(self, gradients: np.ndarray, light: np.ndarray) -> np.ndarray:
        """(N,) ``|n . l|`` for gradients (N, 3) and unit light directions (3,) or (N, 3);
        1 where a gradient vanishes."""
        g = np.asarray(gradients, dtype=np.float64)
        mag = np.sqrt(np.einsum("na,na->n", g, g))
        dots = np.abs(g @ light) if np.ndim(light) == 1 else np.abs(np.einsum("na,na->n", g, light))
        return np.where(mag > 0, dots / np.where(mag > 0, mag, 1.0), 1.0)

    def shade(self, colour: np.ndarray, cosine: np.ndarray) -> np.ndarray:
        """(N, 3) shaded colours for colours (N, 3) and cosines (N,)."""
        c = np.asarray(cosine, dtype=np.float64)[:, None]
        return colour * (self.ambient + self.diffuse * c) + self.specular * c**self.shininess

    def extinction_scale(self, gradients: np.ndarray) -> np.ndarray:
        """(N,) the factor of the extinction: 1, or min(1, |grad| / gradient_opacity)."""
        g = np.asarray(gradients, dtype=np.float64)
        if self.gradient_opacity <= 0:
            return np.ones(g.shape[0])
        return np.minimum(1.0, np.sqrt(np.einsum("na,na->n", g, g)) / self.gradient_opacity)
