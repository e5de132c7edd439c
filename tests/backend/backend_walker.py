"""The tenant-isolation walker: every operation of the OpenAPI document, as every principal of
clinic B, against clinic A's objects (see ``tests/backend/security/test_sec_tenant_walker.py``
and the ``tenant_samples.py`` modules that teach it how to make objects)."""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fastapi import FastAPI

HERE = Path(__file__).resolve().parent
METHODS = ("get", "post", "put", "patch", "delete")


@dataclass
class Sample:
    id: str
    markers: list[str] = field(default_factory=list)


@dataclass
class Operation:
    method: str
    path: str
    params: list[str]
    has_body: bool
    body_required: bool


@dataclass
class Registry:
    samples: dict[str, Callable[[SampleContext], Any]] = field(default_factory=dict)
    bodies: dict[tuple[str, str], Any] = field(default_factory=dict)
    skip: dict[tuple[str, str], str] = field(default_factory=dict)
    sources: list[str] = field(default_factory=list)


def load_registry(root: Path = HERE) -> Registry:
    reg = Registry()
    for path in sorted(root.rglob("tenant_samples.py")):
        spec = importlib.util.spec_from_file_location(f"tenant_samples_{len(reg.sources)}", path)
        assert spec and spec.loader
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        for name, target in (("SAMPLES", reg.samples), ("BODIES", reg.bodies), ("SKIP", reg.skip)):
            extra = getattr(mod, name, {})
            clash = set(extra) & set(target)
            assert not clash, f"{path}: {name} entries {clash} registered twice"
            target.update(extra)
        reg.sources.append(str(path.relative_to(root)))
    return reg


class SampleContext:
    """What factories get: the app, the world (clinics A and B), the clients, and ``need``."""

    def __init__(self, app: FastAPI, world: Any, clients: Any, registry: Registry) -> None:
        self.app = app
        self.world = world
        self.clients = clients
        self.registry = registry
        self.samples: dict[str, Sample] = {}

    def need(self, param: str) -> str:
        """The id of clinic A's sample for ``param`` (created on first use)."""
        if param not in self.samples:
            factory = self.registry.samples.get(param)
            if factory is None:
                raise KeyError(f"no tenant sample registered for path parameter {param!r}")
            made = factory(self)
            self.samples[param] = made if isinstance(made, Sample) else Sample(str(made))
        return self.samples[param].id

    def markers(self) -> set[str]:
        out = {s.id for s in self.samples.values()}
        for s in self.samples.values():
            out.update(m for m in s.markers if m)
        return out


def operations(app: FastAPI, prefix: str = "/api/v1") -> list[Operation]:
    ops = []
    for path, item in app.openapi()["paths"].items():
        if not path.startswith(prefix):
            continue
        for method in METHODS:
            op = item.get(method)
            if op is None:
                continue
            params = [p["name"] for p in op.get("parameters", []) if p.get("in") == "path"]
            body = op.get("requestBody")
            ops.append(
                Operation(
                    method.upper(),
                    path,
                    params,
                    has_body=body is not None,
                    body_required=bool(body and body.get("required")),
                )
            )
    return ops


def fill(path: str, ids: dict[str, str]) -> str:
    for name, value in ids.items():
        path = path.replace("{" + name + "}", value)
    return path
