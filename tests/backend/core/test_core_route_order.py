"""backend.main includes the hot routers first: that must not change which route answers."""

from __future__ import annotations

import re
import uuid
from collections.abc import Iterator, Sequence
from typing import Any

from starlette.routing import compile_path

from backend import main
from backend.routers import ROUTERS


def _flat(router: Any, prefix: str = "") -> Iterator[tuple[str, frozenset[str] | None, str]]:
    for route in router.routes:
        if hasattr(route, "include_context"):  # a router included in a router
            yield from _flat(route.original_router, prefix + route.include_context.prefix)
        else:
            methods = getattr(route, "methods", None)
            yield prefix + route.path, frozenset(methods) if methods else None, route.name


def _first(routes: Sequence[tuple[str, frozenset[str] | None, str]], method: str, path: str) -> Any:
    for template, methods, name in routes:
        if compile_path(template)[0].match(path) and (methods is None or method in methods):
            return template, name
    return None


def test_hot_routers_come_first() -> None:
    order = sorted(ROUTERS, key=main._routing_rank)
    assert [r.prefix for r in order[:2]] == ["/patients", "/sessions"]


def test_the_order_changes_no_route() -> None:
    declared = [r for router in ROUTERS for r in _flat(router)]
    included = [r for router in sorted(ROUTERS, key=main._routing_rank) for r in _flat(router)]
    assert sorted(declared) == sorted(included)
    assert len(declared) > 80
    checked = 0
    for template, methods, _ in declared:
        for value in (str(uuid.uuid4()), "x", "viewer"):
            path = re.sub(r"\{[^}]+\}", value, template)
            for method in methods or {"GET"}:
                assert _first(declared, method, path) == _first(included, method, path), path
                checked += 1
    assert checked > 200
