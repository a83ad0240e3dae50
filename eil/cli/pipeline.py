"""`eil run`: the whole pipeline."""

from __future__ import annotations

from pathlib import Path
from typing import get_args

import typer

from eil import interrupts
from eil.choices import DEFAULT_METHODS, ActionKind, Device, MethodName, TaskName, Until
from eil.cli import app


@app.command("run")
def run_pipeline(
    out: Path = typer.Option(..., "--out", help="run folder (stages reused on rerun)"),
    task: TaskName = typer.Option("reach"),
    profile: str = typer.Option("quick", help="quick (this CPU), paper (GPU), tiny, or a YAML"),
    action_space: ActionKind = typer.Option(
        None, help="replaces the profile's collect.action_space (discrete: the six moves)"
    ),
    seed: int = typer.Option(
        0, min=0, help="collection seeds S*3000 + 0/1000/2000 (extraneous/perfect/heldout)"
    ),
    until: Until = typer.Option(None, help="stop after this stage (the run stays incomplete)"),
    methods: str = typer.Option(
        ",".join(DEFAULT_METHODS),
        help=f"the table's rows, comma-separated, of {', '.join(get_args(MethodName))} "
        "(a rerun may add)",
    ),
    train_seeds: int = typer.Option(
        1, min=1, help="policies per method, from successive seeds: mean +- std over them"
    ),
    data: Path = typer.Option(
        None,
        help="a folder of extraneous.h5, perfect.h5, heldout.h5 collected elsewhere (the arm: "
        "eil collect --robot franka): the run uses them instead of collecting in the sim",
    ),
    device: Device = typer.Option("auto"),
    force: bool = typer.Option(False, "--force", help="start over"),
) -> None:
    """The whole pipeline: collect (or --data), embed, align (UVA), train EIL/BC/Oracle,
    evaluate."""
    from eil.stages.profile import load_profile
    from eil.stages.run import Pipeline, check_methods

    def say(line: str) -> None:
        interrupts.raise_if_interrupted()  # between stages: a swallowed Ctrl-C stops here
        print(line)

    prof = load_profile(profile)
    if action_space is not None:
        prof = prof.with_action_space(action_space)
    inputs = (Path(profile),) if Path(profile).suffix else ()  # a YAML of the user's
    chosen = check_methods(tuple(m.strip() for m in methods.split(",") if m.strip()))
    pipeline = Pipeline(
        task,
        prof,
        out,
        force=force,
        device=device,
        log=say,
        inputs=inputs,
        seed=seed,
        methods=chosen,
        train_seeds=train_seeds,
        data=data,
    )
    result = pipeline.run(until)
    if until is not None:
        print(f"{out}: the stages up to {until} are done")
        return
    print()
    print(result["table"])
    print(f"wrote {out}/results.md, results.json")


@app.command("results")
def results(
    runs: list[Path] = typer.Argument(..., help="eil run folders, and eil eval folders"),
    out: Path = typer.Option(None, "--out", help="markdown file (default: print it)"),
    readme: Path = typer.Option(
        None, help="also update the success summary between its results markers"
    ),
) -> None:
    """The measurements page (docs/results.md) from run folders: ours beside the paper's."""
    from eil.stages.results import results_page, summary_table, with_summary, write_text

    command = " ".join(["eil results", *map(str, runs), *(["--out", str(out)] if out else [])])
    page = results_page(runs, command, None if out is None else out.parent)
    if readme is not None:
        text = with_summary(readme.read_text(), summary_table(runs), readme)
    if out is None:
        print(page)
    else:
        write_text(out, page)
        print(f"wrote {out}")
    if readme is not None:
        write_text(readme, text)
        print(f"updated {readme}")


@app.command("tables")
def tables(
    runs: list[Path] = typer.Argument(..., help="eil run folders (one per task, say)"),
    out: Path = typer.Option(..., "--out", help="folder for tables.md and tables.json"),
    with_policies: bool = typer.Option(
        False, "--with-policies", help="also Table 3: 10 policies a run, trained and evaluated"
    ),
) -> None:
    """The paper's Tables 5 and 6 (extraneous content after filtering, by encoder inputs
    and by method) for run folders, the paper's numbers beside ours; with --with-policies
    Table 3 too (success by encoder inputs, policies with and without the gripper state).
    Trains what a run lacks in RUN/tables/, as the run's profile trains its own."""
    from eil.stages.tables import run_tables, tables_markdown, write_tables

    def say(line: str) -> None:
        interrupts.raise_if_interrupted()
        print(line)

    results = [run_tables(run, say, with_policies) for run in runs]
    md, js = write_tables(results, out)
    print(tables_markdown(results))
    print(f"wrote {md}, {js}")


@app.command("report")
def report(
    folder: Path = typer.Argument(..., help="an eil run or eil align folder"),
    out: Path = typer.Option(None, "--out", help="HTML file (default FOLDER/report.html)"),
    force: bool = typer.Option(False, "--force", help="replace an earlier report at --out"),
) -> None:
    """One self-contained HTML page of a run or an alignment: results beside the paper's,
    the alignment figure, each demo's frames with the dropped ones marked, rollouts and
    training curves."""
    from eil.stages.report import report as write_report

    print(f"wrote {write_report(folder, out, force)}")
