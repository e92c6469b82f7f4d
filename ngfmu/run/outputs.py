"""Where a command writes: output folders and files checked before any long work starts.

A command that runs for minutes and then cannot write its results has lost them, so each
command checks every output path it was given first, with :func:`output_dir` or
:func:`output_file`, and refuses with a :class:`ngfmu.errors.UserError` naming the option
(``--out``, ``--csv``, ...) and the path. Shared by every command that writes (simulate,
system, paper, accuracy, Monte Carlo, regress).
"""

from __future__ import annotations

import os
from pathlib import Path

from ngfmu.errors import UserError


def _blocking_file(path: Path) -> Path | None:
    """The first existing non-folder among ``path``'s parents and ``path`` itself."""
    for part in (*reversed(path.parents), path):
        if part.exists() and not part.is_dir():
            return part
    return None


def output_dir(path: str | Path, option: str = "--out") -> Path:
    """Create the output folder ``path`` (given with ``option``) now, or refuse.

    Raises :class:`UserError` when ``path`` or one of its parents is an existing file, or
    the folder cannot be created.
    """
    path = Path(path)
    blocking = _blocking_file(path)
    if blocking is not None:
        what = "is" if blocking == path else f"is inside {blocking}, which is"
        raise UserError(f"{option} {path}: {what} a file, not a folder; "
                        "give a folder (it is created if missing)")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise UserError(f"{option} {path}: cannot create the folder: "
                        f"{error.strerror or error}") from error
    return path


def output_file(path: str | Path, option: str) -> Path:
    """Check that the file ``path`` (given with ``option``) can be written; create its folder.

    An existing file is overwritten; an existing folder of that name, or a parent that is
    a file, is refused with :class:`UserError`.
    """
    path = Path(path)
    if path.is_dir():
        raise UserError(f"{option} {path}: is a folder; give a file name")
    blocking = _blocking_file(path.parent)
    if blocking is not None:
        raise UserError(f"{option} {path}: {blocking} is a file, not a folder")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise UserError(f"{option} {path}: cannot create its folder: "
                        f"{error.strerror or error}") from error
    if not os.access(path.parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise UserError(f"{option} {path}: not writable")
    return path
