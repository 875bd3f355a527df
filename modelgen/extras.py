"""The optional parts of modelgen: what each extra of ``pyproject.toml`` brings, and the one-line
error that says how to install it when a command needs it (docs/development.md).

The core (``pip install .``) carries what ``derive``, ``simulate``, ``firmware``, ``trajopt``
and ``robustness`` need. The URDF importer (``urdf``) and the tuning search (``tune``) import
their packages only when they run, through :func:`require`.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterable

from .errors import UsageError

#: each extra of ``pyproject.toml``'s optional dependencies: the modules modelgen imports from it
EXTRAS: dict[str, tuple[str, ...]] = {
    "urdf": ("yourdfpy", "lxml"),
    "tune": ("optuna", "sqlalchemy", "distributed"),
}


def install_line(extra: str) -> str:
    """The command that installs ``extra`` (a key of :data:`EXTRAS`)."""
    return f"pip install 'modelgen[{extra}]'"


def require(extra: str, user: str, modules: Iterable[str] | None = None) -> None:
    """Import the ``modules`` of ``extra`` that ``user`` needs (default: all of them).

    Parameters
    ----------
    extra : str
        A key of :data:`EXTRAS`.
    user : str
        What needs them, as the message names it (``modelgen import urdf``).
    modules : iterable of str, optional
        Some of ``EXTRAS[extra]``.

    Raises
    ------
    UsageError
        ``USER needs the EXTRA extra: pip install 'modelgen[EXTRA]'`` when one of them cannot
        be imported (not installed, or installed without what it depends on).
    """
    wanted = EXTRAS[extra] if modules is None else tuple(modules)
    unknown = sorted(set(wanted) - set(EXTRAS[extra]))
    if unknown:
        raise ValueError(f"{unknown} are not modules of the {extra} extra")
    for module in wanted:
        try:
            importlib.import_module(module)
        except ImportError:
            raise UsageError(f"{user} needs the {extra} extra: {install_line(extra)}") from None
