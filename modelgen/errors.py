"""The one error type a user sees for a bad model file or bad arguments."""

from __future__ import annotations


def printable(text: object) -> str:
    """``text`` with every character that does not print (a line break of any kind, a tab, a
    terminal's escape) written as its Python escape: part of a message that stays one line
    whatever a file or a name holds.

    Parameters
    ----------
    text : object
        A file name, a key, a message (taken as ``str``).

    Returns
    -------
    str
        The text, printable.
    """
    return "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in str(text))


class ModelError(Exception):
    """A problem with the model file (or the command line), located in the source.

    Printed by the CLI as ``error: FILE:LINE: KEY: message`` with exit status 2, followed by a
    second line ``hint: ...`` when the error knows what to try.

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
    hint : str, optional
        What to try, in one line (the keys to change, say); printed on a line of its own.
    """

    def __init__(
        self, file: str, line: int, key: str, message: str, hint: str | None = None
    ) -> None:
        self.file = file
        self.line = line
        self.key = key
        self.message = " ".join(str(message).split())
        self.hint = None if hint is None else " ".join(str(hint).split())
        super().__init__(self.error_line())

    def error_line(self) -> str:
        """The first line, ``error: FILE:LINE: KEY: message`` (each part :func:`printable`)."""
        return (
            f"error: {printable(self.file)}:{self.line}: {printable(self.key)}: "
            f"{printable(self.message)}"
        )

    def format(self) -> str:
        """What the CLI prints: the error line, then ``hint: ...`` when there is a hint."""
        return self.error_line() + ("" if self.hint is None else f"\nhint: {printable(self.hint)}")


class UsageError(Exception):
    """A problem on the user's side that is not in the model file: a missing tool, a compiler or
    emulator refusing or not finishing the build, a path that cannot be written.

    Printed by the CLI as ``error: MESSAGE`` with exit status 2.

    Parameters
    ----------
    message : str
        What is wrong and, where there is one, what to do about it; whitespace (newlines
        included) is collapsed so that it prints as one line.
    """

    def __init__(self, message: str) -> None:
        self.message = " ".join(str(message).split())
        super().__init__(self.message)

    def format(self) -> str:
        return f"error: {printable(self.message)}"
