"""Typed configuration files: TOML tables read into frozen dataclasses, every key checked.

:func:`read_file` parses a TOML (or YAML) file with errors naming the file; :func:`read_table` turns one
table into a dataclass: unknown keys are errors naming the table and the allowed keys, values are
converted by the field's annotation (``float``, ``int``, ``bool``, ``str``, ``tuple[...]``, ``dict``;
``X | None`` allows None) and a wrong type names the key. Used by the dataset and experiment configs.
"""

from __future__ import annotations

import dataclasses
import os
import tomllib
import typing
from pathlib import Path
from typing import Any

from gearml.errors import InputError, quoted

MAX_CONFIG_BYTES = 1 << 20
"""Largest config file read (bytes): a config is a few hundred bytes to a few KiB; anything a file may
expand to is bounded by this, since YAML aliases (the only construct that expands) are refused."""
MAX_CONFIG_DEPTH = 32
"""Deepest nesting of tables and lists in a config file (a config nests three levels)."""


def read_file(path: str | os.PathLike) -> dict[str, Any]:
    """The mapping in a ``.toml`` (or ``.yaml``/``.yml``) file; ``FileNotFoundError`` / ``InputError``.

    Bounded while parsing, before any object is built from it: at most :data:`MAX_CONFIG_BYTES` are
    read, YAML aliases (``*a``: the construct behind an 826-byte "billion laughs" file) are refused at
    the first one, and nesting deeper than :data:`MAX_CONFIG_DEPTH` is refused (YAML while composing,
    TOML after parsing its bounded text)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such config file")
    if not path.is_file():
        raise InputError(f"{path}: not a file (a config is a TOML or YAML file)")
    with open(path, "rb") as handle:
        raw = handle.read(MAX_CONFIG_BYTES + 1)
    if len(raw) > MAX_CONFIG_BYTES:
        raise InputError(
            f"{path}: larger than {MAX_CONFIG_BYTES >> 10} KiB (gearml.configfile.MAX_CONFIG_BYTES); a "
            "config file is a few KiB: refused unparsed"
        )
    is_yaml = path.suffix.lower() in (".yaml", ".yml")
    try:
        text = raw.decode("utf-8-sig")  # a BOM (Windows editors) is not part of the text
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not UTF-8 text (byte {exc.start}); a config is a text file") from None
    if is_yaml:
        data = _load_yaml(text, path)
    else:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise InputError(f"{path}: invalid TOML ({exc})") from None
        except RecursionError:
            raise InputError(f"{path}: nested deeper than {MAX_CONFIG_DEPTH} levels; refused") from None
        _check_depth(data, path)
    if data is None and is_yaml:
        data = {}
    if not isinstance(data, dict):
        raise InputError(f"{path}: a config file holds a table of keys, got {type(data).__name__}")
    return data


def _check_depth(data: Any, path: Path) -> None:
    """``InputError`` when lists/tables nest deeper than :data:`MAX_CONFIG_DEPTH` (iterative walk)."""
    stack = [(data, 0)]
    while stack:
        value, depth = stack.pop()
        if depth > MAX_CONFIG_DEPTH:
            raise InputError(f"{path}: nested deeper than {MAX_CONFIG_DEPTH} levels; refused")
        if isinstance(value, dict):
            stack.extend((v, depth + 1) for v in value.values())
        elif isinstance(value, list):
            stack.extend((v, depth + 1) for v in value)


def _load_yaml(text: str, path: Path) -> Any:
    """``yaml.safe_load`` of ``text`` refusing aliases and deep nesting while composing (before any
    object is constructed)."""
    import yaml

    class BoundedLoader(yaml.SafeLoader):
        depth = 0

        def compose_node(self, parent, index):
            if self.check_event(yaml.AliasEvent):
                mark = self.peek_event().start_mark
                raise InputError(
                    f"{path}: line {mark.line + 1}: YAML alias (*{self.peek_event().anchor}); a config "
                    "spells every value out (aliases can expand without bound): refused"
                )
            self.depth += 1
            if self.depth > MAX_CONFIG_DEPTH:
                mark = self.peek_event().start_mark
                raise InputError(
                    f"{path}: line {mark.line + 1}: nested deeper than {MAX_CONFIG_DEPTH} levels; refused"
                )
            try:
                return super().compose_node(parent, index)
            finally:
                self.depth -= 1

    loader = BoundedLoader(text)
    try:
        return loader.get_single_data()
    except InputError:
        raise
    except RecursionError:
        raise InputError(f"{path}: nested deeper than {MAX_CONFIG_DEPTH} levels; refused") from None
    except yaml.YAMLError as exc:
        first = str(exc).strip().splitlines()
        raise InputError(f"{path}: invalid YAML ({type(exc).__name__}: {' '.join(first)[:200]})") from None
    finally:
        loader.dispose()


def check_keys(data: Any, allowed, where: str, source: str) -> dict[str, Any]:
    """``data`` as a dict whose keys are all in ``allowed``; ``InputError`` naming the unknown ones."""
    if not isinstance(data, dict):
        raise InputError(f"{source}: [{where}] must be a table, got {type(data).__name__}")
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise InputError(
            f"{source}: unknown key(s) {[f'{where}.{k}' for k in unknown]}; allowed in [{where}]: "
            f"{sorted(allowed)}"
        )
    return dict(data)


def read_table(cls, data: Any, where: str, source: str, **fixed: Any):
    """An instance of the dataclass ``cls`` from a TOML table (see the module docstring).

    ``fixed``: further constructor arguments that do not come from the file (e.g. nested tables
    already converted). Errors of ``cls``'s own validation are re-raised naming ``source``.
    """
    hints = typing.get_type_hints(cls)
    fields = {f.name for f in dataclasses.fields(cls) if f.init} - set(fixed)
    values = {
        key: convert(value, hints[key], f"{where}.{key}", source)
        for key, value in check_keys(data, fields, where, source).items()
    }
    try:
        return cls(**values, **fixed)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{source}: [{where}] {exc}") from exc


def convert(value: Any, annotation: Any, key: str, source: str) -> Any:
    """``value`` converted to ``annotation`` (see the module docstring); ``InputError`` naming ``key``."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        if value is None and type(None) in args:
            return None
        options = [a for a in args if a is not type(None)]
        errors = []
        for option in options:
            try:
                return convert(value, option, key, source)
            except InputError as exc:
                errors.append(str(exc))
        raise InputError(
            errors[0] if len(errors) == 1 else f"{source}: {key}: {quoted(value)} fits none of {options}"
        )
    if annotation is Any:
        return value
    if origin is tuple:
        items = value if isinstance(value, list | tuple) else [value]
        inner = args[0] if args else Any
        return tuple(convert(v, inner, key, source) for v in items)
    if origin is dict or annotation is dict:
        if not isinstance(value, dict):
            raise InputError(f"{source}: {key} must be a table, got {quoted(value)}")
        return dict(value)
    if origin is typing.Literal:
        if value not in args:
            raise InputError(f"{source}: {key} must be one of {list(args)}, got {quoted(value)}")
        return value
    if annotation is bool:
        if not isinstance(value, bool):
            raise InputError(f"{source}: {key} must be true or false, got {quoted(value)}")
        return value
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise InputError(f"{source}: {key} must be a number, got {quoted(value)}")
        return float(value)
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(f"{source}: {key} must be an integer, got {quoted(value)}")
        return value
    if annotation is str:
        if not isinstance(value, str):
            raise InputError(f"{source}: {key} must be a string, got {quoted(value)}")
        return value
    return value
