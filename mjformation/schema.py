"""A small typed-schema engine: frozen dataclasses are the schema of the scenario file.

`build(cls, data, path)` turns parsed YAML into validated dataclass instances, with errors that
name the key path and suggest the nearest valid key; `to_plain` writes them back as plain YAML data;
`reference` prints every key with its type, default and description (`mjformation schema`).
Field documentation lives in `field(metadata={"doc": ...})`, so the reference is generated from the
code and cannot drift from it.
"""

from __future__ import annotations

import ast
import dataclasses
import difflib
import functools
import math
import operator
import re
import types
from typing import Any, Literal, Union, get_args, get_origin, get_type_hints


class ScenarioError(ValueError):
    """Invalid scenario input. `path` is the dotted key path, `message` the problem."""

    def __init__(self, path: str, message: str, file: str | None = None):
        self.path, self.message, self.file = path, message, file
        super().__init__(self._text())

    def _text(self) -> str:
        where = ": ".join(p for p in (self.file, self.path) if p)
        return f"{where}: {self.message}" if where else self.message

    def in_file(self, file: str) -> "ScenarioError":
        return ScenarioError(self.path, self.message, file)


def join(path: str, key: Any) -> str:
    return f"{path}.{key}" if path else str(key)


WORLD_EXTENT = 1e6  # m: the largest |x| or |y| of a position given in a scenario (robots, obstacles)


def check_range(path: str, value: float, low: float, high: float, unit: str = "", *, open_low: bool = False) -> None:
    """Refuse a number outside [low, high] (or (low, high] with open_low), NaN and infinities included."""
    ok = (low < value if open_low else low <= value) and value <= high
    if not ok:
        side = "(" if open_low else "["
        unit = f" {unit}" if unit else ""
        raise ScenarioError(path, f"must be in {side}{low:g}, {high:g}]{unit}, got {value:g}")


def option(default: Any = dataclasses.MISSING, doc: str = "", *, parse=None, factory=None, shown: str | None = None):
    """A dataclass field with documentation and, optionally, a custom parser `parse(value, path)`.

    `shown` replaces the type printed by the key reference (for custom formats such as edge lists).
    """
    meta = {"doc": doc}
    if parse is not None:
        meta["parse"] = parse
    if shown is not None:
        meta["type"] = shown
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


# --- safe arithmetic expressions: numbers, pi, + - * / and parentheses ----------------------------

_BINOPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv}
_UNARY = {ast.USub: operator.neg, ast.UAdd: operator.pos}
_NAMES = {"pi": math.pi}


def _evaluate(node: ast.AST) -> float:
    if isinstance(node, ast.Expression):
        return _evaluate(node.body)
    if isinstance(node, ast.Constant) and type(node.value) in (int, float):
        return float(node.value)
    if isinstance(node, ast.Name) and node.id in _NAMES:
        return _NAMES[node.id]
    if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
        left, right = _evaluate(node.left), _evaluate(node.right)
        if isinstance(node.op, ast.Div) and right == 0:
            raise ValueError("division by zero")
        return _BINOPS[type(node.op)](left, right)
    if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
        return _UNARY[type(node.op)](_evaluate(node.operand))
    raise ValueError("only numbers, pi, + - * / and parentheses are allowed")


def parse_number(value: Any, path: str) -> float:
    """A finite float from a YAML number or a safe expression string such as `-3*pi/4`.

    The expression is parsed with `ast` and evaluated by walking the tree: nothing is `eval`ed.
    """
    if isinstance(value, bool) or value is None:
        raise ScenarioError(path, f"expected a number, got {_show(value)}")
    if isinstance(value, (int, float)):
        try:
            result = float(value)
        except OverflowError:
            raise ScenarioError(path, "must be finite, got an integer too large for a float") from None
    elif isinstance(value, str):
        text = value.strip()
        if len(text) > 200:
            raise ScenarioError(path, "number expression is too long")
        try:
            result = _evaluate(ast.parse(text, mode="eval"))
        except (SyntaxError, ValueError, OverflowError, RecursionError, MemoryError) as exc:
            reason = str(exc) if isinstance(exc, ValueError) else "not an arithmetic expression"
            raise ScenarioError(path, f"cannot read {value!r} as a number: {reason}") from None
    else:
        raise ScenarioError(path, f"expected a number, got {_show(value)}")
    if not math.isfinite(result):
        raise ScenarioError(path, f"must be finite, got {value!r}")
    return result


def _show(value: Any) -> str:
    kind = {dict: "a mapping", list: "a list", str: "a string", bool: "a boolean"}.get(type(value))
    if value is None:
        return "nothing (null)"
    return f"{kind} {value!r}" if kind and not isinstance(value, (dict, list)) else (kind or repr(value))


def suggest(word: str, choices) -> str:
    close = difflib.get_close_matches(str(word), [str(c) for c in choices], n=1, cutoff=0.5)
    return f" (did you mean {close[0]!r}?)" if close else ""


# --- building dataclasses from plain data ---------------------------------------------------------


def shorten(text: Any, limit: int = 60) -> Any:
    """A user's string cut for an error message (a 10 MB name must not become a 10 MB line)."""
    return text if not isinstance(text, str) or len(text) <= limit else f"{text[:limit]}…"


