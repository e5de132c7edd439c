"""``pneumarm serve`` caps glibc's malloc arenas before it starts its threads (RSS creep)."""

from __future__ import annotations

import platform
import subprocess
import sys

import pytest

from pneumarm.commands import server


@pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc",
                    reason="glibc only")  # fmt: skip
def test_mallopt_is_applied_in_a_fresh_process() -> None:
    code = "from pneumarm.commands.server import limit_malloc_arenas as f; print(f())"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "True"


def test_without_a_c_library_nothing_is_done(monkeypatch: pytest.MonkeyPatch) -> None:
    import ctypes.util

    monkeypatch.setattr(ctypes.util, "find_library", lambda name: None)
    assert server.limit_malloc_arenas() is False


def test_serve_calls_it_before_building_the_app(monkeypatch: pytest.MonkeyPatch) -> None:
    import inspect

    src = inspect.getsource(server.register)
    body = src[src.index("def serve(") :]
    assert body.index("limit_malloc_arenas()") < body.index("create_app(settings)")
