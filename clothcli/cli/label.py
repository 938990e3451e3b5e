"""`clothcli label`: the 11-property labels of a garment (schema: schemas/properties.yaml)."""

from __future__ import annotations

import sys
from pathlib import Path

import typer
from rich.markup import escape
from rich.table import Table

from clothcli.cli.common import Command, console, data_root, open_catalog, parse_garment_id
from clothcli.errors import CatalogError, LabelError
from clothcli.schema import Property, Schema, load_schema
from clothcli.store.catalog import CATALOG_FILENAME, LABEL_KINDS, Catalog
from clothcli.store.labels_csv import export_labels_csv, parse_labels_csv

PERSON_KINDS = ("person", "imported")  # what `label` writes; sim_truth comes only from the simulated rig
_KIND_STYLE = {"person": "bold green", "imported": "cyan", "sim_truth": "magenta"}


def register(app: typer.Typer) -> None:
    @app.command("label", cls=Command)
    def label_cmd(
        ctx: typer.Context,
        garment: str | None = typer.Argument(None, help="Garment id (an integer)."),
        assignments: list[str] | None = typer.Argument(
            None, help="PROPERTY=VALUE ...: property keys or unique prefixes; class keys, names or indices."),
        show: bool = typer.Option(False, "--show", help="Print the labels of GARMENT (all garments without one)."),
        history: bool = typer.Option(False, "--history", help="Print every label GARMENT ever had."),
        schema_flag: bool = typer.Option(False, "--schema", help="Print the label schema."),
        import_file: Path | None = typer.Option(None, "--import", help="Labels from a CSV (validated first).",
                                                dir_okay=False),
        export_file: Path | None = typer.Option(None, "--export", help="Write labels to a CSV.", dir_okay=False),
        kind: str | None = typer.Option(
            None, "--kind", help="Label kind: person (default) | imported (default for --import). sim_truth is "
            "the simulator's own."),
        author: str = typer.Option("", "--author", help="Who labels (default: the login name)."),
        new: bool = typer.Option(False, "--new", help="GARMENT (or the CSV's garments) may be new to the catalog: "
                                 "create it (otherwise a mistyped id is refused; a terminal asks)."),
    ) -> None:
        """Label a garment's properties, or show, import and export labels.

        [b]clothcli label 42 thickness=2 textile=denim season=winter[/]

        With no values it asks for each property (Enter keeps the current value). Relabelling keeps history.
        """
        modes = [name for name, on in (("--show", show), ("--history", history), ("--schema", schema_flag),
                                       ("--import", import_file), ("--export", export_file)) if on]
        if len(modes) > 1:
            raise LabelError(f"choose one of {', '.join(modes)}")
        schema = load_schema()
        if schema_flag:
            console.print(schema_table(schema))
            return
        garment_id = parse_garment_id(garment) if garment is not None else None
        if assignments and modes:
            raise LabelError(f"{modes[0]} takes no PROPERTY=VALUE assignments")
        if kind is not None and kind not in LABEL_KINDS:
            raise LabelError(f"label kind {kind!r} is not one of {', '.join(PERSON_KINDS)}")
        if kind is not None and kind not in PERSON_KINDS:
            raise LabelError(f"label kind {kind!r} is the simulator's ground truth, written only by the simulated "
                             f"rig; a person labels as {' or '.join(PERSON_KINDS)}")
        if import_file is not None:
            _import(ctx, schema, import_file, kind or "imported", author, new)
            return
        if garment_id is None and not (show or export_file):
            raise LabelError("give a garment id: clothcli label GARMENT [PROPERTY=VALUE ...] (or --show, --schema)")
        given = schema.parse_assignments(assignments) if assignments else None  # refused before anything opens
        reading = bool(show or history or export_file)
        if not reading:
            confirm_new_garments(ctx, [garment_id], new)  # before anything is created
        with open_catalog(ctx, create=not reading, readonly=None if reading else False) as catalog:
            if export_file is not None:
                ids = [garment_id] if garment_id is not None else None
                n = export_labels_csv(catalog, schema, export_file, ids)
                console.print(f"wrote {n} garment(s) to {escape(str(export_file))}")
            elif show and garment_id is None:
                console.print(all_garments_table(catalog, schema))
            elif (show or history) and catalog.garment(garment_id) is None:
                raise CatalogError(f"no garment {garment_id} in the catalog at {catalog.root}")
            elif show:
                console.print(garment_table(catalog, schema, garment_id))
            elif history:
                console.print(history_table(catalog, schema, garment_id))
            else:
                labels = given if given is not None else ask_labels(catalog, schema, garment_id)
                if labels:
                    catalog.set_labels(garment_id, labels, schema, kind=kind or "person", author=author)
                console.print(f"garment {garment_id}: {_describe(schema, labels)}")


