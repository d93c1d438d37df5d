"""Whole-file writes that never leave a half-written file: ``atomic_path`` and friends.

``atomic_path(path)`` yields a temporary path in the same folder (so the final rename stays
on one file system); when the block ends without an exception the temporary file gets the
mode a newly created file would get (``0o666 & ~umask``, not mkstemp's 0600) and replaces
``path`` with ``os.replace``; on any exception (Ctrl-C included) it is removed and ``path``
is left as it was. The temporary name keeps the final suffix (``.a.mp4.x8k2.part.mp4``) for
writers that choose a format by it (ffmpeg).

The sweep's results CSV is not written this way: it is appended to row by row, so that a
killed sweep keeps its finished rows (``stitchsim.sweep.table``).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def current_umask() -> int:
    """The process's file-creation mask (read by setting and restoring it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary file next to ``path`` to write into; it becomes ``path`` on success.

    Args:
        path: the file to write; its folder must exist.

    Yields:
        The temporary file's path (same folder, same final suffix).
    """
    path = Path(path)
    handle, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".part{path.suffix}",
                                    dir=path.parent)
    os.close(handle)
    temporary = Path(name)
    try:
        yield temporary
        os.chmod(temporary, 0o666 & ~current_umask())
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see ``atomic_path``); returns the path.

    Args:
        path: the file to write.
        data: its whole content.

    Returns:
        ``path`` as a ``Path``.
    """
    with atomic_path(path) as temporary:
        temporary.write_bytes(data)
    return Path(path)


def atomic_write_text(path: str | Path, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (see ``atomic_path``); returns the path.

    Args:
        path: the file to write.
        text: its whole content.
        encoding: the text's encoding.

    Returns:
        ``path`` as a ``Path``.
    """
    return atomic_write_bytes(path, text.encode(encoding))
