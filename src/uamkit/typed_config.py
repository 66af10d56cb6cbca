"""Settings defined once, and frozen dataclasses built from TOML tables with errors that name
the field path.

A setting is a dataclass field made by :func:`setting`: its default, type (the annotation),
unit, bounds, what None means where it may be None, its group and a one-line doc. From that
one definition come its validation (:func:`check_settings`, in the dataclass's
``__post_init__``), the file parsers' key checks and messages (:func:`read_setting`), the
command line's flags (:func:`uamkit.cli.flags.add_setting_flags`) and the reference tables of the
documentation (:func:`settings_markdown`).

:func:`from_table` builds nested dataclasses (the platform parameters, the rig file, the
simulation's tables): unknown keys, missing keys and wrong types are refused with the dotted
path of the field and the accepted keys.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from typing import Any, TypeVar, get_args, get_origin, get_type_hints

from uamkit.errors import ParameterError

T = TypeVar("T")
METADATA_KEY = "uamkit.setting"


class _Required:
    """The default of a setting that has none: a file must give it."""

    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()


@dataclasses.dataclass(frozen=True)
class Setting:
    """What a setting is, besides its name, type and default (see :func:`setting`)."""

    doc: str
    unit: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False  # (low, ...: the bound itself is not valid
    high_open: bool = False
    none_means: str = ""  # the setting may be None, meaning this
    zero_is_none: bool = True  # with none_means: 0 stands for None in files (TOML has no null)
    group: str = ""
    key: str = ""  # its name in files and on the command line, where not the field's
    flag: str = ""  # its command-line flag, where not --KEY
    choices: tuple[Any, ...] = ()  # the valid values (of each item, for a list)
    prefixes: tuple[str, ...] = ()  # a string's valid beginnings (of each item, for a list)
    min_items: int = 0  # a list of any length has at least this many items
    metavar: str = ""  # its value's name on the command line, where not derived
    in_files: bool = True  # files may set it (else it is set from elsewhere, as it says)

    def bounds(self) -> str:
        """The valid range in words ("in (0, 1.571)", ">= 3"), or ''."""
        lo, hi = self.low, self.high
        if lo is not None and hi is not None:
            left, right = "(" if self.low_open else "[", ")" if self.high_open else "]"
            return f"in {left}{lo:.4g}, {hi:.4g}{right}"
        if lo is not None:
            return f"{'>' if self.low_open else '>='} {lo:.4g}"
        if hi is not None:
            return f"{'<' if self.high_open else '<='} {hi:.4g}"
        return ""

    def expected(self, kind: str) -> str:
        """What a valid value is, for messages ("a number in (0, 1.571) rad (0: no limit)";
        for a list, "a list of 3 numbers, each in [-30, 30] m/s")."""
        if kind.startswith("a list"):
            each = self.expected("")
            return f"{kind}, each {each}" if each else kind
        if self.choices:
            return f"one of {', '.join(str(c) for c in self.choices)}"
        if self.prefixes:
            return f"{kind + ' ' if kind else ''}beginning {', '.join(self.prefixes)}"
        text = " ".join(t for t in (kind, self.bounds(), self.unit if self.bounds() else "") if t)
        if not self.none_means:
            return text
        return text + (
            f" (0: {self.none_means})" if self.zero_is_none else f" (unset: {self.none_means})"
        )

    def holds(self, value: float) -> bool:
        """Whether ``value`` is within the bounds."""
        if math.isnan(value):
            return False
        lo, hi = self.low, self.high
        if lo is not None and (value < lo or (self.low_open and value == lo)):
            return False
        return hi is None or not (value > hi or (self.high_open and value == hi))


def setting(default: Any, doc: str, **kw: Any) -> Any:
    """A dataclass field that is a setting: ``default`` (:data:`REQUIRED`: none, a file must
    give it), a one-line ``doc`` and the rest of :class:`Setting` (``unit``, ``low`` /
    ``high`` and whether they are open, ``none_means``, ``choices``, ``prefixes``, ``group``,
    ``key``). A setting whose type is a tuple is a list in files; its bounds, choices and
    prefixes hold for each item."""
    meta = {METADATA_KEY: Setting(doc, **kw)}
    if default is REQUIRED:
        return dataclasses.field(metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def settings_of(cls: Any) -> dict[str, tuple[dataclasses.Field[Any], Setting, Any]]:
    """Field name -> (field, setting, type) of every setting of dataclass ``cls``."""
    hints = get_type_hints(cls)
    return {
        f.name: (f, f.metadata[METADATA_KEY], hints[f.name])
        for f in dataclasses.fields(cls)
        if METADATA_KEY in f.metadata
    }


def scalar_kind(tp: Any) -> type:
    """The scalar type of a setting (``float | None`` is float)."""
    if get_origin(tp) in (typing.Union, types.UnionType):
        return next(a for a in get_args(tp) if a is not type(None))
    return tp


_WORDS = {float: "a number", int: "an integer", bool: "true or false", str: "a string"}
_PLURAL = {float: "numbers", int: "integers", bool: "booleans", str: "strings"}


def list_items(tp: Any) -> tuple[type, int | None] | None:
    """For a list setting (a tuple type), its items' type and their number (None: any)."""
    if get_origin(tp) is not tuple:
        return None
    args = get_args(tp)
    if len(args) == 2 and args[1] is Ellipsis:
        return args[0], None
    return args[0], len(args)


