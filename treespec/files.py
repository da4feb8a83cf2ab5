"""Opening the files treespec reads: regular files only, each within a size bound.

Every file a user names (a spec and its includes, a URDF, weights, demonstrations, a
saved policy's files, a training checkpoint) is opened here. A FIFO, a device, a socket
or a folder is refused before anything is read from it (it is opened with
``O_NONBLOCK``, so opening a FIFO without a writer does not wait, and checked with
``fstat`` on the open descriptor, so what is checked is what is read); a file whose size
is over its bound is refused by its size, before it is read (a sparse file of tens of
GiB costs nothing). The bounds are documented in docs/safety.md.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import BinaryIO

from .errors import TreespecError

MiB = 1 << 20

_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))


def _kind(mode: int) -> str:
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def printable(path: str | Path) -> str:
    """A path as text for a message (surrogates and control characters escaped)."""
    text = str(path)
    return text if text.isprintable() else ascii(text)[1:-1]


def open_regular(path: str | Path, limit: int, what: str,
                 error: type[TreespecError] = TreespecError) -> BinaryIO:
    """``path`` opened for reading in binary, when it is a regular file of at most
    ``limit`` bytes; else ``error`` naming the path, what it is, and the bound."""
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        reason = "no such file" if isinstance(exc, FileNotFoundError) else exc.strerror
        raise error(f"{printable(path)}: cannot read the {what}: {reason}") from None
    except ValueError:  # a NUL, or a character the file system cannot encode
        raise error(f"{printable(path)}: cannot read the {what}: the path holds a NUL or "
                    "a character the file system cannot encode") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise error(f"{printable(path)}: the {what} must be a regular file; this is "
                        f"{_kind(st.st_mode)}")
        if st.st_size > limit:
            raise error(f"{printable(path)}: {st.st_size} bytes; treespec reads {what} files "
                        f"up to {limit} bytes ({limit / MiB:g} MiB)")
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_regular(path: str | Path, limit: int, what: str,
                 error: type[TreespecError] = TreespecError) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes (see :func:`open_regular`);
    a file that grows past the bound while it is read is refused too."""
    with open_regular(path, limit, what, error) as fh:
        data = fh.read(limit + 1)
    if len(data) > limit:
        raise error(f"{printable(path)}: more than {limit} bytes; treespec reads {what} "
                    f"files up to {limit} bytes")
    return data


def check_regular(path: str | Path, limit: int, what: str,
                  error: type[TreespecError] = TreespecError) -> Path:
    """``path`` when it is a regular file within ``limit`` bytes, for a library that opens
    the file itself (safetensors, Pinocchio's mesh loader)."""
    open_regular(path, limit, what, error).close()
    return Path(path)
