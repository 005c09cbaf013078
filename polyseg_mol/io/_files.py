"""Files that appear whole: a finished temporary file moved into place.

A new file gets the permissions the umask gives it; a file that is replaced
keeps its mode; a symlink stays a symlink and its target is replaced.  A
write that fails, or is interrupted, leaves nothing behind.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import stat
from pathlib import Path


def destination(path) -> Path:
    """Where writing ``path`` lands: the file itself, or a symlink's final target."""
    return Path(os.path.realpath(path))


def refuse_directory(path) -> None:
    """Raise ``IsADirectoryError`` naming ``path`` as given when it is (or links to) a directory.

    Called before anything is written: else the failure comes only when
    the finished temporary file is moved onto the directory, and names
    that temporary file.
    """
    if destination(path).is_dir():
        raise IsADirectoryError(f"{str(path)!r} is a directory; give the name of a file to write")


def temporary_beside(path, suffix: str = ".tmp", *, into: list) -> str:
    """A new empty temporary file (mode 0600) in the directory of :func:`destination` ``(path)``.

    Its name is appended to ``into`` before the file exists, so that an
    interrupt at any moment leaves no file that ``into`` does not name.

    Raises
    ------
    IsADirectoryError
        If ``path`` is a directory (:func:`refuse_directory`).
    """
    refuse_directory(path)
    target = destination(path)
    while True:
        into.append(str(target.parent / f".{target.name}.{secrets.token_hex(6)}{suffix}"))
        try:
            os.close(os.open(into[-1], os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
            return into[-1]
        except FileExistsError:
            into.pop()


def publish(tmp, path) -> None:
    """Move the finished ``tmp`` (made 0600 by ``mkstemp``) onto :func:`destination` ``(path)``
    atomically, with the mode of the file it replaces or, for a new file, the umask's."""
    target = destination(path)
    try:
        mode = stat.S_IMODE(os.stat(target).st_mode)
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        mode = 0o666 & ~umask
    os.chmod(tmp, mode)
    os.replace(tmp, target)


@contextlib.contextmanager
def written(path, suffix: str = ".tmp"):
    """Yield a temporary file to write ``path``'s content into; publish it on success, remove it
    on any failure or interruption."""
    temporaries = []
    try:
        tmp = temporary_beside(path, suffix, into=temporaries)
        yield tmp
        publish(tmp, path)
    except BaseException:
        for name in temporaries:
            Path(name).unlink(missing_ok=True)
        raise


def check_writable(path, option: str) -> Path:
    """Check, before any work, that ``path`` can be written as a new file.

    The directory must exist and accept a new file (probed by creating and
    removing a temporary file), and ``path`` must not be a directory or an
    existing read-only file.

    Parameters
    ----------
    path : str or os.PathLike
        The output file.
    option : str
        The option that named it, for the error message (e.g. ``"--out"``).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    ValueError
        Naming ``option`` and the reason.
    """
    path = Path(path)
    parent = path.parent
    if str(path) == "" or path.name in ("", ".", ".."):
        raise ValueError(f"{option}: {str(path)!r} is not a file name")
    if path.is_dir():
        raise ValueError(f"{option}: {str(path)!r} is a directory")
    if not parent.is_dir():
        raise ValueError(f"{option}: directory {str(parent)!r} does not exist")
    if path.exists() and not os.access(path, os.W_OK):
        raise ValueError(f"{option}: {str(path)!r} exists and is read-only")
    probe = []
    try:
        temporary_beside(path, ".probe", into=probe)  # where the write's temporary file will go
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise ValueError(f"{option}: cannot write to directory {str(destination(path).parent)!r} ({reason})") from None
    finally:
        for name in probe:
            Path(name).unlink(missing_ok=True)
    return path
