"""``eil filter``: new demos joined to an existing UVA alignment, without embedding the old
demos again or changing their selection.

The new demos are embedded with the encoder the old ones were (of a run, the encoder
candidate its alignment kept: its temporal head where it has one, else its encoder; an
``eil align --encoder`` folder's encoder), and UVA's walk
runs again over old and new with the old demos replaying their recorded walks
(``eil.align.uva.uva_join``) and the options the old alignment ran with. The output is what
``eil align`` writes for the new demos: selection.npz, report.json, alignment.png.
"""

from __future__ import annotations

from pathlib import Path

from eil import EilError
from eil.align.files import load_embeddings
from eil.align.quality import selection_quality
from eil.align.returns import ReturnsConfig, dataset_returns
from eil.align.uva import UVAConfig, uva_join
from eil.data.dataset import Dataset
from eil.embed.encode import encode
from eil.runs import read_json, require_complete
from eil.stages.align import load_paths, write_alignment
from eil.stages.layout import chosen_encoder, encoder_suffix, final_encoder


def aligned_parts(aligned: Path) -> tuple[Path, Path, dict, list]:
    """(its align folder, the encoder its embeddings came from, its report, the old demos'
    embeddings) of an ``eil run`` folder or an ``eil align`` folder."""
    aligned = Path(aligned)
    run = (aligned / "pipeline.json").is_file()
    folder = aligned / "align" if run else aligned
    require_complete(folder, "eil filter: alignment")
    report = read_json(folder / "report.json")
    if report.get("method") != "uva" or "joined_to" in report:
        what = "new demos joined to another" if "joined_to" in report else report.get("method")
        raise EilError(f"{folder}: not a UVA alignment of its own ({what}): join to that one")
    if not (folder / "paths.npz").is_file():
        raise EilError(f"{folder} has no paths.npz (made before eil kept UVA's walks): align again")
    data = Path(report["data"])
    if run:
        suffix = encoder_suffix(chosen_encoder(aligned))
        encoder = final_encoder(aligned, suffix)
        old = load_embeddings(aligned / f"embeddings{suffix}.npz", data)
    elif report.get("encoder") is None:
        raise EilError(
            f"{folder} was aligned from given embeddings (--embeddings): no encoder to embed "
            "new demos with; align with --encoder"
        )
    else:
        encoder = Path(report["encoder"])
        embedded = report.get("embeddings")
        old = load_embeddings(embedded, data) if embedded else encode(encoder, data)
    return folder, encoder, report, old


def filter_demos(aligned: Path, data: Path, out: Path, force: bool = False) -> dict:
    """Join the demos of ``data`` to the UVA alignment of ``aligned`` and write their
    selection into ``out``; returns its report."""
    folder, encoder, old_report, old = aligned_parts(aligned)
    paths = load_paths(folder / "paths.npz", len(old))
    uva = UVAConfig(**old_report["options"])
    data = Path(data)
    new = encode(encoder, data)
    returns = None
    if uva.returns != "off":
        # the closure the old alignment's returns were found with
        closure = old_report.get("returns", {}).get("closure")
        config = ReturnsConfig(closures=(closure,)) if closure else ReturnsConfig()
        returns = dataset_returns(data, config).masks
    alignment = uva_join(old, paths, new, uva, returns)
    with Dataset(data) as ds:
        labels = [ep.extraneous for ep in ds]
    labels = labels if all(lab is not None for lab in labels) else None
    report = {
        "method": "uva",
        "options": uva.model_dump(),
        "data": str(data),
        "encoder": str(encoder),
        "joined_to": str(folder),
        "warnings": [],
    }
    quality = selection_quality(new, alignment.keep)
    return write_alignment(
        out, data, alignment, quality, labels, report, (data, encoder, folder), force
    )
