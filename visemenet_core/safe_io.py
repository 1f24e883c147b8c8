"""Safe outputs: the one way the core writes a file the user asked for.

Contract:
- `check_output(path, inputs)` runs before any work: it refuses an output that is a folder, whose
  folder is missing or is a file, or that is the same file as one of the inputs (`infer a.wav -o
  a.wav` would replace the recording). `check_out_dir(path)` is the same for an output folder.
- `atomic_write(path)` yields a file object on a temporary file in the output's own folder (same
  file system, so the final `os.replace` is atomic); the old output, if any, is replaced only after
  the whole new one is written and flushed to disk. On any failure (disk full, permission, an
  exception from the caller's writer, kill -9) the old output is untouched and the temporary file
  is removed (kill -9 can leave a hidden `.NAME.*.tmp` beside it, never a half-written NAME).
- Every failure raises OutputError: one line naming the file, the problem and what to do.
"""
from __future__ import annotations

import contextlib
import errno
import json
import os
import stat
import tempfile
from typing import IO, Iterable, Iterator, Optional, Union

PathLike = Union[str, os.PathLike]


class OutputError(OSError):
    """An output that cannot be written safely. str() is the one-line message (names the file)."""

    def __str__(self) -> str:
        return self.args[0] if self.args else "output error"


_HINTS = {
    errno.ENOSPC: "the disk is full; free some space or write to another disk",
    errno.EDQUOT: "the disk quota is used up; free some space or write elsewhere",
    errno.EACCES: "permission denied; choose a folder you can write to",
    errno.EPERM: "not permitted; choose a folder you can write to",
    errno.EROFS: "the file system is read-only; write elsewhere",
    errno.ENOTDIR: "a part of the path is a file, not a folder; fix the path",
    errno.ENOENT: "the folder does not exist; create it first or fix the path",
    errno.EISDIR: "is a folder; give a file name",
    errno.ENAMETOOLONG: "the name is too long; use a shorter one",
}


def describe(path: PathLike, ex: OSError, unchanged: bool = False) -> OutputError:
    """An OSError while writing `path` -> OutputError with one line that says what to do."""
    hint = _HINTS.get(ex.errno) or (ex.strerror or str(ex))
    tail = "; an existing file there is unchanged" if unchanged else ""
    return OutputError(f"{os.fspath(path)}: cannot write ({hint}){tail}")


def _same_file(a: str, b: str) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        # one of them does not exist (yet): compare the resolved names
        return os.path.realpath(a) == os.path.realpath(b)


def check_output(path: PathLike, inputs: Iterable[PathLike] = ()) -> str:
    """Refuse, before any work, an output path that cannot or must not be written. Returns it."""
    path = os.fspath(path)
    if not path:
        raise OutputError("output: empty file name; give a file name")
    if os.path.isdir(path):
        raise OutputError(f"{path}: is a folder; give a file name inside it "
                          f"(or use --out-dir where the command has it)")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.exists(parent):
        raise OutputError(f"{path}: the folder {parent} does not exist; create it first or fix the path")
    if not os.path.isdir(parent):
        raise OutputError(f"{path}: {parent} is a file, not a folder; fix the path")
    if os.path.exists(path) and not stat.S_ISREG(os.stat(path).st_mode):
        raise OutputError(f"{path}: not a regular file (a device, FIFO or socket); give a file name")
    for inp in inputs:
        inp = os.fspath(inp)
        if _same_file(path, inp):
            also = "" if inp == path else f" ({inp})"
            raise OutputError(f"{path}: is also an input{also}; writing it would destroy the "
                              f"input, give another output name")
    return path


def check_out_dir(path: PathLike, create: bool = True) -> str:
    """An output folder: refused if it is a file; created if missing (with `create`). Returns it."""
    path = os.fspath(path)
    if os.path.exists(path) and not os.path.isdir(path):
        raise OutputError(f"{path}: --out-dir is a file, not a folder; give a folder name")
    if create:
        try:
            os.makedirs(path, exist_ok=True)
        except OSError as ex:
            raise describe(path, ex) from None
    return path


@contextlib.contextmanager
def atomic_write(path: PathLike, mode: str = "w", encoding: Optional[str] = "utf-8",
                 newline: Optional[str] = "\n") -> Iterator[IO]:
    """Write `path` all or nothing (see the module docstring). mode: "w" (text) or "wb"."""
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_write: mode must be 'w' or 'wb', got {mode!r}")
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    existed = os.path.exists(path)
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix="." + os.path.basename(path) + ".",
                                   suffix=".tmp")
    except OSError as ex:
        raise describe(path, ex, existed) from None
    try:
        # mkstemp makes the file 0600; an output gets the mode a plain open() would give it
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, (stat.S_IMODE(os.stat(path).st_mode) if existed else 0o666 & ~umask))
        kw = {} if "b" in mode else {"encoding": encoding, "newline": newline}
        with os.fdopen(fd, mode, **kw) as f:
            fd = -1
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        tmp = None
    except OSError as ex:
        if isinstance(ex, OutputError):
            raise
        raise describe(path, ex, existed) from None
    finally:
        if fd >= 0:
            os.close(fd)
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)


def write_text(path: PathLike, text: str) -> None:
    """Write a whole text file atomically (UTF-8, "\\n" line ends)."""
    with atomic_write(path) as f:
        f.write(text)


def check_input_file(path: str, error: type, kind: str, advice: str) -> os.stat_result:
    """The stat of an input that must be a plain file; error(one line naming path) when it is
    missing, unreadable, a folder ("is a folder, not {kind}") or a FIFO/device/socket (which
    would block or never end: "... ; {advice}")."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise error(f"{path}: file not found") from None
    except OSError as ex:
        raise error(f"{path}: cannot read ({ex.strerror})") from None
    if stat.S_ISDIR(st.st_mode):
        raise error(f"{path}: is a folder, not {kind}")
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{path}: not a regular file (a FIFO, device or socket); {advice}")
    return st


def load_json(path: str, error: type):
    """The JSON value of a UTF-8 file; error(f"{path}: not valid JSON (...)") where it is not
    JSON or not UTF-8 (OSError and RecursionError pass through to the caller)."""
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except (json.JSONDecodeError, UnicodeDecodeError) as ex:
        raise error(f"{path}: not valid JSON ({ex})") from None
