"""The sweep's results file: a CSV that grows one row per finished variant.

* The header is written once, when the file is created.
* Each row is formatted in memory and written with a single ``os.write`` on a file opened
  with ``O_APPEND`` and no user-space buffer, so it reaches the operating system as soon
  as the variant finishes and a killed sweep leaves only whole rows (a row cut short by a
  crash mid-write, e.g. a full disk, has no final newline and is dropped on resume).
* An exclusive advisory lock (``flock``, where the platform has it) keeps two sweeps from
  appending to the same file at once.
* Resuming first checks, read-only, that the file is this spec's (header and whole rows of
  its width; a file that is not is left untouched and named in the error), then drops a
  partial last line and returns the ``variant_id`` of every row already there.

Cells: floats are written with ``repr`` (they read back exactly), None as an empty cell,
booleans as true/false, lists as JSON; messages are single-line.
"""

from __future__ import annotations

import csv
import io
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stitchsim.errors import InputError

try:  # POSIX
    import fcntl
except ImportError:  # pragma: no cover - Windows: no lock
    fcntl = None


def check_new_output(path: str | Path, resume: bool) -> None:
    """InputError if ``path`` exists and we are not resuming (checked before any work).

    Args:
        path: the results CSV.
        resume: the sweep resumes (an existing file is then expected).

    Raises:
        InputError: ``path`` exists and ``resume`` is False.
    """
    if not resume and Path(path).exists():
        raise InputError(f"{path}: exists; pass --resume to continue that sweep, or remove "
                         "the file")


def cell(value: Any) -> str:
    """One CSV cell for a value.

    Args:
        value: None, a bool, a float, a list/tuple/dict or anything with a ``str``.

    Returns:
        "" for None, true/false, ``repr`` of a float, JSON of a container, else the text
        on one line (runs of whitespace joined by one space).
    """
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, list | tuple | dict):
        return json.dumps(value)
    return " ".join(str(value).split())


def format_row(values: list[Any]) -> bytes:
    """One CSV line (with its newline) as bytes.

    Args:
        values: the cells' values (``cell``), in column order.

    Returns:
        The UTF-8 line, ending in a newline.
    """
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow([cell(v) for v in values])
    return buffer.getvalue().encode("utf-8")


