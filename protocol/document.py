"""Reading a parsed YAML/JSON document field by field: every check raises the format's
own error naming the key and the problem (shared by the scene, plan and model parsers)."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable

from .errors import MulticoverError

LARGEST = 1e7      # no coordinate, length or time in a document is beyond this


class Reader:
    """Checks of one format; ``error`` is the exception it raises (SceneError, PlanError, ...)."""

    def __init__(self, error: type[MulticoverError]) -> None:
        self.error = error

    def fail(self, key: str, problem: str):
        raise self.error(f"{key}: {problem}")

    def read_text(self, path: str | Path) -> str:
        """A document file's text; the error names the file and why it cannot be read."""
        try:
            return Path(path).read_text()
        except OSError as exc:
            raise self.error(f"{path}: {exc.strerror}") from None
        except UnicodeDecodeError as exc:
            raise self.error(f"{path}: not UTF-8 text (byte {exc.start})") from None

    def within(self, where: str, parse: Callable, *args: Any):
        """``parse(*args)``, its error prefixed with ``where`` (the file or the message)."""
        try:
            return parse(*args)
        except self.error as exc:
            raise self.error(f"{where}: {exc}") from None

    def mapping(self, value: Any, key: str, allowed: set[str], required: set[str] = frozenset()) -> dict:
        if not isinstance(value, dict):
            self.fail(key, f"expected a mapping, got {type(value).__name__}")
        prefix = "" if key in ("scene", "plan", "model") else f"{key}."
        for k in value:
            if k not in allowed:
                self.fail(f"{prefix}{k}", f"unknown key (allowed: {', '.join(sorted(allowed))})")
        for k in sorted(required - value.keys()):
            self.fail(f"{prefix}{k}", "missing key")
        return value

    def obj(self, value: Any, key: str) -> dict:
        """A mapping whose keys are not checked (documents that may carry more keys)."""
        if not isinstance(value, dict):
            self.fail(key, "expected an object")
        return value

    def list(self, value: Any, key: str, min_len: int = 0) -> list:
        if not isinstance(value, list):
            self.fail(key, f"expected a list, got {type(value).__name__}")
        if len(value) < min_len:
            self.fail(key, f"needs at least {min_len} entries, got {len(value)}")
        return value

    def string(self, value: Any, key: str) -> str:
        if not isinstance(value, str) or not value.strip():
            self.fail(key, "expected a non-empty string")
        return value

    def boolean(self, value: Any, key: str) -> bool:
        if not isinstance(value, bool):
            self.fail(key, f"expected true or false, got {value!r}")
        return value

    def number(self, value: Any, key: str, lo: float | None = None, hi: float | None = None,
               positive: bool = False, integer: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(key, f"expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value) or abs(value) > LARGEST:
            self.fail(key, f"{value} is not a usable number")
        if positive and value <= 0:
            self.fail(key, f"must be positive, got {value:g}")
        if lo is not None and value < lo:
            self.fail(key, f"{value:g} is below {lo:g}")
        if hi is not None and value > hi:
            self.fail(key, f"{value:g} is above {hi:g}")
        if integer and value != int(value):
            self.fail(key, f"must be a whole number, got {value:g}")
        return value

    def integer(self, value: Any, key: str, lo: int | None = None, hi: int | None = None) -> int:
        return int(self.number(value, key, lo, hi, integer=True))

    def pair(self, value: Any, key: str, positive: bool = False) -> tuple[float, float]:
        if not isinstance(value, list) or len(value) != 2:
            self.fail(key, f"expected [north, east], got {value!r}")
        return (self.number(value[0], f"{key}[0]", positive=positive),
                self.number(value[1], f"{key}[1]", positive=positive))

    def choice(self, value: Any, key: str, choices: tuple[str, ...]) -> str:
        if value not in choices:
            self.fail(key, f"{value!r} is not one of {', '.join(choices)}")
        return str(value)
