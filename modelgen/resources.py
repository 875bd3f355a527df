"""Where the shipped data lives, and where the user's caches live.

The shipped data: the Jinja templates and the firmware sources. In a source checkout they are
the top-level folders ``templates/`` and ``firmware_sim/``. The wheel carries them inside the
package, as ``modelgen/templates`` and ``modelgen/firmware_sim`` (``pyproject.toml`` maps the
folders there), so an installed modelgen finds them through :mod:`importlib.resources` from
any working directory.

The caches (docs/cli.md): the compiled C (``build``) and the planned swing-ups
(``plans``), each a folder of the user's own, :func:`user_cache`. What is read from a cache is
trusted only in a folder that no one else can write: :func:`private_folder` makes it (0o700)
and refuses one owned by another user or writable by the group or others.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Mapping
from importlib.resources import files
from pathlib import Path

from .errors import UsageError

#: the shipped data folders
DATA_FOLDERS = ("templates", "firmware_sim")


def data_dir(name: str) -> Path:
    """The folder ``name`` (one of :data:`DATA_FOLDERS`) of this installation.

    Parameters
    ----------
    name : str
        ``"templates"`` or ``"firmware_sim"``.

    Returns
    -------
    Path
        ``modelgen/<name>`` inside an installed package, else ``<name>`` beside the package in a
        source checkout.

    Raises
    ------
    FileNotFoundError
        When neither exists: a broken installation.
    """
    if name not in DATA_FOLDERS:
        raise ValueError(f"unknown data folder {name!r}; expected one of {DATA_FOLDERS}")
    package = Path(str(files("modelgen")))
    for candidate in (package / name, package.parent / name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(
        f"modelgen's {name}/ folder is missing from {package} (and from "
        "its parent): reinstall modelgen"
    )


def templates_dir() -> Path:
    """The shipped Jinja templates."""
    return data_dir("templates")


def firmware_dir(part: str) -> Path:
    """A folder of the shipped firmware: ``app``, ``board`` or ``demo``."""
    return data_dir("firmware_sim") / part


def user_cache(kind: str, var: str, env: Mapping[str, str] | None = None) -> Path:
    """The cache folder ``kind`` (``"build"``, ``"plans"``): ``$<var>`` when set, else
    ``$XDG_CACHE_HOME/modelgen/<kind>``, else ``~/.cache/modelgen/<kind>``."""
    env = os.environ if env is None else env
    if env.get(var):
        return Path(env[var]).expanduser()
    base = env.get("XDG_CACHE_HOME") or str(Path("~/.cache").expanduser())
    return Path(base) / "modelgen" / kind


def unsafe(path: Path, follow: bool = False) -> str | None:
    """Why ``path`` (a cache folder, or an entry in one) is not to be trusted, or None: owned
    by another user, writable by its group or others, or (``follow`` False) a symbolic link.
    A path that does not exist is None."""
    try:
        st = os.stat(path) if follow else os.lstat(path)
    except FileNotFoundError:
        return None
    if stat.S_ISLNK(st.st_mode):
        return "a symbolic link"
    uid = getattr(os, "geteuid", None)  # no owners to compare where there is none (Windows)
    if uid is not None and st.st_uid != uid():
        return "not owned by you"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return "writable by others"
    return None


def check_private(path: Path, var: str, follow: bool = False) -> None:
    """Refuse a cache entry ``path`` that :func:`unsafe` rejects.

    Raises
    ------
    UsageError
        ``PATH: not owned by you; remove it or set VAR`` (or ``writable by others``, ``a
        symbolic link``).
    """
    why = unsafe(path, follow)
    if why is not None:
        raise UsageError(f"{path}: {why}; remove it or set {var}")


def private_folder(path: Path, var: str, create: bool = True) -> Path:
    """The cache folder ``path`` (named by the environment variable ``var``), made private to
    the user (0o700; its missing parents as the umask says) when ``create``, and checked
    (:func:`check_private`; a link the user made to the folder itself is followed).

    Raises
    ------
    UsageError
        For a folder of another user or one that others can write.
    OSError
        When it cannot be made.
    """
    if create:
        path.mkdir(mode=0o700, parents=True, exist_ok=True)
    check_private(path, var, follow=True)
    return path
