"""The shipped kernels (curvisplat.prebuilt) and numba's cache as curvisplat uses it
(curvisplat._numba_cache): complete for a default render, used only where they apply,
merged into numba's cache without losing entries, and a kernel's cache entries expired
when a module it imports changes."""

from __future__ import annotations

import hashlib
import os
import platform
import shutil
import subprocess
import sys
from pathlib import Path

import numba
import pytest

import curvisplat as cs
from curvisplat import _numba_cache as nc
from curvisplat import prebuilt

PACKAGE = Path(cs.__file__).resolve().parent
INFO = prebuilt.shipped_info()
APPLIES = (
    prebuilt.host_supports_portable_target()
    and INFO.get("numba") == numba.__version__
    and INFO.get("python", "").rsplit(".", 1)[0] == platform.python_version().rsplit(".", 1)[0]
)
STALE = prebuilt.stale_modules()
STALE_REASON = (
    f"the shipped kernels are stale for {', '.join(STALE)}: the first run compiles them"
    " until `python tools/build_prebuilt.py` renews them"
)


def clean_env(**extra: str) -> dict[str, str]:
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES", "NUMBA_CACHE_DIR")
        and not k.startswith("CURVISPLAT_")
    }
    env.update(extra)
    return env


def python(code: str, env: dict[str, str]) -> str:
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    )
    return proc.stdout.strip()


def test_numba_offers_the_private_cache_api_curvisplat_uses():
    """If a numba release changes its cache internals, this fails with a plain message
    naming what is missing (and the shipped kernels are simply not used meanwhile)."""
    nc.check()


def test_every_kernel_module_is_found():
    modules = prebuilt.kernel_modules()
    for name in ("sampling._darts", "splatting._raster", "raycast._kernels", "geometry._blocks"):
        assert f"curvisplat.{name}" in modules
    assert "curvisplat.splatting.renderer" not in modules  # orchestration, no kernels


def test_a_kernel_modules_hash_covers_the_modules_it_imports():
    deps = nc.dependencies("curvisplat.sampling._darts")
    assert {"curvisplat.geometry._trilinear", "curvisplat.sampling._lists"} <= set(deps)
    assert "curvisplat.sampling.poisson" not in deps  # orchestration is not kernel code
    assert "curvisplat._numba_cache" not in deps


def test_shipped_entries_are_portable_and_complete():
    """Every shipped index was written by the build's numba for the portable target and
    names data files that are there, with no orphans."""
    folders = [
        f for f in (PACKAGE / "prebuilt").iterdir() if f.is_dir() and f.name != "__pycache__"
    ]
    assert folders, "no shipped kernels: run tools/build_prebuilt.py"
    current = set(prebuilt.kernel_modules()) - set(STALE)

    def fresh(folder: Path, path: Path) -> bool:  # stale entries may name types gone since
        return f"curvisplat.{folder.name}.{path.name.split('.')[0]}" in current

    for folder in folders:
        named = set()
        for index in filter(lambda i: fresh(folder, i), folder.glob("*.nbi")):
            version, _, keys = nc.read_index(index)
            assert version == INFO["numba"]
            assert keys
            for key in keys:
                assert key[1][1] == prebuilt.PORTABLE_CPU  # (sig, (triple, cpu, features), ..)
            named |= set(
                nc.load_index(folder, index.name[: -len(".nbi")], _stamp_of(index)).values()
            )
        for name in named:
            assert (folder / name).is_file()
        assert {p.name for p in folder.glob("*.nbc") if fresh(folder, p)} == named, folder


def _stamp_of(index: Path) -> object:
    return nc.read_index(index)[1]


@pytest.mark.skipif(bool(STALE), reason=STALE_REASON)
def test_shipped_entries_match_the_installed_sources():
    """Each shipped index names the content hash of its installed kernel module."""
    for module in prebuilt.kernel_modules():
        folder = PACKAGE / "prebuilt" / module.split(".")[1]
        stem = module.rpartition(".")[2]
        stamp = hashlib.sha256(nc.module_file(module).read_bytes()).digest()
        for index in folder.glob(f"{stem}.*.nbi"):
            assert _stamp_of(index) == stamp, index.name


def test_importing_curvisplat_does_not_start_numba():
    """The command line must pick numba's target before any kernel module loads."""
    code = "import sys, curvisplat, curvisplat.cli; print('numba' in sys.modules)"
    assert python(code, clean_env()) == "False"


@pytest.mark.skipif(not prebuilt.host_supports_portable_target(), reason="no x86-64-v3 CPU")
def test_select_target_only_where_nobody_chose():
    code = "from curvisplat import prebuilt; print(prebuilt.select_target())"
    assert python(code, clean_env()) == "True"
    assert python(code, clean_env(NUMBA_CPU_NAME="generic")) == "False"
    assert python(code, clean_env(CURVISPLAT_NATIVE_KERNELS="1")) == "False"
    late = "import curvisplat.splatting._raster; " + code  # numba's target already set up
    assert python(late, clean_env()) == "False"
    chosen = (
        "from curvisplat import prebuilt; prebuilt.select_target(); "
        "from numba.core.registry import cpu_target; "
        "print(cpu_target.target_context.codegen().magic_tuple()[1])"
    )
    assert python(chosen, clean_env()) == prebuilt.PORTABLE_CPU


