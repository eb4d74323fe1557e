from __future__ import annotations

import itertools

import numpy as np
import pytest
from helpers import curved_grid
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import curvisplat as cs

VARIANTS = [
    cs.Plot3DFormat(
        formatted=fmtd,
        byte_order=order,
        record_markers=markers,
        multiblock=mb,
        precision=prec,
        iblank=ib,
    )
    for fmtd, order, markers, mb, prec, ib in itertools.product(
        (False, True), ("big", "little"), (False, True), (False, True), (4, 8), (False, True)
    )
    if not (fmtd and (order == "little" or markers or prec == 4))  # one formatted layout per mb/ib
] + [
    cs.Plot3DFormat(
        byte_order=order,
        record_markers=True,
        multiblock=mb,
        precision=8,
        iblank=True,
        marker_bytes=8,
    )
    for order in ("big", "little")
    for mb in (False, True)
]


def _with_solution(g: cs.CurvilinearGrid, seed: int, f32: bool) -> cs.CurvilinearGrid:
    rng = np.random.default_rng(seed)
    dims = g.dims

    def r(*shape, offset=0.0):
        a = rng.uniform(0.5, 2.0, size=shape) + offset
        return a.astype(np.float32).astype(np.float64) if f32 else a

    ib = rng.integers(0, 3, size=dims) - 1  # -1, 0, 1: overset codes included
    meta = {"q_properties": {"fsmach": 0.5, "alpha": 2.0, "re": 1e5, "time": 0.25}}
    return cs.CurvilinearGrid(
        g.points,
        {
            "density": r(*dims),
            "momentum": r(*dims, 3),
            "stagnation_energy": r(*dims, offset=3.0),
            "f0": r(*dims),
            "f1": r(*dims),
        },
        ib,
        meta,
    )


def _blocks(fmt: cs.Plot3DFormat) -> list[cs.CurvilinearGrid]:
    f32 = fmt.precision == 4
    first = _with_solution(curved_grid((5, 4, 3), f32=f32), 0, f32)
    if not fmt.multiblock:
        return [first]
    second = curved_grid((3, 6, 2)).points + 5.0
    if f32:
        second = second.astype(np.float32).astype(np.float64)
    return [first, _with_solution(cs.CurvilinearGrid(second), 1, f32)]


def _name(fmt: cs.Plot3DFormat) -> str:
    return "-".join(
        [
            "ascii" if fmt.formatted else fmt.byte_order,
            "rec" if fmt.record_markers else "raw",
            "multi" if fmt.multiblock else "single",
            f"f{8 * fmt.precision}",
            "iblank" if fmt.iblank else "noblank",
            f"m{fmt.marker_bytes}",
        ]
    )


@pytest.mark.parametrize("fmt", VARIANTS, ids=_name)
def test_round_trip_is_exact_and_detected(tmp_path, fmt):
    blocks = _blocks(fmt)
    xyz, q, f = tmp_path / "g.xyz", tmp_path / "g.q", tmp_path / "g.f"
    cs.write_plot3d(xyz, blocks, fmt, q=q, f=f)
    assert cs.io.read_plot3d_format(xyz) == fmt
    back = cs.read_plot3d(xyz, q, f)
    assert len(back) == len(blocks)
    for a, b in zip(blocks, back, strict=True):
        np.testing.assert_array_equal(a.points, b.points)
        if fmt.iblank:
            np.testing.assert_array_equal(a.iblank, b.iblank)
        else:
            assert b.iblank is None
        for name in ("density", "momentum", "stagnation_energy", "f0", "f1"):
            np.testing.assert_array_equal(a.fields[name], b.fields[name])
        assert b.meta["q_properties"] == a.meta["q_properties"]


def test_overrides_fix_every_guess(tmp_path):
    fmt = cs.Plot3DFormat(byte_order="little", precision=8, iblank=True)
    g = _blocks(fmt)
    cs.write_plot3d(tmp_path / "g.xyz", g, fmt)
    got = cs.read_plot3d(
        tmp_path / "g.xyz",
        byte_order="little",
        record_markers=False,
        multiblock=False,
        precision=8,
        iblank=True,
        formatted=False,
    )
    np.testing.assert_array_equal(got[0].points, g[0].points)
    # a wrong override is refused, not misread
    with pytest.raises(cs.FileFormatError):
        cs.read_plot3d(tmp_path / "g.xyz", byte_order="big")


