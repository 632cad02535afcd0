"""Checking the files read (existence and size, before parsing) and writing outputs safely:
atomic, concurrent-safe, never over an input, one-line errors naming the path (bpy-free). The one
place the command line's writes go through."""

from __future__ import annotations

import errno
import os
import shutil
import tempfile
from pathlib import Path


def check_input_file(path: os.PathLike | str, what: str, max_bytes: int) -> Path:
    """``path`` as a Path once it is a regular file of at most ``max_bytes`` bytes; else a
    ValueError naming the path and ``what`` it should be ("mesh file", "landmark file", ...). The
    one size-and-existence check of the files the runtime reads, made before anything is parsed."""
    p = Path(path)
    a = "an" if what[:1].lower() in "aeiou" else "a"
    if p.is_dir():
        raise ValueError(f"{p}: is a directory, not {a} {what}")
    if not p.is_file():
        raise ValueError(f"{p}: no such {what}")
    size = p.stat().st_size
    if size > max_bytes:
        raise ValueError(f"{p}: {size} bytes is too large for {a} {what} (at most {max_bytes})")
    return p


class OutputError(OSError):
    """An output that cannot or must not be written; the message names it and says why."""


def _why(exc: OSError) -> str:
    if exc.errno == errno.ENOSPC:
        return "no space left on the device"
    if exc.errno == errno.EXDEV:
        return "it is on another file system than its temporary file"
    return exc.strerror or str(exc)


def check_not_input(out: Path, inputs) -> None:
    """Refuse an output that is one of the inputs (the same file, through links too)."""
    for i in inputs or ():
        if i is None:
            continue
        try:
            same = os.path.samefile(out, i)
        except OSError:
            same = os.path.realpath(out) == os.path.realpath(i)
        if same:
            raise OutputError(f"{out}: is also an input ({i}); choose another output")


def resolve_output(path: os.PathLike | str) -> Path:
    """The file to write for ``path``: a symbolic link's target (a dangling link is refused, so
    nothing is created where the link points), else the path."""
    p = Path(path)
    if p.is_symlink():
        target = p.resolve()
        if not target.exists() and not target.parent.is_dir():
            raise OutputError(f"{p}: is a link to {target}, whose folder does not exist")
        return target
    return p


def write_text(path: os.PathLike | str, text: str, inputs=(), make_parents: bool = True) -> None:
    """Write a text file atomically: a uniquely named temporary file beside it, then renamed, so
    concurrent writers never share a temporary and the last one wins. A link is followed; a
    device or pipe (/dev/null, /dev/stdout) is written directly, never replaced."""
    write_bytes(path, text.encode("utf-8"), inputs, make_parents)


def write_bytes(path: os.PathLike | str, data: bytes, inputs=(), make_parents: bool = True) -> None:
    p = resolve_output(path)
    check_not_input(p, inputs)
    if p.exists() and not p.is_file() and not p.is_dir():  # a device or a pipe
        try:
            with open(p, "wb") as f:
                f.write(data)
        except OSError as exc:
            raise OutputError(f"{p}: cannot write ({_why(exc)})") from None
        return
    if p.is_dir():
        raise OutputError(f"{p}: is a directory")
    try:
        if make_parents:
            p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".tmp-{p.name}-", dir=p.parent)
    except OSError as exc:
        raise OutputError(f"{p}: cannot write ({_why(exc)})") from None
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, p)
    except OSError as exc:
        _unlink(tmp)
        raise OutputError(f"{p}: cannot write ({_why(exc)})") from None
    except BaseException:
        _unlink(tmp)
        raise


def _unlink(p) -> None:
    try:
        os.unlink(p)
    except OSError:
        pass


def write_dir(out: os.PathLike | str, files: dict, inputs=()) -> None:
    """Write several files into the folder ``out``: all of them into a temporary folder inside
    ``out`` first (same file system, so it works on a mount point too), then each renamed into
    place. Every target is checked before anything is moved, so a failure leaves ``out`` as it
    was. Values are text, bytes, or a function writing to a given path; functions run in order
    (a report written last can time the others)."""
    out = resolve_output(out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a directory")
    for name in files:
        rel = Path(name)
        if rel.is_absolute() or ".." in rel.parts or not rel.parts:
            raise OutputError(f"{out / name}: output name leaves the output directory")
        target = out / name
        check_not_input(target, inputs)
        if target.is_dir():
            raise OutputError(f"{target}: is a directory; remove it or choose another --out")
        if target.is_symlink() or (target.exists() and not target.is_file()):
            raise OutputError(f"{target}: is not a regular file; remove it or choose another --out")
    try:
        out.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".facesketch-", dir=out))
    except OSError as exc:
        raise OutputError(f"{out}: cannot write the output directory ({_why(exc)})") from None
    try:
        for name, data in files.items():
            target = tmp / name
            try:
                target.parent.mkdir(parents=True, exist_ok=True)  # parts/...
                if isinstance(data, str):
                    target.write_text(data, encoding="utf-8")
                elif isinstance(data, (bytes, bytearray)):
                    target.write_bytes(data)
                else:
                    data(target)
            except OSError as exc:
                raise OutputError(f"{out / name}: cannot write ({_why(exc)})") from None
        for name in files:
            try:
                (out / name).parent.mkdir(parents=True, exist_ok=True)
                os.replace(tmp / name, out / name)
            except OSError as exc:
                raise OutputError(f"{out / name}: cannot write ({_why(exc)})") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
