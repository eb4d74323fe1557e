"""numba's on-disk cache as curvisplat uses it. Every use of numba's private API is here.

numba caches a compiled kernel in files beside its module (``__pycache__``, or the
folder numba picks when that is not writable): per function an index
(``<stem>.<name>-<line>.py311.nbi``: numba's version, the module file's content hash,
and a table from (signature, target, bytecode hash) to data files) and its data files
(``.nbc``). Two things numba does not do, which curvisplat needs:

- **Dependencies.** numba checks only the file of the function it loads, but a kernel's
  machine code includes the helpers it inlines or calls from other modules. So each
  kernel module's entries are stamped with the hash of every curvisplat module it
  imports, directly or not (:func:`watch`); when that changes, its entries are removed
  before anything of it compiles, and numba compiles afresh.
- **Shipping.** :mod:`curvisplat.prebuilt` copies entries built elsewhere into numba's
  folder for a module (:func:`merge_entries`).

:func:`check` raises :class:`NumbaCacheChanged` with a plain message when the numba
installed does not offer what this module relies on; a test calls it.
"""

from __future__ import annotations

import ast
import hashlib
import os
import pickle
import tempfile
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
_DEPS_SUFFIX = ".curvisplat-deps"
_watched: set[str] = set()
_hashes: dict[Path, bytes] = {}


class NumbaCacheChanged(RuntimeError):
    """The installed numba's cache internals are not those this module relies on."""


# ------------------------------------------------------------------ numba's private API


def cache_folder(dispatcher) -> Path:
    """The folder numba caches this cached dispatcher's module in."""
    return Path(dispatcher._cache._cache_path)


def source_stamp(dispatcher) -> object:
    """What numba records of the dispatcher's module file (its content hash)."""
    return dispatcher._cache._cache_file._source_stamp


def _index_file(folder: Path, base: str, stamp: object):
    from numba.core.caching import IndexDataCacheFile

    return IndexDataCacheFile(str(folder), base, stamp)


def load_index(folder: Path, base: str, stamp: object) -> dict:
    """The entries (key -> data file name) of index ``<base>.nbi`` in ``folder``: empty
    when missing, or written by another numba or for another source stamp."""
    return _index_file(folder, base, stamp)._load_index()


def save_index(folder: Path, base: str, stamp: object, entries: dict) -> None:
    """Write index ``<base>.nbi`` in ``folder`` with ``entries`` (key -> data file name)."""
    folder.mkdir(parents=True, exist_ok=True)
    _index_file(folder, base, stamp)._save_index(entries)


def read_index(path: Path) -> tuple[str, object, set]:
    """(numba version, source stamp, entry keys) of an index file, whatever numba reads
    it now."""
    with open(path, "rb") as f:
        version = pickle.load(f)
        stamp, overloads = pickle.loads(f.read())
    return version, stamp, set(overloads)


def merge_entries(entries: dict, source: Path, folder: Path, base: str, stamp: object) -> None:
    """Add the entries ``entries`` (key -> data file name in ``source``) that index
    ``<base>.nbi`` in ``folder`` lacks, each data file copied under a name that index
    does not use."""
    theirs = _index_file(folder, base, stamp)
    present = theirs._load_index()
    missing = {
        key: name
        for key, name in entries.items()
        if key not in present or not (folder / present[key]).exists()
    }
    if not missing:
        return
    folder.mkdir(parents=True, exist_ok=True)
    used = set(present.values())
    number = 1
    for key, name in missing.items():
        while theirs._data_name(number) in used:
            number += 1
        new_name = theirs._data_name(number)
        used.add(new_name)
        _copy_atomically(source / name, folder / new_name)
        present[key] = new_name
    theirs._save_index(present)  # numba writes it to a temporary name, then renames


def user_cache_folder(root: Path, source: Path) -> Path:
    """The folder numba caches a module file's kernels in under ``NUMBA_CACHE_DIR=root``."""
    from numba.core.caching import _CacheLocator

    return root / _CacheLocator.get_suitable_cache_subpath(str(source))


def check() -> None:
    """Raise :class:`NumbaCacheChanged` unless the installed numba has every private
    piece this module uses, so that a numba upgrade fails one test with a plain message
    instead of silently shipping nothing."""
    import numba

    try:
        from numba.core.caching import IndexDataCacheFile
    except ImportError as exc:
        raise NumbaCacheChanged(
            f"numba {numba.__version__} has no numba.core.caching.IndexDataCacheFile"
            f" ({exc}); curvisplat/_numba_cache.py needs updating"
        ) from None
    from numba.core import caching

    if not callable(
        getattr(getattr(caching, "_CacheLocator", None), "get_suitable_cache_subpath", None)
    ):
        raise NumbaCacheChanged(
            f"numba {numba.__version__}: no _CacheLocator.get_suitable_cache_subpath();"
            " curvisplat/_numba_cache.py needs updating"
        )
    for name in ("_load_index", "_save_index", "_data_name"):
        if not callable(getattr(IndexDataCacheFile, name, None)):
            raise NumbaCacheChanged(
                f"numba {numba.__version__}: IndexDataCacheFile has no {name}();"
                " curvisplat/_numba_cache.py needs updating"
            )

    @numba.njit(cache=True)
    def probe(x):  # never called: only its cache object is looked at
        return x

    cache = getattr(probe, "_cache", None)
    file = getattr(cache, "_cache_file", None)
    if getattr(cache, "_cache_path", None) is None or not hasattr(file, "_source_stamp"):
        raise NumbaCacheChanged(
            f"numba {numba.__version__}: a cached dispatcher has no _cache._cache_path or"
            " _cache._cache_file._source_stamp; curvisplat/_numba_cache.py needs updating"
        )


