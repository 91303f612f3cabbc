"""Reading input files so that every failure names the file, where it can the line or the
column, and what was expected (issue 46): JSON, JSON lines, TOML, CSV and NPZ.

Every reader raises :class:`InputFileError` (a ``ValueError``, so the command line's one
error boundary prints it as a message), never a decoder's bare message such as
"Expecting value: line 2 column 1 (char 12)" that leaves the user guessing which of a
folder's files is at fault.
"""
from __future__ import annotations

import json
from pathlib import Path


class InputFileError(ValueError):
    """An input file is missing, unreadable or not what was expected."""


def _text(path: Path, what: str) -> str:
    if not path.exists():
        raise InputFileError(f"{path}: {what} not found")
    if path.is_dir():
        raise InputFileError(f"{path}: is a folder; expected {what}")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputFileError(f"{path}: cannot read {what} ({exc.strerror})") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise InputFileError(f"{path}: not UTF-8 text (byte 0x{raw[exc.start]:02x} on line "
                             f"{line}); expected {what} saved as UTF-8") from None


def read_text(path, what: str = "a text file") -> str:
    return _text(Path(path), what)


def read_json(path, what: str = "a JSON file", kind: type | None = dict):
    """The parsed JSON document; ``kind`` (default dict: a JSON object) is the top level
    required (None: any)."""
    path = Path(path)
    text = _text(path, what)
    if not text.strip():
        raise InputFileError(f"{path}: empty; expected {what}")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputFileError(f"{path}: line {exc.lineno}, column {exc.colno}: not valid JSON "
                             f"({exc.msg}); expected {what}") from None
    if kind is not None and not isinstance(data, kind):
        raise InputFileError(f"{path}: the top level is a JSON {type(data).__name__}, "
                             f"expected a JSON {'object' if kind is dict else kind.__name__}"
                             f" ({what})")
    return data


def read_toml(path, what: str = "a TOML file") -> dict:
    import tomllib
    path = Path(path)
    text = _text(path, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputFileError(f"{path}: not valid TOML ({exc}); expected {what}") from None


def read_npz(path, what: str = "an NPZ archive") -> dict:
    """The arrays of an ``.npz`` file, loaded now (the archive is closed on return)."""
    import zipfile

    import numpy as np
    path = Path(path)
    if not path.is_file():
        raise InputFileError(f"{path}: {what} not found")
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as exc:
        raise InputFileError(f"{path}: not a readable NPZ archive ({exc}); expected "
                             f"{what}") from None


def read_csv(path, what: str = "a CSV file", required: tuple[str, ...] = (),
             numeric: tuple[str, ...] = ()):
    """A pandas DataFrame; ``required`` columns must be there and ``numeric`` ones hold
    numbers (a cell such as 'abc' is named by its line and column). Empty cells stay NaN:
    the caller decides what a missing value means (:func:`drop_incomplete`)."""
    import io

    import pandas as pd
    path = Path(path)
    text = _text(path, what)
    if not text.strip():
        raise InputFileError(f"{path}: empty (no header line); expected {what}")
    try:
        frame = pd.read_csv(io.StringIO(text))
    except pd.errors.ParserError as exc:
        raise InputFileError(f"{path}: not a well-formed CSV ({str(exc).strip()}); expected "
                             f"{what}") from None
    missing = [c for c in required if c not in frame.columns]
    if missing:
        raise InputFileError(f"{path}: column(s) {', '.join(missing)} missing (it has "
                             f"{', '.join(map(str, frame.columns))}); expected {what}")
    for column in numeric:
        if column not in frame.columns:
            continue
        values = pd.to_numeric(frame[column], errors="coerce")
        bad = values.isna() & frame[column].notna()
        if bad.any():
            row = int(bad.to_numpy().nonzero()[0][0])
            raise InputFileError(f"{path}: line {row + 2}, column {column!r}: "
                                 f"{frame[column].iloc[row]!r} is not a number")
        frame[column] = values
    return frame


def drop_incomplete(frame, columns, path, log=None):
    """``frame`` without the rows that lack a value (NaN or inf) in ``columns``, saying
    which lines were dropped (through ``log``, default the jackdem logger's warning); an
    input with no complete row is refused."""
    import numpy as np

    from .log import LOG
    values = frame[list(columns)].to_numpy(dtype=float)
    ok = np.isfinite(values).all(axis=1)
    if ok.all():
        return frame
    lines = [int(k) + 2 for k in np.nonzero(~ok)[0]]  # + header, 1-based
    shown = ", ".join(map(str, lines[:8])) + (" …" if len(lines) > 8 else "")
    if not ok.any():
        raise InputFileError(f"{path}: no row has a value in every one of "
                             f"{', '.join(columns)}")
    (log or LOG.warning)(f"{path}: {len(lines)} of {len(frame)} rows dropped (line(s) "
                         f"{shown}): no number in {', '.join(columns)}")
    return frame[ok].reset_index(drop=True)
