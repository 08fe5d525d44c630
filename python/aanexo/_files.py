"""The files users hand us: reading them, checking them against their schema, writing TOML.

Every file a user writes (scenario, rig, subject, study) is read the same way: its text
(:func:`read_toml`), its TOML (:func:`parse_toml`), then :func:`decode` into its schema, one
:class:`Table` (a msgspec Struct that refuses unknown keys) per table of the file. A file that
does not fit is one line naming the file, the field by its dotted path and what was expected::

    rig.toml: safety.watchdog_ms: expected a number, got str
    rig.toml: motors[2].can_id: expected 1..32, got 40
    S.toml: joints[0].max_speed_dps: must be > 0 deg/s, got 0
    s.toml: unknown table [robot] (expected: scenario, model, controller, ...)

What a schema cannot say (a bound that depends on another field or on another file) is checked
after the decode, in plain code, in one place per file type.

The words of a message come from the field's type: ``a number``, ``an integer``, ``one of a, b``,
a bound (:func:`number`, :func:`integer`), or the field's own (:func:`described`). A type error
inside an array of plain values names the array; a table that says what it holds (``expected``)
is described by that alone; a top-level table as a whole is named by its header (``[emg]``).
"""

from __future__ import annotations

import math
import os
import re
import sys
import tomllib
import types
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal, TypeVar, Union, get_args, get_origin

import msgspec
import tomli_w

T = TypeVar("T")

# --- reading ---------------------------------------------------------------------------------


def read_text(path: str | os.PathLike, error: type[Exception], what: str) -> str:
    """The file's text, or ``error("PATH: why")`` for a missing file, a folder, a binary file or
    an unreadable one; ``what`` names what was expected (``"a model file"``)."""
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{p}: no such file") from None
    except IsADirectoryError:
        raise error(f"{p}: is a directory, expected {what}") from None
    except UnicodeDecodeError:
        raise error(f"{p}: not a text file") from None
    except OSError as e:
        raise error(f"{p}: cannot read ({e.strerror})") from None


def read_toml(
    path: str | os.PathLike,
    bundled: tuple[str, ...],
    folder: str,
    error: type[Exception],
    what: str,
) -> tuple[str, str]:
    """``(text, source)`` of a ``.toml`` file, or of a file bundled in ``aanexo/data/FOLDER``
    by one of the ``bundled`` names; ``error`` in one line naming the file otherwise."""
    if str(path) in bundled:
        res = resources.files("aanexo.data").joinpath(folder, f"{path}.toml")
        return res.read_text("utf-8"), str(path)
    p = Path(path)
    if p.suffix.lower() != ".toml":
        raise error(f"{p}: expected a .toml {what}")
    return read_text(p, error, f"a {what}"), str(p)


def parse_toml(text: str, source: str, error: type[Exception]) -> dict:
    """The TOML document, or ``error("SOURCE: invalid TOML: why")``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise error(f"{source}: invalid TOML: {e}") from None


def finite(v, where: str, error: type[Exception]) -> float:
    """``v`` as a finite float (a TOML integer may be too large for one), or ``error``."""
    try:
        x = float(v)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        raise error(f"{where}: must be finite, got {v}")
    return x


# --- writing ---------------------------------------------------------------------------------


def dump_toml(data: dict[str, Any]) -> str:
    """``data`` as TOML text (tomli-w) that loads back to the same; a None is left out (a
    default of "not given")."""

    def given(v):
        if isinstance(v, dict):
            return {k: given(x) for k, x in v.items() if x is not None}
        if isinstance(v, list | tuple):
            return [given(x) for x in v]
        return v

    return tomli_w.dumps(given(data))


def write_csv(path: str | os.PathLike, cols: dict[str, Any]) -> None:
    """Columns of numbers as CSV under a plain header, each value the shortest text that reads
    back to it exactly (Arrow's writer: five times numpy's ``savetxt``)."""
    import numpy as np
    import pyarrow as pa
    from pyarrow import csv

    table = pa.table({k: np.asarray(v, dtype=float) for k, v in cols.items()})
    with open(path, "wb") as f:
        f.write((",".join(cols) + "\n").encode())
        csv.write_csv(table, f, write_options=csv.WriteOptions(include_header=False))


# --- schemas ---------------------------------------------------------------------------------


class Table(msgspec.Struct, forbid_unknown_fields=True):
    """One table of a user's file: a key it does not know is an error."""


_MAX = sys.float_info.max