@dataclass
class ResultsFile:
    """An open results CSV, locked, positioned to append.

    Attributes:
        path: the file.
        columns: the header, in order.
        finished: ``variant_id`` of every row already in the file (on resume).
        dropped_partial: whether a partial last line was cut off when resuming.
        created: whether this call created the file.
        appended: rows written since opening.
    """

    path: Path
    columns: tuple[str, ...]
    finished: set[str] = field(default_factory=set)
    dropped_partial: bool = False
    created: bool = False
    appended: int = 0
    _fd: int = -1

    @classmethod
    def open(cls, path: str | Path, columns: tuple[str, ...], resume: bool) -> ResultsFile:
        """Create ``path`` (error if it exists, unless ``resume``) or reopen it to resume.

        An existing file is checked read-only first (this spec's header, whole rows of its
        width): a file that fails the check is left exactly as it was.

        Args:
            path: the results CSV.
            columns: the header, in order.
            resume: reopen an existing file (or create a missing one) and skip its rows.

        Returns:
            The open, locked ``ResultsFile`` (``finished`` set on resume).

        Raises:
            InputError: the file exists without ``resume``, is not this spec's results file,
                cannot be read, or another sweep holds its lock.
            FileExistsError: the file was created by someone else between the check and
                the open.
        """
        path = Path(path)
        out = cls(path, tuple(columns))
        flags = os.O_RDWR | os.O_APPEND
        out.created = not path.exists()
        if not resume:
            try:
                out._fd = os.open(path, flags | os.O_CREAT | os.O_EXCL, 0o666)
            except FileExistsError:  # created since the check
                check_new_output(path, resume)
                raise
        else:
            if not out.created:
                out._check(_read(path))  # before opening it for writing
            out._fd = os.open(path, flags | os.O_CREAT, 0o666)
        try:
            out._lock()
            out._prepare()
        except BaseException:
            out.close()
            raise
        return out

    def _lock(self) -> None:
        if fcntl is None:  # pragma: no cover
            return
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise InputError(f"{self.path}: another sweep is writing this file") from None

    def _check(self, data: bytes) -> tuple[set[str], int]:
        """Validate a results file's contents without changing anything: the ``variant_id``
        of its rows, and the length of its whole lines (a partial last line is a row cut
        by a crash). InputError naming the file if it is not this spec's results file."""
        keep = data.rfind(b"\n") + 1
        header_line = format_row(list(self.columns))
        if keep == 0:  # no whole line: empty, or a header cut short by a crash
            if header_line.startswith(data):
                return set(), 0
            raise InputError(f"{self.path}: not a sweep results file (no header line)")
        try:
            reader = csv.reader(io.StringIO(data[:keep].decode("utf-8")))
            header = tuple(next(reader))
            rows = list(reader)
        except (UnicodeDecodeError, csv.Error, StopIteration) as exc:
            raise InputError(f"{self.path}: not a sweep results file ({exc})") from None
        if header != self.columns:
            if "variant_id" not in header:
                raise InputError(f"{self.path}: not a sweep results file (its first line is "
                                 "not a sweep header)")
            raise InputError(f"{self.path}: its columns ({', '.join(header)}) are not this "
                             f"spec's ({', '.join(self.columns)}): resume the spec that wrote "
                             "it, or write to a new file")
        index = header.index("variant_id")
        finished = set()
        for line, row in enumerate(rows, start=2):
            if len(row) != len(header):
                raise InputError(f"{self.path}: line {line}: {len(row)} cells, expected "
                                 f"{len(header)}")
            finished.add(row[index])
        return finished, keep

    def _prepare(self) -> None:
        """Check what is there (under the lock), then drop a partial last line and write
        the header if the file is new."""
        size = os.fstat(self._fd).st_size
        data = os.pread(self._fd, size, 0) if size else b""
        self.finished, keep = self._check(data)
        if keep < len(data):
            os.ftruncate(self._fd, keep)
            self.dropped_partial = keep > 0
        if keep == 0:
            self._write(format_row(list(self.columns)))

    def _write(self, data: bytes) -> None:
        written = os.write(self._fd, data)
        if written != len(data):  # only on a full disk or a quota: the row is cut
            raise OSError(f"{self.path}: short write ({written} of {len(data)} bytes)")

    def append(self, row: dict[str, Any]) -> None:
        """Write one row (missing columns empty) with a single write call.

        Args:
            row: column -> value (``cell``); keys not in ``columns`` are ignored.

        Raises:
            OSError: a short write (a full disk or a quota).
        """
        self._write(format_row([row.get(c) for c in self.columns]))
        self.appended += 1

    def discard_if_unused(self) -> None:
        """Close, and remove the file if this call created it and wrote no row (so that a
        sweep that could not start leaves nothing behind)."""
        self.close()
        if self.created and self.appended == 0:
            self.path.unlink(missing_ok=True)

    def close(self) -> None:
        """Close the file (releasing its lock); closing twice does nothing."""
        if self._fd >= 0:
            os.close(self._fd)  # releases the lock
            self._fd = -1

    def __enter__(self) -> ResultsFile:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _read(path: Path) -> bytes:
    """A file's bytes, read-only (InputError naming it if it cannot be read)."""
    try:
        with open(path, "rb") as handle:
            return handle.read()
    except OSError as exc:
        raise InputError(f"{path}: cannot read it: {exc.strerror or exc}") from None


def read_rows(path: str | Path) -> list[dict[str, str]]:
    """All rows of a results CSV as dicts of strings (empty cells are "").

    Args:
        path: the results CSV.

    Returns:
        One column -> text dict per row, in file order.
    """
    with open(path, newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))
