"""Every output file of modelgen is written here: whole or not at all, never through a symbolic
link, never outside its folder (docs/cli.md#what-a-command-writes).

* :func:`write_file` writes one file: to a temporary name in its folder (created exclusively,
  never through a link), flushed to the disk, then renamed over the destination. A kill or a
  full disk at any moment leaves the previous file whole; a symbolic link at the destination is
  replaced, never followed.
* :func:`write_folder` writes the folder of one run (``derive``'s ``OUT/<name>/``): the whole new
  folder is built beside the old one, in a hidden temporary folder of the same parent, and the
  two are swapped in one step (Linux ``renameat2(RENAME_EXCHANGE)``); the old one is then
  deleted. A kill at any moment leaves the whole old folder or the whole new one, never a mix,
  and no file of an older run stays beside the new ones.
* :func:`save_figure` renders a Matplotlib figure into memory and writes it by :func:`write_file`.

A write is given the folder it must stay in, its ``root`` (the folder the user named, which may
itself be a link): every folder between the root and the file is made here and opened without
following links, so a symbolic link among them is refused (:class:`LinkRefused`) and nothing
lands outside the root. Any failure is a :class:`CannotWrite` naming the path it was writing.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import io
import os
import secrets
import shutil
import stat
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

#: ``renameat2``'s flag that swaps the two names (linux/fs.h)
RENAME_EXCHANGE = 2
#: the errors of ``renameat2`` that mean "not here" (an old kernel or C library, a file system
#: without the exchange): the folder is swapped by two renames instead (:func:`swap_folders`)
NO_EXCHANGE = frozenset({errno.ENOSYS, errno.EINVAL, errno.ENOTSUP})
_DIR_FLAGS = os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW | os.O_CLOEXEC
_NEW_FLAGS = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC


class CannotWrite(OSError):
    """An output could not be written: ``filename`` the path being written (a file or a
    folder), ``strerror`` why."""


class LinkRefused(CannotWrite):
    """A folder on the way to an output is a symbolic link: refused, so that nothing is written
    outside the output folder."""


@contextlib.contextmanager
def _writing(path: Path | str) -> Iterator[None]:
    """Turn a failed system call into a :class:`CannotWrite` of ``path``."""
    try:
        yield
    except CannotWrite:
        raise
    except OSError as exc:
        raise CannotWrite(exc.errno or errno.EIO, exc.strerror or str(exc), str(path)) from exc


def _plain_name(name: str, path: Path) -> str:
    if name in ("", ".", "..") or "/" in name or "\0" in name:
        raise CannotWrite(errno.EINVAL, "not a plain file name", str(path))
    return name


def _open_folder(folder: Path, root: Path, mode: int = 0o777) -> int:
    """A descriptor of ``folder`` (``root`` or a folder inside it), each missing folder made;
    ``root`` is made with its parents like ``mkdir -p``, the folders below it are opened
    without following a link.

    Raises
    ------
    LinkRefused
        When a folder below ``root`` is a symbolic link.
    CannotWrite
        When a folder cannot be made or opened, or ``folder`` is not inside ``root``.
    """
    parts = _below(folder, root)
    with _writing(root):
        with contextlib.suppress(FileExistsError):  # a file there: ENOTDIR below
            root.mkdir(mode=mode, parents=True, exist_ok=True)
        fd = os.open(root, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    here = root
    for part in parts:
        here = here / part
        fd = _enter(fd, part, here, mode)  # closes the fd it is given, also on failure
    return fd


def _below(folder: Path, root: Path) -> tuple[str, ...]:
    """The names of the folders from ``root`` down to ``folder``."""
    try:
        parts = folder.relative_to(root).parts
    except ValueError:
        raise CannotWrite(errno.EINVAL, f"not inside {root}", str(folder)) from None
    for part in parts:
        _plain_name(part, folder)
    return parts


def _enter(fd: int, name: str, path: Path, mode: int) -> int:
    """The descriptor of the folder ``name`` in the folder ``fd`` (made when missing, refused
    when a link); ``fd`` is closed."""
    try:
        with _writing(path):
            with contextlib.suppress(FileExistsError):
                os.mkdir(name, mode, dir_fd=fd)
            try:
                return os.open(name, _DIR_FLAGS, dir_fd=fd)
            except OSError as exc:
                if exc.errno in (errno.ELOOP, errno.ENOTDIR) and _is_link(fd, name):
                    raise LinkRefused(
                        errno.ELOOP,
                        "a symbolic link: output is never written through one (remove it)",
                        str(path),
                    ) from None
                raise
    finally:
        os.close(fd)


def _is_link(fd: int, name: str) -> bool:
    try:
        return stat.S_ISLNK(os.lstat(name, dir_fd=fd).st_mode)
    except OSError:
        return False


def _write_at(fd: int, name: str, data: bytes, mode: int) -> None:
    """Write ``data`` to ``name`` in the folder ``fd``: a fresh temporary file, flushed, then
    renamed over ``name`` (a link there is replaced, not followed); the temporary file is
    removed on failure."""
    tmp = f".{name[:200]}.{secrets.token_hex(4)}.tmp"
    out = os.open(tmp, _NEW_FLAGS, mode, dir_fd=fd)
    try:
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(out, view) :]
            os.fsync(out)
        finally:
            os.close(out)
        os.replace(tmp, name, src_dir_fd=fd, dst_dir_fd=fd)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp, dir_fd=fd)
        raise


def _bytes(data: str | bytes) -> bytes:
    return data.encode("utf-8") if isinstance(data, str) else data


def check_writable(folder: Path | str) -> None:
    """Raise unless ``folder`` can be written: made in the nearest folder above it that exists
    (probed by making and removing a hidden folder there; nothing is left).

    Raises
    ------
    CannotWrite
        Naming ``folder``, with the system's reason (a file on the way, no permission, a
        read-only file system).
    """
    here = Path(folder)
    while not here.exists() and here != here.parent:
        here = here.parent
    with _writing(folder):
        if not here.is_dir():
            raise NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR))
        os.rmdir(tempfile.mkdtemp(prefix=".modelgen-probe-", dir=here))


def make_folder(folder: Path | str, root: Path | str | None = None, private: bool = False) -> Path:
    """Make ``folder`` (and the folders up to it) inside ``root`` (default: ``folder`` itself);
    ``private``: mode 0o700.

    Raises
    ------
    CannotWrite
        As :func:`_open_folder`; :class:`LinkRefused` for a link below ``root``.
    """
    folder = Path(folder)
    os.close(_open_folder(folder, Path(root or folder), 0o700 if private else 0o777))
    return folder


def write_file(
    path: Path | str, data: str | bytes, root: Path | str | None = None, private: bool = False
) -> Path:
    """Write ``data`` (text as UTF-8) to ``path`` atomically (module docstring), the folders up
    to it made inside ``root`` (default: the file's folder).

    Parameters
    ----------
    path : Path or str
        The file.
    data : str or bytes
        Its whole content.
    root : Path or str, optional
        The output folder the file must stay in.
    private : bool, optional
        The file readable by the user alone (0o600) and the folders made 0o700; otherwise the
        usual modes less the umask.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    CannotWrite
        When it cannot be written (the previous file, if any, is left whole);
        :class:`LinkRefused` for a link among the folders below ``root``.
    """
    path = Path(path)
    name = _plain_name(path.name, path)
    fd = _open_folder(path.parent, Path(root or path.parent), 0o700 if private else 0o777)
    try:
        with _writing(path):
            _write_at(fd, name, _bytes(data), 0o600 if private else 0o666)
            os.fsync(fd)
    finally:
        os.close(fd)
    return path


def save_figure(fig: Any, path: Path | str, root: Path | str | None = None, **kwargs: Any) -> Path:
    """``fig.savefig`` (Matplotlib) into memory, in the format of ``path``'s suffix, then
    :func:`write_file`; ``kwargs`` go to ``savefig``."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format=Path(path).suffix.lstrip(".") or "png", **kwargs)
    return write_file(path, buffer.getvalue(), root)


def write_folder(folder: Path | str, files: Mapping[str, str | bytes], root: Path | str) -> Path:
    """Make ``folder`` (a folder inside ``root``) hold ``files`` and nothing else, swapped in
    whole (module docstring). A file whose content is unchanged keeps its modification time.
    Concurrent writers of one folder take turns (a lock on its parent).

    Parameters
    ----------
    folder : Path or str
        The folder of the run.
    files : mapping of str to str or bytes
        File name (a plain name) to content.
    root : Path or str
        The output folder ``folder`` must stay in.

    Returns
    -------
    Path
        ``folder``.

    Raises
    ------
    CannotWrite
        When it cannot be written (the old folder, if any, is left whole); :class:`LinkRefused`
        when ``folder`` or a folder above it below ``root`` is a symbolic link.
    """
    folder = Path(folder)
    name = _plain_name(folder.name, folder)
    for file in files:
        _plain_name(file, folder / file)
    parent = _open_folder(folder.parent, Path(root))
    try:
        with _writing(folder):
            fcntl.flock(parent, fcntl.LOCK_EX)
            _remove_leftovers(parent, name)
            old = _old_folder(parent, name, folder)
            try:
                new = _new_folder(parent, name, files, old)
            finally:
                if old is not None:
                    os.close(old)
            try:
                swap_folders(parent, new, name)
            except BaseException:
                with contextlib.suppress(OSError):
                    shutil.rmtree(new, dir_fd=parent)
                raise
            os.fsync(parent)
    finally:
        os.close(parent)  # and the lock with it
    return folder


def _hidden(name: str, what: str) -> str:
    return f".{name}.{what}-{secrets.token_hex(4)}"


def _remove_leftovers(parent: int, name: str) -> None:
    """Delete the temporary folders of ``name`` that a killed run left (the lock is held: no
    live run owns one)."""
    for entry in os.listdir(parent):
        if not entry.startswith((f".{name}.new-", f".{name}.old-")):
            continue
        if stat.S_ISDIR(os.lstat(entry, dir_fd=parent).st_mode):
            shutil.rmtree(entry, dir_fd=parent)  # never follows a link
        else:
            os.unlink(entry, dir_fd=parent)


def _old_folder(parent: int, name: str, folder: Path) -> int | None:
    """A descriptor of the current folder ``name`` (None when there is none)."""
    return _enter(os.dup(parent), name, folder, 0o777) if _exists(parent, name) else None


def _exists(parent: int, name: str) -> bool:
    try:
        os.lstat(name, dir_fd=parent)
    except FileNotFoundError:
        return False
    return True


def _new_folder(parent: int, name: str, files: Mapping[str, str | bytes], old: int | None) -> str:
    """The hidden folder beside ``name`` that holds ``files``, flushed; its name."""
    new = _hidden(name, "new")
    os.mkdir(new, 0o777, dir_fd=parent)
    try:
        fd = os.open(new, _DIR_FLAGS, dir_fd=parent)
        try:
            for file, data in sorted(files.items()):
                content = _bytes(data)
                _write_at(fd, file, content, 0o666)
                if old is not None:
                    _keep_time(old, fd, file, content)
            os.fsync(fd)
        finally:
            os.close(fd)
    except BaseException:
        with contextlib.suppress(OSError):
            shutil.rmtree(new, dir_fd=parent)
        raise
    return new


def _keep_time(old: int, new: int, file: str, content: bytes) -> None:
    """Give the new ``file`` the old one's times when its content is the same."""
    try:
        fd = os.open(file, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC, dir_fd=old)
    except OSError:
        return
    with os.fdopen(fd, "rb") as f:
        same = f.read(len(content) + 1) == content
        st = os.fstat(f.fileno())
    if same:
        os.utime(file, ns=(st.st_atime_ns, st.st_mtime_ns), dir_fd=new)


def _exchange(parent: int, a: str, b: str) -> int:
    """``renameat2(parent, a, parent, b, RENAME_EXCHANGE)``: 0, or the error number (ENOSYS
    when the C library has no ``renameat2``)."""
    libc = ctypes.CDLL(None, use_errno=True)
    call = getattr(libc, "renameat2", None)
    if call is None:
        return errno.ENOSYS
    call.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    call.restype = ctypes.c_int
    if call(parent, os.fsencode(a), parent, os.fsencode(b), RENAME_EXCHANGE) == 0:
        return 0
    return ctypes.get_errno()


def swap_folders(parent: int, new: str, name: str) -> None:
    """Put the folder ``new`` at ``name`` (both in the folder ``parent``) and delete what was
    there.

    With an existing ``name``, the two are exchanged in one step by ``renameat2``. Where that
    call is not available (:data:`NO_EXCHANGE`: an old kernel or C library, another system, a
    file system without it) the old folder is renamed aside to a hidden name first and the new
    one renamed in after: a kill between the two leaves no ``name`` for that instant, with the
    old run whole in the hidden folder (deleted by the next write of ``name``).
    """
    if not _exists(parent, name):
        os.rename(new, name, src_dir_fd=parent, dst_dir_fd=parent)
        return
    err = _exchange(parent, new, name)
    if err == 0:
        shutil.rmtree(new, dir_fd=parent)
        return
    if err not in NO_EXCHANGE:
        raise OSError(err, os.strerror(err))
    aside = _hidden(name, "old")
    os.rename(name, aside, src_dir_fd=parent, dst_dir_fd=parent)
    try:
        os.rename(new, name, src_dir_fd=parent, dst_dir_fd=parent)
    except BaseException:
        os.rename(aside, name, src_dir_fd=parent, dst_dir_fd=parent)
        raise
    shutil.rmtree(aside, dir_fd=parent)
