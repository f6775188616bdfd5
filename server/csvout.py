"""CSV: the one writer, for downloads (a header row, one row per record, a meaningful file name)
and for the files `htlab train` / `evaluate` write.

Every cell, header row included, goes through `cell()`, the one place to neutralise
spreadsheet formulas or change number formatting. A text cell that a spreadsheet would
read as a formula (it begins with = + - @, a tab or a carriage return) gets a leading
apostrophe, as OWASP recommends; numbers are written as numbers (a negative score stays
-1.5, not '-1.5).
"""

from __future__ import annotations

import csv
import io
import os
import re
from pathlib import Path
from typing import TextIO

FORMULA_START = ("=", "+", "-", "@", "\t", "\r", "\n")


def cell(v) -> str:
    if hasattr(v, "item") and not isinstance(v, str | bytes):
        v = v.item()  # numpy scalars
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, int):
        return str(v)
    return neutralise(str(v))


def neutralise(text: str) -> str:
    """Text a spreadsheet could run as a formula, made inert with a leading apostrophe
    (also when spaces come first: some spreadsheets skip them)."""
    return "'" + text if text.startswith(FORMULA_START) or text.lstrip(" ").startswith(FORMULA_START) else text


def write_rows(f: TextIO, rows: list[dict], columns: list[str] | None = None) -> None:
    """Header and rows to a text file with the csv module, every cell through `cell()`. RFC 4180 line ends
    (CRLF): the csv module quotes a field holding a character of the line terminator, so a cell with a lone
    CR or LF is quoted and never splits its row in a reader."""
    columns = columns or (list(rows[0]) if rows else [])
    if not columns:
        return  # nothing to say: an empty file, not an empty header
    w = csv.writer(f, lineterminator="\r\n")
    w.writerow([cell(c) for c in columns])
    for r in rows:
        w.writerow([cell(r.get(c)) for c in columns])


def csv_text(rows: list[dict], columns: list[str] | None = None) -> str:
    buf = io.StringIO()
    write_rows(buf, rows, columns)
    return buf.getvalue()


def write_csv(path: str | os.PathLike, rows: list[dict], columns: list[str] | None = None) -> Path:
    """A CSV file written atomically (a temporary file renamed into place): `htlab train` / `evaluate`."""
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".tmp")
    with tmp.open("w", newline="", encoding="utf-8") as f:
        write_rows(f, rows, columns)
    tmp.replace(path)
    return path


def safe_filename(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip("-") or "htlab.csv"


def csv_response(rows: list[dict], filename: str, columns: list[str] | None = None):
    from fastapi.responses import Response  # here: the CLI writes CSV files without loading the web stack

    return Response(csv_text(rows, columns), media_type="text/csv; charset=utf-8",
                    headers={"Content-Disposition": f'attachment; filename="{safe_filename(filename)}"'})
