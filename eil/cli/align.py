"""`eil align`, `eil filter`: keep masks from embeddings."""

from __future__ import annotations

from pathlib import Path

import typer

from eil.choices import AlignMethod, UVANormalize, UVAReference, UVAReturns
from eil.cli import app, refuse_unused
from eil.config import validate


@app.command()
def align(
    ctx: typer.Context,
    data: Path = typer.Option(..., "--data", help="dataset (.h5)"),
    out: Path = typer.Option(..., "--out", help="run folder"),
    method: AlignMethod = typer.Option("uva", help="uva (no reference); nn, dtw: --reference"),
    embeddings: list[Path] = typer.Option(
        None,
        help="embeddings of --data (.npz, eil embed encode); UVA: several encoders', chosen "
        "between without labels (eil/align/choose.py)",
    ),
    encoder: Path = typer.Option(None, help="encoder run: embed --data (and a .h5 reference)"),
    reference: Path = typer.Option(None, help="perfect reference demos (.h5 or .npz)"),
    reference_episode: int = typer.Option(0, help="which demo of --reference"),
    clean: list[Path] = typer.Option(
        None,
        help="demos known to hold no extraneous stretch (.h5 with --encoder, or a .npz per "
        "--embeddings): label-free estimates the choice goes by (eil/align/quality.py)",
    ),
    reference_stat: UVAReference = typer.Option("mean", help="UVA: the virtual reference"),
    lookahead: int = typer.Option(None, help="UVA: frames selection may look ahead (all)"),
    stop_ratio: float = typer.Option(3.0, help="UVA: end a walk this far off (<=0: never)"),
    gap_ratio: float = typer.Option(0.5, help="UVA: keep skipped frames this near the way"),
    tie_ratio: float = typer.Option(None, help="UVA: take the first frame this near the best"),
    keep_short_jumps: bool = typer.Option(
        False, "--keep-short-jumps", help="UVA: keep what a walk skips in a short jump"
    ),
    normalize: UVANormalize = typer.Option("none", help="UVA: demo: each demo's own range"),
    returns: UVAReturns = typer.Option(
        "off", help="UVA: drop the stretches the gripper comes back from (only), or cut them first"
    ),
    max_voters: int = typer.Option(64, help="UVA: demos proposing each round (<=0: all)"),
    force: bool = typer.Option(False, "--force"),
) -> None:
    """Keep the frames the demos agree on, drop the extraneous ones (selection.npz)."""
    from eil.stages.align import align as run_align
    from eil.stages.align import report_table

    refuse_unused(ctx, reference_episode=None if reference is not None else "without --reference")
    uva = _uva_options(
        ctx,
        method,
        reference_stat=reference_stat,
        lookahead=lookahead,
        stop_ratio=None if stop_ratio <= 0 else stop_ratio,  # NaN stays, and is refused
        gap_ratio=gap_ratio,
        tie_ratio=tie_ratio,
        keep_short_jumps=keep_short_jumps,
        normalize=normalize,
        returns=returns,
        max_voters=max_voters if max_voters > 0 else None,
    )
    given = list(embeddings or [])
    report = run_align(
        data,
        out,
        method,
        embeddings=given if len(given) > 1 else (given[0] if given else None),
        encoder=encoder,
        reference=reference,
        reference_episode=reference_episode,
        force=force,
        uva=uva,
        clean=list(clean) if clean else None,
    )
    print(report_table(report))
    if len(given) > 1:
        print(f"kept the alignment of {report['embeddings']} (eil/align/choose.py, no labels)")
    print(f"wrote {out}/selection.npz, report.json, alignment.png")


def _uva_options(ctx: typer.Context, method: str, **given):
    """UVA's options from ``eil align``'s (named as its parameters), validated; None for
    the other methods, where giving any of them is an error."""
    from eil.stages.align import UVAConfig

    if method != "uva":
        refuse_unused(ctx, **dict.fromkeys(given, f"to --method {method} (UVA options)"))
        return None
    given["reference"] = given.pop("reference_stat")
    return validate(UVAConfig, given, "UVA options")


@app.command("filter")
def filter_new(
    aligned: Path = typer.Option(..., "--aligned", help="an eil run or eil align folder (UVA)"),
    data: Path = typer.Option(..., "--data", help="new demos (.h5) of the same task"),
    out: Path = typer.Option(..., "--out", help="run folder for their selection"),
    force: bool = typer.Option(False, "--force"),
) -> None:
    """Select the frames of new demos against an existing UVA alignment (its encoder, its
    path of references, its options) without aligning the old demos again."""
    from eil.stages.align import report_table
    from eil.stages.filter import filter_demos

    report = filter_demos(aligned, data, out, force)
    print(report_table(report))
    print(f"wrote {out}/selection.npz, report.json, alignment.png")