def kind_words(tp: Any, s: Setting | None = None) -> str:
    items = list_items(scalar_kind(tp))
    if items is not None:
        item, n = items
        if n is not None:
            count = str(n)
        elif s is not None and s.min_items:
            count = f"{s.min_items} or more"
        else:
            count = "any number of"
        return f"a list of {count} {_PLURAL.get(item, _describe(item))}"
    return _WORDS.get(scalar_kind(tp), _describe(tp))


def _item_holds(s: Setting, kind: type, value: Any) -> bool:
    """Whether one value (a scalar, or one item of a list) is of ``kind`` and valid."""
    try:
        _scalar(kind, value, "", None)
    except ParameterError:
        return False
    if kind in (int, float) and not s.holds(float(value)):
        return False
    if s.choices and value not in s.choices:
        return False
    return not (s.prefixes and not str(value).startswith(s.prefixes))


def setting_problem(s: Setting, tp: Any, value: Any) -> str | None:
    """What is wrong with ``value`` for a setting ``s`` of type ``tp`` (None: nothing): what
    a valid value is, in words."""
    if value is None:
        return None if s.none_means else s.expected(kind_words(tp, s))
    items = list_items(scalar_kind(tp))
    if items is None:
        kind = scalar_kind(tp)
        if kind not in (float, int, bool, str):
            return None
        return None if _item_holds(s, kind, value) else s.expected(kind_words(tp, s))
    item, n = items
    ok = (
        isinstance(value, list | tuple)
        and (len(value) == n if n is not None else len(value) >= s.min_items)
        and all(_item_holds(s, item, v) for v in value)
    )
    return None if ok else s.expected(kind_words(tp, s))


def setting_error(name: str, s: Setting, tp: Any, value: Any) -> ParameterError | None:
    """The error for ``value`` of setting ``name`` (None: it is valid): for a list whose
    length is right, its first bad item (``name[i]``) and what an item may be."""
    problem = setting_problem(s, tp, value)
    if problem is None:
        return None
    items = list_items(scalar_kind(tp))
    if items is not None and isinstance(value, list | tuple):
        bad = [i for i, v in enumerate(value) if not _item_holds(s, items[0], v)]
        if bad:
            item = s.expected(_WORDS.get(items[0], ""))
            return ParameterError(f"{name}[{bad[0]}]", value[bad[0]], item)
    return ParameterError(name, list(value) if isinstance(value, tuple) else value, problem)


def check_settings(obj: Any) -> None:
    """Raise :class:`ParameterError` for the first setting of ``obj`` not of its type or
    outside its bounds (or None where it may not be)."""
    for name, (_f, s, tp) in settings_of(type(obj)).items():
        error = setting_error(name, s, tp, getattr(obj, name))
        if error is not None:
            raise error


def setting_keys(cls: Any) -> dict[str, str]:
    """The file keys of ``cls``'s settings -> their field names."""
    return {(s.key or name): name for name, (_f, s, _tp) in settings_of(cls).items() if s.in_files}


def read_setting(cls: Any, key: str, value: Any, where: str) -> Any:
    """The value of file key ``key`` of ``cls`` (at ``where``, for messages): type-checked,
    0 read as None where the setting may be None, within its bounds."""
    name = setting_keys(cls)[key]
    _f, s, tp = settings_of(cls)[name]
    kind = scalar_kind(tp)
    zero = value == 0 and not isinstance(value, bool)
    if s.none_means and s.zero_is_none and kind in (int, float) and zero:
        return None
    error = setting_error(where, s, tp, value)
    if error is not None:
        raise error
    if list_items(kind) is not None:
        return tuple(_scalar(list_items(kind)[0], v, where, None) for v in value)  # type: ignore[index]
    return _scalar(kind, value, where, None) if kind in (float, int, bool, str) else value


def setting_flag(cls: Any, name: str) -> str:
    """The command-line flag of ``cls``'s setting ``name``."""
    s = settings_of(cls)[name][1]
    return s.flag or "--" + (s.key or name).replace("_", "-")


def settings_markdown(cls: Any, heading: str = "") -> str:
    """The reference table of ``cls``'s settings, by group: key, default, unit, valid values
    and doc (what the documentation shows; a test keeps it current)."""
    out = [f"### {heading}", ""] if heading else []
    groups: dict[str, list[str]] = {}
    for name, (f, s, tp) in settings_of(cls).items():
        if not s.in_files:
            continue
        default = _default_words(f)
        valid = s.expected(kind_words(tp, s))
        doc = s.doc.replace("|", "\\|")
        row = f"| `{s.key or name}` | {default} | {s.unit} | {valid} | {doc} |"
        groups.setdefault(s.group, []).append(row)
    for group, rows in groups.items():
        if group:
            out += [f"**{group}**", ""]
        out += ["| key | default | unit | valid | what it is |", "|---|---|---|---|---|", *rows, ""]
    return "\n".join(out)


