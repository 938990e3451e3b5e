"""Labels as CSV: one row per garment, one column per property, class keys as the values.

Import validates the whole file before anything is written, so a typo in row 90 does not leave rows
1-89 labelled and the rest not; every problem names the file, the line and the column.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

from clothcli.errors import LabelError
from clothcli.schema import Schema
from clothcli.store import durable
from clothcli.store.catalog import Catalog

GARMENT_COLUMN = "garment_id"
_GARMENT_ALIASES = ("garment_id", "garment", "id")


def export_labels_csv(catalog: Catalog, schema: Schema, path: str | Path,
                      garment_ids: list[int] | None = None) -> int:
    """Write the current labels (any kind, a person's first) of every garment, or of `garment_ids`.

    Written durably (store/durable.py), so an existing file is replaced whole or not at all.
    Returns the number of garment rows.
    """
    ids = garment_ids if garment_ids is not None else [int(g["garment_id"]) for g in catalog.garments()]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([GARMENT_COLUMN, *schema.keys()])
    for garment_id in ids:
        labels = catalog.labels(garment_id, schema)
        writer.writerow([garment_id, *(schema.get(k).classes[labels[k]].key if k in labels else ""
                                       for k in schema.keys())])
    target = Path(path)
    try:
        durable.write_text(target, buf.getvalue())
    except OSError as exc:
        raise LabelError(f"cannot write {target}: {exc.strerror}") from None
    return len(ids)


def parse_labels_csv(path: str | Path, schema: Schema) -> dict[int, dict[str, int]]:
    """{garment id: {property: class index}} from a CSV; raises LabelError at the first bad cell.

    Header: `garment_id` then property keys (unique prefixes and display names work too). Cells: class
    keys, names or indices; an empty cell leaves that property as it is. Lines starting with `#` and
    blank lines are skipped.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise LabelError(f"cannot read {p}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise LabelError(f"{p}: not a UTF-8 text file") from None
    reader = csv.reader(io.StringIO(text))
    header: list[str] | None = None
    columns: list[str] = []
    out: dict[int, dict[str, int]] = {}
    first_line: dict[int, int] = {}
    try:
        for row in reader:
            line = reader.line_num
            if not row or all(not c.strip() for c in row) or row[0].lstrip().startswith("#"):
                continue
            if header is None:
                header = [c.strip() for c in row]
                columns = _parse_header(header, schema, p, line)
                continue
            if len(row) != len(header):
                raise LabelError(f"{p} line {line}: {len(row)} cells, the header has {len(header)}")
            garment_id = _parse_garment(row[0], p, line)
            if garment_id in out:
                raise LabelError(f"{p} line {line}: garment {garment_id} already on line {first_line[garment_id]}")
            labels: dict[str, int] = {}
            for key, cell in zip(columns[1:], row[1:], strict=True):
                if cell.strip():
                    try:
                        labels[key] = schema.get(key).parse_value(cell)
                    except LabelError as exc:
                        raise LabelError(f"{p} line {line}, column {key}: {exc}") from None
            out[garment_id] = labels
            first_line[garment_id] = line
    except csv.Error as exc:
        raise LabelError(f"{p} line {reader.line_num}: not valid CSV ({exc})") from None
    if header is None:
        raise LabelError(f"{p}: empty; expected a header `{GARMENT_COLUMN},{','.join(schema.keys())}`")
    return out


def _parse_header(header: list[str], schema: Schema, path: Path, line: int) -> list[str]:
    if header[0].lower() not in _GARMENT_ALIASES:
        raise LabelError(f"{path} line {line}, column 1: expected {GARMENT_COLUMN!r}, got {header[0]!r}")
    keys = [GARMENT_COLUMN]
    for cell in header[1:]:
        try:
            key = schema.resolve_key(cell).key
        except LabelError as exc:
            raise LabelError(f"{path} line {line}, column {cell!r}: {exc}") from None
        if key in keys:
            raise LabelError(f"{path} line {line}: property {key} appears in two columns")
        keys.append(key)
    return keys


def _parse_garment(cell: str, path: Path, line: int) -> int:
    text = cell.strip()
    if not text.isdigit():
        raise LabelError(f"{path} line {line}, column {GARMENT_COLUMN}: {text!r} is not a garment id "
                         "(a non-negative integer)")
    return int(text)
