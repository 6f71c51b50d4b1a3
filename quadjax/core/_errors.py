"""The one error type of user-facing input."""

from __future__ import annotations

from typing import Any

__all__ = ["ConfigError", "NO_VALUE"]


class _NoValue:
    """The value of a ``ConfigError`` about a key the user gave without a value (an
    unknown key, a missing bound): the message then names the key only."""

    def __repr__(self) -> str:
        return "NO_VALUE"

    def __reduce__(self):
        return "NO_VALUE"


NO_VALUE = _NoValue()


class ConfigError(ValueError):
    """A bad configuration value: ``key``, ``value`` and what is allowed (one line).

    ``value`` is what the user gave; ``NO_VALUE`` when they gave none (``KEY: allowed``)."""

    def __init__(self, key: str, value: Any, allowed: str):
        self.key, self.value, self.allowed = key, value, allowed
        super().__init__(f"{key}: {allowed}" if value is NO_VALUE else f"{key} = {value!r}: {allowed}")
