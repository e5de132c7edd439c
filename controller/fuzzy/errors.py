"""Typed errors of the fuzzy engine; all subclass :class:`ValueError` and name the bad value."""

from __future__ import annotations

__all__ = ["FuzzyConfigError", "FuzzyDefinitionError", "FuzzyInputError", "RuleSyntaxError"]


class FuzzyDefinitionError(ValueError):
    """A fuzzy system built in code is inconsistent (unknown set, unordered points, ...)."""


class RuleSyntaxError(FuzzyDefinitionError):
    """A rule string cannot be parsed or names an unknown variable or set.

    ``text`` is the rule text, ``position`` the character offset of the problem (or -1).
    """

    def __init__(self, message: str, text: str = "", position: int = -1) -> None:
        self.text = text
        self.position = position
        where = f" at character {position}" if position >= 0 else ""
        super().__init__(f"{message}{where} in rule {text!r}" if text else message)


class FuzzyInputError(ValueError):
    """A crisp input is not a finite number (NaN), or the wrong number of inputs was given."""


class FuzzyConfigError(ValueError):
    """A fuzzy rule file is invalid.

    ``field`` is the dotted path of the first offending key (for example
    ``joints.shoulder.rules.3.if``); ``errors`` holds every ``(field, message)`` found.
    """

    def __init__(self, source: str, errors: list[tuple[str, str]]) -> None:
        self.source = source
        self.errors = errors
        self.field = errors[0][0] if errors else ""
        lines = "; ".join(f"{loc}: {msg}" for loc, msg in errors)
        super().__init__(f"invalid fuzzy rule file {source}: {lines}")
