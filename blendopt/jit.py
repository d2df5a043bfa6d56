"""Compiled loops (numba), optional: whether they are used, and how a plain-Python loop is compiled.

A compiled kernel here is always a plain Python function over floats and arrays,
which stays the reference: the same source runs undecorated without numba or
with ``BLENDOPT_NO_JIT=1`` in the environment, and tests check both agree.
Helpers a kernel calls are compiled too and bound in its globals, so the
reference calls the Python helpers and the compiled kernel the compiled ones.
The simulator's kernels are :mod:`blendopt.sim.kernels`, the ABS/EBD layer's
:mod:`blendopt.strategies.kernels`.
"""

from __future__ import annotations

import hashlib
import math
import os
from pathlib import Path

OPTIONS = {"cache": True, "nogil": True, "error_model": "numpy"}  # x/0 gives inf or nan, as in numpy

_HAVE_NUMBA: bool | None = None  # whether numba imports (found out once)
_COMPILED: dict = {}  # id of the Python function -> (the function, its compiled version)


# BLENDOPT_NO_JIT looked up in the environment's own mapping (os.environ.get encodes the key at every call,
# a microsecond: the simulator asks a few times per run)
_ENV = getattr(os.environ, "_data", None)
_KEY = os.environ.encodekey("BLENDOPT_NO_JIT") if _ENV is not None and hasattr(os.environ, "encodekey") else None


def enabled() -> bool:
    """Whether compiled kernels are used (numba importable and BLENDOPT_NO_JIT unset, or set empty)."""
    global _HAVE_NUMBA
    if (_ENV.get(_KEY) if _KEY is not None else os.environ.get("BLENDOPT_NO_JIT")):
        return False
    if _HAVE_NUMBA is None:
        try:
            import numba  # noqa: F401
        except ImportError:
            _HAVE_NUMBA = False
        else:
            _HAVE_NUMBA = True
    return _HAVE_NUMBA


def inline(func):
    """Mark a helper to be compiled into its callers (numba ``inline="always"``).

    For the small helpers a loop calls at every point with arrays among their arguments: a compiled call
    passes each array as a structure and counts its references, which costs more than the helper's own
    arithmetic (an interpolation on a grid: 45 us -> 20 us for 469 points). The function itself is unchanged.
    """
    func._inline = True
    return func


_KERNEL_FILES = ("jit.py", "sim/kernels.py", "sim/battery_kernels.py", "sim/motion_kernels.py",
                 "sim/trace_kernels.py", "strategies/kernels.py")  # every file whose functions are compiled
_CACHE_CHECKED = False


def check_cache(package: Path | None = None) -> bool:
    """Remove the kernels' numba cache files when any kernel file changed since they were written.

    numba keys a cached function by its own source file only: a kernel calling a helper of another
    file (``backward_run`` the battery recursion, a motion's pass the map's power) would load machine
    code that no longer matches that helper after an edit. The kernel files are hashed together
    (:data:`_KERNEL_FILES`); on a new hash their ``__pycache__/*.nbi`` / ``*.nbc`` files go and the
    kernels recompile. Done once per process, before the first compile; a read-only install (whose
    files change only together, on reinstalling) and a cache moved elsewhere (``NUMBA_CACHE_DIR``) are
    left to numba. ``package``: another package folder (a test's). Returns whether files were removed.
    """
    global _CACHE_CHECKED
    if package is None:
        if _CACHE_CHECKED:
            return False
        _CACHE_CHECKED = True
        if os.environ.get("NUMBA_CACHE_DIR"):
            return False  # the cache lives elsewhere, where other code's may too: left alone
    root = package or Path(__file__).parent
    try:
        sources = [root / name for name in _KERNEL_FILES]
        digest = hashlib.sha256(b"".join(p.read_bytes() for p in sources if p.is_file())).hexdigest().encode()
        marker = root / "__pycache__" / "numba_kernels.sha256"
        if marker.is_file() and marker.read_bytes() == digest:
            return False
        for folder in {p.parent / "__pycache__" for p in sources}:
            for stale in [*folder.glob("*.nbi"), *folder.glob("*.nbc")]:
                stale.unlink(missing_ok=True)
        marker.parent.mkdir(exist_ok=True)
        marker.write_bytes(digest)
    except OSError:
        return False
    return True


def compile_kernel(func, helpers: dict | None = None):
    """``func`` compiled (once), with the helper functions ``helpers`` (name -> function) compiled and bound.

    Helpers are compiled in their order, each seeing the ones before it (list a helper after those
    it calls). The helpers of one ``helpers`` dict are compiled once and shared by every kernel bound
    to it (numba compiles each for its argument types once, and LLVM inlines the small ones into
    their callers). For callers that checked :func:`enabled`.
    """
    hit = _COMPILED.get(id(func))
    if hit is not None and hit[0] is func:
        return hit[1]
    import numba

    check_cache()
    out = numba.njit(**OPTIONS)(_bound(func, _helper_globals(helpers or {})))
    _COMPILED[id(func)] = (func, out)
    return out


def compiled_helper(helpers: dict, name: str):
    """The compiled version of the helper ``name`` of ``helpers`` (the one its callers use)."""
    return _helper_globals(helpers)[name]


_HELPER_GLOBALS: dict = {}  # id of a helpers dict -> (the dict, its names bound to compiled helpers)


def _helper_globals(helpers: dict) -> dict:
    hit = _HELPER_GLOBALS.get(id(helpers))
    if hit is not None and hit[0] is helpers and len(hit[1]) == len(helpers) + 1:
        return hit[1]
    import numba

    check_cache()
    glb = {"math": math}
    for name, f in helpers.items():
        options = {**OPTIONS, "inline": "always"} if getattr(f, "_inline", False) else OPTIONS
        glb[name] = numba.njit(**options)(_bound(f, glb))
    _HELPER_GLOBALS[id(helpers)] = (helpers, glb)
    return glb


def _bound(func, glb: dict):
    """A copy of ``func`` whose globals name the compiled helpers ``glb`` instead of the Python ones."""
    return type(func)(func.__code__, {**func.__globals__, **glb}, func.__name__, func.__defaults__, func.__closure__)


__all__ = ["OPTIONS", "check_cache", "compile_kernel", "compiled_helper", "enabled", "inline"]