def _words(**say) -> dict[str, Any] | None:
    return {k: v for k, v in say.items() if v} or None


def number(*, gt=None, ge=None, lt=None, le=None, unit: str = "", expected: str = ""):
    """The type of a finite number (a TOML integer is taken as one) within the bounds given.
    ``unit`` follows a bound in a message; ``expected`` replaces the words for the field."""
    low = {"gt": gt} if gt is not None else {"ge": -_MAX if ge is None else ge}
    high = {"lt": lt} if lt is not None else {"le": _MAX if le is None else le}
    return Annotated[float, msgspec.Meta(**low, **high, extra=_words(unit=unit, expected=expected))]


def integer(*, gt=None, ge=None, lt=None, le=None, expected: str = ""):
    """The type of an integer within the bounds given (``expected``: as :func:`number`)."""
    return Annotated[int, msgspec.Meta(gt=gt, ge=ge, lt=lt, le=le, extra=_words(expected=expected))]


def described(
    t,
    *,
    expected: str = "",
    missing: str = "",
    min_length: int | None = None,
    max_length: int | None = None,
    pattern: str | None = None,
):
    """``t`` with its own words: ``expected`` for what it must be (in place of the words its type
    gives), ``missing`` for a hint when it is left out; and its lengths or pattern."""
    return Annotated[
        t,
        msgspec.Meta(
            min_length=min_length,
            max_length=max_length,
            pattern=pattern,
            extra=_words(expected=expected, missing=missing),
        ),
    ]


#: A finite number, without bounds.
FINITE = number()

Label = Callable[[str, int, Any], "str | None"]


def decode(
    data: dict, schema: type[T], source: str, error: type[Exception], label: Label | None = None
) -> T:
    """``data`` (a TOML document) as ``schema``, or ``error`` in one line naming ``source``, the
    field and what was expected. ``label(table, index, entry)`` may name an entry of an array of
    tables its own way (a study's ``[[grid]] 1 (controller.theta)``)."""
    try:
        return msgspec.convert(data, schema)
    except msgspec.ValidationError as e:
        raise error(f"{source}: {explain(str(e), data, schema, label)}") from None


def as_dict(table: msgspec.Struct) -> dict[str, Any]:
    """A decoded table as plain data (what was left out has its default; UNSET is left out)."""
    return msgspec.to_builtins(table)


# --- the one-line message --------------------------------------------------------------------

_AT = re.compile(r"^(?P<what>.*?)(?: - at `\$(?P<path>[^`]*)`)?$")
_STEP = re.compile(r"\.([^.\[]+)|\[(\d+)\]")
_TYPE = re.compile(r"^Expected `[^`]*`, got `[^`]*`$")
_LENGTH = re.compile(r"^Expected `array` of length")
_BOUND = re.compile(r"^Expected `(int|float)` [<>]=?")
_NAME = re.compile(r"`([^`]*)`")


def explain(message: str, data: Any, schema: Any, label: Label | None = None) -> str:
    """msgspec's ValidationError (``Expected `int`, got `str` - at `$.motors[2].kt```) in the
    project's words (``motors[2].kt: expected an integer, got str``), without the file name."""
    m = _AT.match(message)
    what = m["what"]
    steps: list[str | int] = [int(i) if i else name for name, i in _STEP.findall(m["path"] or "")]
    types_, values = _walk(schema, data, steps)
    t, v = types_[-1], values[-1]

    def where(at: list, table: bool = False) -> str:
        return _where(at, data, label, table)

    if what.startswith("Object contains unknown field"):
        key = _NAME.search(what)[1]
        cls, say = _struct(t, v)
        if not steps:
            return f"unknown table [{key}] (expected: {', '.join(_keys(cls))})"
        if "expected" in say:
            return f"{where(steps, True)}: expected {say['expected']}"
        return f"{where(steps)}: unknown key '{key}' (expected: {', '.join(_keys(cls))})"
    if what.startswith("Object missing required field"):
        key = _NAME.search(what)[1]
        cls, say = _struct(t, v)
        if "expected" in say:
            return f"{where(steps, True)}: expected {say['expected']}"
        field = _field(cls, key) if cls is not None else Any
        base, fsay = _info(field)
        hint = f" ({fsay['missing']})" if "missing" in fsay else ""
        if cls is not None and key == cls.__struct_config__.tag_field:
            return f"{where([*steps, key])}: missing (expected {_tags(t)})"
        if not steps and _is_struct(base):
            return f"missing [{key}]{hint}"
        if not steps and get_origin(base) is list:
            return f"missing [[{key}]]{hint}"
        return f"{where([*steps, key])}: missing{hint}"
    if what.startswith("Invalid value"):  # a tag: the kind of table
        return f"{where(steps[:-1])}: expected {_tags(types_[-2])}, got {_shown(v)}"
    base, say = _info(_member(t, v))
    if _TYPE.match(what):
        if steps and isinstance(steps[-1], int) and _plain(base):
            # Inside an array of plain values: the array is not what it should be.
            return f"{where(steps[:-1])}: expected {_expected(t, steps)}, got {type(v).__name__}"
        table = _is_struct(base) or get_origin(base) is dict
        return f"{where(steps, table)}: expected {_expected(t, steps)}, got {type(v).__name__}"
    if what == "Number out of range" or (_BOUND.match(what) and base is float):
        if not _finite(v):
            return f"{where(steps)}: must be finite, got {v}"
    if _BOUND.match(what):
        if "expected" in say:
            return f"{where(steps)}: expected {say['expected']}, got {_shown(v)}"
        return f"{where(steps)}: {_range(say)}, got {_shown(v)}"
    if _LENGTH.match(what) or what.startswith(("Expected `str` matching", "Invalid enum value")):
        return f"{where(steps)}: expected {_expected(t, steps)}, got {_shown(v)}"
    return f"{where(steps)}: {what.replace('`', '')}"  # none of the above: msgspec's words


