"""Atomic file writes: a temporary file in the target's directory, renamed into place.

An interrupted or failing write (an exception, SIGINT, a full disk) leaves the previous file
as it was and removes its temporary file; readers never see a half-written file.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import IO, Iterator

__all__ = ["atomic_path", "atomic_open", "atomic_write_text", "check_writable"]


def _new_file_mode(target: Path) -> int:
    """The permission bits of the existing ``target``, or those ``open()`` gives a new file."""
    try:
        return target.stat().st_mode & 0o7777
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path next to ``path``; renamed onto ``path`` when the block succeeds.

    For writers that take a file name (meshio, matplotlib). The temporary name keeps the
    suffix of ``path`` so that writers choosing a format by suffix choose the same one.

    Parameters
    ----------
    path : str or PathLike
        The file to (re)place. Its directory must exist.

    Yields
    ------
    Path
        The temporary file to write.
    """
    target = Path(path)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=f".tmp{target.suffix}")
    os.close(fd)
    try:
        # mkstemp makes the file private (0600): give it the mode a plain open() would
        os.chmod(tmp, _new_file_mode(target))
        yield Path(tmp)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "w", **kwargs) -> Iterator[IO]:
    """``open(path, mode)`` that writes a temporary file and renames it onto ``path`` on success.

    Parameters
    ----------
    path : str or PathLike
    mode : {"w", "wb"}
    **kwargs
        Passed to :func:`open` (``newline``, ``encoding``).
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open writes whole files: mode must be 'w' or 'wb', got {mode!r}")
    with atomic_path(path) as tmp:
        with open(tmp, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """``Path(path).write_text(text)``, atomically; returns the path."""
    with atomic_open(path, "w") as fh:
        fh.write(text)
    return Path(path)


def check_writable(path: str | os.PathLike, *, overwrite: bool = True) -> Path:
    """Check, before any long work, that ``path`` can be written; return it as a Path.

    Parameters
    ----------
    path : str or PathLike
    overwrite : bool
        When False, an existing ``path`` is an error.

    Raises
    ------
    FileExistsError
        ``path`` exists and ``overwrite`` is False.
    OSError
        ``path`` is a directory, or its directory does not exist or is not writable.
    """
    p = Path(path)
    if p.is_dir():
        raise IsADirectoryError(f"{p}: is a directory")
    if p.exists() and not overwrite:
        raise FileExistsError(f"{p}: exists and would be overwritten")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise FileNotFoundError(f"{p}: directory {parent} does not exist")
    # the real test: can a file be created there (permissions, read-only mounts)
    try:
        fd, tmp = tempfile.mkstemp(dir=parent, prefix=f".{p.name}.", suffix=".check")
    except OSError as exc:
        raise PermissionError(f"{p}: cannot write in {parent}: {exc.strerror or exc}") from None
    os.close(fd)
    os.unlink(tmp)
    return p