def _default_words(f: dataclasses.Field[Any]) -> str:
    """A setting's default as a file would write it ("required" where it has none)."""
    if f.default is dataclasses.MISSING:
        return "required"
    if f.default is None:
        return "none"
    if isinstance(f.default, tuple):
        return repr(list(f.default))
    return repr(f.default)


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
    settings = settings_of(cls)
    for name, f in fields.items():
        if name in table and name in settings:  # a setting says what is valid itself
            try:
                kwargs[name] = _convert(hints[name], table[name], prefix + name, source)
            except ParameterError:
                s = settings[name][1]
                error = setting_error(prefix + name, s, hints[name], table[name])
                if error is None:  # not of its type, though valid as its setting says
                    error = ParameterError(prefix + name, table[name], s.expected(""))
                raise ParameterError(error.field, error.value, error.expected, source) from None
        elif name in table:
            kwargs[name] = _convert(hints[name], table[name], prefix + name, source)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ParameterError(prefix + name, None, f"a value ({_describe(hints[name])})", source)
    try:
        return cls(**kwargs)
    except ParameterError as exc:  # raised by the dataclass's own __post_init__ checks
        raise ParameterError(prefix + exc.field, exc.value, exc.expected, source) from None


# --- the keys of a file's tables ----------------------------------------------------------

KEY_FILES = ("scenario", "campaign", "rig")  # the files whose tables are listed
KEY_TABLES: list[Keys] = []  # every table's keys, in the order the modules declare them


@dataclasses.dataclass(frozen=True)
class Key:
    """One key of a file's table, as its parser accepts it and the file reference lists it:
    its ``name``, what it ``takes`` (in words, with the unit), what it is (``doc``) and its
    ``default`` in words ("" where there is none or it is ``required``)."""

    name: str
    takes: str
    doc: str
    default: str = ""
    required: bool = False

    def __post_init__(self) -> None:
        if not self.doc.strip() or not self.takes.strip():
            raise ParameterError(f"key '{self.name}'", self.doc, "a doc line and what it takes")


@dataclasses.dataclass(frozen=True)
class Keys:
    """The keys one table of a file accepts (``file``, one of :data:`KEY_FILES`), each with its
    doc: the one definition of the table's parser check (:meth:`problem`) and of its section of
    the file reference (:meth:`markdown`). ``settings`` names a settings dataclass whose every
    setting (:func:`setting`) the table accepts too; ``listed`` false keeps it off the
    reference (a table made of others). Made tables are kept in :data:`KEY_TABLES`."""

    table: str
    doc: str
    keys: tuple[Key, ...]
    file: str = "scenario"
    settings: Any = None
    listed: bool = True

    def __post_init__(self) -> None:
        if self.file not in KEY_FILES:
            raise ParameterError("file", self.file, f"one of {', '.join(KEY_FILES)}")
        names = [k.name for k in self.keys]
        if len(set(names)) != len(names):
            raise ParameterError(self.table, names, "keys of distinct names")
        if self.listed:
            KEY_TABLES.append(self)

    @property
    def names(self) -> frozenset[str]:
        """Every key the table accepts."""
        extra = setting_keys(self.settings) if self.settings is not None else {}
        return frozenset(k.name for k in self.keys) | frozenset(extra)

    @property
    def required(self) -> frozenset[str]:
        """The keys the table must have (its own, and its settings without a default)."""
        own = frozenset(k.name for k in self.keys if k.required)
        if self.settings is None:
            return own
        table = settings_of(self.settings)
        needed = {
            key
            for key, name in setting_keys(self.settings).items()
            if table[name][0].default is dataclasses.MISSING
            and table[name][0].default_factory is dataclasses.MISSING
        }
        return own | needed

    def __add__(self, other: Keys) -> Keys:
        """The keys of both (a table made of two; not listed on its own)."""
        return Keys(self.table, self.doc, self.keys + other.keys, self.file, self.settings, False)

    def problem(self, table: dict[str, Any]) -> tuple[str, str] | None:
        """The first key ``table`` may not have or lacks, and what is wrong; None if none."""
        allowed = self.names
        unknown = sorted(set(table) - allowed)
        if unknown:
            return unknown[0], f"unknown key; valid keys are: {', '.join(sorted(allowed))}"
        missing = sorted(self.required - set(table))
        if missing:
            return "", f"missing '{missing[0]}'"
        return None

    def markdown(self, settings_link: str = "") -> str:
        """This table's section of the file reference."""
        out = [f"### `{self.table}`", "", self.doc, ""]
        out += ["| key | takes | default | what it is |", "|---|---|---|---|"]
        for k in self.keys:
            default = "required" if k.required else (k.default or "none")
            cells = (f"`{k.name}`", k.takes, default, k.doc)
            out.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
        if self.settings is not None:
            name = getattr(self.settings, "__name__", str(self.settings))
            where = f" ([settings]({settings_link}))" if settings_link else ""
            out.append(
                f"| every setting of `{name}` | | | as the settings page lists them{where} |"
            )
        return "\n".join([*out, ""])
