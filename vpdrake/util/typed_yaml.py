"""YAML files read into dataclass schemas: every key checked against its field's type, one line per refusal.

A schema is a dataclass whose annotations say what each key holds: bool, int, float, str, Literal[...]
(choices), tuple[X, ...] or tuple[X, Y] (a YAML list; a fixed length where the tuple names one), list[X],
dict[str, X], X | None, a nested dataclass (a YAML mapping; a section left empty takes its defaults) and
Any. `Annotated[X, Range(...)]` bounds numbers (each element of a list of numbers) and
`Annotated[X, Must(test, words)]` adds any other rule. A field without a default is required.

Ints stay ints where a float is asked (PEP 484: an int is a float), so a value reads back as written;
a whole float (2.0) where an int is asked reads as that int. Numbers are finite: NaN and infinity are refused.

Every refusal is one VpdrakeError line starting with `where` (the caller's name for the file) and the
key's dotted path: "cell file cell.yaml: table.top_z must be a number in [-100, 100], got 'high'".
An unknown key is named with the closest allowed key; a key given twice in one mapping is refused
(PyYAML would keep the last one silently).
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import numbers
import types
import typing
import unicodedata
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import yaml

from vpdrake.util.errors import VpdrakeError

T = TypeVar("T")
_SHOW_CHARS = 60


@dataclass(frozen=True)
class Range:
    """Bounds on a number (on each number of a list); `words` replaces the bounds in messages where
    another key sets them (checked by the caller)."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""
    words: str = ""

    def holds(self, v: float) -> bool:
        """v lies within the bounds."""
        if self.lo is not None and (v < self.lo or (self.lo_open and v == self.lo)):
            return False
        return self.hi is None or v < self.hi or (not self.hi_open and v == self.hi)

    def phrase(self) -> str:
        """The bounds as a message writes them after a kind: "in (0, 100] m", "at least 1"."""
        unit = f" {self.unit}" if self.unit else ""
        if self.words or (self.lo is not None and self.hi is not None):
            return f"in {self.text()}"
        if self.lo is not None:
            return f"{'above' if self.lo_open else 'at least'} {_num(self.lo)}{unit}"
        return f"{'below' if self.hi_open else 'at most'} {_num(self.hi)}{unit}" if self.hi is not None else ""

    def text(self) -> str:
        """The bounds as an interval: "(0, 100] m"."""
        if self.words:
            return self.words
        lo = "-inf" if self.lo is None else _num(self.lo)
        hi = "inf" if self.hi is None else _num(self.hi)
        left = "(" if self.lo_open or self.lo is None else "["
        right = ")" if self.hi_open or self.hi is None else "]"
        return f"{left}{lo}, {hi}{right}" + (f" {self.unit}" if self.unit else "")


@dataclass(frozen=True)
class Must:
    """A rule beyond the type (`test` of the converted value); `words` say in messages what it allows."""

    test: Callable[[Any], bool]
    words: str


def one_line(max_chars: int = 200) -> Must:
    """A rule for names: a line of text, not blank, without control characters."""
    def test(v: str) -> bool:
        return 0 < len(v.strip()) and len(v) <= max_chars and not any(
            unicodedata.category(c).startswith("C") for c in v)
    return Must(test, f"a line of text, 1 to {max_chars} characters")


class _Refused(Exception):
    """A value that does not fit its field (or is missing): the key's path, what the field allows, the value."""

    def __init__(self, key: str, allowed: str, value: Any, missing: bool = False) -> None:
        super().__init__(key, allowed, value)
        self.key, self.allowed, self.value, self.missing = key, allowed, value, missing


def refusal(where: str, key: str, allowed: str, value: Any) -> VpdrakeError:
    """The one-line error for a value of `key` that is not `allowed` (for checks a schema cannot state)."""
    tip = ""
    if isinstance(value, str) and ("number" in allowed or "whole" in allowed):
        try:
            tip = f" (YAML reads {show(value)} as text: write it as {float(value)!r})"
        except ValueError:
            pass
    return VpdrakeError(f"{where}: {key} must be {allowed}, got {show(value)}{tip}")


