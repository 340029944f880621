"""Atomic writes: a temp file (or folder) beside the target, fsync, then ``os.replace`` — readers see the
old content or the new, never a torn one, and a failed write leaves no temp behind.

    with atomic.target(path) as tmp:     # tmp: an empty file beside path
        write_something(tmp)             # any writer that opens the path itself (OCP, plyfile, PIL)
    with atomic.target_dir(folder) as tmp:
        fill(tmp)                        # the folder replaces ``folder`` as a whole (``replace_dir``)

Temps are created with the modes a plain ``open``/``mkdir`` gives (0666 / 0777 less the umask), not
``mkstemp``'s 0600 or ``mkdtemp``'s 0700, which a rename would keep: outputs, run dirs and cache entries
follow the user's umask, so a teammate, a web server or a cluster job can read them.
"""

from __future__ import annotations

import os
import secrets
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

_TRIES = 100  # temp names tried before giving up (each is 32 random bits: a clash is already rare)


def _temp_name(path: Path, tag: str, suffix: str) -> Path:
    return path.parent / f".{path.name}.{tag}{secrets.token_hex(4)}{suffix}"


def _new_file(path: Path, suffix: str) -> Path:
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
    for _ in range(_TRIES):
        tmp = _temp_name(path, "", suffix)
        try:
            os.close(os.open(tmp, flags, 0o666))  # the umask applies, as for open(path, "w")
        except FileExistsError:
            continue
        return tmp
    raise FileExistsError(f"{path.parent}: no free temp name for '{path.name}' after {_TRIES} tries")


def temp_dir(parent: str | Path, prefix: str = ".tmp-") -> Path:
    """A new empty folder in ``parent`` (same file system as its siblings), mode 0777 less the umask."""
    parent = Path(parent)
    for _ in range(_TRIES):
        tmp = parent / f"{prefix}{secrets.token_hex(4)}"
        try:
            os.mkdir(tmp, 0o777)
        except FileExistsError:
            continue
        return tmp
    raise FileExistsError(f"{parent}: no free temp folder name after {_TRIES} tries")


def _fsync(path: Path) -> None:
    with open(path, "rb") as f:
        os.fsync(f.fileno())


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        try:
            os.unlink(path)
        except FileNotFoundError:
            pass


@contextmanager
def target(path: str | Path, *, fsync: bool = True, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield an empty temp file beside ``path``; on a clean exit fsync it and rename it onto ``path``.

    On an exception (also one raised by the caller to refuse what it wrote) the temp is removed and
    ``path`` is untouched. fsync=False for records that need no durability across a power cut (run.json,
    reports): the rename is still atomic. suffix: the temp's extension, for writers that pick a format
    by it (``.tmp.glb``).
    """
    path = Path(path)
    tmp = _new_file(path, suffix)
    done = False
    try:
        yield tmp
        if fsync:
            _fsync(tmp)
        os.replace(tmp, path)
        done = True
    finally:
        if not done:
            _remove(tmp)


def replace_dir(src: str | Path, dst: str | Path) -> None:
    """Move the folder ``src`` onto ``dst``, replacing a folder there: the old one is renamed aside, the new
    one renamed in, then the old one removed. A reader sees the old folder or the new one, each whole (or,
    between the two renames, none)."""
    src, dst = Path(src), Path(dst)
    if not (dst.exists() or dst.is_symlink()):
        os.replace(src, dst)
        return
    old = _temp_name(dst, "old-", "")
    os.replace(dst, old)
    try:
        os.replace(src, dst)
    except OSError:
        os.replace(old, dst)  # put the old folder back
        raise
    _remove(old)


@contextmanager
def target_dir(path: str | Path) -> Iterator[Path]:
    """Yield an empty temp folder beside ``path``; on a clean exit it replaces ``path`` (``replace_dir``),
    on an exception it is removed and ``path`` is untouched."""
    path = Path(path)
    tmp = temp_dir(path.parent, f".{path.name}.")
    done = False
    try:
        yield tmp
        replace_dir(tmp, path)
        done = True
    finally:
        if not done:
            _remove(tmp)


def write_bytes(path: str | Path, data: bytes, *, fsync: bool = True) -> None:
    with target(path, fsync=fsync) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)


def write_text(path: str | Path, text: str, *, fsync: bool = True) -> None:
    write_bytes(path, text.encode(), fsync=fsync)
