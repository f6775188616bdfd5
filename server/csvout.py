"""CSV downloads: a header row, one row per record, a meaningful file name.

Every cell goes through `cell()`, the one place to neutralise spreadsheet
formulas or change number formatting.
"""

from __future__ import annotations

import csv
import io
import re

from fastapi.responses import Response


def cell(v) -> str:
    if hasattr(v, "item") and not isinstance(v, str | bytes):
        v = v.item()  # numpy scalars
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def csv_text(rows: list[dict], columns: list[str] | None = None) -> str:
    columns = columns or (list(rows[0]) if rows else [])
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([cell(r.get(c)) for c in columns])
    return buf.getvalue()


def safe_filename(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip("-") or "htlab.csv"


def csv_response(rows: list[dict], filename: str, columns: list[str] | None = None) -> Response:
    return Response(csv_text(rows, columns), media_type="text/csv; charset=utf-8",
                    headers={"Content-Disposition": f'attachment; filename="{safe_filename(filename)}"'})