def _error(where: str, e: _Refused) -> VpdrakeError:
    if e.missing:
        return VpdrakeError(f"{where}: {e.key} is missing; it must be {e.allowed}")
    return refusal(where, e.key, e.allowed, e.value)


def show(value: Any) -> str:
    """A value as a message shows it: short, one line, no control characters."""
    text = repr(value) if not isinstance(value, (list, tuple)) else "[" + ", ".join(show(v) for v in value) + "]"
    text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
    return text if len(text) <= _SHOW_CHARS else text[:_SHOW_CHARS - 3] + "..."


def _num(x: float) -> str:
    """A bound as a message writes it: 1000000, 0.05, -0.5."""
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:g}"


def _key_name(key: Any) -> str:
    """A key as a message names it: as written when it is plain text, else its repr."""
    return key if isinstance(key, str) and key.isprintable() and 0 < len(key) <= _SHOW_CHARS else show(key)


# --- reading the file -------------------------------------------------------------------------------

def yaml_problem(e: yaml.YAMLError) -> str:
    """A YAML error on one line: what is wrong and where (line, column)."""
    problem = getattr(e, "problem", None) or (str(e).splitlines() or [type(e).__name__])[0]
    mark = getattr(e, "problem_mark", None)
    at = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    return " ".join(f"{at}{problem}".split())


def _refuse_repeats(node: yaml.Node, where: str, path: str = "") -> None:
    """VpdrakeError for the first mapping of the document that gives one key twice.

    A file that is a list (a batch catalogue, setups.yaml) names its items "entry 1", "entry 2", ... as the
    rest of their messages do; a list inside a mapping names its items key[0], key[1], ... as the schema does."""
    if isinstance(node, yaml.MappingNode):
        seen: set[tuple[str, str]] = set()
        for key_node, value_node in node.value:
            if isinstance(key_node, yaml.ScalarNode):
                name = path + key_node.value
                if (key_node.tag, key_node.value) in seen:
                    raise VpdrakeError(f"{where}: key {_key_name(name)} appears twice (line "
                                       f"{key_node.start_mark.line + 1}); give each key once")
                seen.add((key_node.tag, key_node.value))
                _refuse_repeats(value_node, where, name + ".")
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            if path:
                _refuse_repeats(item, where, f"{path[:-1]}[{i}].")
            else:
                _refuse_repeats(item, f"{where}: entry {i + 1}")


def read_yaml(path: str | Path, where: str | None = None) -> Any:
    """The data of a YAML file (None when empty); VpdrakeError in one line if it is missing, unreadable,
    not UTF-8, not YAML, or repeats a key."""
    path = Path(path)
    where = where or str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise VpdrakeError(f"{where} not found; pass an existing YAML file") from None
    except UnicodeDecodeError:
        raise VpdrakeError(f"{where} is not UTF-8 text; give a YAML file") from None
    except OSError as e:
        raise VpdrakeError(f"{where}: {e.strerror or e}; give a readable YAML file") from None
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _refuse_repeats(node, where)
        return loader.construct_document(node)
    except yaml.YAMLError as e:
        raise VpdrakeError(f"{where} is not valid YAML ({yaml_problem(e)}); fix its syntax") from None
    except (TypeError, ValueError, RecursionError) as e:   # an unhashable key, a bad date or a deep alias chain
        raise VpdrakeError(f"{where} is not valid YAML ({type(e).__name__}: {show(str(e))}); fix it") from None
    finally:
        loader.dispose()


def load_typed(path: str | Path, schema: type[T], where: str | None = None) -> T:
    """A YAML file read into the dataclass `schema`, every key checked (one-line VpdrakeError otherwise)."""
    where = where or str(path)
    return from_data(read_yaml(path, where), schema, where)


# --- data into a schema -----------------------------------------------------------------------------

