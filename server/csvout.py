"""CSV downloads: a header row, one row per record, a meaningful file name.

Every cell, header row included, goes through `cell()`, the one place to neutralise
spreadsheet formulas or change number formatting. A text cell that a spreadsheet would
read as a formula (it begins with = + - @, a tab or a carriage return) gets a leading
apostrophe, as OWASP recommends; numbers are written as numbers (a negative score stays
-1.5, not '-1.5).
"""

from __future__ import annotations

import io
import re

from fastapi.responses import Response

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


def field(text: str) -> str:
    """RFC 4180 quoting: a field with a comma, a quote, CR or LF is quoted, its quotes doubled. (The csv
    module leaves a lone CR unquoted when the line terminator is LF, which splits the row in a reader.)"""
    if any(ch in text for ch in ',"\r\n'):
        return '"' + text.replace('"', '""') + '"'
    return text


def csv_text(rows: list[dict], columns: list[str] | None = None) -> str:
    columns = columns or (list(rows[0]) if rows else [])
    buf = io.StringIO()
    buf.write(",".join(field(cell(c)) for c in columns) + "\n")
    for r in rows:
        buf.write(",".join(field(cell(r.get(c))) for c in columns) + "\n")
    return buf.getvalue()


def safe_filename(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip("-") or "htlab.csv"


def csv_response(rows: list[dict], filename: str, columns: list[str] | None = None) -> Response:
    return Response(csv_text(rows, columns), media_type="text/csv; charset=utf-8",
                    headers={"Content-Disposition": f'attachment; filename="{safe_filename(filename)}"'})