def _walk(schema, data, steps) -> tuple[list, list]:
    """The declared type and the given value at the root and after each step of a path."""
    t, v = schema, data
    ts, vs = [t], [v]
    for s in steps:
        base, _ = _info(_member(t, v))
        if isinstance(s, str):
            if _is_struct(base):
                t = _field(base, s)
            elif get_origin(base) is dict:
                t = get_args(base)[1]
            else:
                t = Any
            v = v.get(s) if isinstance(v, dict) else None
        else:
            args = get_args(base)
            if get_origin(base) is list and args:
                t = args[0]
            elif get_origin(base) is tuple and args:
                t = args[0] if args[-1] is Ellipsis else args[min(s, len(args) - 1)]
            else:
                t = Any
            v = v[s] if isinstance(v, list) and s < len(v) else None
        ts.append(t)
        vs.append(v)
    return ts, vs


def _info(t) -> tuple[Any, dict[str, Any]]:
    """A type without its annotations, and what they say (bounds, lengths, words)."""
    say: dict[str, Any] = {}
    while get_origin(t) is Annotated:
        t, *metas = get_args(t)
        for meta in metas:
            if not isinstance(meta, msgspec.Meta):
                continue
            for k in ("gt", "ge", "lt", "le", "min_length", "max_length", "pattern"):
                if getattr(meta, k) is not None:
                    say.setdefault(k, getattr(meta, k))
            for k, x in (meta.extra or {}).items():
                say.setdefault(k, x)
    return t, say


def _is_struct(t) -> bool:
    return isinstance(t, type) and issubclass(t, msgspec.Struct)


def _is_union(t) -> bool:
    return get_origin(t) in (Union, types.UnionType)


def _members(t) -> list:
    """A union's members, without None and UNSET (the "not given" of a field)."""
    return [m for m in get_args(t) if m not in (type(None), msgspec.UnsetType)]


def _plain(t) -> bool:
    """A value that is not a table or an array."""
    if _is_union(t):
        return all(_plain(_info(m)[0]) for m in _members(t))
    return not (_is_struct(t) or get_origin(t) in (list, tuple, dict) or t in (list, dict))


def _member(t, v):
    """The member of a union type that the value ``v`` is meant as (a table, by its tag)."""
    base, _ = _info(t)
    if not _is_union(base):
        return t
    members = _members(base)
    for m in members:
        b, _ = _info(m)
        if isinstance(v, dict) and _is_struct(b):
            tag = b.__struct_config__.tag_field
            if tag is None or v.get(tag) == b.__struct_config__.tag:
                return m
        if isinstance(v, list) and get_origin(b) in (list, tuple):
            return m
    return members[0] if len(members) == 1 else t


def _struct(t, v) -> tuple[type | None, dict]:
    """The table type at a place (its union member for ``v``) and its words."""
    _, outer = _info(t)
    base, say = _info(_member(t, v))
    if _is_union(base):  # a tagged table of an unknown kind: its first
        base = next((b for b, _ in map(_info, _members(base)) if _is_struct(b)), None)
    return (base if _is_struct(base) else None), {**outer, **say}


