"""Names that become paths (dataset names, run names, output sub-folders), validated in one place.

A name is one path component: letters, digits, ``.``, ``_``, ``-`` (and inner spaces), at most 128
characters, not starting with ``.`` (so never ``.``, ``..`` or a hidden folder), no separators, no
drive or absolute form. :func:`child_path` joins a checked name to its root folder and checks that the
result really lies in that folder (a symlinked name pointing elsewhere is refused too);
:func:`check_inside` checks that a user's file lies inside the folder it was given in.
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
from collections.abc import Iterator, Sequence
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


def resolved(path: str | os.PathLike) -> Path | None:
    """``path`` with its symbolic links and ``..`` resolved; None if it cannot be (a link loop, a bad
    name): what the containment checks of user folders (imports, model folders) compare."""
    try:
        return Path(path).resolve()
    except (OSError, RuntimeError, ValueError):
        return None


def check_inside(file: str | os.PathLike, folder: str | os.PathLike, where: str | None = None) -> None:
    """``InputError`` unless ``file`` lies inside ``folder`` once links and ``..`` are resolved (a recording
    of a folder, a file a manifest lists); ``where`` prefixes the message (a manifest line)."""
    real, root = resolved(file), resolved(folder)
    if real is None or root is None:  # a symbolic-link loop
        raise InputError(f"{where + ': ' if where else ''}{file}: its path cannot be resolved (a link loop?)")
    if not real.is_relative_to(root):
        raise InputError(
            f"{where + ': ' if where else ''}{file} resolves to {real}, outside {folder}: recordings must "
            f"lie inside {folder}; copy or link the folder itself"
        )


def output_files(
    folder: str | os.PathLike, names: Sequence[str], *, overwrite: bool = False, option: str = "--out"
) -> dict[str, Path]:
    """The paths of the output files ``names`` in ``folder`` (created), checked before anything is
    written: two outputs of one name are refused, and so is an existing file (a symbolic link counts)
    unless ``overwrite``. Write each with :func:`written_atomically`, which replaces a link rather than
    writing through it."""
    repeated = sorted({n for n in names if list(names).count(n) > 1})
    if repeated:
        raise InputError(f"{option}: two outputs would be written to the same file {repeated}")
    out = output_folder(folder, option)
    paths = {n: out / check_name(n, "output file name") for n in names}
    existing = [p.name for p in paths.values() if os.path.lexists(p)]
    if existing and not overwrite:
        shown = ", ".join(existing[:3]) + (f" and {len(existing) - 3} more" if len(existing) > 3 else "")
        raise InputError(
            f"{option} {out}: {shown} already exist(s); give --overwrite to replace, or another {option}"
        )
    return paths


@contextlib.contextmanager
def written_atomically(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix) to write to; on success it replaces ``path`` in one
    step (a reader never sees half a file; a symbolic link at ``path`` is replaced, its target
    untouched), on failure it is removed."""
    path = Path(path)
    temporary = path.with_name(f".{path.stem}.writing-{secrets.token_hex(8)}{path.suffix}")
    # created exclusively (a name planted beforehand, a link, is never written through), with the mode
    # a plain open gives under the umask
    os.close(os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    try:
        yield temporary
        os.replace(temporary, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            temporary.unlink()
