"""Where numba keeps pfseg's compiled kernels: a folder named by what was compiled, so the cache cannot go stale.

numba checks a cached kernel against its own source file only (the file's
modification time and size).  A kernel that calls a kernel, or reads a
module-level constant, of another file keeps its old machine code when
that other file changes: ``band.py`` calls ``measures.rho`` and
``distance.signed_distance``, ``moves.py`` four other files.  After a
``git pull`` into an editable install, or between the two halves of a
before/after benchmark in one working copy, the old code would run.

So at import (:func:`configure`, called by ``pfseg/__init__.py`` before
anything imports numba) pfseg points ``NUMBA_CACHE_DIR`` at
``<user cache>/pfseg/numba-<key>``, ``<key>`` a hash of every module that
imports numba, of every pfseg module those import (the closure), and of
numba's and Python's versions: a change to any of them compiles into a
new folder.  Folders of other keys unused for :data:`STALE_AFTER_S` are
removed.  A ``NUMBA_CACHE_DIR`` the user set is left as it is (one pfseg
set, inherited by a child process of another checkout, is not); where the
cache folder cannot be made, numba keeps its default (``__pycache__``
beside the sources).

The user cache is ``$XDG_CACHE_HOME`` or ``~/.cache`` (Linux),
``~/Library/Caches`` (macOS), ``%LOCALAPPDATA%`` (Windows).
"""

from __future__ import annotations

import ast
import hashlib
import os
import re
import shutil
import sys
import time
from importlib import metadata
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
PREFIX = "numba-"
# another key's folder not touched for this long is removed: a run of an older pfseg still using it meanwhile
# would only compile again
STALE_AFTER_S = 24 * 3600.0
# a kernel module imports numba itself (tests/test_compile_cache.py checks every @njit file does): the roots
_IMPORTS_NUMBA = re.compile(r"^(from[ \t]+numba\b|import[ \t][^\n]*\bnumba\b)", re.MULTILINE)
# the variable pfseg set NUMBA_CACHE_DIR from: a child process that inherits both is not the user's choice
OURS = "PFSEG_NUMBA_CACHE_DIR"
# an import statement, indented or not, its parenthesised names over several lines
_IMPORT = re.compile(
    r"^[ \t]*((?:from[ \t]+[\w.]+[ \t]+import[ \t]+(?:\([^)]*\)|[^\n]*))|(?:import[ \t]+[^\n]*))", re.MULTILINE
)


def kernel_sources(package: Path = PACKAGE) -> list[Path]:
    """The modules of ``package`` that import numba and every module of ``package`` they import, sorted."""
    package = Path(package).resolve()
    files = sorted(package.rglob("*.py"))
    todo = [p for p in files if _IMPORTS_NUMBA.search(p.read_text(encoding="utf-8"))]
    seen: set[Path] = set()
    while todo:
        path = todo.pop()
        if path in seen:
            continue
        seen.add(path)
        todo.extend(_imported(path, package) - seen)
    return sorted(seen)


def _imported(path: Path, package: Path) -> set[Path]:
    """The files of ``package`` (resolved) that ``path`` imports (relative imports and ``<package name>.`` ones)."""
    # the import statements alone are parsed: the whole kernel files take several times longer, at every import
    text = path.read_text(encoding="utf-8")
    try:
        nodes: list[ast.AST] = [n for m in _IMPORT.finditer(text) for n in ast.parse(m.group(1).strip()).body]
    except SyntaxError:  # a statement the pattern cut short (a comment holding a parenthesis, a continuation)
        nodes = list(ast.walk(ast.parse(text)))
    here = path.parent
    out: set[Path | None] = set()
    for node in nodes:
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = here
                for _ in range(node.level - 1):
                    base = base.parent
                parts = node.module.split(".") if node.module else []
            elif node.module and node.module.split(".")[0] == package.name:
                base, parts = package, node.module.split(".")[1:]
            else:
                continue
            target = base.joinpath(*parts)
            names = [target.joinpath(a.name) for a in node.names]  # ``from . import x``: x may be a module
            out.update(_module_file(t) for t in [target, *names])
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == package.name:
                    out.add(_module_file(package.joinpath(*a.name.split(".")[1:])))
    return {p for p in out if p is not None and p.is_relative_to(package)}


def _module_file(target: Path) -> Path | None:
    for candidate in (target.with_suffix(".py"), target / "__init__.py"):
        if candidate.is_file():
            return candidate.resolve()
    return None


def cache_key(package: Path = PACKAGE) -> str:
    """12 hex digits of the hash of the kernel sources (paths and bytes), numba's version and Python's."""
    h = hashlib.sha256()
    for path in kernel_sources(package):
        h.update(path.relative_to(package).as_posix().encode())
        h.update(path.read_bytes())
    try:
        numba = metadata.version("numba")
    except metadata.PackageNotFoundError:
        numba = "absent"
    h.update(f"numba {numba} python {sys.version}".encode())
    return h.hexdigest()[:12]


def user_cache_dir(environ=os.environ) -> Path:
    """This platform's folder for a user's caches."""
    if sys.platform == "win32" and environ.get("LOCALAPPDATA"):
        return Path(environ["LOCALAPPDATA"])
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Caches"
    return Path(environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")


def configure(environ=os.environ, package: Path = PACKAGE) -> Path | None:
    """Point numba's cache at this build's folder (see the module docstring); the folder, or None if left alone."""
    chosen = environ.get("NUMBA_CACHE_DIR")
    if chosen and chosen != environ.get(OURS):
        return None
    try:
        root = user_cache_dir(environ) / "pfseg"
        folder = root / f"{PREFIX}{cache_key(package)}"
        folder.mkdir(parents=True, exist_ok=True)
        os.utime(folder)  # in use: not stale for the other builds' pruning
    except (OSError, RuntimeError, ValueError):  # no home folder, a read-only one, a source not UTF-8
        return None
    environ["NUMBA_CACHE_DIR"] = environ[OURS] = str(folder)
    if environ is os.environ and "numba" in sys.modules:  # imported before pfseg: it read the environment already
        sys.modules["numba"].core.config.CACHE_DIR = str(folder)
    _prune(root, folder)
    return folder


def _prune(root: Path, keep: Path) -> None:
    """Remove the other builds' folders not used for :data:`STALE_AFTER_S`."""
    now = time.time()
    for other in root.glob(f"{PREFIX}*"):
        try:
            stale = other != keep and other.is_dir() and now - other.stat().st_mtime > STALE_AFTER_S
        except OSError:
            continue
        if stale:
            shutil.rmtree(other, ignore_errors=True)
