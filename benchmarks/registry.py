"""The benchmarks: each module ``benchmarks.<name>`` has ``run(quick: bool) -> dict`` returning
``{"name": NAME, "metrics": {...}, "peers": {PEER: {...}}, "notes": [...], "command": str}`` and a
module docstring whose first line describes it."""

from __future__ import annotations

import importlib
import json
import platform
import subprocess
import time
from pathlib import Path
from typing import Any

BENCHMARKS: tuple[str, ...] = (
    "ik",
    "fuzzy",
    "tick",
    "twin",
    "api",
    "ingest",
    "estop",
    "estop_controller",
    "viz",
    "report",
    "soak",
    "load20",
    "chaos",
)

DOCS = Path(__file__).resolve().parents[1] / "docs" / "benchmarks.md"
BEGIN = "<!-- BEGIN RESULTS {name} -->"
END = "<!-- END RESULTS {name} -->"


def names() -> list[str]:
    """Benchmarks whose module exists (the others belong to issues not yet built)."""
    out = []
    for n in BENCHMARKS:
        try:
            importlib.import_module(f"benchmarks.{n}")
        except ModuleNotFoundError as exc:
            if exc.name == f"benchmarks.{n}":
                continue
            raise
        out.append(n)
    return out


def describe() -> dict[str, str]:
    out = {}
    for n in names():
        mod = importlib.import_module(f"benchmarks.{n}")
        out[n] = (mod.__doc__ or "").strip().splitlines()[0] if mod.__doc__ else ""
    return out


def run(name: str, quick: bool = False) -> dict[str, Any]:
    mod = importlib.import_module(f"benchmarks.{name}")
    t0 = time.perf_counter()
    res: dict[str, Any] = mod.run(quick=quick)
    res.setdefault("name", name)
    res.setdefault("peers", {})
    res.setdefault("notes", [])
    res["command"] = f"pneumarm bench {name} --json" + (" --quick" if quick else "")
    res["wall_s"] = round(time.perf_counter() - t0, 2)
    return res


def render_text(res: dict[str, Any]) -> str:
    lines = [f"== {res['name']} ({res.get('wall_s', '?')} s)"]
    for k, v in res["metrics"].items():
        lines.append(f"  {k:28s} {_fmt(v)}")
    for peer, metrics in res.get("peers", {}).items():
        lines.append(f"  peer {peer}:")
        for k, v in metrics.items():
            lines.append(f"    {k:26s} {_fmt(v)}")
    for note in res.get("notes", []):
        lines.append(f"  note: {note}")
    return "\n".join(lines)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return json.dumps(v) if isinstance(v, dict | list) else str(v)


def machine_line() -> str:
    try:
        cpu = next(
            line.split(":", 1)[1].strip()
            for line in Path("/proc/cpuinfo").read_text().splitlines()
            if line.startswith("model name")
        )
    except (OSError, StopIteration):
        cpu = platform.processor() or "unknown CPU"
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False
        ).stdout.strip()
    except OSError:
        rev = ""
    import os

    return (
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {cpu}, {os.cpu_count()} cores,"
        f" Python {platform.python_version()}, commit {rev or 'uncommitted'}"
    )


def write_docs(results: list[dict[str, Any]], quick: bool = False) -> None:
    """Replace each benchmark's block in docs/benchmarks.md (appending blocks that are new)."""
    text = DOCS.read_text(encoding="utf-8") if DOCS.exists() else "# Benchmarks\n"
    for res in results:
        begin, end = BEGIN.format(name=res["name"]), END.format(name=res["name"])
        block = [begin, f"### `{res['name']}`", "", f"Command: `{res['command']}`", ""]
        block.append(f"Measured: {machine_line()}" + (" (quick mode)" if quick else ""))
        block += ["", "| metric | value |", "|---|---|"]
        block += [f"| {k} | {_fmt(v)} |" for k, v in res["metrics"].items()]
        for peer, metrics in res.get("peers", {}).items():
            block += ["", f"Peer **{peer}**, same run:", "", "| metric | value |", "|---|---|"]
            block += [f"| {k} | {_fmt(v)} |" for k, v in metrics.items()]
        if res.get("notes"):
            block += [""] + [f"- {n}" for n in res["notes"]]
        block.append(end)
        new = "\n".join(block)
        if begin in text and end in text:
            pre, rest = text.split(begin, 1)
            _, post = rest.split(end, 1)
            text = pre + new + post
        else:
            text = text.rstrip("\n") + "\n\n" + new + "\n"
    DOCS.parent.mkdir(parents=True, exist_ok=True)
    DOCS.write_text(text, encoding="utf-8")
