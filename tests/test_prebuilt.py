"""The shipped kernels (curvisplat.prebuilt): fresh for the sources, complete for a default
render, used only where they apply, merged into numba's cache without losing entries."""

from __future__ import annotations

import hashlib
import os
import pickle
import platform
import re
import subprocess
import sys
from pathlib import Path

import numba
import pytest

import curvisplat as cs
from curvisplat import prebuilt

PACKAGE = Path(cs.__file__).resolve().parent
INFO = prebuilt.shipped_info()
APPLIES = (
    prebuilt.host_supports_portable_target()
    and INFO.get("numba") == numba.__version__
    and INFO.get("python", "").rsplit(".", 1)[0] == platform.python_version().rsplit(".", 1)[0]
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


@pytest.mark.parametrize("package", prebuilt.PACKAGES)
def test_shipped_entries_are_fresh_for_the_sources(package):
    """Each shipped index names the content hash of the installed ``_kernels.py`` and
    data files that exist; a kernel edited without ``tools/build_prebuilt.py`` fails."""
    source = PACKAGE / package / "_kernels.py"
    stamp = hashlib.sha256(source.read_bytes()).digest()
    folder = PACKAGE / "prebuilt" / package
    indexes = sorted(folder.glob("*.nbi"))
    assert indexes, f"no shipped kernels for {package}"
    named = set()
    for index in indexes:
        assert index.name.startswith("_kernels."), index.name
        with open(index, "rb") as f:
            version = pickle.load(f)
            shipped_stamp, overloads = pickle.loads(f.read())
        assert version == INFO["numba"]
        assert shipped_stamp == stamp, f"{index.name} is stale: run tools/build_prebuilt.py"
        assert overloads
        for key, name in overloads.items():
            assert key[1][1] == prebuilt.PORTABLE_CPU  # (sig, (triple, cpu, features), ...)
            assert (folder / name).is_file()
            named.add(name)
    assert {p.name for p in folder.glob("*.nbc")} == named  # no orphans


@pytest.mark.parametrize("package", prebuilt.PACKAGES)
def test_shipped_kernels_were_built_from_every_file_they_use(package):
    """numba keys its cache to the kernel module alone; ``build.json`` must name (and
    match) each curvisplat module the kernels import too, or an edited footprint constant
    would ship stale machine code."""
    text = (PACKAGE / package / "_kernels.py").read_text()
    imported = {f"{m}.py" for m in re.findall(r"^from \.(\w+) import", text, re.M)}
    assert imported <= set(prebuilt.SOURCES[package])
    assert not re.search(r"^from \.\.", text, re.M), "kernels import another subpackage"
    assert INFO["sources"][package] == prebuilt.source_hashes(package), (
        "the shipped kernels are stale: run tools/build_prebuilt.py"
    )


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
    late = "import curvisplat.splatting; " + code  # numba's target already set up
    assert python(late, clean_env()) == "False"
    chosen = (
        "from curvisplat import prebuilt; prebuilt.select_target(); "
        "from numba.core.registry import cpu_target; "
        "print(cpu_target.target_context.codegen().magic_tuple()[1])"
    )
    assert python(chosen, clean_env()) == prebuilt.PORTABLE_CPU


@pytest.mark.skipif(not APPLIES, reason="the shipped kernels are for another CPU, numba or Python")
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


@pytest.mark.skipif(not APPLIES, reason="the shipped kernels are for another CPU, numba or Python")
def test_activate_gives_a_python_session_the_shipped_kernels(tmp_path):
    code = (
        "import curvisplat as cs\n"
        "assert cs.prebuilt.activate()\n"
        "g = cs.datasets.blunt_fin()\n"
        "s = cs.resample(g, progress=False)\n"
        "img = cs.render(s, cs.Camera.orbit(g.bounds, 48, 48), cs.TransferFunction.default())\n"
        "assert img[..., 3].max() > 0.5\n"
    )
    env = clean_env(NUMBA_CACHE_DIR=str(tmp_path / "numba"), NUMBA_DEBUG_CACHE="1")
    out = python(code, env)
    assert "data loaded" in out and "data saved" not in out


class FakeIndex:
    """numba's IndexDataCacheFile as :func:`prebuilt._merge` uses it."""

    def __init__(self, overloads: dict):
        self.overloads = dict(overloads)

    def _load_index(self) -> dict:
        return dict(self.overloads)

    def _save_index(self, overloads: dict) -> None:
        self.overloads = dict(overloads)

    def _data_name(self, number: int) -> str:
        return f"f.{number}.nbc"


def test_merge_keeps_existing_entries_and_their_files(tmp_path):
    shipped, target = tmp_path / "shipped", tmp_path / "target"
    shipped.mkdir()
    target.mkdir()
    (shipped / "f.1.nbc").write_bytes(b"portable one")
    (shipped / "f.2.nbc").write_bytes(b"portable two")
    (target / "f.1.nbc").write_bytes(b"native")
    theirs = FakeIndex({"native key": "f.1.nbc"})
    ours = {"key one": "f.1.nbc", "key two": "f.2.nbc"}
    assert prebuilt._merge(ours, shipped, theirs, target)
    index = theirs.overloads
    assert index["native key"] == "f.1.nbc" and (target / "f.1.nbc").read_bytes() == b"native"
    assert {(target / index[k]).read_bytes() for k in ours} == {b"portable one", b"portable two"}
    assert len(set(index.values())) == 3
    before = {p.name: p.read_bytes() for p in target.iterdir()}
    assert prebuilt._merge(ours, shipped, theirs, target)  # a second time changes nothing
    assert {p.name: p.read_bytes() for p in target.iterdir()} == before
    assert not list(target.glob("*.tmp"))


def test_lazy_exports():
    assert cs.render is cs.splatting.render and cs.resample is cs.sampling.resample
    assert {"render", "resample", "RenderOptions"} <= set(dir(cs))
    with pytest.raises(AttributeError, match="no attribute 'nonexistent'"):
        cs.nonexistent  # noqa: B018