def _describe(schema: Schema, labels: dict[str, int]) -> str:
    if not labels:
        return "nothing changed"
    return ", ".join(f"{k}={schema.get(k).classes[i].key}" for k, i in labels.items())


def confirm_new_garments(ctx: typer.Context, garment_ids: list[int], new: bool) -> None:
    """A garment the catalog lacks is created only on purpose (a typo would create one): --new, or a yes on a
    terminal. Asked before the catalog is opened for writing, so a refusal leaves the store untouched."""
    if new:
        return
    root = data_root(ctx)
    known: list[dict] = []
    if (root / CATALOG_FILENAME).exists():
        with open_catalog(ctx, create=False, readonly=None) as catalog:
            known = catalog.garments()
    ids = {int(g["garment_id"]) for g in known}
    unknown = sorted(g for g in garment_ids if g not in ids)
    if not unknown:
        return
    shown = ", ".join(map(str, unknown[:8])) + (" ..." if len(unknown) > 8 else "")
    what = f"garment {shown} is" if len(unknown) == 1 else f"{len(unknown)} garments ({shown}) are"
    hint = f" (it holds {len(known)}: ids {min(ids)}..{max(ids)})" if known else ""
    if sys.stdin.isatty() and console.is_terminal:
        if typer.confirm(f"{what} not in the catalog at {root}{hint}; create?", default=False):
            return
        raise LabelError("nothing labelled")
    raise LabelError(f"{what} not in the catalog at {root}{hint}; pass --new to create "
                     f"{'it' if len(unknown) == 1 else 'them'}")


def _import(ctx: typer.Context, schema: Schema, path: Path, kind: str, author: str, new: bool) -> None:
    rows = parse_labels_csv(path, schema)  # the whole file, before anything is written
    confirm_new_garments(ctx, list(rows), new)
    with open_catalog(ctx) as catalog:
        catalog.set_labels_many(rows, schema, kind=kind, author=author)
    n_labels = sum(len(v) for v in rows.values())
    console.print(f"imported {n_labels} label(s) of {len(rows)} garment(s) from {escape(str(path))} as {kind}")


def ask_labels(catalog: Catalog, schema: Schema, garment_id: int) -> dict[str, int]:
    """Ask for each property in turn; Enter keeps the current value. Returns only what changed."""
    current = catalog.label_rows(garment_id, schema)
    console.print(f"[b]garment {garment_id}[/]: type a class key, name or index; Enter keeps the current value")
    changed: dict[str, int] = {}
    for prop in schema.properties:
        row = current.get(prop.key)
        value = _ask_one(prop, None if row is None else int(row["class_index"]), None if row is None else row["kind"])
        if value is not None and (row is None or value != int(row["class_index"])):
            changed[prop.key] = value
    return changed


def _ask_one(prop: Property, current: int | None, current_kind: str | None) -> int | None:
    choices = "  ".join(f"[b]{c.index}[/] {c.key}" for c in prop.classes)
    now = "unlabelled" if current is None else f"{prop.classes[current].key} ({current_kind})"
    console.print(f"\n[b]{prop.name}[/] ({prop.kind}), now {now}\n  {choices}", highlight=False)
    while True:
        try:
            answer = console.input(f"  {prop.key}> ").strip()
        except EOFError:
            raise LabelError("no answer on stdin; give the labels as PROPERTY=VALUE arguments") from None
        if not answer:
            return current
        try:
            return prop.parse_value(answer)
        except LabelError as exc:
            console.print(f"  [red]{escape(str(exc))}[/]", highlight=False)


