"""The one JSON-lines journal: append-only, every record on disk before ``append``
returns, and one recovery rule for every journal in jackdem (the calibration history, the
discrepancy workflow's evaluation store).

Recovery: a last line cut by a kill (no newline, or not JSON) is a torn tail; it is
trimmed before the next append, so the next record starts on a line of its own and
nothing whole is lost. A bad line in the middle (a damaged file, not a kill) is reported
with its line number and kept aside in ``<file>.rejected``; every intact record before and
after it is kept.
"""
from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

from .atomic import atomic_open, fsync_folder
from .jsonsafe import json_default


class JournalWarning(UserWarning):
    """A journal held lines that are not records; they were kept aside."""


class Journal:
    """Records (JSON objects) in a JSON-lines file. ``is_record`` tells a record from a
    line that parses but is something else (a stray value)."""

    def __init__(self, path, is_record=None):
        self.path = Path(path)
        self.is_record = is_record or (lambda rec: True)
        self.records: list[dict] = []
        self._whole_bytes: int | None = None  # file length up to the last whole record
        self.rejected: list[int] = []  # line numbers kept aside at the last load

    def load(self, keep_aside: bool = True) -> list[dict]:
        """Read every whole record; see the module docstring for what is not one.
        ``keep_aside=False`` only reads (a report of someone else's, or an installed,
        journal): bad lines are skipped and the file is left as it is."""
        self.records, self.rejected, self._whole_bytes = [], [], None
        if not self.path.is_file():
            return self.records
        data = self.path.read_bytes()
        lines = data.split(b"\n")
        torn = lines.pop()  # text after the last newline: empty, or a torn tail
        bad, offset, whole = [], 0, 0
        for number, raw in enumerate(lines, start=1):
            offset += len(raw) + 1
            record = _parse(raw)
            if record is None and not raw.strip():
                whole = offset
                continue
            if record is None or not self.is_record(record):
                bad.append((number, raw))
                continue
            self.records.append(record)
            whole = offset
        if torn.strip():
            record = _parse(torn)
            if record is not None and self.is_record(record):
                self.records.append(record)  # whole, only its newline is missing
                whole = len(data)
            self._whole_bytes = whole  # the next append trims to here (and adds a newline)
        if bad and keep_aside:
            self._set_aside(bad, lines)
        return self.records

    def _set_aside(self, bad, lines) -> None:
        """Move bad middle lines to ``<file>.rejected`` and rewrite the journal without
        them (atomically), so that they are reported once and nothing whole is lost."""
        rejected = self.path.with_name(self.path.name + ".rejected")
        with open(rejected, "ab") as fh:
            for number, raw in bad:
                fh.write(f"# line {number} of {self.path.name}\n".encode() + raw + b"\n")
            fh.flush()
            os.fsync(fh.fileno())
        self.rejected = [number for number, _ in bad]
        with atomic_open(self.path, "w") as fh:
            for rec in self.records:
                fh.write(json.dumps(rec, default=json_default) + "\n")
        self._whole_bytes = None
        warnings.warn(f"{self.path}: line(s) {', '.join(map(str, self.rejected))} are not "
                      f"records; kept aside in {rejected.name}, the {len(self.records)} "
                      "whole records kept", JournalWarning, stacklevel=3)

    def append(self, record: dict) -> None:
        """Write one record and fsync it (a torn tail is trimmed first)."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        line = json.dumps(record, default=json_default) + "\n"
        new = not self.path.exists()
        with open(self.path, "ab") as fh:
            if self._whole_bytes is not None:
                fh.truncate(self._whole_bytes)
                if self._whole_bytes and not _ends_with_newline(self.path, self._whole_bytes):
                    fh.write(b"\n")
                self._whole_bytes = None
            fh.write(line.encode())
            fh.flush()
            os.fsync(fh.fileno())
        if new:
            fsync_folder(self.path.parent)
        self.records.append(record)

    def of_type(self, kind: str) -> list[dict]:
        return [r for r in self.records if r.get("type") == kind]


def _parse(raw: bytes):
    try:
        record = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        return None
    return record if isinstance(record, dict) else None


def _ends_with_newline(path: Path, length: int) -> bool:
    with open(path, "rb") as fh:
        fh.seek(length - 1)
        return fh.read(1) == b"\n"
