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


# Outputs. A folder treespec writes holds MARK, which names the command that wrote it and
# the entries it wrote; a folder is written only when it is new, empty, or marked (and
# then only with force); it never holds an input, and never lies inside an input folder.

MARK = ".treespec-output"
MAX_MARK = 1 * MiB


class OutputError(TreespecError):
    """An output that would replace something treespec did not write, or an input."""


def _inside(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


def _real(path: str | Path) -> Path:
    try:
        return Path(os.path.realpath(path))
    except (OSError, ValueError):
        raise OutputError(f"{printable(path)}: not a path this file system can hold") from None


def _mark(folder: Path) -> dict | None:
    """The folder's mark, or None when it has none (or one that is not treespec's)."""
    import json

    try:
        raw = read_regular(folder / MARK, MAX_MARK, "output mark")
        mark = json.loads(raw.decode("utf-8"))
    except (TreespecError, UnicodeDecodeError, ValueError, RecursionError):
        return None
    if not (isinstance(mark, dict) and isinstance(mark.get("written_by"), str)
            and isinstance(mark.get("files"), list)
            and all(isinstance(f, str) for f in mark["files"])):
        return None
    return mark


def check_output_folder(path: str | Path, writer: str, inputs=(), force: bool = False,
                        also: tuple[str, ...] = ()) -> Path:
    """``path`` (made absolute) when ``writer`` may write the folder: it does not exist,
    is empty, or holds only what treespec wrote there (``force`` to replace that; ``also``:
    names the writer may leave without listing them); and no input lies in it, nor it in
    an input folder. Else an OutputError that says why and what to do."""
    shown = printable(path)
    out = _real(path)
    for item in inputs:
        if item is None:
            continue
        source = _real(item)
        if _inside(source, out):
            raise OutputError(f"{shown}: the output folder holds an input of this command, "
                              f"{printable(item)}; writing there would replace it: choose "
                              "another folder")
        if os.path.isdir(source) and _inside(out, source):
            raise OutputError(f"{shown}: the output folder lies inside the input folder "
                              f"{printable(item)} (its files would be read as inputs next "
                              "time): choose a folder outside it")
    if not os.path.lexists(out):
        return out
    if not os.path.isdir(out):
        raise OutputError(f"{shown}: exists and is not a folder; choose a folder name")
    try:
        entries = sorted(os.listdir(out))
    except OSError as exc:
        raise OutputError(f"{shown}: cannot list the folder: {exc.strerror}") from None
    if not entries:
        return out
    mark = _mark(out)
    if mark is None:
        listed = ", ".join(printable(e) for e in entries[:5]) + (", ..." if len(entries) > 5
                                                                  else "")
        raise OutputError(f"{shown}: the folder is not empty and was not written by treespec "
                          f"(it holds {listed}); treespec writes only into a new or empty "
                          "folder, or one it wrote before: choose another")
    foreign = [e for e in entries
               if e != MARK and e not in mark["files"] and e not in also
               and not (e.startswith(".") and ".part" in e)]  # an interrupted write
    if foreign:
        raise OutputError(f"{shown}: holds {', '.join(printable(e) for e in foreign[:5])}, "
                          f"which {mark['written_by']} did not write there; move it or "
                          "choose another folder")
    if not force:
        raise OutputError(f"{shown}: holds the output of an earlier `{mark['written_by']}`; "
                          "pass --force (force=True) to replace it, or choose another folder")
    return out


def write_mark(folder: str | Path, writer: str) -> None:
    """Record in ``folder`` that ``writer`` wrote what it holds now."""
    import json

    folder = Path(folder)
    entries = sorted(e for e in os.listdir(folder) if e != MARK)
    text = json.dumps({"written_by": writer, "files": entries}, indent=1) + "\n"
    tmp = folder / f".{MARK}.part"
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, folder / MARK)


class OutputFolder:
    """A folder written whole or not at all: files go into a sibling staging folder,
    which replaces the target when the ``with`` block ends without an exception (an
    exception, Ctrl-C included, removes it and leaves the target as it was).

    ``with OutputFolder(out, "treespec compile", inputs, force) as staged: ...``
    """

    def __init__(self, path: str | Path, writer: str, inputs=(), force: bool = False):
        self.target = check_output_folder(path, writer, inputs, force)
        self.writer = writer
        self.staged: Path | None = None

    def __enter__(self) -> Path:
        import tempfile

        parent = self.target.parent
        parent.mkdir(parents=True, exist_ok=True)
        self.staged = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.partial-",
                                            dir=parent))
        return self.staged

    def __exit__(self, kind, exc, tb) -> None:
        import shutil

        staged = self.staged
        assert staged is not None
        if kind is not None:
            shutil.rmtree(staged, ignore_errors=True)
            return
        try:
            write_mark(staged, self.writer)
            self._commit(staged)
        except BaseException:
            shutil.rmtree(staged, ignore_errors=True)
            raise

    def _commit(self, staged: Path) -> None:
        import shutil
        import uuid

        target = self.target
        if not os.path.lexists(target):
            os.rename(staged, target)
            return
        aside = target.with_name(f".{target.name}.old-{uuid.uuid4().hex[:8]}")
        try:
            os.rename(target, aside)  # what treespec wrote there before (checked)
        except OSError:  # the current folder, a mount point: replace entry by entry
            for name in os.listdir(target):
                entry = target / name
                shutil.rmtree(entry) if entry.is_dir() and not entry.is_symlink() \
                    else entry.unlink()
            for name in os.listdir(staged):
                os.replace(staged / name, target / name)
            staged.rmdir()
            return
        os.rename(staged, target)
        shutil.rmtree(aside, ignore_errors=True)


def check_output_file(path: str | Path, inputs=()) -> Path:
    """``path`` when writing it replaces no input (a file given to this command)."""
    out = _real(path)
    for item in inputs:
        if item is not None and _real(item) == out:
            raise OutputError(f"{printable(path)}: is an input of this command; writing it "
                              "would replace it: choose another file name")
    if os.path.isdir(out):
        raise OutputError(f"{printable(path)}: is a folder; give a file name")
    return out


def write_file(path: str | Path, data: bytes | str, inputs=()) -> Path:
    """Write ``data`` to ``path`` whole or not at all (a temporary name, then a rename),
    refusing to replace an input."""
    out = check_output_file(path, inputs)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.part-{os.getpid()}")
    try:
        if isinstance(data, str):
            tmp.write_text(data, encoding="utf-8")
        else:
            tmp.write_bytes(data)
        os.replace(tmp, out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return Path(path)