def test_trailing_padding_is_tolerated(tmp_path):
    fmt = cs.Plot3DFormat()
    g = _blocks(fmt)
    cs.write_plot3d(tmp_path / "g.xyz", g, fmt, q=tmp_path / "g.q")
    with open(tmp_path / "g.q", "ab") as fh:
        fh.write(b"\0" * 484)
    back = cs.read_plot3d(tmp_path / "g.xyz", tmp_path / "g.q")
    np.testing.assert_array_equal(back[0].fields["density"], g[0].fields["density"])


def test_read_returns_a_grid_for_single_and_a_list_for_multi_block(tmp_path):
    single, multi = cs.Plot3DFormat(), cs.Plot3DFormat(multiblock=True)
    cs.write_plot3d(tmp_path / "s.xyz", _blocks(single), single)
    cs.write_plot3d(tmp_path / "m.xyz", _blocks(multi), multi)
    assert isinstance(cs.read(tmp_path / "s.xyz"), cs.CurvilinearGrid)
    m = cs.read(tmp_path / "m.xyz")
    assert isinstance(m, list) and [b.dims for b in m] == [(5, 4, 3), (3, 6, 2)]


def test_function_names(tmp_path):
    fmt = cs.Plot3DFormat()
    g = _blocks(fmt)
    cs.write_plot3d(tmp_path / "g.xyz", g, fmt, f=tmp_path / "g.f")
    back = cs.read_plot3d(tmp_path / "g.xyz", f=tmp_path / "g.f", function_names=["a", "b"])
    np.testing.assert_array_equal(back[0].field("b"), g[0].fields["f1"])
    with pytest.raises(cs.FileFormatError, match="2 variables but 1 names"):
        cs.read_plot3d(tmp_path / "g.xyz", f=tmp_path / "g.f", function_names=["a"])


# ------------------------------------------------------------------ the blunt fin


def test_blunt_fin_facts(blunt_fin):
    assert blunt_fin.dims == (40, 32, 32)
    rho = blunt_fin.field("density")
    assert round(float(rho.min()), 4) == 0.1926 and round(float(rho.max()), 4) == 4.9775
    fmt = blunt_fin.meta["plot3d_format"]
    assert fmt == cs.Plot3DFormat(byte_order="big", precision=4)


# ------------------------------------------------------------------ bad input


def _valid_files(tmp_path):
    fmt = cs.Plot3DFormat()
    g = _blocks(fmt)
    cs.write_plot3d(tmp_path / "g.xyz", g, fmt, q=tmp_path / "g.q")
    return tmp_path / "g.xyz", tmp_path / "g.q"


def test_truncated_grid_file(tmp_path):
    xyz, _ = _valid_files(tmp_path)
    xyz.write_bytes(xyz.read_bytes()[:-10])
    with pytest.raises(
        cs.FileFormatError, match=r"g\.xyz: truncated or inconsistent: .* 5x4x3 nodes"
    ):
        cs.read_plot3d(xyz)


def test_header_disagrees_with_size(tmp_path):
    xyz, _ = _valid_files(tmp_path)
    buf = bytearray(xyz.read_bytes())
    buf[0:4] = np.array([50], ">i4").tobytes()
    xyz.write_bytes(bytes(buf))
    with pytest.raises(cs.FileFormatError, match="truncated or inconsistent: .* 50x4x3 nodes"):
        cs.read_plot3d(xyz)


def test_not_plot3d_at_all(tmp_path):
    p = tmp_path / "notes.txt"
    p.write_text("Hello, this is not a grid.\n")
    with pytest.raises(cs.FileFormatError, match="notes.txt"):
        cs.read(p)


