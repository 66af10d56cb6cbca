"""Build frozen dataclasses from TOML tables, with errors that name the field path.

Used for the platform parameter file and, later, scenario files: unknown keys, missing keys
and wrong types are refused with the dotted path of the field and the accepted keys.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any, TypeVar, get_args, get_origin, get_type_hints

from uamkit.errors import ParameterError

T = TypeVar("T")


def _describe(tp: Any) -> str:
    origin = get_origin(tp)
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_describe(args[0])}"
        return f"a list of {len(args)} {_describe(args[0])}s"
    if dataclasses.is_dataclass(tp):
        return f"a table ({getattr(tp, '__name__', tp)})"
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_describe(a) for a in get_args(tp))
    return {float: "number", int: "integer", str: "string", bool: "boolean"}.get(
        tp, getattr(tp, "__name__", str(tp))
    )


def _union(tp: Any, value: Any, path: str, source: str | None) -> Any:
    args = get_args(tp)
    if value is None and type(None) in args:
        return None
    for arg in args:
        if arg is type(None):
            continue
        try:
            return _convert(arg, value, path, source)
        except ParameterError:
            pass
    raise ParameterError(path, value, _describe(tp), source)


def _tuple(tp: Any, value: Any, path: str, source: str | None) -> tuple[Any, ...]:
    args = get_args(tp)
    if not isinstance(value, list | tuple):
        raise ParameterError(path, value, _describe(tp), source)
    if len(args) == 2 and args[1] is Ellipsis:
        return tuple(_convert(args[0], v, f"{path}[{i}]", source) for i, v in enumerate(value))
    if len(value) != len(args):
        raise ParameterError(path, value, _describe(tp), source)
    return tuple(
        _convert(a, v, f"{path}[{i}]", source)
        for i, (a, v) in enumerate(zip(args, value, strict=True))
    )


def _scalar(tp: Any, value: Any, path: str, source: str | None) -> Any:
    """A number, integer, boolean or string, type-checked (a boolean is not a number)."""
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ParameterError(path, value, "a number", source)
        return float(value)
    ok, expected = {
        int: (isinstance(value, int) and not isinstance(value, bool), "an integer"),
        bool: (isinstance(value, bool), "true or false"),
        str: (isinstance(value, str), "a string"),
    }[tp]
    if not ok:
        raise ParameterError(path, value, expected, source)
    return value


def _convert(tp: Any, value: Any, path: str, source: str | None) -> Any:
    origin = get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return _union(tp, value, path, source)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ParameterError(path, value, _describe(tp), source)
        return from_table(tp, value, path=path, source=source)  # type: ignore[arg-type]
    if origin is tuple:
        return _tuple(tp, value, path, source)
    if tp in (float, int, bool, str):
        return _scalar(tp, value, path, source)
    if origin is dict:
        if not isinstance(value, dict):
            raise ParameterError(path, value, "a table", source)
        _, vt = get_args(tp)
        return {str(k): _convert(vt, v, f"{path}.{k}", source) for k, v in value.items()}
    return value


def from_table(cls: type[T], table: dict[str, Any], path: str = "", source: str | None = None) -> T:
    """Instantiate dataclass ``cls`` from a TOML table; errors name ``path.field`` and ``source``."""
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(table) - set(fields))
    prefix = f"{path}." if path else ""
    if unknown:
        raise ParameterError(
            f"{prefix}{unknown[0]}", table[unknown[0]], f"one of the keys {sorted(fields)}", source
        )
    kwargs = {}
    for name, f in fields.items():
        if name in table:
            kwargs[name] = _convert(hints[name], table[name], prefix + name, source)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ParameterError(prefix + name, None, f"a value ({_describe(hints[name])})", source)
    try:
        return cls(**kwargs)
    except ParameterError as exc:  # raised by the dataclass's own __post_init__ checks
        raise ParameterError(prefix + exc.field, exc.value, exc.expected, source) from None