def from_data(raw: Any, schema: type[T], where: str) -> T:
    """Plain data (a parsed YAML mapping) as the dataclass `schema`, every key checked; None is all defaults."""
    if raw is not None and not isinstance(raw, dict):
        raise VpdrakeError(f"{where} is not a mapping of the keys {', '.join(_names(schema))}; got "
                           f"{_kind(raw)} {show(raw)}")
    try:
        return _build(raw or {}, schema, "")
    except _Refused as e:
        raise _error(where, e) from None
    except _Unknown as e:
        raise VpdrakeError(f"{where}: {e}") from None


def check_fields(obj: Any, where: str, prefix: str = "") -> None:
    """VpdrakeError for the first field of the dataclass instance `obj` its annotation does not allow."""
    hints = _hints(type(obj))
    for f in _init_fields(type(obj)):
        try:
            _convert(getattr(obj, f.name), hints[f.name], prefix + f.name)
        except _Refused as e:
            raise _error(where, e) from None


def schema_keys(schema: type, prefix: str = "") -> list[str]:
    """The dotted keys of a schema's plain values, in order ("camera.fx"); nested dataclasses opened."""
    hints = _hints(schema)
    out: list[str] = []
    for f in _init_fields(schema):
        tp = _strip(hints[f.name])
        out.extend(schema_keys(tp, f"{prefix}{f.name}.") if dataclasses.is_dataclass(tp) else [prefix + f.name])
    return out


class _Unknown(Exception):
    """A key the schema does not have (the message names it and the closest allowed one)."""


@functools.cache
def _hints(schema: type) -> dict[str, Any]:
    return typing.get_type_hints(schema, include_extras=True)


def _init_fields(schema: type) -> list[dataclasses.Field]:
    return [f for f in dataclasses.fields(schema) if f.init]


def _names(schema: type) -> list[str]:
    return [f.name for f in _init_fields(schema)]


def _strip(tp: Any) -> Any:
    """The type under Annotated and Optional (what a field holds when it holds something)."""
    if typing.get_origin(tp) is typing.Annotated:
        return _strip(typing.get_args(tp)[0])
    if _is_union(tp):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return _strip(args[0]) if len(args) == 1 else tp
    return tp


def _is_union(tp: Any) -> bool:
    return typing.get_origin(tp) in (typing.Union, types.UnionType)


def _kind(value: Any) -> str:
    return {list: "a list", str: "text", bool: "a boolean", int: "a number", float: "a number",
            type(None): "nothing"}.get(type(value), type(value).__name__)


def _build(raw: dict, schema: type[T], prefix: str) -> T:
    """The dataclass from its mapping: unknown keys refused, missing required keys named, values converted."""
    names = _names(schema)
    for key in raw:
        if key not in names:
            close = difflib.get_close_matches(str(key), names, n=1, cutoff=0.6)
            hint = f" (did you mean {prefix}{close[0]}?)" if close else ""
            section = f"{prefix[:-1]}'s keys" if prefix else "the keys"
            raise _Unknown(f"unknown key {prefix}{_key_name(key)}{hint}; {section} are {', '.join(names)}")
    hints = _hints(schema)
    values = {}
    for f in _init_fields(schema):
        key = prefix + f.name
        if f.name in raw:
            values[f.name] = _convert(raw[f.name], hints[f.name], key)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise _Refused(key, describe(hints[f.name]), None, missing=True)
    return schema(**values)


