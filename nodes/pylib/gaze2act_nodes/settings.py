"""Environment settings of a node, parsed with errors that name the variable and what it takes."""

from __future__ import annotations

import os


class SettingError(ValueError):
    pass


def text(name: str, default: str | None = None) -> str | None:
    value = os.environ.get(name, "").strip()
    return value if value else default


def number(name: str, default: float, minimum: float | None = None) -> float:
    raw = text(name)
    if raw is None:
        return default
    try:
        value = float(raw)
    except ValueError:
        raise SettingError(f"env {name}={raw!r} is not a number") from None
    if value != value or (minimum is not None and value < minimum):
        raise SettingError(f"env {name}={raw!r} must be a number ≥ {minimum}")
    return value


def integer(name: str, default: int, minimum: int | None = None) -> int:
    raw = text(name)
    if raw is None:
        return default
    try:
        value = int(raw)
    except ValueError:
        raise SettingError(f"env {name}={raw!r} is not an integer") from None
    if minimum is not None and value < minimum:
        raise SettingError(f"env {name}={raw!r} must be ≥ {minimum}")
    return value


def flag(name: str, default: bool) -> bool:
    raw = text(name)
    if raw is None:
        return default
    lowered = raw.lower()
    if lowered in ("1", "true", "yes", "on"):
        return True
    if lowered in ("0", "false", "no", "off"):
        return False
    raise SettingError(f"env {name}={raw!r} must be true or false")


def choice(name: str, default: str, allowed: tuple[str, ...]) -> str:
    value = (text(name) or default).lower()
    if value not in allowed:
        raise SettingError(f"env {name}={value!r} must be one of {', '.join(allowed)}")
    return value
