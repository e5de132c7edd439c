"""Base classes and field types for API schemas (XCreate / XUpdate / XRead).

- :class:`InputSchema`: request bodies. Unknown fields are refused, NaN/inf refused,
  strings stripped.
- :class:`ReadSchema`: responses, built from ORM objects (``from_attributes``).
- :data:`Name` / :data:`Text`: strings without control characters (``Text`` allows newlines
  and tabs).
"""

from __future__ import annotations

import unicodedata
from typing import Annotated

from pydantic import AfterValidator, BaseModel, ConfigDict, StringConstraints


class InputSchema(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, str_strip_whitespace=True)


class ReadSchema(BaseModel):
    model_config = ConfigDict(from_attributes=True)


# Explicit embeddings, overrides and isolates (the "Trojan Source" characters). Implicit marks
# (LRM/RLM) and joiners (ZWJ/ZWNJ) stay allowed: real names in RTL and Indic scripts use them.
_BIDI_CONTROLS = frozenset("\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069")


def _no_control(value: str, *, allow_newlines: bool) -> str:
    for ch in value:
        if allow_newlines and ch in "\n\t\r":
            continue
        if unicodedata.category(ch) in ("Cc", "Cs", "Co", "Cn") or ch in "\u2028\u2029":
            raise ValueError(f"contains the control/unassigned character U+{ord(ch):04X}")
        if ch in _BIDI_CONTROLS:
            raise ValueError(
                f"contains the bidirectional control character U+{ord(ch):04X}, which can make"
                " text display differently from what is stored"
            )
    return value


def _name(value: str) -> str:
    return _no_control(value, allow_newlines=False)


single_line = _name
"""Validator for one-line strings that are not names (e-mail addresses, ...)."""


def _text(value: str) -> str:
    return _no_control(value, allow_newlines=True)


Name = Annotated[str, StringConstraints(min_length=1, max_length=200), AfterValidator(_name)]
"""A single-line, non-empty name (max 200 characters, no control characters)."""

Text = Annotated[str, StringConstraints(max_length=10_000), AfterValidator(_text)]
"""Free text (max 10,000 characters; newlines and tabs allowed, other control characters not)."""