@pytest.mark.slow
@pytest.mark.skipif(not APPLIES, reason="the shipped kernels are for another CPU, numba or Python")
@pytest.mark.skipif(bool(STALE), reason=STALE_REASON)
def test_first_render_compiles_nothing(tmp_path):
    """A default render of the bundled fin with an empty numba cache and no cached splats
    (a fresh install), and a ray cast, load every kernel from the shipped entries: numba
    saves nothing."""
    env = clean_env(
        NUMBA_CACHE_DIR=str(tmp_path / "numba"),
        CURVISPLAT_CACHE_DIR=str(tmp_path / "splats"),
        NUMBA_DEBUG_CACHE="1",
    )
    for command in (["render", "--size", "64"], ["raycast", "--size", "8"]):
        out = tmp_path / f"{command[0]}.png"
        proc = subprocess.run(
            [sys.executable, "-m", "curvisplat", *command, "-o", str(out)],
            capture_output=True,
            text=True,
            env=env,
            check=True,
        )
        assert out.stat().st_size > 0
        assert "data loaded" in proc.stdout
        assert "data saved" not in proc.stdout, [
            line for line in proc.stdout.splitlines() if "data saved" in line
        ]


@pytest.mark.slow
@pytest.mark.skipif(not APPLIES, reason="the shipped kernels are for another CPU, numba or Python")
@pytest.mark.skipif(bool(STALE), reason=STALE_REASON)
def test_activate_gives_a_python_session_the_shipped_kernels(tmp_path):
    code = (
        "import curvisplat as cs\n"
        "assert cs.prebuilt.activate()\n"
        "g = cs.datasets.blunt_fin()\n"
        "s = cs.resample(g)\n"
        "img = cs.render(s, cs.Camera.orbit(g.bounds, 48, 48), cs.TransferFunction.default())\n"
        "assert img[..., 3].max() > 0.5\n"
    )
    env = clean_env(NUMBA_CACHE_DIR=str(tmp_path / "numba"), NUMBA_DEBUG_CACHE="1")
    out = python(code, env)
    assert "data loaded" in out and "data saved" not in out


def test_a_stale_build_is_not_seeded(tmp_path, monkeypatch):
    """A kernel module whose recorded hash differs from the installed sources is left to
    numba (nothing is copied), and the whole set then counts as not ready."""
    assert not prebuilt._seed_module("curvisplat.splatting._sort", "not the hash")


def test_merge_keeps_existing_entries_and_their_files(tmp_path):
    shipped, target = tmp_path / "shipped", tmp_path / "target"
    (shipped / "f.1.nbc").parent.mkdir()
    (shipped / "f.1.nbc").write_bytes(b"portable one")
    (shipped / "f.2.nbc").write_bytes(b"portable two")
    target.mkdir()
    (target / "f.1.nbc").write_bytes(b"native")
    nc.save_index(target, "f", "stamp", {"native key": "f.1.nbc"})
    ours = {"key one": "f.1.nbc", "key two": "f.2.nbc"}
    nc.merge_entries(ours, shipped, target, "f", "stamp")
    index = nc.load_index(target, "f", "stamp")
    assert index["native key"] == "f.1.nbc" and (target / "f.1.nbc").read_bytes() == b"native"
    assert {(target / index[k]).read_bytes() for k in ours} == {b"portable one", b"portable two"}
    assert len(set(index.values())) == 3
    before = {p.name: p.read_bytes() for p in target.iterdir()}
    nc.merge_entries(ours, shipped, target, "f", "stamp")  # a second time changes nothing
    assert {p.name: p.read_bytes() for p in target.iterdir()} == before
    assert not list(target.glob("*.tmp"))
    assert nc.load_index(target, "f", "another stamp") == {}  # numba's own staleness rule


@pytest.mark.slow
def test_editing_an_imported_module_expires_a_kernels_cache(tmp_path):
    """numba checks only a kernel's own file; when a module its kernels import changes
    (here a comment added to the trilinear helpers the darts inline), their entries
    are removed before anything compiles, so numba compiles afresh."""
    copy = tmp_path / "curvisplat"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__", "prebuilt"))
    (copy / "prebuilt").mkdir()
    shutil.copy(PACKAGE / "prebuilt" / "__init__.py", copy / "prebuilt" / "__init__.py")
    env = clean_env(PYTHONPATH=str(tmp_path), NUMBA_DEBUG_CACHE="1")
    code = "from curvisplat.sampling import _darts; _darts.new_scratch(4)"
    assert "data saved" in python(code, env)
    assert "data loaded" in python(code, env)
    helper = copy / "geometry" / "_trilinear.py"
    helper.write_text(helper.read_text() + "\n# an edit\n")
    assert "data saved" in python(code, env)
    assert "data loaded" in python(code, env)


def test_lazy_exports():
    assert cs.render is cs.splatting.render and cs.resample is cs.sampling.resample
    assert {"render", "resample", "RenderOptions", "SplatRenderer"} <= set(dir(cs))
    with pytest.raises(AttributeError, match="no attribute 'nonexistent'"):
        cs.nonexistent  # noqa: B018
