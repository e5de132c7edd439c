"""docs/safety.md names a test for every rule: those tests must exist, and every rule of the
supervisor must be in the document."""

from __future__ import annotations

import ast
import re
from pathlib import Path

from controller.runtime.safety import RULES

ROOT = Path(__file__).resolve().parents[3]
DOC = ROOT / "docs" / "safety.md"
REF = re.compile(r"`((?:tests/controller/control/)?test_[a-z_]+\.py)?::(test_\w+)(\[[\w-]+\])?")


def _functions(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}


def test_every_test_named_in_safety_md_exists() -> None:
    text = DOC.read_text(encoding="utf-8")
    current: str | None = None
    refs: list[tuple[str, str]] = []
    for m in REF.finditer(text):
        if m.group(1):
            current = m.group(1)
        assert current is not None, f"test reference without a file: {m.group(0)}"
        refs.append((current, m.group(2)))
    assert len(refs) > 60
    missing = []
    for file, name in refs:
        path = (
            ROOT / file if file.startswith("tests/") else ROOT / "tests/controller/runtime" / file
        )
        if not path.exists() or name not in _functions(path):
            missing.append(f"{file}::{name}")
    assert not missing, missing


def test_every_rule_is_documented() -> None:
    text = DOC.read_text(encoding="utf-8")
    for name, _ in RULES:
        assert f"| `{name}`" in text, name
