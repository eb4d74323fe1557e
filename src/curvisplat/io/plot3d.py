"""PLOT3D grid (XYZ), solution (Q) and function (F) files: read and write every variant.

Variants: binary or formatted (ASCII); single or multi-block; with or without Fortran
record markers (4-byte, or the 8-byte ones some old compilers wrote); big- or
little-endian; float32 or float64; with or without
IBLANK (grid files only). Every variant is detected from the bytes, and every guess can
be overridden by passing the corresponding keyword.

Detection, in order:

1. formatted: the file is nothing but ASCII digits, signs, dots, exponents and spaces.
2. byte order and record markers: a file with markers starts with a 4- (or 8-) byte length whose
   copy follows the record; both byte orders are tried and only plausible header
   integers (1 .. 2^28) are accepted.
3. header: multi-block (a block count, then the dimensions) or single block; 3-D (I, J,
   K) or 2-D (I, J), which has no volume and is refused.
4. precision and IBLANK: the data size each choice implies is compared with the bytes
   that follow the header; an exact fit wins, else the fit with the least trailing
   padding (some writers pad, the shipped blunt fin Q file has 484 extra bytes).

Layout per block: all x (i fastest, then j, then k), all y, all z, then IBLANK as int32;
a Q block is four floats (free-stream Mach, angle of attack, Reynolds number, time)
followed by five variables (density, three momentum components, stagnation energy); an F
block header carries a fourth number, the count of variables.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..errors import FileFormatError, GridError, ParameterError, located
from ..grid import CurvilinearGrid
from ._atomic import atomic_open

MAX_DIM = 1 << 28
MAX_PADDING = 4096  # bytes of trailing padding always tolerated after a whole layout


def pad_fraction(data_bytes: int) -> int:
    """Trailing padding tolerated after ``data_bytes`` of data: 10 % of it."""
    return data_bytes // 10


_ASCII_OK = re.compile(rb"^[\s0-9eEdD+\-.,]*$")


@dataclass(frozen=True)
class Plot3DFormat:
    """How a PLOT3D file is laid out.

    Parameters
    ----------
    formatted : bool, default: False
        ASCII text instead of binary.
    byte_order : {"big", "little"}, default: "big"
    record_markers : bool, default: False
        Fortran unformatted sequential records (length before and after each).
    multiblock : bool, default: False
        A block count precedes the dimensions.
    precision : {4, 8}, default: 4
        Bytes per float.
    iblank : bool, default: False
        Grid files only: an int32 IBLANK array follows the coordinates of each block.
    marker_bytes : {4, 8}, default: 4
        Size of a record marker when ``record_markers``.
    """

    formatted: bool = False
    byte_order: str = "big"
    record_markers: bool = False
    multiblock: bool = False
    precision: int = 4
    iblank: bool = False
    marker_bytes: int = 4

    def __post_init__(self) -> None:
        if self.byte_order not in ("big", "little"):
            raise ParameterError(f"byte_order must be 'big' or 'little', got {self.byte_order!r}")
        if self.precision not in (4, 8):
            raise ParameterError(f"precision must be 4 or 8, got {self.precision!r}")
        if self.marker_bytes not in (4, 8):
            raise ParameterError(f"marker_bytes must be 4 or 8, got {self.marker_bytes!r}")

    @property
    def _int(self) -> np.dtype:
        return np.dtype(">i4" if self.byte_order == "big" else "<i4")

    @property
    def _marker(self) -> np.dtype:
        return np.dtype((">" if self.byte_order == "big" else "<") + f"i{self.marker_bytes}")

    @property
    def _float(self) -> np.dtype:
        code = "f4" if self.precision == 4 else "f8"
        return np.dtype((">" if self.byte_order == "big" else "<") + code)


@dataclass(frozen=True)
class _Parsed:
    """A file split into header integers and data, before the data is interpreted."""

    fmt: Plot3DFormat
    dims: list[tuple[int, ...]]  # per block: (I, J, K) or (I, J, K, nvars), or 2-D variants
    data: bytes | np.ndarray  # binary payload after the header, or ASCII tokens
    ndim: int


# --------------------------------------------------------------------------- reading


def _kind_header_width(kind: str, ndim: int) -> int:
    """Integers per block in the header: 3 (or 2) dims, plus nvars for F files."""
    return ndim + (1 if kind == "f" else 0)


def _block_values(kind: str, dims: tuple[int, ...], ndim: int, iblank: bool) -> tuple[int, int]:
    """(floats, ints) one block holds."""
    n = math.prod(dims[:ndim])  # Python ints: no overflow on garbage headers
    if kind == "xyz":
        return ndim * n, (n if iblank else 0)
    if kind == "q":
        return 4 + (ndim + 2) * n, 0
    return dims[ndim] * n, 0


def _plausible(dims: list[tuple[int, ...]]) -> bool:
    return all(1 <= d <= MAX_DIM for blk in dims for d in blk) and all(
        math.prod(blk) <= MAX_DIM for blk in dims
    )


def _read_records(buf: bytes, fmt: Plot3DFormat) -> tuple[list[bytes], int]:
    """Split a Fortran sequential file into record payloads; returns (records, leftover)."""
    records: list[bytes] = []
    pos, n = 0, len(buf)
    it, m = fmt._marker, fmt.marker_bytes
    while pos + 2 * m <= n:
        length = int(np.frombuffer(buf, it, 1, pos)[0])
        end = pos + m + length
        if length < 0 or end + m > n:
            break
        if int(np.frombuffer(buf, it, 1, end)[0]) != length:
            break
        records.append(buf[pos + m : end])
        pos = end + m
    return records, n - pos


def _marker_size(buf: bytes, byte_order: str) -> int:
    """4 or 8 when the file starts with a Fortran record of that marker size, else 0."""
    for m in (4, 8):
        if len(buf) < 2 * m:
            continue
        it = np.dtype((">" if byte_order == "big" else "<") + f"i{m}")
        length = int(np.frombuffer(buf, it, 1, 0)[0])
        if length <= 0 or length % 4 or length + 2 * m > len(buf):
            continue
        if int(np.frombuffer(buf, it, 1, m + length)[0]) == length:
            return m
    return 0


def _header_candidates(
    ints: np.ndarray, kind: str, multiblock: bool | None
) -> list[tuple[bool, int, list[tuple[int, ...]], int]]:
    """Possible (multiblock, ndim, dims, header_ints) readings of leading integers."""
    out = []
    for mb in (True, False) if multiblock is None else (multiblock,):
        for ndim in (3, 2):
            width = _kind_header_width(kind, ndim)
            if mb:
                if ints.size < 1:
                    continue
                nb = int(ints[0])
                if not 1 <= nb <= 1_000_000 or ints.size < 1 + nb * width:
                    continue
                flat = ints[1 : 1 + nb * width]
                used = 1 + nb * width
            else:
                if ints.size < width:
                    continue
                nb, flat, used = 1, ints[:width], width
            dims = [tuple(int(x) for x in flat[b * width : (b + 1) * width]) for b in range(nb)]
            if _plausible(dims):
                out.append((mb, ndim, dims, used))
    return out


def _fit_binary(
    kind: str,
    dims: list[tuple[int, ...]],
    ndim: int,
    nbytes: int,
    fmt: Plot3DFormat,
    precision: int | None,
    iblank: bool | None,
) -> tuple[int, int, bool] | None:
    """Best (padding, precision, iblank) for a data size, or None when nothing fits."""
    best = None
    for prec in (4, 8) if precision is None else (precision,):
        for ib in ((False, True) if iblank is None else (iblank,)) if kind == "xyz" else (False,):
            need = 0
            for blk in dims:
                nf, ni = _block_values(kind, blk, ndim, ib)
                need += nf * prec + ni * 4
            pad = nbytes - need
            if pad >= 0 and (best is None or pad < best[0]):
                best = (pad, prec, ib)
    return best


def _parse_binary(path: Path, buf: bytes, kind: str, hints: dict) -> _Parsed:
    orders = ("big", "little") if hints.get("byte_order") is None else (hints["byte_order"],)
    options = []  # (is_2d, padding, fmt, dims, data)
    for order in orders:
        found = _marker_size(buf, order)
        if hints.get("record_markers") is None:
            markers_opts = ((found > 0, found or 4),)
        elif hints["record_markers"]:
            markers_opts = ((True, hints.get("marker_bytes") or found or 4),)
        else:
            markers_opts = ((False, 4),)
        for markers, mbytes in markers_opts:
            base = Plot3DFormat(byte_order=order, record_markers=markers, marker_bytes=mbytes)
            if markers:
                records, _ = _read_records(buf, base)
                if not records:
                    continue
                # header: the block count record (if any) and the dimensions record
                for nrec in (1, 2):
                    if len(records) < nrec:
                        continue
                    if any(len(r) % 4 for r in records[:nrec]):
                        continue
                    ints = np.concatenate([np.frombuffer(r, base._int) for r in records[:nrec]])
                    for mb, ndim, dims, used in _header_candidates(
                        ints, kind, hints.get("multiblock")
                    ):
                        if used != ints.size or (nrec == 2) != mb:
                            continue
                        data = b"".join(records[nrec:])
                        options.append((ndim, mb, dims, data, base))
            else:
                nints = min(len(buf) // 4, 1 + 4 * 100_000)
                ints = np.frombuffer(buf, base._int, nints)
                for mb, ndim, dims, used in _header_candidates(ints, kind, hints.get("multiblock")):
                    options.append((ndim, mb, dims, buf[used * 4 :], base))
    fits = []
    shortest = None  # (needed, available, dims) of the closest 3-D reading that is short
    for ndim, mb, dims, data, base in options:
        fit = _fit_binary(
            kind, dims, ndim, len(data), base, hints.get("precision"), hints.get("iblank")
        )
        if fit is None:
            if ndim == 3:
                need = sum(_block_values(kind, blk, 3, False)[0] * 4 for blk in dims)
                if shortest is None or need - len(data) < shortest[0] - shortest[1]:
                    shortest = (need, len(data), dims)
            continue
        pad, prec, ib = fit
        if pad and (ndim != 3 or pad > max(MAX_PADDING, pad_fraction(len(data) - pad))):
            continue  # padding is tolerated only after a whole 3-D layout, and little of it
        fmt = replace(base, multiblock=mb, precision=prec, iblank=ib)
        # exact 3-D fits first, then exact 2-D, then the least padding
        fits.append(((pad > 0, pad, ndim != 3), _Parsed(fmt, dims, data, ndim)))
    if not fits:
        if shortest is not None:
            need, have, dims = shortest
            shape = " + ".join("x".join(str(d) for d in blk[:3]) for blk in dims)
            raise FileFormatError(
                located(
                    path,
                    f"truncated or inconsistent: its header says {shape} nodes, which need at "
                    f"least {need} bytes of data, but {have} follow",
                )
            )
        raise FileFormatError(
            located(path, f"not a PLOT3D {kind.upper()} file (no layout fits its {len(buf)} bytes)")
        )
    fits.sort(key=lambda f: f[0])
    return fits[0][1]


def _parse_ascii(path: Path, buf: bytes, kind: str, hints: dict) -> _Parsed:
    text = buf.decode("ascii").replace(",", " ").replace("d", "e").replace("D", "e")
    try:
        tokens = np.array(text.split(), dtype=np.float64)
    except ValueError as exc:
        raise FileFormatError(
            located(path, f"formatted PLOT3D file has a bad number: {exc}")
        ) from None
    lead = tokens[: 1 + 4 * 100_000]
    is_int = (np.abs(lead) <= MAX_DIM) & (lead == np.round(lead))
    n_int = int(np.argmin(is_int)) if not is_int.all() else lead.size
    ints = lead[:n_int].astype(np.int64)
    fits = []
    for mb, ndim, dims, used in _header_candidates(ints, kind, hints.get("multiblock")):
        for ib in (
            ((False, True) if hints.get("iblank") is None else (hints["iblank"],))
            if kind == "xyz"
            else (False,)
        ):
            need = sum(sum(_block_values(kind, blk, ndim, ib)) for blk in dims)
            if used + need == tokens.size:
                fmt = Plot3DFormat(formatted=True, multiblock=mb, precision=8, iblank=ib)
                fits.append((ndim != 3, _Parsed(fmt, dims, tokens[used:], ndim)))
    if not fits:
        raise FileFormatError(
            located(
                path,
                f"not a formatted PLOT3D {kind.upper()} file ({tokens.size} numbers fit no layout)",
            )
        )
    fits.sort(key=lambda f: f[0])
    return fits[0][1]


def _parse(path: Path, kind: str, hints: dict) -> _Parsed:
    try:
        buf = path.read_bytes()
    except OSError as exc:
        raise FileFormatError(located(path, f"cannot read: {exc.strerror or exc}")) from None
    if not buf:
        raise FileFormatError(located(path, "file is empty"))
    formatted = hints.get("formatted")
    if formatted is None:
        formatted = bool(_ASCII_OK.match(buf)) and any(c in b"0123456789" for c in buf[:64])
    parsed = (
        _parse_ascii(path, buf, kind, hints) if formatted else _parse_binary(path, buf, kind, hints)
    )
    if parsed.ndim == 2:
        raise FileFormatError(
            located(path, "is a 2-D PLOT3D file: a plane has no volume to render")
        )
    for b, blk in enumerate(parsed.dims):
        if min(blk[:3]) < 2:
            raise FileFormatError(
                located(path, f"block {b} has dims {blk[:3]}: a flat block has no volume to render")
            )
    return parsed


def _block_arrays(parsed: _Parsed, kind: str) -> list[tuple[np.ndarray, np.ndarray | None]]:
    """Per block: (floats, ints or None) as 1-D arrays in file order."""
    out = []
    fmt, pos = parsed.fmt, 0
    for blk in parsed.dims:
        nf, ni = _block_values(kind, blk, 3, fmt.iblank)
        if fmt.formatted:
            tok = parsed.data
            assert isinstance(tok, np.ndarray)
            floats = tok[pos : pos + nf]
            ints = tok[pos + nf : pos + nf + ni].astype(np.int64) if ni else None
            pos += nf + ni
        else:
            data = parsed.data
            assert isinstance(data, bytes)
            with np.errstate(invalid="ignore"):  # signalling NaNs in the file
                floats = np.frombuffer(data, fmt._float, nf, pos).astype(np.float64)
            pos += nf * fmt.precision
            ints = None
            if ni:
                ints = np.frombuffer(data, fmt._int, ni, pos).astype(np.int64)
                pos += ni * 4
        out.append((floats, ints))
    return out


def _lattice(flat: np.ndarray, dims: tuple[int, ...]) -> np.ndarray:
    """File order (i fastest) to an (I, J, K) array."""
    return np.reshape(flat, dims[:3], order="F")


def read_plot3d_format(
    path: str | os.PathLike[str], kind: str = "xyz", **hints: object
) -> Plot3DFormat:
    """Detect a PLOT3D file's layout.

    Parameters
    ----------
    path : path-like
    kind : {"xyz", "q", "f"}, default: "xyz"
    **hints
        Any :class:`Plot3DFormat` field, to fix that guess.

    Returns
    -------
    Plot3DFormat
    """
    return _parse(Path(path), kind, hints).fmt


def read_plot3d(
    xyz: str | os.PathLike[str],
    q: str | os.PathLike[str] | None = None,
    f: str | os.PathLike[str] | None = None,
    *,
    function_names: Sequence[str] | None = None,
    gamma: float = 1.4,
    gas_constant: float = 1.0,
    formatted: bool | None = None,
    byte_order: str | None = None,
    record_markers: bool | None = None,
    multiblock: bool | None = None,
    precision: int | None = None,
    iblank: bool | None = None,
    marker_bytes: int | None = None,
) -> list[CurvilinearGrid]:
    """Read a PLOT3D grid file with optional solution (Q) and function (F) files.

    Parameters
    ----------
    xyz : path-like
        Grid file.
    q : path-like, optional
        Solution file; gives fields ``density``, ``momentum`` (vector) and
        ``stagnation_energy``, and all fields of :mod:`curvisplat.fields` by name.
    f : path-like, optional
        Function file; gives fields ``f0``, ``f1``, ... or ``function_names``.
    function_names : sequence of str, optional
        Names for the F file's variables.
    gamma : float, default: 1.4
        Ratio of specific heats for derived fields.
    gas_constant : float, default: 1.0
        Gas constant R for derived fields.
    formatted, byte_order, record_markers, multiblock, precision, iblank, marker_bytes : optional
        Override the detection (for all three files; ``iblank`` for the grid only).

    Returns
    -------
    list of CurvilinearGrid
        One grid per block.

    Raises
    ------
    FileFormatError
        When a file is truncated, malformed, not PLOT3D, 2-D, or disagrees with the grid.
    GridError
        When coordinates are NaN or infinite.
    """
    hints = {
        "formatted": formatted,
        "byte_order": byte_order,
        "record_markers": record_markers,
        "multiblock": multiblock,
        "precision": precision,
        "marker_bytes": marker_bytes,
    }
    Plot3DFormat(**{k: v for k, v in hints.items() if v is not None})  # checks the values
    xyz_path = Path(xyz)
    parsed = _parse(xyz_path, "xyz", {**hints, "iblank": iblank})
    blocks = _block_arrays(parsed, "xyz")
    fields: list[dict[str, np.ndarray]] = [{} for _ in blocks]
    metas: list[dict[str, object]] = [
        {
            "source": str(xyz_path),
            "block": b,
            "plot3d_format": parsed.fmt,
            "gamma": float(gamma),
            "gas_constant": float(gas_constant),
        }
        for b in range(len(blocks))
    ]

    def check_dims(other: _Parsed, other_path: Path) -> None:
        if len(other.dims) != len(parsed.dims):
            raise FileFormatError(
                located(
                    other_path,
                    f"has {len(other.dims)} block(s), the grid {xyz_path.name} has {len(parsed.dims)}",
                )
            )
        for b, (a, g) in enumerate(zip(other.dims, parsed.dims, strict=True)):
            if tuple(a[:3]) != tuple(g[:3]):
                raise FileFormatError(
                    located(
                        other_path,
                        f"block {b} dims {tuple(a[:3])} disagree with the grid's {tuple(g[:3])}",
                    )
                )

    if q is not None:
        q_path = Path(q)
        qp = _parse(q_path, "q", hints)
        check_dims(qp, q_path)
        for b, ((floats, _), blk) in enumerate(zip(_block_arrays(qp, "q"), qp.dims, strict=True)):
            n = int(np.prod(blk[:3]))
            props = floats[:4]
            var = [_lattice(floats[4 + v * n : 4 + (v + 1) * n], blk) for v in range(5)]
            fields[b]["density"] = var[0]
            fields[b]["momentum"] = np.stack(var[1:4], axis=-1)
            fields[b]["stagnation_energy"] = var[4]
            metas[b]["q_source"] = str(q_path)
            metas[b]["q_properties"] = {
                "fsmach": float(props[0]),
                "alpha": float(props[1]),
                "re": float(props[2]),
                "time": float(props[3]),
            }
    if f is not None:
        f_path = Path(f)
        fp = _parse(f_path, "f", hints)
        check_dims(fp, f_path)
        for b, ((floats, _), blk) in enumerate(zip(_block_arrays(fp, "f"), fp.dims, strict=True)):
            n, nvar = int(np.prod(blk[:3])), blk[3]
            names = (
                list(function_names)
                if function_names is not None
                else [f"f{v}" for v in range(nvar)]
            )
            if len(names) != nvar:
                raise FileFormatError(
                    located(f_path, f"has {nvar} variables but {len(names)} names were given")
                )
            for v, name in enumerate(names):
                fields[b][name] = _lattice(floats[v * n : (v + 1) * n], blk)
            metas[b]["f_source"] = str(f_path)

    grids = []
    for b, ((floats, ints), blk) in enumerate(zip(blocks, parsed.dims, strict=True)):
        n = int(np.prod(blk[:3]))
        pts = np.stack([_lattice(floats[c * n : (c + 1) * n], blk) for c in range(3)], axis=-1)
        ib = _lattice(ints, blk) if ints is not None else None
        try:
            grids.append(CurvilinearGrid(pts, fields[b], ib, metas[b]))
        except GridError as exc:
            where = f"block {b}: " if len(blocks) > 1 else ""
            raise GridError(located(xyz_path, f"{where}{exc}")) from None
    return grids


# --------------------------------------------------------------------------- writing


def _flat(a: np.ndarray) -> np.ndarray:
    return np.reshape(a, -1, order="F")


def _emit(
    path: str | os.PathLike[str],
    fmt: Plot3DFormat,
    header: list[np.ndarray],
    blocks: list[list[list[np.ndarray]]],
) -> None:
    """Write a file: header records, then each block's records.

    ``blocks[b]`` is a list of records, each a list of arrays written back to back;
    integer arrays go out as int32, float arrays in the format's precision.
    """
    with atomic_open(path, "wb") as fh:
        if fmt.formatted:
            for rec in header:
                fh.write((" ".join(str(int(v)) for v in rec) + "\n").encode())
            for part in (a for blk in blocks for rec in blk for a in rec):
                if part.dtype.kind == "i":
                    words, per_line = [str(int(v)) for v in part], 10
                else:
                    words, per_line = [repr(float(v)) for v in part], 4
                lines = [" ".join(words[i : i + per_line]) for i in range(0, len(words), per_line)]
                fh.write(("\n".join(lines) + "\n").encode())
            return
        for rec in [[h] for h in header] + [rec for blk in blocks for rec in blk]:
            payload = b"".join(
                a.astype(fmt._int if a.dtype.kind == "i" else fmt._float).tobytes() for a in rec
            )
            marker = np.array([len(payload)], fmt._marker).tobytes()
            fh.write(marker + payload + marker if fmt.record_markers else payload)


def _header(
    grids: Sequence[CurvilinearGrid], fmt: Plot3DFormat, extra: list[int] | None = None
) -> list[np.ndarray]:
    dims = []
    for b, g in enumerate(grids):
        dims += list(g.dims) + ([extra[b]] if extra is not None else [])
    if fmt.multiblock:
        return [np.array([len(grids)]), np.array(dims)]
    if len(grids) != 1:
        raise ParameterError("a single-block format holds exactly one grid; set multiblock=True")
    return [np.array(dims)]


def write_plot3d(
    xyz: str | os.PathLike[str],
    grids: CurvilinearGrid | Sequence[CurvilinearGrid],
    fmt: Plot3DFormat = Plot3DFormat(),
    *,
    q: str | os.PathLike[str] | None = None,
    f: str | os.PathLike[str] | None = None,
    function_names: Sequence[str] | None = None,
) -> None:
    """Write grids as a PLOT3D grid file, and optionally Q and F files, in one layout.

    Parameters
    ----------
    xyz : path-like
        Grid file to write.
    grids : CurvilinearGrid or sequence of them
        One grid per block.
    fmt : Plot3DFormat
        Layout of all files. With ``fmt.iblank`` each grid's ``iblank`` (all ones where
        None) is written.
    q : path-like, optional
        Solution file from fields ``density``, ``momentum``, ``stagnation_energy``.
    f : path-like, optional
        Function file from the named scalar fields.
    function_names : sequence of str, optional
        Fields for the F file; default all stored scalar fields ``f0``, ``f1``, ...
    """
    grids = [grids] if isinstance(grids, CurvilinearGrid) else list(grids)
    blocks = []
    for g in grids:
        coords = np.concatenate([_flat(g.points[..., c]) for c in range(3)])
        if fmt.iblank:  # IBLANK shares the coordinates' record
            ib = g.iblank if g.iblank is not None else np.ones(g.dims, np.int32)
            blocks.append([[coords, _flat(ib).astype(np.int64)]])
        else:
            blocks.append([[coords]])
    _emit(xyz, fmt, _header(grids, fmt), blocks)
    qfmt = replace(fmt, iblank=False)
    if q is not None:
        qblocks = []
        for g in grids:
            props = g.meta.get("q_properties", {})
            head = np.array(
                [props.get(k, 0.0) for k in ("fsmach", "alpha", "re", "time")], np.float64
            )
            mom = g.field("momentum")
            var = [
                g.field("density"),
                mom[..., 0],
                mom[..., 1],
                mom[..., 2],
                g.field("stagnation_energy"),
            ]
            qblocks.append([[head], [np.concatenate([_flat(v) for v in var])]])
        _emit(q, qfmt, _header(grids, fmt), qblocks)
    if f is not None:
        names_per = []
        for g in grids:
            names = (
                list(function_names)
                if function_names is not None
                else sorted(
                    (n for n in g.fields if re.fullmatch(r"f\d+", n)), key=lambda s: int(s[1:])
                )
            )
            names_per.append(names)
        fblocks = [
            [[np.concatenate([_flat(g.field(n)) for n in names])]]
            for g, names in zip(grids, names_per, strict=True)
        ]
        _emit(f, qfmt, _header(grids, fmt, [len(n) for n in names_per]), fblocks)
