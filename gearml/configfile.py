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

from gearml.errors import InputError


def read_file(path: str | os.PathLike) -> dict[str, Any]:
    """The mapping in a ``.toml`` (or ``.yaml``/``.yml``) file; ``FileNotFoundError`` / ``InputError``."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such config file")
    try:
        text = path.read_text()
        if path.suffix.lower() in (".yaml", ".yml"):
            import yaml

            data = yaml.safe_load(text) or {}
        else:
            data = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: invalid TOML ({exc})") from exc
    except Exception as exc:  # yaml.YAMLError
        raise InputError(f"{path}: invalid YAML ({type(exc).__name__}: {exc})") from exc
    if not isinstance(data, dict):
        raise InputError(f"{path}: a config file holds a table of keys, got {type(data).__name__}")
    return data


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
            errors[0] if len(errors) == 1 else f"{source}: {key}: {value!r} fits none of {options}"
        )
    if annotation is Any:
        return value
    if origin is tuple:
        items = value if isinstance(value, list | tuple) else [value]
        inner = args[0] if args else Any
        return tuple(convert(v, inner, key, source) for v in items)
    if origin is dict or annotation is dict:
        if not isinstance(value, dict):
            raise InputError(f"{source}: {key} must be a table, got {value!r}")
        return dict(value)
    if origin is typing.Literal:
        if value not in args:
            raise InputError(f"{source}: {key} must be one of {list(args)}, got {value!r}")
        return value
    if annotation is bool:
        if not isinstance(value, bool):
            raise InputError(f"{source}: {key} must be true or false, got {value!r}")
        return value
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise InputError(f"{source}: {key} must be a number, got {value!r}")
        return float(value)
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(f"{source}: {key} must be an integer, got {value!r}")
        return value
    if annotation is str:
        if not isinstance(value, str):
            raise InputError(f"{source}: {key} must be a string, got {value!r}")
        return value
    return value
