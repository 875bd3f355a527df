"""Where the shipped data lives: the Jinja templates and the firmware sources.

In a source checkout they are the top-level folders ``templates/`` and ``firmware_sim/``. The
wheel carries them inside the package, as ``modelgen/templates`` and ``modelgen/firmware_sim``
(``pyproject.toml`` maps the folders there), so an installed modelgen finds them through
:mod:`importlib.resources` from any working directory.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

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