def _is_optional(tp) -> tuple[bool, Any]:
    if get_origin(tp) in (Union, types.UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        if len(args) == 1 and len(get_args(tp)) == 2:
            return True, args[0]
    return False, tp


def convert(tp, value: Any, path: str) -> Any:
    """Validate and convert `value` to the annotated type `tp`."""
    optional, inner = _is_optional(tp)
    if value is None:
        if optional:
            return None
        raise ScenarioError(path, "is required (got null)")
    tp = inner
    origin = get_origin(tp)
    if tp is float:
        return parse_number(value, path)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(path, f"expected a whole number, got {_show(value)}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ScenarioError(path, f"expected a string, got {_show(value)}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ScenarioError(path, f"expected true or false, got {_show(value)}")
        return value
    if origin is Literal:
        choices = get_args(tp)
        if value not in choices:
            listed = ", ".join(map(str, choices))
            raise ScenarioError(path, f"must be one of {listed}, got {value!r}{suggest(value, choices)}")
        return value
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ScenarioError(path, f"expected a list, got {_show(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(convert(args[0], v, join(path, i)) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ScenarioError(path, f"expected a list of {len(args)} values, got {len(value)}")
        return tuple(convert(a, v, join(path, i)) for i, (a, v) in enumerate(zip(args, value)))
    if origin is dict:
        key_tp, val_tp = get_args(tp)
        if not isinstance(value, dict):
            raise ScenarioError(path, f"expected a mapping, got {_show(value)}")
        return {convert(key_tp, k, path): convert(val_tp, v, join(path, k)) for k, v in value.items()}
    if dataclasses.is_dataclass(tp):
        return build(tp, value, path)
    if tp is Any:
        return value
    raise TypeError(f"schema type {tp!r} at {path} is not supported")  # a bug in the schema


_PLAIN_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def _show_key(key: Any) -> str:
    """A key that the dotted path cannot show (empty, with spaces, null, a number, non-ASCII
    look-alikes such as a Cyrillic 'а'), quoted with escapes."""
    if key is None:
        return "null"
    text = ascii(key)
    return text if len(text) <= 60 else f"{text[:60]}…"


@functools.cache
def _schema_of(cls) -> tuple[dict, dict]:
    """Type hints and init fields of a schema dataclass (computed once per class)."""
    return get_type_hints(cls), {f.name: f for f in dataclasses.fields(cls) if f.init}


def build(cls, data: Any, path: str = ""):
    """Build dataclass `cls` from a mapping, checking keys, types and required fields."""
    if not isinstance(data, dict):
        raise ScenarioError(path, f"expected a mapping, got {_show(data)}")
    hints, fields = _schema_of(cls)
    for key in data:
        if key not in fields:
            if isinstance(key, str) and _PLAIN_KEY.fullmatch(key):
                raise ScenarioError(join(path, key), f"unknown key{suggest(key, fields)}")
            hint = suggest(key.strip(), fields) if isinstance(key, str) else ""
            raise ScenarioError(path, f"unknown key {_show_key(key)}{hint}")
    values = {}
    for name, f in fields.items():
        where = join(path, name)
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ScenarioError(where, "is required")
            continue
        parse = f.metadata.get("parse")
        values[name] = parse(data[name], where) if parse else convert(hints[name], data[name], where)
    instance = cls(**values)
    check = getattr(instance, "check", None)
    if check is not None:
        check(path)
    return instance


# --- writing back ---------------------------------------------------------------------------------


def to_plain(obj: Any) -> Any:
    """Plain YAML-ready data from schema objects (None fields are left out)."""
    if hasattr(obj, "to_plain"):
        return obj.to_plain()
    if dataclasses.is_dataclass(obj):
        out = {}
        for f in dataclasses.fields(obj):
            if not f.init:
                continue
            value = getattr(obj, f.name)
            if value is not None:
                out[f.name] = to_plain(value)
        return out
    if isinstance(obj, (list, tuple)):
        return [to_plain(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_plain(v) for k, v in obj.items()}
    return obj


# --- the key reference ----------------------------------------------------------------------------


def type_name(tp) -> str:
    optional, inner = _is_optional(tp)
    origin = get_origin(inner)
    if inner is float:
        name = "number"
    elif inner is int:
        name = "integer"
    elif inner is str:
        name = "string"
    elif inner is bool:
        name = "boolean"
    elif origin is Literal:
        name = " | ".join(map(str, get_args(inner)))
    elif origin is tuple:
        args = get_args(inner)
        if len(args) == 2 and args[1] is Ellipsis:
            name = f"list of {type_name(args[0])}"
        else:
            name = "[" + ", ".join(type_name(a) for a in args) + "]"
    elif origin is dict:
        name = f"mapping name -> {type_name(get_args(inner)[1])}"
    elif dataclasses.is_dataclass(inner):
        name = "mapping"
    else:
        name = getattr(inner, "__name__", str(inner))
    return f"{name} (optional)" if optional else name


def reference(cls, prefix: str = "", seen: tuple = ()) -> list[tuple[str, str, str, str]]:
    """Rows (key path, type, default, doc) for every key of `cls`, nested dataclasses included."""
    rows = []
    hints = get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        key = join(prefix, f.name)
        tp = hints[f.name]
        if f.default is not dataclasses.MISSING:
            default = "null" if f.default is None else repr(f.default)
        elif f.default_factory is not dataclasses.MISSING:
            made = f.default_factory()
            default = "see below" if dataclasses.is_dataclass(made) else repr(made)
        else:
            default = "required"
        shown = f.metadata.get("type") or type_name(tp)
        rows.append((key, shown, default, f.metadata.get("doc", "")))
        if "type" in f.metadata:  # a custom format, described by its own line
            continue
        _, inner = _is_optional(tp)
        nested = inner
        if get_origin(inner) is tuple and get_args(inner)[-1] is Ellipsis:
            nested, key = get_args(inner)[0], key + "[]"
        elif get_origin(inner) is dict:
            nested, key = get_args(inner)[1], key + ".<name>"
        if dataclasses.is_dataclass(nested) and nested not in seen:
            rows.extend(reference(nested, key, seen + (nested,)))
        for extra in f.metadata.get("see", ()):
            rows.extend(reference(extra, key, seen + (extra,)))
    return rows
