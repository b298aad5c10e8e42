"""The errors a user can cause, and the field checks that raise them with a message naming the fix."""

from __future__ import annotations


class ConfigError(ValueError):
    """A config value a user set is invalid; the message names the field and a valid value."""


class CheckpointError(RuntimeError):
    """A checkpoint path is missing, incomplete, corrupt or of another kind/version; the message says which."""


def check(ok: bool, field_name: str, message: str) -> None:
    """Raise ConfigError("field_name: message") unless `ok`."""
    if not ok:
        raise ConfigError(f"{field_name}: {message}")


def check_range(value: tuple[float, float], field_name: str) -> None:
    """A (lo, hi) pair with lo <= hi."""
    check(len(value) == 2 and value[0] <= value[1], field_name, f"expected (lo, hi) with lo <= hi, got {value}")
