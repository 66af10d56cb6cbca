"""Command-line flags derived from settings (:func:`uamkit.typed_config.setting`): each flag
takes its type, its check, its words for what is valid and its help from the one definition
of the setting it sets."""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

from uamkit.errors import ParameterError
from uamkit.typed_config import (
    Setting,
    kind_words,
    list_items,
    read_setting,
    scalar_kind,
    setting_flag,
    settings_of,
)


def _metavar(s: Setting, kind: type) -> str:
    named = {"s": "SECONDS", "m": "METRES", "rad": "RAD", "Hz": "HZ", "N": "NEWTONS"}
    return named.get(s.unit, "N" if kind is int else "VALUE")


def add_setting_flags(
    parser: argparse.ArgumentParser | Any,
    cls: Any,
    names: tuple[str, ...],
    what: str,
    prefix: str = "",
) -> None:
    """A ``--key`` flag (dashes for underscores, or the setting's ``flag``) for each of
    ``cls``'s settings ``names``, into ``prefix + name``: its value checked as the setting
    defines (a list comma-separated; a boolean a switch, ``--no-...`` turning it off), its
    help the setting's doc, unit and bounds, default None (``what``'s own)."""
    table = settings_of(cls)
    for name in names:
        _f, s, tp = table[name]
        flag = setting_flag(cls, name)
        detail = ", ".join(t for t in (s.unit, s.bounds()) if t)
        default = f"{detail + '; ' if detail else ''}default: {what}"
        kind = scalar_kind(tp)
        dest = prefix + name
        if kind is bool:
            off = flag.startswith("--no-")
            doc = f"switch off: {s.doc}" if off else s.doc
            parser.add_argument(
                flag, dest=dest, action="store_const", const=not off, help=f"{doc} ({default})"
            )
            continue
        listed = list_items(kind) is not None
        parser.add_argument(
            flag,
            dest=dest,
            type=_flag_reader(cls, name, flag),
            default=None,
            choices=None if listed else (s.choices or None),
            metavar=s.metavar
            or ("A,B,..." if listed else None if s.choices else _metavar(s, kind)),
            help=f"{s.doc}{', comma-separated' if listed else ''} ({default})",
        )


def _flag_reader(cls: Any, name: str, flag: str) -> Any:
    """The command line's reader of ``cls``'s setting ``name`` (a list: comma-separated
    items): the text read as the setting's type, then checked by the files' own reader
    (:func:`~uamkit.typed_config.read_setting`)."""
    _f, s, tp = settings_of(cls)[name]
    items = list_items(scalar_kind(tp))
    kind = items[0] if items is not None else scalar_kind(tp)
    listed = ", comma-separated" if items is not None else ""

    def read(text: str) -> Any:
        try:
            value = tuple(kind(x) for x in text.split(",")) if items is not None else kind(text)
        except ValueError:
            expected = s.expected(kind_words(tp, s))
            raise argparse.ArgumentTypeError(f"got {text!r}, expected {expected}{listed}") from None
        try:
            return read_setting(cls, s.key or name, value, flag)
        except ParameterError as exc:
            item = exc.field[len(flag) :]  # a list's bad item, "[i]"
            where = f" (item {item[1:-1]}: {exc.value!r})" if item else ""
            raise argparse.ArgumentTypeError(
                f"got {text!r}{where}, expected {exc.expected}{listed if not item else ''}"
            ) from None

    return read


def add_record_flag(
    parser: argparse.ArgumentParser | Any, cls: Any, flag: str, dest: str, what: str
) -> None:
    """A repeatable ``flag`` whose value is one ``cls`` (a dataclass of settings): its
    settings' values comma-separated in their order, those with a default last and optional
    (``--rotor-fault GENERATOR,ROTOR,LOSS[,START_S]``); each checked as its setting defines.
    ``dest`` gets the list of them."""
    table = settings_of(cls)
    names = list(table)
    required = [n for n in names if table[n][0].default is dataclasses.MISSING]
    metavar = ",".join(n.upper() for n in required) + "".join(
        f"[,{n.upper()}]" for n in names[len(required) :]
    )

    def read(text: str) -> Any:
        parts = text.split(",")
        if not len(required) <= len(parts) <= len(names):
            raise argparse.ArgumentTypeError(f"got {text!r}, expected {metavar}")
        kw = {}
        for name, part in zip(names, parts, strict=False):
            try:
                kw[name] = _flag_reader(cls, name, name)(part)
            except argparse.ArgumentTypeError as exc:
                raise argparse.ArgumentTypeError(f"{text}: {name}: {exc}") from None
        return cls(**kw)

    docs = "; ".join(f"{n.upper()}: {table[n][1].doc}" for n in names)
    parser.add_argument(
        flag,
        dest=dest,
        action="append",
        default=[],
        type=read,
        metavar=metavar,
        help=f"{what} (repeatable; {docs})".replace("%", "%%"),
    )


__all__ = ["add_record_flag", "add_setting_flags"]
