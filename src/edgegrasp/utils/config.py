"""Typed configs: frozen dataclasses ⇄ plain dicts / YAML, with ``a.b=value`` overrides.

Layering (code anchors, rule 9): code defaults ⊕ YAML preset ⊕ command-line ``a.b=value`` overrides.
Every value is checked against the declared field type (``int``, ``float``, ``bool``, ``str``,
``Literal[...]``, ``tuple[T, ...]``, ``X | None`` and nested dataclasses); nothing goes through ``eval``.
Unknown keys are errors, so a typo fails at load time and names the full dotted path.

A dataclass whose fields changed may define ``migrate_config_dict(data, path) -> dict``, a classmethod
that :func:`config_from_dict` calls before checking the keys: it rewrites the keys of an older version
(a checkpoint's stored config, a run's ``config.yaml``, a dotted override written for the old fields)
into today's fields, and raises :class:`ConfigError` for what has no meaning any more.
"""

from __future__ import annotations

import dataclasses
import numbers
import types
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal, TypeVar, Union, get_args, get_origin, get_type_hints

import yaml

from edgegrasp.errors import ConfigError, InputError

T = TypeVar("T")


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _check_value(tp: Any, value: Any, path: str) -> Any:
    """Coerce ``value`` to the annotation ``tp`` or raise ``InputError`` naming ``path``."""
    if tp is Any:
        return value
    if dataclasses.is_dataclass(tp):
        return _check_dataclass(tp, value, path)
    origin = get_origin(tp)
    if origin in (Union, types.UnionType):
        return _check_union(tp, value, path)
    if origin is Literal:
        return _check_literal(tp, value, path)
    if origin is tuple:
        return _check_tuple(tp, value, path)
    scalar = _SCALAR_CHECKS.get(tp)
    if scalar is None:
        raise InputError(f"config {path}: unsupported field type {_type_name(tp)}")
    return scalar(value, path)


def _check_dataclass(tp: Any, value: Any, path: str) -> Any:
    if isinstance(value, tp):
        return value
    if not isinstance(value, Mapping):
        raise InputError(f"config {path}: expected a mapping for {tp.__name__}, got {value!r}")
    return config_from_dict(tp, value, path)


def _check_union(tp: Any, value: Any, path: str) -> Any:
    options = get_args(tp)
    if value is None:
        if type(None) in options:
            return None
        raise InputError(f"config {path}: may not be null")
    errors = []
    for option in options:
        if option is type(None):
            continue
        try:
            return _check_value(option, value, path)
        except InputError as exc:
            errors.append(str(exc))
    raise InputError(f"config {path}: {value!r} matches none of {_type_name(tp)} ({'; '.join(errors)})")


def _check_literal(tp: Any, value: Any, path: str) -> Any:
    allowed = get_args(tp)
    if value not in allowed:
        raise InputError(f"config {path}: {value!r} is not one of {list(allowed)}")
    return value


def _check_tuple(tp: Any, value: Any, path: str) -> tuple:
    args = get_args(tp)
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise InputError(f"config {path}: expected a list, got {value!r}")
    if len(args) == 2 and args[1] is Ellipsis:
        return tuple(_check_value(args[0], v, f"{path}[{i}]") for i, v in enumerate(value))
    if len(value) != len(args):
        raise InputError(f"config {path}: expected {len(args)} values, got {len(value)} ({value!r})")
    return tuple(_check_value(a, v, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, value)))


def _check_bool(value: Any, path: str) -> bool:
    if isinstance(value, bool):
        return value
    raise InputError(f"config {path}: expected true/false, got {value!r}")


