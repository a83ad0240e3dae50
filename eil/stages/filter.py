"""``eil filter``: new demos placed against an existing UVA alignment, without aligning (or
embedding) the old demos again.

The new demos are embedded with the encoder the old ones were (a run's temporal head where
it has one, else its encoder; an ``eil align --encoder`` folder's encoder) and walk through
the old alignment's path of virtual references (``eil.align.uva.uva_against``) with the
options it ran with. The output is what ``eil align`` writes for them: selection.npz,
report.json, alignment.png.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from eil import EilError
from eil.align.quality import selection_quality
from eil.align.uva import UVAConfig, uva_against
from eil.data.dataset import Dataset
from eil.embed.encode import encode
from eil.runs import read_json, require_complete
from eil.stages.align import write_alignment


def aligned_parts(aligned: Path) -> tuple[Path, Path, dict]:
    """(its align folder, the encoder its embeddings came from, its report) of an ``eil
    run`` folder or an ``eil align`` folder."""
    aligned = Path(aligned)
    if (aligned / "pipeline.json").is_file():
        folder = aligned / "align"
        encoder = aligned / "temporal" if (aligned / "temporal").is_dir() else aligned / "embed"
    else:
        folder, encoder = aligned, None
    require_complete(folder, "eil filter: alignment")
    report = read_json(folder / "report.json")
    if report.get("method") != "uva":
        raise EilError(f"{folder}: aligned with {report.get('method')}, not uva: no UVA path")
    if encoder is None:
        if report.get("encoder") is None:
            raise EilError(
                f"{folder} was aligned from given embeddings (--embeddings): no encoder to "
                "embed new demos with; align with --encoder"
            )
        encoder = Path(report["encoder"])
    if not (folder / "references.npz").is_file():
        raise EilError(
            f"{folder} has no references.npz (made before eil kept UVA's path): align again"
        )
    return folder, encoder, report


def filter_demos(aligned: Path, data: Path, out: Path, force: bool = False) -> dict:
    """Place the demos of ``data`` against the UVA alignment of ``aligned`` and write their
    selection into ``out``; returns its report."""
    folder, encoder, old = aligned_parts(aligned)
    with np.load(folder / "references.npz") as z:
        references, scale = z["references"], float(z["scale"])
    uva = UVAConfig(**old["options"])
    data = Path(data)
    embs = encode(encoder, data)
    alignment = uva_against(embs, references, scale, uva)
    with Dataset(data) as ds:
        labels = [ep.extraneous for ep in ds]
    labels = labels if all(lab is not None for lab in labels) else None
    report = {
        "method": "uva",
        "options": uva.model_dump(),
        "data": str(data),
        "encoder": str(encoder),
        "placed_against": str(folder),
        "warnings": [],
    }
    quality = selection_quality(embs, alignment.keep)
    return write_alignment(
        out, data, alignment, quality, labels, report, (data, encoder, folder), force
    )