def schema_table(schema: Schema) -> Table:
    table = Table(title=f"label schema v{schema.version}, content hash {schema.content_hash} ({schema.path})",
                  show_lines=True, title_justify="left")
    table.add_column("property", no_wrap=True)
    table.add_column("kind", no_wrap=True)
    table.add_column("n", justify="right")
    table.add_column("chance", justify="right")
    table.add_column("classes: index key (example)")
    for p in schema.properties:
        classes = ", ".join(f"[b]{c.index}[/] {c.key}" + (f" [dim]({c.example})[/]" if c.example else "")
                            for c in p.classes)
        table.add_row(f"{p.key}\n[dim]{p.name}[/]", p.kind, str(p.n_classes), f"{p.chance:.2f}", classes)
    return table


def _kind_text(kind: str) -> str:
    return f"[{_KIND_STYLE.get(kind, '')}]{kind}[/]"


def garment_table(catalog: Catalog, schema: Schema, garment_id: int) -> Table:
    rows = catalog.label_rows(garment_id, schema)
    g = catalog.garment(garment_id)
    title = f"garment {garment_id}" + ("" if g is None else f" ({g['source']})") + f"  schema {schema.content_hash}"
    table = Table(title=title, title_justify="left")
    for col in ("property", "class", "index", "kind", "author", "labelled at"):
        table.add_column(col)
    for p in schema.properties:
        r = rows.get(p.key)
        if r is None:
            table.add_row(p.key, "[dim]-[/]", "", "", "", "")
        else:
            table.add_row(p.key, r["class_key"], str(r["class_index"]), _kind_text(r["kind"]), escape(r["author"]),
                          r["created_at"][:19].replace("T", " "))
    return table


def all_garments_table(catalog: Catalog, schema: Schema) -> Table:
    """One row per garment: how many properties are labelled, and each label with its kind."""
    table = Table(title=f"labels (schema {schema.content_hash}); kind: [green]p[/] person, [cyan]i[/] imported, "
                  "[magenta]s[/] sim_truth", title_justify="left")
    table.add_column("garment", justify="right")
    table.add_column("source")
    table.add_column("labelled", justify="right")
    table.add_column("labels")
    n_props = len(schema.properties)
    for g in catalog.garments():
        rows = catalog.label_rows(int(g["garment_id"]), schema)
        cells = [f"{p.key}={rows[p.key]['class_key']}[{_KIND_STYLE[rows[p.key]['kind']]}]/{rows[p.key]['kind'][0]}[/]"
                 for p in schema.properties if p.key in rows]
        table.add_row(str(g["garment_id"]), g["source"], f"{len(rows)}/{n_props}", " ".join(cells) or "[dim]-[/]")
    return table


def history_table(catalog: Catalog, schema: Schema, garment_id: int) -> Table:
    table = Table(title=f"label history of garment {garment_id} (current schema {schema.content_hash})",
                  title_justify="left")
    for col in ("#", "labelled at", "property", "class", "kind", "author", "schema"):
        table.add_column(col, no_wrap=col in ("labelled at", "schema"))
    current = {r["id"] for r in catalog.label_rows(garment_id, schema).values()}
    for r in catalog.label_history(garment_id):
        mark = "[b]*[/]" if r["id"] in current else ""
        other = "" if r["schema_hash"] == schema.content_hash else " [yellow](other schema)[/]"
        schema_cell = f"v{r['schema_version']} {r['schema_hash'][:8]}{other}"
        table.add_row(f"{r['id']}{mark}", r["created_at"][:19].replace("T", " "), r["property"], r["class_key"],
                      _kind_text(r["kind"]), escape(r["author"]), schema_cell)
    table.caption = "* = current label"
    return table