def _field(cls, name: str):
    for f in msgspec.structs.fields(cls):
        if f.encode_name == name:
            return f.type
    return str if name == cls.__struct_config__.tag_field else Any


def _keys(cls) -> list[str]:
    if cls is None:
        return []
    tag = cls.__struct_config__.tag_field
    return ([tag] if tag else []) + [f.encode_name for f in msgspec.structs.fields(cls)]


def _tags(t) -> str:
    """``dist = uniform | normal``: the kinds of a tagged table."""
    kinds = [_info(m)[0].__struct_config__ for m in _members(_info(t)[0])]
    return f"{kinds[0].tag_field} = " + " | ".join(str(k.tag) for k in kinds)


_SINGULAR = {float: "a number", int: "an integer", str: "a string", bool: "true or false"}
_PLURAL = {float: "numbers", int: "integers", str: "strings", bool: "true or false values"}


def _expected(t, steps: list) -> str:
    """What a value of type ``t`` is, in words (``steps``: where it is, to name a table)."""
    base, say = _info(t)
    if "expected" in say:
        return say["expected"]
    if _is_union(base):
        members = _members(base)
        if all(_is_struct(_info(m)[0]) and _info(m)[0].__struct_config__.tag for m in members):
            return f"a table with {_tags(base)}"
        return " or ".join(dict.fromkeys(_expected(m, steps) for m in members))
    if "pattern" in say:
        return f"a string matching {say['pattern']}"
    if base in _SINGULAR:
        return _SINGULAR[base]
    if get_origin(base) is Literal:
        return "one of " + ", ".join(map(str, get_args(base)))
    if _is_struct(base) or base is dict or get_origin(base) is dict:
        return "a table"
    args = get_args(base)
    if get_origin(base) is list or base is list:
        item = _info(args[0])[0] if args else Any
        if _is_struct(item):
            name = steps[-1] if len(steps) == 1 and isinstance(steps[-1], str) else None
            words = f"[[{name}]] tables" if name else "an array of tables"
        else:
            words = f"an array of {_PLURAL[item]}" if item in _PLURAL else "an array"
        return words + (f" (at least {say['min_length']})" if "min_length" in say else "")
    if get_origin(base) is tuple:
        item = _info(args[0])[0]
        return f"{len(args)} {_PLURAL.get(item, 'values')}"
    return "a value"


def _range(say: dict) -> str:
    """The bounds of a number, in words: ``must be above 0 s to 5 s``."""

    def n(x) -> str:
        return str(x) if isinstance(x, int) else f"{x:g}"

    unit = f" {say['unit']}" if say.get("unit") else ""
    lo = next(((k, say[k]) for k in ("gt", "ge") if k in say and say[k] != -_MAX), None)
    hi = next(((k, say[k]) for k in ("lt", "le") if k in say and say[k] != _MAX), None)
    if lo and hi:
        start = "from" if lo[0] == "ge" else "above"
        end = "to" if hi[0] == "le" else "to below"
        return f"must be {start} {n(lo[1])}{unit} {end} {n(hi[1])}{unit}"
    if lo:
        return f"must be {'>' if lo[0] == 'gt' else 'at least'} {n(lo[1])}{unit}"
    if hi:
        return f"must be {'below' if hi[0] == 'lt' else 'at most'} {n(hi[1])}{unit}"
    return "out of range"


def _finite(v) -> bool:
    try:
        return math.isfinite(float(v))
    except (TypeError, ValueError, OverflowError):
        return False


def _shown(v) -> str:
    return repr(v) if isinstance(v, str) else str(v)


def _where(steps: list, data: Any, label: Label | None, table: bool = False) -> str:
    """A place in the file: ``motors[2].kt``; ``[emg]`` for a top-level table as a whole;
    ``label``'s name for an entry of an array of tables, then ``: rest``."""
    if label and len(steps) >= 2 and isinstance(steps[1], int):
        entries = data.get(steps[0]) if isinstance(data, dict) else None
        entry = entries[steps[1]] if isinstance(entries, list) else None
        head = label(steps[0], steps[1], entry)
        if head:
            rest = _dotted(steps[2:])
            return f"{head}: {rest}" if rest else head
    if table and len(steps) == 1:
        return f"[{steps[0]}]"
    return _dotted(steps)


def _dotted(steps: list) -> str:
    out = ""
    for s in steps:
        out += f"[{s}]" if isinstance(s, int) else (f".{s}" if out else s)
    return out
