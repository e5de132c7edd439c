"""Typed ``njit`` for the twin's kernels, with a guard against stale numba caches.

``numba.njit`` is untyped for mypy; :func:`njit` wraps it so the decorated kernels keep their
Python signatures (mypy checks their bodies as ordinary Python, which is also how they run
under ``NUMBA_DISABLE_JIT=1``, the pure-Python reference used by ``benchmarks/twin.py``).

Numba's on-disk cache (``cache=True``) keys a compiled function on its own source file only:
a kernel compiled against an older version of a function it calls in *another* module would be
reloaded unchanged. Every kernel module of the twin is listed in :data:`KERNEL_MODULES`; when
any of them changes, the cached objects of all of them are dropped before they are compiled.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar, cast

import numba

__all__ = ["KERNEL_MODULES", "njit"]

F = TypeVar("F", bound=Callable[..., Any])

#: Modules of controller.plant that hold numba kernels (they call each other).
KERNEL_MODULES = ("geometry", "valves", "muscle", "mechanics", "human", "sensors", "kernel")

_HERE = Path(__file__).resolve().parent


def _guard_cache() -> None:
    digest = hashlib.sha256()
    for name in KERNEL_MODULES:
        try:
            digest.update((_HERE / f"{name}.py").read_bytes())
        except OSError:
            return
    cache = _HERE / "__pycache__"
    stamp = cache / "twin-kernels.sha256"
    want = digest.hexdigest()
    try:
        if stamp.read_text() == want:
            return
    except OSError:
        pass
    try:
        cache.mkdir(exist_ok=True)
        for name in KERNEL_MODULES:
            for f in cache.glob(f"{name}.*.nb[ic]"):
                f.unlink(missing_ok=True)
        stamp.write_text(want)
    except OSError:  # read-only install: numba falls back to its user cache dir
        return


_guard_cache()


def njit(fn: F) -> F:
    """``numba.njit(cache=True)`` keeping ``fn``'s type for mypy."""
    return cast(F, numba.njit(cache=True)(fn))
