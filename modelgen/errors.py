"""The one error type a user sees for a bad model file or bad arguments."""

from __future__ import annotations


class ModelError(Exception):
    """A problem with the model file (or the command line), located in the source.

    Printed by the CLI as ``error: FILE:LINE: KEY: message`` with exit status 2.

    Parameters
    ----------
    file : str
        Path of the model file as the user gave it.
    line : int
        1-based line in that file (0 when no line applies).
    key : str
        Dotted key path, e.g. ``control.balance.Q``.
    message : str
        What is wrong, in one line.
    """

    def __init__(self, file: str, line: int, key: str, message: str) -> None:
        self.file = file
        self.line = line
        self.key = key
        self.message = " ".join(str(message).split())
        super().__init__(self.format())

    def format(self) -> str:
        return f"error: {self.file}:{self.line}: {self.key}: {self.message}"
