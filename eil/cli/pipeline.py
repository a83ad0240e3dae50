"""`eil run`: the whole pipeline."""

from __future__ import annotations

from pathlib import Path

import typer

from eil import interrupts
from eil.cli import app


@app.command("run")
def run_pipeline(
    out: Path = typer.Option(..., "--out", help="run folder (stages reused on rerun)"),
    task: str = typer.Option("reach", help="reach, push or stir"),
    profile: str = typer.Option("quick", help="quick (this CPU), paper (GPU), tiny, or a YAML"),
    device: str = typer.Option("auto", help="auto, cpu or cuda"),
    force: bool = typer.Option(False, "--force", help="start over"),
) -> None:
    """The whole pipeline: collect, embed, align (UVA), train EIL/BC/Oracle, evaluate."""
    from eil.stages.run import Pipeline, load_profile

    def say(line: str) -> None:
        interrupts.raise_if_interrupted()  # between stages: a swallowed Ctrl-C stops here
        print(line)

    prof = load_profile(profile)
    inputs = (Path(profile),) if Path(profile).suffix else ()  # a YAML of the user's
    result = Pipeline(task, prof, out, force=force, device=device, log=say, inputs=inputs).run()
    print()
    print(result["table"])
    print(f"wrote {out}/results.md, results.json")
