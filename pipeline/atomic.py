"""Atomic file output: nothing half-written is ever visible under its final name.

Every writer goes through a temporary file in the destination directory, flushed and fsynced,
then `os.replace`d into place (atomic on POSIX within one file system). Temporary names start
with `.walkcap-tmp-` so that a run can sweep the leftovers of a killed predecessor.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

TMP_PREFIX = ".walkcap-tmp-"


def fsync_dir(directory: Path) -> None:
    """Make a rename in `directory` durable (best effort: a directory that cannot be opened is skipped)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(final: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path next to `final`; on success move it into place.

    The temporary keeps `final`'s suffix, so writers that pick a format by extension
    (USD, OpenImageIO, PyAV) behave as they would for the final name. On an exception the
    temporary is removed and `final` is left as it was.
    """
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=TMP_PREFIX, suffix=final.suffix, dir=final.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    tmp.unlink()  # writers such as Sdf.Layer.Export refuse or misbehave on an existing file
    try:
        yield tmp
        if not tmp.exists():
            raise FileNotFoundError(f"writer produced no file for {final}")
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, final)
        fsync_dir(final.parent)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_bytes(final: str | os.PathLike, data: bytes) -> None:
    """Write `data` to `final` atomically."""
    with atomic_path(final) as tmp:
        tmp.write_bytes(data)


def write_text(final: str | os.PathLike, text: str) -> None:
    """Write UTF-8 `text` to `final` atomically."""
    write_bytes(final, text.encode("utf-8"))


@contextlib.contextmanager
def atomic_dir(final: str | os.PathLike) -> Iterator[Path]:
    """Yield an empty staging directory; on success it replaces `final` as a whole.

    An existing `final` is moved aside and deleted only after the new one is in place, so a
    crash leaves either the old directory or the new one (plus a stray `.walkcap-tmp-*`
    sibling that the next run sweeps), never a mix.
    """
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=TMP_PREFIX, dir=final.parent))
    # mkdtemp makes the directory 0700; the output should have the usual permissions.
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(staging, 0o777 & ~umask)
    try:
        yield staging
        old = None
        if final.exists():
            old = Path(tempfile.mkdtemp(prefix=TMP_PREFIX, dir=final.parent))
            os.rmdir(old)
            os.replace(final, old)
        os.replace(staging, final)
        fsync_dir(final.parent)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)


def sweep_leftovers(directory: str | os.PathLike) -> int:
    """Remove `.walkcap-tmp-*` files and folders left in `directory` by a killed run."""
    directory = Path(directory)
    count = 0
    if not directory.is_dir():
        return 0
    for entry in directory.iterdir():
        if entry.name.startswith(TMP_PREFIX):
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry, ignore_errors=True)
            else:
                entry.unlink(missing_ok=True)
            count += 1
    return count