def _check_int(value: Any, path: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise InputError(f"config {path}: expected an integer, got {value!r}")
    return value


def _check_float(value: Any, path: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"config {path}: expected a number, got {value!r}")
    return float(value)


def _check_str(value: Any, path: str) -> str:
    if not isinstance(value, str):
        raise InputError(f"config {path}: expected a string, got {value!r}")
    return value


_SCALAR_CHECKS = {bool: _check_bool, int: _check_int, float: _check_float, str: _check_str}
"""Checkers of the scalar field types, by type."""


def config_from_dict(cls: type[T], data: Mapping[str, Any], path: str = "") -> T:
    """Build the dataclass ``cls`` from a (nested) mapping; missing fields keep their defaults.

    Raises:
        InputError: unknown key, wrong type, or a value the dataclass' own validation rejects.
    """
    if not isinstance(data, Mapping):
        raise InputError(f"config {path or cls.__name__}: expected a mapping, got {type(data).__name__}")
    migrate = getattr(cls, "migrate_config_dict", None)
    if migrate is not None:
        data = migrate(data, path or cls.__name__)
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        where = path or cls.__name__
        raise InputError(f"config {where}: unknown key(s) {unknown}; known: {sorted(fields)}")
    kwargs = {}
    for name, value in data.items():
        kwargs[name] = _check_value(hints[name], value, f"{path}.{name}" if path else name)
    try:
        return cls(**kwargs)
    except ConfigError as exc:  # keep the named error: only say where in the config it stands
        raise ConfigError(f"config {path or cls.__name__}: {exc}") from exc
    except (TypeError, ValueError) as exc:
        raise InputError(f"config {path or cls.__name__}: {exc}") from exc


def _bound_text(gt: float | None, ge: float | None, lt: float | None, le: float | None) -> str:
    """``> 0``, ``≥ 1``, ``in (0, 1]``: the bounds of :func:`check_bounds` as its messages print them."""
    low = (f"({gt:g}", gt) if gt is not None else (f"[{ge:g}", ge) if ge is not None else None
    high = (f"{lt:g})", lt) if lt is not None else (f"{le:g}]", le) if le is not None else None
    if low and high:
        return f"in {low[0]}, {high[0]}"
    parts = [f"> {gt:g}" if gt is not None else None, f"≥ {ge:g}" if ge is not None else None,
             f"< {lt:g}" if lt is not None else None, f"≤ {le:g}" if le is not None else None]
    return " and ".join(p for p in parts if p)


def is_number(value: Any) -> bool:
    """Whether a config value is a real number (``int``, ``float``, numpy scalars); ``True`` / ``False``
    are not numbers here."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def check_bounds(
    name: str,
    value: float | Sequence[float],
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
) -> None:
    """The check of a number field in a config's ``__post_init__``: ``value`` (or every item of a tuple
    ``value``) must be > ``gt``, ≥ ``ge``, < ``lt`` and ≤ ``le``, for each bound given. NaN meets no
    bound; ``True`` / ``False`` are not numbers here.

    Args:
        name: the field as a user writes it (``optim.lr``), named in the message.
        value: the number, or a tuple of numbers that must each meet the bounds.
        gt, ge, lt, le: the bounds (at least one).
    Raises:
        ConfigError: ``"optim.lr must be > 0, got -1.0"``, ``"optim.lr_decay must be in (0, 1], got 2"``,
            ``"input.image_std must be > 0 (each value), got (0.2, 0.0, 0.2)"``; a value that is no number
            says so.
    """
    if gt is None and ge is None and lt is None and le is None:
        raise TypeError("check_bounds: give at least one of gt, ge, lt, le")
    is_seq = isinstance(value, Sequence) and not isinstance(value, str)
    items = tuple(value) if is_seq else (value,)
    bounds = _bound_text(gt, ge, lt, le)
    for item in items:
        if not is_number(item):
            raise ConfigError(f"{name} must be a number {bounds}, got {value!r}")
        ok = ((gt is None or item > gt) and (ge is None or item >= ge)
              and (lt is None or item < lt) and (le is None or item <= le))
        if not ok:
            each = " (each value)" if is_seq else ""
            raise ConfigError(f"{name} must be {bounds}{each}, got {value}")


def check_fields(
    config: Any,
    where: str,
    *names: str,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
) -> None:
    """:func:`check_bounds` on each of the fields ``names`` of ``config`` (in that order), each named
    ``where.name`` in the message: ``check_fields(self, "optim", "lr", "weight_decay", ge=0)``.

    Raises:
        ConfigError: the first field out of bounds, as :func:`check_bounds` says it.
    """
    for name in names:
        check_bounds(f"{where}.{name}", getattr(config, name), gt=gt, ge=ge, lt=lt, le=le)


def config_to_dict(obj: Any) -> Any:
    """Dataclass → nested plain dict (tuples become lists), ready for YAML or ``torch.save``."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: config_to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (tuple, list)):
        return [config_to_dict(v) for v in obj]
    return obj


def merge_dicts(base: Mapping[str, Any], update: Mapping[str, Any]) -> dict[str, Any]:
    """Recursive merge: mappings merge key by key, anything else in ``update`` replaces ``base``."""
    out = dict(base)
    for key, value in update.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge_dicts(out[key], value)
        else:
            out[key] = value
    return out


def _parse_value(raw: str, item: str) -> Any:
    """A YAML value; numbers YAML 1.1 leaves as strings (``1e9``, ``1.0e9``) become floats."""
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError as exc:
        raise InputError(f"override {item!r}: value is not valid YAML ({exc})") from exc
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``["a.b=3", "c=[1, 2]"]`` → ``{"a": {"b": 3}, "c": [1, 2]}``; values are parsed as YAML scalars.

    Raises:
        InputError: an item without ``=`` or with an empty key.
    """
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip() or any(not k for k in key.strip().split(".")):
            raise InputError(f"override {item!r}: expected KEY.PATH=VALUE")
        value = _parse_value(raw, item)
        node = out
        parts = key.strip().split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise InputError(f"override {item!r}: {part!r} was already given a scalar value")
        node[parts[-1]] = value
    return out


def apply_overrides(obj: T, overrides: Mapping[str, Any] | Sequence[str]) -> T:
    """A copy of the dataclass ``obj`` with nested overrides (a mapping or ``a.b=value`` strings)."""
    if not isinstance(overrides, Mapping):
        overrides = parse_overrides(list(overrides))
    if not overrides:
        return obj
    return config_from_dict(type(obj), merge_dicts(config_to_dict(obj), overrides))


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping (an empty file is ``{}``).

    Raises:
        FileNotFoundError: no such file.  InputError: not YAML, or not a mapping at the top.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"config file not found: {path}")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise InputError(f"{path}: not valid YAML ({exc})") from exc
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a mapping at the top level, got {type(data).__name__}")
    return data


def dump_yaml(obj: Any) -> str:
    """A dataclass (or dict) as YAML text, keys in declaration order."""
    return yaml.safe_dump(config_to_dict(obj), sort_keys=False)


__all__ = [
    "apply_overrides",
    "check_bounds",
    "check_fields",
    "config_from_dict",
    "config_to_dict",
    "dump_yaml",
    "is_number",
    "load_yaml",
    "merge_dicts",
    "parse_overrides",
]
