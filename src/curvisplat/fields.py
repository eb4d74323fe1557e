"""Fields derived from a PLOT3D solution (Q) the way VTK's PLOT3D reader defines them.

A Q file holds density rho, momentum m = rho (u, v, w) and stagnation energy e per node.
With gamma (default 1.4) and gas constant R (default 1) from ``grid.meta``:

- ``velocity`` = m / rho (a vector), ``velocity_magnitude`` = |velocity|
- ``pressure`` p = (gamma - 1) (e - rho |v|^2 / 2)
- ``temperature`` = p / (rho R)
- ``enthalpy`` = gamma (e / rho - |v|^2 / 2)
- ``mach`` = |v| / a with a^2 = gamma (gamma - 1) (e / rho - |v|^2 / 2)
- ``entropy`` = R / (gamma - 1) ln((p / p_inf) / rho^gamma) with rho_inf = c_inf = 1 and
  p_inf = 1 / gamma
- ``vorticity`` = curl of velocity by the chain rule through the grid metrics (central
  differences inside, one-sided at borders), ``vorticity_magnitude`` its length.

Any vector field ``f`` also gives ``f_x``, ``f_y``, ``f_z`` and ``f_magnitude``. A zero
density is replaced by 1 before dividing, as VTK does.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .errors import FieldError

Q_FIELDS = ("density", "momentum", "stagnation_energy")
Q_DERIVED = (
    "velocity",
    "velocity_magnitude",
    "pressure",
    "temperature",
    "enthalpy",
    "mach",
    "entropy",
    "vorticity",
    "vorticity_magnitude",
)
_COMPONENTS = {"x": 0, "y": 1, "z": 2}


def _has_q(fields: dict[str, np.ndarray]) -> bool:
    return all(name in fields for name in Q_FIELDS)


def derivable_names(fields: dict[str, np.ndarray]) -> list[str]:
    """Names :func:`derive` can compute from these stored fields, vectors' parts included."""
    names: list[str] = []
    vectors = [n for n, a in fields.items() if np.ndim(a) == 4]
    if _has_q(fields):
        names += list(Q_DERIVED)
        vectors += ["velocity", "vorticity"]
    for v in dict.fromkeys(vectors):
        names += [f"{v}_x", f"{v}_y", f"{v}_z"]
        if f"{v}_magnitude" not in names:
            names.append(f"{v}_magnitude")
    return names


def _central(a: np.ndarray, axis: int) -> np.ndarray:
    """Derivative along a lattice axis: central inside, one-sided at the two borders."""
    return np.gradient(a, axis=axis, edge_order=1)


def _vorticity(points: np.ndarray, vel: np.ndarray) -> np.ndarray:
    """Curl of a node vector field on a curvilinear grid, (I, J, K, 3)."""
    dx = np.stack([_central(points, a) for a in range(3)], axis=-1)  # (..., 3 xyz, 3 xi)
    dv = np.stack([_central(vel, a) for a in range(3)], axis=-1)  # (..., 3 uvw, 3 xi)
    singular = (np.linalg.det(dx) == 0.0)[..., None, None]
    # metrics: inverse of dX/dxi (rows grad xi, grad eta, grad zeta); zero where singular
    inv = np.linalg.inv(np.where(singular, np.eye(3), dx))
    inv = np.where(singular, 0.0, inv)
    grad = np.einsum("...ck,...kd->...cd", dv, inv)  # grad[..., c, d] = d vel_c / d x_d
    return np.stack(
        [
            grad[..., 2, 1] - grad[..., 1, 2],
            grad[..., 0, 2] - grad[..., 2, 0],
            grad[..., 1, 0] - grad[..., 0, 1],
        ],
        axis=-1,
    )


def derive(
    fields: Mapping[str, np.ndarray], points: np.ndarray, meta: Mapping[str, Any], name: str
) -> np.ndarray:
    """Compute a derived field by name from a grid's stored fields.

    Parameters
    ----------
    fields : mapping of str to (I, J, K) or (I, J, K, 3) arrays
        The stored point fields.
    points : (I, J, K, 3) float
        Node positions (for the vorticity's metrics).
    meta : mapping
        ``gamma`` and ``gas_constant`` when the file gave them.
    name : str
        One of :data:`Q_DERIVED`, or ``<vector>_x|_y|_z|_magnitude``.

    Returns
    -------
    (I, J, K) or (I, J, K, 3) float64

    Raises
    ------
    FieldError
        When the name is unknown or the fields lack what it needs.
    """
    base, _, suffix = name.rpartition("_")
    if base and (suffix in _COMPONENTS or suffix == "magnitude"):
        vec = None
        if base in fields:
            vec = np.asarray(fields[base], dtype=np.float64)
        elif base in Q_DERIVED and _has_q(fields):
            vec = derive(fields, points, meta, base)
        if vec is not None and vec.ndim == 4:
            if suffix == "magnitude":
                return np.sqrt(np.einsum("...c,...c->...", vec, vec))
            return vec[..., _COMPONENTS[suffix]].copy()
    if name not in Q_DERIVED or not _has_q(fields):
        known = [*fields, *(n for n in derivable_names(fields) if n not in fields)]
        raise FieldError(f"unknown field {name!r}; this grid has: {', '.join(known) or 'none'}")
    gamma = float(meta.get("gamma", 1.4))
    gas_r = float(meta.get("gas_constant", 1.0))
    rho = np.asarray(fields["density"], dtype=np.float64)
    rho = np.where(rho != 0.0, rho, 1.0)
    mom = np.asarray(fields["momentum"], dtype=np.float64)
    e = np.asarray(fields["stagnation_energy"], dtype=np.float64)
    vel = mom / rho[..., None]
    v2 = np.einsum("...c,...c->...", vel, vel)
    if name == "velocity":
        return vel
    if name == "velocity_magnitude":
        return np.sqrt(v2)
    p = (gamma - 1.0) * (e - 0.5 * rho * v2)
    if name == "pressure":
        return p
    if name == "temperature":
        return p / (rho * gas_r)
    if name == "enthalpy":
        return gamma * (e / rho - 0.5 * v2)
    if name == "mach":
        a2 = gamma * (gamma - 1.0) * (e / rho - 0.5 * v2)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.sqrt(v2 / a2)
    if name == "entropy":
        p_inf = 1.0 / gamma
        with np.errstate(divide="ignore", invalid="ignore"):
            return gas_r / (gamma - 1.0) * np.log((p / p_inf) / rho**gamma)
    vort = _vorticity(np.asarray(points, dtype=np.float64), vel)
    if name == "vorticity":
        return vort
    return np.sqrt(np.einsum("...c,...c->...", vort, vort))