# ------------------------------------------------------------------ dependencies


def module_file(module: str) -> Path:
    """The source file of a curvisplat module (``curvisplat.sampling._darts``)."""
    parts = module.split(".")[1:]
    path = PACKAGE_DIR.joinpath(*parts)
    return path / "__init__.py" if path.is_dir() else path.with_suffix(".py")


def _is_module(name: str) -> bool:
    return name.startswith("curvisplat.") and module_file(name).exists()


def _module_level_imports(body: list) -> list:
    """The import statements a module runs when it loads: at its top level and in its
    top-level ``if``/``try`` blocks (a function's lazy imports cannot change compiled
    kernels, which cannot import)."""
    out = []
    for node in body:
        if isinstance(node, ast.Import | ast.ImportFrom):
            out.append(node)
        elif isinstance(node, ast.If):
            if not (isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING"):
                out += _module_level_imports(node.body + node.orelse)
        elif isinstance(node, ast.Try):
            out += _module_level_imports(
                node.body
                + node.orelse
                + node.finalbody
                + [n for h in node.handlers for n in h.body]
            )
    return out


def imports(module: str) -> set[str]:
    """The curvisplat modules whose code ``module`` uses when it loads: for ``from X
    import Y`` the module Y if it is one, else X (a package's ``__init__`` only when
    names come from it)."""
    path = module_file(module)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = set()
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in _module_level_imports(tree.body):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package
                for _ in range(node.level - 1):
                    base = base.rpartition(".")[0]
                stem = f"{base}.{node.module}" if node.module else base
            else:
                stem = node.module or ""
            for alias in node.names:
                target = f"{stem}.{alias.name}"
                if _is_module(target):
                    out.add(target)
                elif _is_module(stem):
                    out.add(stem)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if _is_module(a.name))
    out.discard(module)
    return out


def dependencies(module: str) -> list[str]:
    """Every curvisplat module ``module`` imports, directly or through others, sorted
    (this module left out: it compiles nothing)."""
    seen: set[str] = set()
    todo = [module]
    while todo:
        for dep in imports(todo.pop()):
            if dep not in seen and dep not in (module, __name__):
                seen.add(dep)
                todo.append(dep)
    return sorted(seen)


def _file_hash(path: Path) -> bytes:
    if path not in _hashes:
        _hashes[path] = hashlib.sha256(path.read_bytes()).digest()
    return _hashes[path]


def dependency_stamp(module: str) -> str:
    """A hex hash of the sources of :func:`dependencies` of ``module`` (its own file is
    numba's to check)."""
    h = hashlib.sha256()
    for dep in dependencies(module):
        h.update(dep.encode() + b"\0" + _file_hash(module_file(dep)))
    return h.hexdigest()


def _stem(module: str) -> str:
    return module.rpartition(".")[2]


def watch(dispatcher) -> None:
    """Called for every kernel as it is defined (:mod:`curvisplat._jit`): on the first
    one of a module, remove the module's cache entries if the modules it depends on
    have changed since they were written, and stamp the folder with their hash. Any
    failure leaves numba's cache as it is."""
    module = dispatcher.py_func.__module__
    if module in _watched or not module.startswith("curvisplat."):
        return
    _watched.add(module)
    try:
        folder = cache_folder(dispatcher)
        stamp_file = folder / f"{_stem(module)}{_DEPS_SUFFIX}"
        stamp = dependency_stamp(module)
        try:
            if stamp_file.read_text() == stamp:
                return
        except OSError:
            pass
        expire(folder, module)
        write_stamp(folder, module, stamp)
    except (OSError, AttributeError, SyntaxError):
        pass


def expire(folder: Path, module: str) -> None:
    """Remove every cache file of ``module``'s kernels from ``folder``."""
    for path in folder.glob(f"{_stem(module)}.*.nb[ic]"):
        path.unlink(missing_ok=True)


def write_stamp(folder: Path, module: str, stamp: str | None = None) -> None:
    """Record that ``module``'s entries in ``folder`` go with the current dependencies."""
    folder.mkdir(parents=True, exist_ok=True)
    text = dependency_stamp(module) if stamp is None else stamp
    fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
    with os.fdopen(fd, "w") as out:
        out.write(text)
    os.replace(tmp, folder / f"{_stem(module)}{_DEPS_SUFFIX}")


def _copy_atomically(source: Path, target: Path) -> None:
    fd, tmp = tempfile.mkstemp(dir=target.parent, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as out:
            out.write(source.read_bytes())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
