"""Names that become paths (dataset names, run names, output sub-folders), validated in one place.

A name is one path component: letters, digits, ``.``, ``_``, ``-`` (and inner spaces), at most 128
characters, not starting with ``.`` (so never ``.``, ``..`` or a hidden folder), no separators, no
drive or absolute form. :func:`child_path` joins a checked name to its root folder and checks that the
result really lies in that folder (a symlinked name pointing elsewhere is refused too).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from gearml.errors import InputError

MAX_NAME_LENGTH = 128
_NAME = re.compile(r"^[A-Za-z0-9_\-][A-Za-z0-9_\-. ]*$")


def check_name(name: object, what: str = "name") -> str:
    """``name`` if it is a safe single path component, else :class:`~gearml.errors.InputError`."""
    if not isinstance(name, str):
        raise InputError(f"{what} must be a string, got {type(name).__name__}")
    problem = None
    if not name:
        problem = "is empty"
    elif len(name) > MAX_NAME_LENGTH:
        problem = f"is longer than {MAX_NAME_LENGTH} characters"
    elif name.startswith("."):
        problem = "starts with '.' ('.', '..' and hidden names are not allowed)"
    elif any(sep in name for sep in ("/", "\\", os.sep, os.altsep or "/")) or Path(name).is_absolute():
        problem = "contains a path separator (a name is one folder name, not a path)"
    elif name != name.strip():
        problem = "starts or ends with white space"
    elif not _NAME.match(name):
        problem = "may only hold letters, digits, '.', '_', '-' and inner spaces"
    if problem:
        shown = name if len(name) <= 40 else name[:37] + "..."
        raise InputError(f"{what} {shown!r} {problem}")
    return name


def child_path(root: str | os.PathLike, name: str, what: str = "name") -> Path:
    """``root / name`` for a checked ``name``, refused if it resolves outside ``root``."""
    root = Path(root)
    path = root / check_name(name, what)
    resolved_root = root.resolve()
    if path.resolve().parent != resolved_root:
        raise InputError(f"{what} {name!r} resolves outside {root} ({path.resolve()})")
    return path


def output_folder(path: str | os.PathLike, option: str = "--out") -> Path:
    """The folder ``path``, created with its parents; :class:`~gearml.errors.InputError` naming
    ``option`` when it, or a parent, is a file (or cannot be created)."""
    folder = Path(path)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise InputError(f"{option} {folder}: a file, not a folder; give a folder to write into") from None
    except NotADirectoryError:
        raise InputError(f"{option} {folder}: a parent of it is a file, not a folder") from None
    except OSError as exc:
        raise InputError(f"{option} {folder}: cannot create the folder ({exc.strerror or exc})") from exc
    return folder
