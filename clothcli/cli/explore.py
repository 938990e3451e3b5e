"""`clothcli explore`: closed-loop exploration with re-trials, its Table III evaluation, policy comparison."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import typer
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from clothcli.cli.collect import InterruptedSession, ctrl_c_finishes_iteration
from clothcli.cli.common import Command, check_seed, console, err_console, open_catalog, parse_garment_id, state
from clothcli.errors import ClothError, DeviceError


def _fmt(value: float | None, digits: int = 2) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def exploration_tables(doc: dict[str, Any]) -> tuple[Table, Table]:
    trials = Table("Trial", "Outcome", "Depth score", "P(good data)", "Washing-method p", "Confident",
                   title=f"garment {doc['garment_id']}: session {doc['session_id']} (stop rule {doc['stop_on']})")
    for t in doc["trial_log"]:
        trials.add_row(str(t["trial"]), t["outcome"], _fmt(t["depth_score"]), _fmt(t["p_good_data"]),
                       _fmt(t["washing_method_probability"]), "yes" if t["confident"] else "no")
    how = {"confident": f"trial {doc['decided_by_trial']} (confident)",
           "fallback": f"no trial reached {doc['threshold']:.2f}: the most confident contact trial "
                       f"({doc['decided_by_trial']})",
           "fused": "fused: normalised product of the contact trials "
                    f"({'confident' if doc['confident'] else 'not confident'})",
           "none": "no trial produced a prediction"}[doc["method"]]
    final = Table("Property", "Predicted", "Probability",
                  title=f"{doc['trials']} trial(s); decided by {how}")
    for p in doc["prediction"]:
        final.add_row(p["name"], p["class_name"], f"{p['probability']:.2f}")
    return trials, final


def _progress(quiet: bool) -> Progress:
    return Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TextColumn("{task.fields[note]}"), TimeElapsedColumn(), TimeRemainingColumn(), console=console,
                    disable=quiet)


def register(app: typer.Typer) -> None:
    @app.command("explore", cls=Command)
    def explore_cmd(
        ctx: typer.Context,
        garment: str = typer.Option(None, "--garment", help="Garment id to explore. [dim red]\\[required unless "
                                    "--evaluate][/]"),
        tactile_model: Path = typer.Option(..., "--tactile-model", help="Tactile (or video) model file or folder."),
        depth_model: Path = typer.Option(..., "--depth-model", help="Depth (grip-success) model file or folder."),
        threshold: float = typer.Option(0.75, "--threshold",
                                        help="The confidence (of --stop-on) that ends the exploration."),
        stop_on: str = typer.Option(None, "--stop-on", help="What the confidence is: 'good-data' (P(good data) "
                                    "from the grip judge; the default where the tactile model has one) or "
                                    "'washing' (the washing method's top probability, the paper's rule)."),
        max_trials: int = typer.Option(5, "--max-trials", help="Trials at most per exploration."),
        fuse: bool = typer.Option(False, "--fuse", help="Answer with the normalised product of the contact trials' "
                                  "probabilities instead of the last confident trial (beyond the paper)."),
        rig: Path = typer.Option(None, "--rig", help="Rig file (default: hardware/sim.yaml, the simulated rig)."),
        seed: int = typer.Option(None, "--seed", help="Session seed, 0 <= s < 2^32 (default: random; --evaluate: 0)."),
        as_json: bool = typer.Option(False, "--json", help="Print the result as JSON instead of tables."),
        evaluate: bool = typer.Option(False, "--evaluate", help="The paper's Table III over --garments."),
        garments: str = typer.Option("test", "--garments",
                                     help="--evaluate: 'test' (the tactile model's unseen garments), 'all', "
                                     "or ids like 3,7,12."),
        repeats: int = typer.Option(5, "--repeats", help="--evaluate: explorations per garment (the paper: 5)."),
        compare: bool = typer.Option(False, "--compare-policies",
                                     help="--evaluate: also grip at random on the same garments and seeds and "
                                     "compare contact rates."),
        json_out: Path = typer.Option(None, "--json-out", dir_okay=False, help="--evaluate: write JSON here."),
        markdown: Path = typer.Option(None, "--markdown", dir_okay=False, help="--evaluate: write Markdown here."),
        threads: int = typer.Option(None, "--threads", help="Torch threads (default: $OMP_NUM_THREADS, else "
                                    "all cores)."),
    ) -> None:
        """Explore a garment closed-loop: the depth network picks the grip, the tactile network predicts, and
        the robot re-tries while the trial's confidence (--stop-on) stays below --threshold."""
        from clothcli.explore.evaluate import resolve_garments
        from clothcli.explore.loop import ExploreSettings, load_models
        from clothcli.schema import load_schema

        settings = ExploreSettings(threshold, max_trials, fuse, str(rig) if rig else None, stop_on)
        settings.check()
        if evaluate:
            if garment is not None:
                raise ClothError("--evaluate explores --garments; drop --garment")
            if repeats < 1:
                raise ClothError(f"--repeats must be at least 1, got {repeats}")
        else:
            if garment is None:
                raise ClothError("give --garment ID (or --evaluate for Table III)")
            if compare or json_out or markdown:
                raise ClothError("--compare-policies, --json-out and --markdown go with --evaluate")
        if rig is not None and not rig.exists():
            raise ClothError(f"--rig {rig}: no such rig file")
        check_seed(seed)
        garment_id = None if evaluate else parse_garment_id(garment)
        from clothcli.learn.threads import thread_count, torch_threads

        schema = load_schema()
        models = load_models(tactile_model, depth_model, schema)
        catalog = open_catalog(ctx)
        try:
            ids = resolve_garments(catalog, garments, models.tactile.path, schema) if evaluate else [garment_id]
            _check_models_dataset(catalog, models, ids, state(ctx).data_explicit)
            with torch_threads(thread_count(0, threads)):
                if evaluate:
                    _evaluate(catalog, models, settings, ids, repeats, 0 if seed is None else seed, compare,
                              as_json, json_out, markdown, schema)
                else:
                    _explore_one(catalog, models, settings, garment_id, seed, as_json, schema)
        finally:
            catalog.close()


