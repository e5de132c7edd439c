"""Names and free text refuse characters that hide or reorder what is displayed."""

from __future__ import annotations

import pytest
from pydantic import BaseModel, ValidationError

from backend.core.schemas import Name, Text


class _M(BaseModel):
    name: Name
    text: Text = ""


@pytest.mark.parametrize("ch", ["\u202e", "\u202a", "\u2066", "\u2069", "\x00", "\x1b", "\u2028"])
def test_hidden_or_reordering_characters_are_refused(ch: str) -> None:
    with pytest.raises(ValidationError) as exc:
        _M(name=f"Mario{ch}Rossi")
    assert exc.value.errors()[0]["loc"] == ("name",)
    with pytest.raises(ValidationError):
        _M(name="ok", text=f"note{ch}")


@pytest.mark.parametrize(
    "name", ["Mario Rossi", "Zoë Ångström", "محمد\u200fعلي", "क्\u200dष", "李小龍"]
)
def test_real_names_in_many_scripts_are_accepted(name: str) -> None:
    assert _M(name=name).name == name