def _convert(value: Any, tp: Any, key: str, rng: Range | None = None) -> Any:
    """`value` as the type `tp` holds it (lists as tuples where a tuple is asked); _Refused if it does not fit."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is typing.Annotated:
        rules = [m for m in args[1:] if isinstance(m, Must)]
        rng = next((m for m in args[1:] if isinstance(m, Range)), rng)
        try:
            out = _convert(value, args[0], key, rng)
        except _Refused as e:
            if rules and e.key == key:   # the rule's words say what the whole value must be
                raise _Refused(key, rules[0].words, value) from None
            raise
        for rule in rules:
            if not rule.test(out):
                raise _Refused(key, rule.words, value)
        return out
    if tp is Any:
        return value
    if _is_union(tp):
        if value is None and type(None) in args:
            return None
        for alt in (a for a in args if a is not type(None)):
            try:
                return _convert(value, alt, key, rng)
            except _Refused as e:
                if e.key != key or len(args) - (type(None) in args) == 1:
                    raise
        raise _Refused(key, describe(tp, rng), value)
    if origin is typing.Literal:
        if isinstance(value, str) and value in args:
            return value
        raise _Refused(key, describe(tp), value)
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if value is None:   # a section left empty: its defaults
            value = {}
        if not isinstance(value, dict):
            raise _Refused(key, describe(tp), value)
        return _build(value, tp, key + ".")
    if origin in (tuple, list):
        return _sequence(value, tp, key, rng)
    if origin is dict or tp is dict:
        if not isinstance(value, dict):
            raise _Refused(key, describe(tp), value)
        if not args:
            return value
        return {k: _convert(v, args[1], f"{key}.{_key_name(k)}") for k, v in value.items()}
    return _scalar(value, tp, key, rng)


def _sequence(value: Any, tp: Any, key: str, rng: Range | None) -> Any:
    """A YAML list as the tuple or list `tp`; one refusal naming the whole list when an element is wrong."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    fixed = origin is tuple and not (len(args) == 2 and args[1] is Ellipsis)
    elems = list(args) if fixed else [args[0] if args else Any]
    if not isinstance(value, (list, tuple)) or (fixed and len(value) != len(elems)):
        raise _Refused(key, describe(tp, rng), value)
    out = []
    for i, item in enumerate(value):
        elem = elems[i] if fixed else elems[0]
        try:
            out.append(_convert(item, elem, f"{key}[{i}]", rng))
        except _Refused:
            if dataclasses.is_dataclass(_strip(elem)):
                raise
            raise _Refused(key, describe(tp, rng), value) from None
    return tuple(out) if origin is tuple else out


def _scalar(value: Any, tp: Any, key: str, rng: Range | None) -> Any:
    """A bool, int, float or str checked (numbers finite and in `rng`)."""
    if tp is bool:
        if isinstance(value, bool):
            return value
    elif tp is str:
        if isinstance(value, str):
            return value
    elif tp in (int, float):
        if isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value):
            number = value if tp is float or isinstance(value, numbers.Integral) else \
                int(value) if float(value).is_integer() else None
            if number is not None and (rng is None or rng.holds(number)):
                return number
    else:
        raise TypeError(f"typed_yaml: no rule for the type {tp!r} of {key}")   # a schema's bug, not the user's
    raise _Refused(key, describe(tp, rng), value)


def describe(tp: Any, rng: Range | None = None) -> str:
    """What a field of type `tp` may hold, in words ("2 numbers, each in (0, 100] m")."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is typing.Annotated:
        rules = [m for m in args[1:] if isinstance(m, Must)]
        if rules:
            return rules[0].words
        return describe(args[0], next((m for m in args[1:] if isinstance(m, Range)), rng))
    if _is_union(tp):
        words = [describe(a, rng) for a in args if a is not type(None)]
        return " or ".join(words + (["null"] if type(None) in args else []))
    if origin is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if dataclasses.is_dataclass(tp):
        return "a mapping of the keys " + ", ".join(_names(tp))
    if origin in (tuple, list):
        fixed = origin is tuple and not (len(args) == 2 and args[1] is Ellipsis)
        elem = args[0] if args else Any
        plural = {float: "numbers", int: "whole numbers", str: "texts"}.get(_strip(elem))
        if fixed and len(set(args)) == 1 and plural:
            head = f"{len(args)} {plural}"
        elif plural:
            head = f"a list of {plural}"
        else:
            return f"a list, each item {describe(elem, rng)}"
        return head + (f", each {rng.phrase()}" if rng and rng.phrase() else "")
    if origin is dict or tp is dict:
        return "a mapping" + (f" of names to {describe(args[1])}" if args and args[1] is not Any else "")
    bounds = f" {rng.phrase()}" if rng and rng.phrase() else ""
    return {bool: "true or false", int: "a whole number" + bounds, float: "a number" + bounds,
            str: "text", Any: "a value"}.get(tp, repr(tp))