def _check_models_dataset(catalog, models, garment_ids: list[int], explicit: bool) -> None:
    """Both models must come from this store, or the user named it (--data) and the garments are there."""
    from clothcli.learn.checkpoint import load_checkpoint
    from clothcli.learn.provenance import check_model_dataset

    for loaded in (models.tactile, models.depth):
        note = check_model_dataset(load_checkpoint(loaded.path), catalog, explicit, loaded.path, garment_ids)
        if note:
            err_console.print(f"[yellow]warning:[/] {escape(note)}", highlight=False, soft_wrap=True)


def _explore_one(catalog, models, settings, garment_id: int, seed: int | None, as_json: bool, schema) -> None:
    from clothcli.collect.session import StopRequest
    from clothcli.explore.loop import exploration_dict, explore_garment

    stop = StopRequest()
    progress = _progress(as_json)
    task = progress.add_task(f"garment {garment_id}", total=settings.max_trials, note="")

    def on_event(kind: str, payload: dict[str, Any]) -> None:
        if kind == "trial":
            t = payload["trial"]
            progress.update(task, advance=1, note=f"trial {t.index + 1}: {t.outcome}, confidence "
                                                  f"{_fmt(t.confidence)}")

    with ctrl_c_finishes_iteration(stop), progress:
        ex = explore_garment(catalog, garment_id, models, settings, seed, stop, on_event)
        progress.update(task, total=len(ex.trials))
    doc = exploration_dict(ex, schema)
    if as_json:
        typer.echo(json.dumps(doc, indent=1))
    else:
        for table in exploration_tables(doc):
            console.print(table)
    _raise_unfinished(ex.status, len(ex.trials), ex.session_id, ex.message)


def _raise_unfinished(status: str, n_trials: int, session_id: str, message: str = "") -> None:
    if status == "interrupted":
        raise InterruptedSession(f"exploration interrupted; its {n_trials} finished trial(s) are stored in "
                                 f"session {session_id}")
    if status == "aborted":
        raise DeviceError(f"exploration aborted: {message}")


def _evaluate(catalog, models, settings, ids: list[int], repeats: int, seed: int, compare: bool, as_json: bool,
              json_out: Path | None, markdown: Path | None, schema) -> None:
    from clothcli.collect.session import StopRequest
    from clothcli.explore.evaluate import EvaluationInterrupted, run_evaluation
    from clothcli.explore.report import comparison_rows, table_rows, to_json, to_markdown

    stop = StopRequest()
    progress = _progress(as_json)
    task = progress.add_task("explorations", total=len(ids) * repeats, note="")

    def on_event(kind: str, payload: dict[str, Any]) -> None:
        if kind == "exploration":
            ex = payload["exploration"]
            progress.update(task, advance=1, note=f"garment {ex.garment_id}: {len(ex.trials)} trial(s)")
        elif kind == "trial":
            progress.update(task, note=f"garment {payload['plan'].garment_id}: trial {payload['trial'].index + 1}")

    try:
        with ctrl_c_finishes_iteration(stop), progress:
                result = run_evaluation(catalog, models, ids, repeats, seed, settings, schema, compare, stop, on_event)
    except EvaluationInterrupted as exc:
        raise InterruptedSession(str(exc)) from None
    if as_json:
        typer.echo(to_json(result))
    else:
        header, rows = table_rows(result)
        table = Table(*header, title=f"Property perception on {len(ids)} unseen garments, closed loop (Table III)")
        for r in rows:
            table.add_row(*r)
        table.caption = result.summary_line()
        console.print(table)
        if result.comparison is not None:
            header, rows = comparison_rows(result.comparison)
            table = Table(*header, title="Grip choice: contact rate on the same garments and seeds")
            for r in rows:
                table.add_row(*r)
            table.caption = result.comparison.summary_line()
            console.print(table)
    if json_out is not None:
        json_out.write_text(to_json(result))
    if markdown is not None:
        markdown.write_text(to_markdown(result))
