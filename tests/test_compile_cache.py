import os
import re
import shutil
import subprocess
import sys
import time

import pytest

from pfseg import compile_cache
from pfseg.compile_cache import _IMPORTS_NUMBA, OURS, PREFIX, STALE_AFTER_S, cache_key, configure, kernel_sources

CALLEE = """from numba import njit

FACTOR = {factor}


@njit(cache=True)
def scaled(x):
    return x * FACTOR
"""
CALLER = """from numba import njit

from ._probe_callee import scaled


@njit(cache=True)
def doubled(x):
    return 2.0 * scaled(x)
"""
KERNEL = re.compile(r"^[ \t]*@(njit|jit|vectorize|guvectorize|numba\.)", re.MULTILINE)
RUN = "from pfseg.levelset.kernels._probe_caller import doubled; print(doubled(1.0))"


def test_the_kernel_sources_are_the_numba_modules_and_what_they_import():
    names = {p.relative_to(compile_cache.PACKAGE).as_posix() for p in kernel_sources()}
    assert {"levelset/kernels/band.py", "levelset/kernels/measures.py", "smoothing/kernels.py"} <= names
    assert "levelset/kernels/contours.py" in names  # imported by measures.py, distance.py, moves.py
    assert "cli.py" not in names and "compile_cache.py" not in names


def test_every_file_with_a_kernel_imports_numba_itself():
    # the key's roots are the modules that import numba: a kernel compiled through a pfseg wrapper would be missed
    for path in compile_cache.PACKAGE.rglob("*.py"):
        text = path.read_text(encoding="utf-8")
        if KERNEL.search(text):
            assert _IMPORTS_NUMBA.search(text), path


def test_a_cache_folder_the_user_chose_is_left_alone(tmp_path):
    environ = {"NUMBA_CACHE_DIR": str(tmp_path / "mine"), "XDG_CACHE_HOME": str(tmp_path)}
    assert configure(environ) is None and environ["NUMBA_CACHE_DIR"] == str(tmp_path / "mine")


@pytest.mark.skipif(sys.platform in ("win32", "darwin"), reason="the XDG cache folder is Linux's")
def test_a_folder_inherited_from_another_pfseg_is_chosen_again(tmp_path):
    other = str(tmp_path / "pfseg" / f"{PREFIX}000000000000")
    environ = {"NUMBA_CACHE_DIR": other, OURS: other, "XDG_CACHE_HOME": str(tmp_path)}
    folder = configure(environ)
    assert folder == tmp_path / "pfseg" / f"{PREFIX}{cache_key()}"
    assert environ["NUMBA_CACHE_DIR"] == environ[OURS] == str(folder)


@pytest.mark.skipif(sys.platform in ("win32", "darwin"), reason="the XDG cache folder is Linux's")
def test_the_folder_is_named_by_the_key_and_stale_builds_are_removed(tmp_path):
    root = tmp_path / "pfseg"
    stale, recent = root / f"{PREFIX}000000000000", root / f"{PREFIX}111111111111"
    for folder in (stale, recent):
        folder.mkdir(parents=True)
    old = time.time() - 2 * STALE_AFTER_S
    os.utime(stale, (old, old))
    environ = {"XDG_CACHE_HOME": str(tmp_path)}
    folder = configure(environ)
    assert folder == root / f"{PREFIX}{cache_key()}" and folder.is_dir()
    assert environ["NUMBA_CACHE_DIR"] == str(folder)
    assert not stale.exists() and recent.exists()


def _copy_with_probe(tmp_path):
    """A copy of the package with a kernel that calls one in another file, reading that file's constant."""
    copy = tmp_path / "src"
    shutil.copytree(compile_cache.PACKAGE, copy / "pfseg", ignore=shutil.ignore_patterns("__pycache__"))
    kernels = copy / "pfseg" / "levelset" / "kernels"
    (kernels / "_probe_callee.py").write_text(CALLEE.format(factor=1.0))
    (kernels / "_probe_caller.py").write_text(CALLER)
    return copy, kernels / "_probe_callee.py"


def _doubled(copy, environ) -> float:
    inherited = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", OURS)}
    env = inherited | environ | {"PYTHONPATH": str(copy)}
    # run from the copy: python -c puts the working directory first on the path
    out = subprocess.run([sys.executable, "-c", RUN], env=env, capture_output=True, text=True, cwd=copy)
    assert out.returncode == 0, out.stderr
    return float(out.stdout.strip())


@pytest.mark.skipif(sys.platform in ("win32", "darwin"), reason="the XDG cache folder is Linux's")
def test_a_changed_callee_in_another_file_changes_the_callers_result(tmp_path):
    copy, callee = _copy_with_probe(tmp_path)
    keyed = {"XDG_CACHE_HOME": str(tmp_path / "cache")}
    assert _doubled(copy, keyed) == 2.0
    callee.write_text(CALLEE.format(factor=3.0))
    assert _doubled(copy, keyed) == 6.0
    # numba's own cache, one folder whatever the sources: the caller's cached code still reads the old constant
    callee.write_text(CALLEE.format(factor=1.0))
    fixed = {"NUMBA_CACHE_DIR": str(tmp_path / "fixed")}
    assert _doubled(copy, fixed) == 2.0
    callee.write_text(CALLEE.format(factor=3.0))
    assert _doubled(copy, fixed) == 2.0
