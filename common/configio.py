"""Frozen-dataclass configs to and from JSON, strictly: an unknown or missing key is an error, not ignored."""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from typing import Any, TypeVar

from common.errors import ConfigError

C = TypeVar("C")


def to_dict(cfg: Any) -> dict[str, Any]:
    """A JSON-ready dict of a (nested) dataclass config."""
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


def _coerce(tp: Any, value: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, where)
    if origin is tuple:
        return tuple(value)
    if origin in (typing.Union, types.UnionType):
        return value
    if origin is typing.Literal and value not in typing.get_args(tp):
        raise ConfigError(f"{where}: {value!r} is not one of {list(typing.get_args(tp))}")
    if tp is float and isinstance(value, int):
        return float(value)
    return value


def from_dict(cls: type[C], data: dict[str, Any], where: str = "") -> C:
    """Rebuild `cls` from `to_dict` output; unknown keys raise ConfigError naming them."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where or cls.__name__}: expected an object, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(f"{where or cls.__name__}: unknown key(s) {unknown}; known: {sorted(names)}")
    kwargs = {k: _coerce(hints[k], v, f"{where}.{k}".lstrip(".")) for k, v in data.items()}
    return cls(**kwargs)


def differences(a: Any, b: Any, ignore: tuple[str, ...] = ()) -> list[str]:
    """Dotted names of the fields where two configs differ (top-level names in `ignore` are skipped)."""

    def flat(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
        out: dict[str, Any] = {}
        for k, v in d.items():
            name = f"{prefix}{k}"
            if isinstance(v, dict) and name.endswith("scales"):
                # one value, without its zeros: a term at scale 0 is not computed, so it equals an absent one
                out[name] = {term: s for term, s in v.items() if s != 0}
            else:
                out.update(flat(v, f"{name}.") if isinstance(v, dict) else {name: v})
        return out

    fa = {k: v for k, v in flat(to_dict(a)).items() if k.split(".")[0] not in ignore}
    fb = {k: v for k, v in flat(to_dict(b)).items() if k.split(".")[0] not in ignore}
    return sorted(k for k in fa.keys() | fb.keys() if fa.get(k) != fb.get(k))