def test_q_dims_disagree(tmp_path):
    xyz, _ = _valid_files(tmp_path)
    other = _with_solution(curved_grid((4, 4, 3), f32=True), 0, True)
    cs.write_plot3d(tmp_path / "o.xyz", other, cs.Plot3DFormat(), q=tmp_path / "o.q")
    with pytest.raises(cs.FileFormatError, match=r"o\.q: block 0 dims \(4, 4, 3\) disagree"):
        cs.read_plot3d(xyz, tmp_path / "o.q")


def test_nan_coordinates(tmp_path):
    xyz, _ = _valid_files(tmp_path)
    g = cs.read_plot3d(xyz)[0]
    buf = bytearray(xyz.read_bytes())
    buf[12 + 4 * 7 : 12 + 4 * 8] = np.array([np.nan], ">f4").tobytes()
    xyz.write_bytes(bytes(buf))
    assert g.dims == (5, 4, 3)
    with pytest.raises(cs.GridError, match=r"g\.xyz: 1 grid node\(s\) have NaN or infinite"):
        cs.read_plot3d(xyz)


def test_two_dimensional_file_is_refused(tmp_path):
    p = tmp_path / "plane.xyz"
    dims = np.array([4, 3], ">i4")
    p.write_bytes(dims.tobytes() + np.arange(24, dtype=">f4").tobytes())
    with pytest.raises(cs.FileFormatError, match="2-D PLOT3D file"):
        cs.read_plot3d(p)


def test_flat_block_is_refused(tmp_path):
    p = tmp_path / "flat.xyz"
    p.write_bytes(np.array([4, 3, 1], ">i4").tobytes() + np.arange(36, dtype=">f4").tobytes())
    with pytest.raises(cs.FileFormatError, match="flat block"):
        cs.read_plot3d(p)


def test_empty_and_missing_files(tmp_path):
    (tmp_path / "e.xyz").write_bytes(b"")
    with pytest.raises(cs.FileFormatError, match="empty"):
        cs.read(tmp_path / "e.xyz")
    with pytest.raises(cs.FileFormatError, match="cannot read"):
        cs.read(tmp_path / "missing.xyz")


# ------------------------------------------------------------------ fuzzing


def _fuzz_sources():
    """The bytes of a few variants' grid and Q files (written in a folder removed at once)."""
    import tempfile
    from pathlib import Path

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        for fmt in (VARIANTS[0], VARIANTS[9], VARIANTS[-1]):
            cs.write_plot3d(d / "g.xyz", _blocks(fmt), fmt, q=d / "g.q")
            out[_name(fmt)] = ((d / "g.xyz").read_bytes(), (d / "g.q").read_bytes())
    return out


FUZZ = _fuzz_sources()


def _read_or_typed_error(path, q=None):
    try:
        res = cs.read_plot3d(path, q)
    except cs.CurvisplatError as exc:
        assert "\n" not in str(exc)
        return None
    assert all(isinstance(g, cs.CurvilinearGrid) for g in res)
    return res


fuzz_settings = settings(
    max_examples=150, deadline=2000, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@fuzz_settings
@given(st.binary(max_size=600))
def test_fuzz_random_bytes(tmp_path, data):
    p = tmp_path / "r.xyz"
    p.write_bytes(data)
    _read_or_typed_error(p)


@fuzz_settings
@given(st.sampled_from(sorted(FUZZ)), st.data())
def test_fuzz_truncations_and_bit_flips(tmp_path, key, data):
    xyz, q = FUZZ[key]
    which = data.draw(st.sampled_from(["xyz", "q"]))
    buf = bytearray(xyz if which == "xyz" else q)
    cut = data.draw(st.integers(0, len(buf)))
    flips = data.draw(st.lists(st.integers(0, 8 * len(buf) - 1), max_size=4))
    for bit in flips:
        buf[bit // 8] ^= 1 << (bit % 8)
    buf = buf[:cut] if data.draw(st.booleans()) else buf
    (tmp_path / "x").write_bytes(bytes(buf) if which == "xyz" else xyz)
    (tmp_path / "q").write_bytes(bytes(buf) if which == "q" else q)
    _read_or_typed_error(tmp_path / "x", tmp_path / "q")
