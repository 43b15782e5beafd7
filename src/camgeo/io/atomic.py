"""Atomic file writes: write a temporary file beside the target, then rename it over.

Every writer of files in camgeo goes through :func:`atomic_write`, so that a
crash, an exception or a full disk in the middle of a write never leaves a
half-written file behind: readers see either the old
file or the whole new one. The rename is :func:`os.replace`, which is atomic
when source and target lie on the same file system, hence the temporary file
in the target's own folder.
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from camgeo._validation import check_choice

__all__ = ["atomic_write", "write_text_atomic", "write_bytes_atomic"]

_MODES = ("w", "wt", "wb")


def _target(path: Any) -> Path:
    if not isinstance(path, str | os.PathLike):
        raise TypeError(f"path must be a str or os.PathLike; got {type(path).__name__}")
    # Follow a symlink so that the file it points to is replaced, not the link.
    target = Path(os.path.realpath(os.fspath(path)))
    if target.is_dir():
        raise IsADirectoryError(f"path must be a file, not a folder; got {os.fspath(path)}")
    return target


def _umask() -> int:
    # os.umask can only be read by setting it; /proc avoids that race on Linux.
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _fsync_folder(folder: Path) -> None:
    # Makes the rename itself durable; not possible (nor needed) on Windows.
    if os.name != "posix":
        return
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _naming(error: OSError, path: Any, temporary: str | None = None) -> OSError:
    """``error`` naming the target ``path`` where it named the temporary file or no file.

    An error about another file (one the caller's block opened) is left alone.
    """
    if error.errno is None or error.filename not in (None, temporary):
        return error
    try:
        return type(error)(error.errno, error.strerror, os.fspath(path))
    except Exception:  # a subclass with another constructor: keep it as it is
        return error


@contextlib.contextmanager
def atomic_write(
    path: str | os.PathLike,
    mode: str = "w",
    *,
    encoding: str | None = None,
    newline: str | None = None,
) -> Iterator[IO[Any]]:
    """Open ``path`` for writing so that it is replaced only if the block succeeds.

    The block writes to a temporary file in the same folder; on success the
    file is flushed, fsynced and renamed over ``path`` with :func:`os.replace`.
    On an exception (``KeyboardInterrupt`` included) the temporary file is
    removed, ``path`` is left as it was, and the exception propagates.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write. Its folder must exist. A symlink is followed: the
        file it points to is replaced. An existing file keeps its permission
        bits; a new one gets the usual ``0o666`` less the umask.
    mode : {"w", "wt", "wb"}
        Text (``"w"``, ``"wt"``) or binary (``"wb"``).
    encoding : str, optional
        Text mode only; UTF-8 by default (not the locale's encoding).
    newline : str, optional
        Text mode only; as for :func:`open`.

    Yields
    ------
    file : file object
        Text or binary, as ``mode`` says. Anything that takes a file object
        writes through it: ``json.dump``, ``numpy.save``, matplotlib's
        ``Figure.savefig(file, format="png")``.

    Raises
    ------
    ValueError
        If ``mode`` is not one of the above, or ``encoding`` or ``newline``
        is given in binary mode.
    TypeError
        If ``path`` is not a str or path.
    OSError
        If the folder does not exist (``FileNotFoundError``) or is not
        writable, the disk is full, or ``path`` is a folder
        (``IsADirectoryError``); the error's ``filename`` is ``path`` (never
        the temporary file), so its message names the target.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     with atomic_write(Path(folder) / "notes.txt") as file:
    ...         _ = file.write("camera 1\\n")
    ...     print((Path(folder) / "notes.txt").read_text(), end="")
    camera 1
    """
    check_choice("mode", mode, _MODES)
    binary = mode == "wb"
    if binary and (encoding is not None or newline is not None):
        raise ValueError(f"encoding and newline must be None in binary mode; got mode {mode!r}")
    target = _target(path)
    if not target.parent.is_dir():
        raise FileNotFoundError(
            errno.ENOENT, f"No such folder to write into: {target.parent}", os.fspath(path)
        )
    existing = target.stat().st_mode & 0o7777 if target.exists() else None
    try:
        fd, temporary = tempfile.mkstemp(
            dir=target.parent, prefix=f".{target.name}.", suffix=".tmp"
        )
    except OSError as error:
        named = _naming(error, path, error.filename)
        if named is error:
            raise
        raise named from error
    try:
        if binary:
            file = os.fdopen(fd, "wb")
        else:
            file = os.fdopen(fd, "w", encoding=encoding or "utf-8", newline=newline)
    except BaseException:
        os.close(fd)
        os.unlink(temporary)
        raise
    try:
        with file:
            yield file
            file.flush()
            os.fsync(file.fileno())
        os.chmod(temporary, existing if existing is not None else 0o666 & ~_umask())
        os.replace(temporary, target)
    except BaseException as error:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(temporary)
        named = _naming(error, path, temporary) if isinstance(error, OSError) else error
        if named is error:
            raise
        raise named from error
    _fsync_folder(target.parent)


def write_text_atomic(
    path: str | os.PathLike, text: str, *, encoding: str = "utf-8", newline: str | None = None
) -> Path:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_write`); return the path.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     print(write_text_atomic(Path(folder) / "a.txt", "hello").read_text())
    hello
    """
    if not isinstance(text, str):
        raise TypeError(f"text must be a str; got {type(text).__name__}")
    with atomic_write(path, "w", encoding=encoding, newline=newline) as file:
        file.write(text)
    return Path(path)


def write_bytes_atomic(path: str | os.PathLike, data: bytes | bytearray | memoryview) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_write`); return the path.

    ``data`` is anything that supports the buffer protocol, e.g. the array
    that ``cv2.imencode(".png", image)`` returns.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     print(write_bytes_atomic(Path(folder) / "a.bin", b"\\x00\\x01").read_bytes())
    b'\\x00\\x01'
    """
    if isinstance(data, str):
        raise TypeError("data must be bytes-like; got str (use write_text_atomic)")
    with atomic_write(path, "wb") as file:
        file.write(data)
    return Path(path)
