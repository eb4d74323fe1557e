from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import curvisplat as cs
from curvisplat.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_info_default_is_the_blunt_fin(capsys):
    code, out, _ = run(capsys, "info")
    assert code == 0
    assert "40 x 32 x 32" in out
    assert "density              0.1926 .. 4.9775" in out


def test_info_json_schema(capsys):
    code, out, _ = run(capsys, "info", "--json")
    assert code == 0
    doc = json.loads(out)
    (blk,) = doc["blocks"]
    assert blk["dims"] == [40, 32, 32]
    assert len(blk["bounds"]) == 6 and blk["bounds"][0] < blk["bounds"][1]
    lo, hi = blk["fields"]["density"]
    assert round(lo, 4) == 0.1926 and round(hi, 4) == 4.9775
    assert blk["iblank"] is False
    assert blk["quality"]["degenerate_cells"] == 39


def test_info_lists_each_block_and_iblank(tmp_path, capsys):
    g = cs.datasets.blunt_fin()
    ib = np.ones(g.dims, int)
    ib[:3] = 0
    blocks = [cs.CurvilinearGrid(g.points, iblank=ib), cs.CurvilinearGrid(g.points[:5, :4, :3])]
    cs.write_plot3d(
        tmp_path / "m.xyz",
        blocks,
        cs.Plot3DFormat(multiblock=True, iblank=True, record_markers=True),
    )
    code, out, _ = run(capsys, "info", str(tmp_path / "m.xyz"), "--json")
    doc = json.loads(out)
    assert code == 0 and [b["dims"] for b in doc["blocks"]] == [[40, 32, 32], [5, 4, 3]]
    assert doc["blocks"][0]["iblank"] is True and doc["blocks"][0]["blanked_points"] == 3 * 32 * 32


def _bad_inputs(tmp_path):
    xyz, _q = cs.datasets.blunt_fin_paths()
    good = xyz.read_bytes()
    cases = {}
    (tmp_path / "trunc.xyz").write_bytes(good[:100_000])
    cases["truncated"] = (["info", str(tmp_path / "trunc.xyz")], "truncated")
    bad = bytearray(good)
    bad[0:4] = np.array([41], ">i4").tobytes()
    (tmp_path / "size.xyz").write_bytes(bytes(bad))
    cases["size"] = (["info", str(tmp_path / "size.xyz")], "header says 41x32x32")
    (tmp_path / "text.txt").write_text("not a grid at all")
    cases["not plot3d"] = (["info", str(tmp_path / "text.txt")], "not a PLOT3D")
    small = cs.CurvilinearGrid(cs.datasets.blunt_fin().points[:5, :5, :5])
    small = small.with_fields(
        density=np.ones((5, 5, 5)),
        momentum=np.ones((5, 5, 5, 3)),
        stagnation_energy=np.ones((5, 5, 5)),
    )
    cs.write_plot3d(tmp_path / "s.xyz", small, q=tmp_path / "s.q")
    cases["q dims"] = (["info", str(xyz), "--q", str(tmp_path / "s.q")], "disagree with the grid")
    nan = bytearray(good)
    nan[12:16] = np.array([np.inf], ">f4").tobytes()
    (tmp_path / "nan.xyz").write_bytes(bytes(nan))
    cases["nan"] = (["info", str(tmp_path / "nan.xyz")], "NaN or infinite")
    cases["missing"] = (["info", str(tmp_path / "nope.xyz")], "cannot read")
    return cases


@pytest.mark.parametrize("case", ["truncated", "size", "not plot3d", "q dims", "nan", "missing"])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, case):
    argv, needle = _bad_inputs(tmp_path)[case]
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert needle in lines[0]
    assert "Traceback" not in err


def test_console_script_exit_status_in_a_subprocess(tmp_path):
    (tmp_path / "junk.bin").write_bytes(b"\x00\x01\x02")
    proc = subprocess.run(
        [sys.executable, "-m", "curvisplat", "info", str(tmp_path / "junk.bin")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "junk.bin" in proc.stderr


def test_a_reader_that_stops_early_gets_no_traceback(tmp_path):
    """``curvisplat info FILE | head -1``: the pipe closes before the tool writes."""
    with subprocess.Popen(
        [sys.executable, "-m", "curvisplat", "info"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    ) as proc:
        proc.stdout.close()  # long before the tool has read the grid and printed anything
        err = proc.stderr.read()
        proc.wait(timeout=60)
    assert "Traceback" not in err and "BrokenPipe" not in err, err
    assert proc.returncode == 1
