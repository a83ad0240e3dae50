"""The align stage: embeddings (given, or encoded with ``eil/embed``) -> keep masks, metrics,
pictures, in a run folder. Used by ``eil align`` and ``eil run``."""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import get_args

import numpy as np

from eil import EilError
from eil.align.choose import choose
from eil.align.files import load_embeddings, read_demo_arrays, save_selection
from eil.align.metrics import format_table, selection_metrics
from eil.align.plot import plot_alignment
from eil.align.quality import quality_line, selection_quality
from eil.align.reference import dtw_alignment, nn_alignment
from eil.align.returns import returns_for
from eil.align.uva import UVAConfig, few_demos_warning, made_by
from eil.choices import AlignMethod
from eil.data.dataset import Dataset
from eil.embed.encode import encode
from eil.files import atomic_output, checksum
from eil.runs import RunDir

METHODS = get_args(AlignMethod)


def _embed(
    data: Path, embeddings: Path | None, encoder: Path | None, reference: Path | None
) -> list[np.ndarray]:
    if embeddings is not None:
        if encoder is not None and (reference is None or Path(reference).suffix == ".npz"):
            raise EilError(
                "give --embeddings or --encoder, not both (--encoder with --embeddings only "
                "embeds a .h5 --reference)"
            )
        return load_embeddings(embeddings, data)
    if encoder is None:
        raise EilError("give --embeddings or --encoder")
    return encode(encoder, data)


def reference_embedding(reference: Path, episode: int, encoder: Path | None) -> np.ndarray:
    """Embeddings of one reference demo: from an embeddings .npz, or a dataset (.h5) encoded
    with ``encoder``."""
    reference = Path(reference)
    if reference.suffix == ".npz":
        demos = load_embeddings(reference)
    else:
        with Dataset(reference) as ds:
            n = len(ds)
        if not 0 <= episode < n:
            raise EilError(f"--reference-episode {episode}: {reference} has episodes 0..{n - 1}")
        if encoder is None:
            raise EilError("a .h5 --reference needs --encoder to embed it")
        demos = encode(encoder, reference)
    if not 0 <= episode < len(demos):
        raise EilError(
            f"--reference-episode {episode}: {reference} has episodes 0..{len(demos) - 1}"
        )
    return demos[episode]


def _clean(files: list[Path], paths: list, encoder: Path | None):
    """The clean demos' embeddings, one list per encoding (None: no clean demos): a .npz
    per embeddings file, in their order, or one .h5 embedded with ``encoder``."""
    if not files:
        return None
    if len(files) == 1 and files[0].suffix != ".npz":
        if encoder is None or len(paths) > 1:
            raise EilError(
                f"--clean {files[0]}: a dataset is embedded with --encoder; with "
                "several --embeddings give each encoder's embeddings of it (.npz)"
            )
        return [encode(encoder, files[0])]
    if len(files) != len(paths) or any(f.suffix != ".npz" for f in files):
        raise EilError(
            f"--clean: {len(files)} files for {len(paths)} encodings; give one "
            ".npz per --embeddings, in their order, or one .h5 with --encoder"
        )
    return [load_embeddings(f) for f in files]


def _uva(encodings, options: list[UVAConfig], labels, clean, returns) -> tuple:
    """UVA with the best of ``options`` on the best of ``encodings`` (per encoder, the demos'
    embeddings), by the label-free score (``eil/align/choose.py``; ``clean``: per encoder
    the clean demos' embeddings, or None; ``returns``: per demo its frames in returns, or
    None): (the chosen candidate, what each candidate scored; labels, where every demo has
    them, score each candidate beside it)."""
    best, tried = choose(encodings, options, clean=clean, returns=returns)
    records = [
        {
            **({"encoder": c.encoder} if len(encodings) > 1 else {}),
            "options": c.options.model_dump(),
            "score": c.score,
            "agreement": c.agreement,
            "quality": c.summary["overall"],
            **(
                {"metrics": selection_metrics(c.alignment.keep, labels)["overall"]}
                if labels
                else {}
            ),
        }
        for c in tried
    ]
    return tried[best], records


def _embeddings_files(method: str, embeddings, reference) -> list[Path | None]:
    """The embeddings files ``align`` reads (one None: encode with the encoder), after
    checking the method against what it was given."""
    if method not in METHODS:
        raise EilError(f"--method must be one of {', '.join(METHODS)}, got {method!r}")
    if method != "uva" and reference is None:
        raise EilError(f"--method {method} needs a perfect --reference demo")
    if method == "uva" and reference is not None:
        raise EilError("--method uva uses no reference; drop --reference")
    if not isinstance(embeddings, list | tuple):
        return [embeddings]
    if method != "uva":
        raise EilError(f"--method {method} aligns one encoder's embeddings, got {len(embeddings)}")
    return list(embeddings)


def clean_dataset(files: list[Path]) -> Path | None:
    """The clean demos' dataset, which sets how loosely a return may close: the .h5 given,
    or the dataset the first clean embeddings file was made from, where it is still there as
    it was (its checksum)."""
    if not files:
        return None
    if files[0].suffix != ".npz":
        return files[0]
    _, meta = read_demo_arrays(files[0])
    path = Path(meta.get("dataset_path", ""))
    if path.is_file() and checksum(path) == meta.get("dataset_sha256"):
        return path
    return None


@dataclass
class _Aligned:
    """What one method made of the demos: its alignment and label-free quality, the UVA
    options it used (None for NN and DTW), which encoder's embeddings, the candidates' records
    where eil chose between several, the warnings, and the returns' report where an option
    asked for them."""

    alignment: object
    quality: object
    options: UVAConfig | None = None
    encoder: int = 0
    tried: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    returns: dict | None = None

    def report(self) -> dict:
        """Its part of report.json: the options, UVA's jump split, the returns, the warnings
        and the candidates."""
        uva = self.options is not None
        return {
            "options": self.options.model_dump() if uva else {},
            # keep_short_jumps' split: the jumps up to this many times their demo's pace kept
            **({"short_jump_split": self.alignment.jump_split} if uva else {}),
            # the frames in returns (eil/align/returns.py), where an option asked for them
            **({"returns": self.returns} if self.returns else {}),
            "warnings": self.warnings,
            **({"candidates": self.tried} if self.tried else {}),
        }


def _by_uva(data: Path, encodings, uva, candidates, labels, clean, clean_data) -> _Aligned:
    """UVA's alignment of ``encodings`` (``_uva``), with the warning of a small demo set
    and, where an option asks for them, the demos' returns found in ``data`` (their closure
    set by the clean demos of ``clean_data``)."""
    options = candidates or [uva or UVAConfig()]
    returns = returns_for(options, data, clean_data)
    warnings = [few_demos_warning(len(encodings[0])), returns and returns.warning]
    warnings = [w for w in warnings if w]
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)
    best, tried = _uva(encodings, options, labels, clean, returns and returns.masks)
    return _Aligned(
        best.alignment,
        best.quality,
        best.options,
        best.encoder,
        tried if candidates or len(encodings) > 1 else [],
        warnings,
        returns and returns.report(),
    )


def _by_reference(method: str, embeddings, reference, clean) -> _Aligned:
    """NN's or DTW's alignment of ``embeddings`` to the reference demo's, and its label-free
    quality (``clean``: per encoder the clean demos' embeddings, or None)."""
    alignment = (nn_alignment if method == "nn" else dtw_alignment)(embeddings, reference)
    return _Aligned(
        alignment, selection_quality(embeddings, alignment.keep, clean=clean and clean[0])
    )


def align(
    data: Path,
    out: Path,
    method: str = "uva",
    *,
    embeddings: Path | list[Path] | None = None,
    encoder: Path | None = None,
    reference: Path | None = None,
    reference_episode: int = 0,
    force: bool = False,
    uva: UVAConfig | None = None,
    candidates: list[UVAConfig] | None = None,
    clean: Path | list[Path] | None = None,
    clean_data: Path | None = None,
) -> dict:
    """Align ``data`` into ``out`` (selection.npz, report.json, alignment.png); ``uva``:
    UVA's options, or ``candidates`` to choose between without labels; ``embeddings``: one
    file, or several encoders' to choose between (UVA); ``clean``: demos with no extraneous
    stretch, whose estimates the quality adds and the choice goes by (quality.py);
    ``clean_data``: their dataset, which sets how loosely a return may close (returns.py;
    default: ``clean_dataset``)."""
    data, paths = Path(data), _embeddings_files(method, embeddings, reference)
    several = isinstance(embeddings, list | tuple)
    encodings = [_embed(data, p, encoder, reference) for p in paths]
    given = [] if clean is None else clean if isinstance(clean, list | tuple) else [clean]
    clean_files = [Path(c) for c in given]
    clean_encodings = _clean(clean_files, paths, encoder)
    with Dataset(data) as ds:
        labels = [ep.extraneous for ep in ds]
        robot = ds.attrs.get("robot", "sim")  # where the demos were collected
    labels = labels if all(lab is not None for lab in labels) else None
    if method == "uva":
        clean_data = clean_data or clean_dataset(clean_files)
        made = _by_uva(data, encodings, uva, candidates, labels, clean_encodings, clean_data)
    else:
        ref = reference_embedding(reference, reference_episode, encoder)
        made = _by_reference(method, encodings[0], ref, clean_encodings)
    report = {
        "method": method,
        **made.report(),
        "data": str(data),
        "robot": robot,
        "embeddings": str(paths[made.encoder]) if paths[made.encoder] else None,
        **(
            {"encoder_candidate": made.encoder, "encoder_embeddings": list(map(str, paths))}
            if several
            else {}
        ),
        "encoder": str(encoder) if encoder else None,
        "reference": str(reference) if reference else None,
        "reference_episode": reference_episode if reference else None,
        "clean": [str(c) for c in clean_files] or None,
    }
    inputs = (data, *paths, encoder, reference, *clean_files)
    return write_alignment(out, data, made.alignment, made.quality, labels, report, inputs, force)


def write_alignment(out, data, alignment, quality, labels, report, inputs, force) -> dict:
    """An alignment's folder: selection.npz, report.json (``report`` completed with the
    counts, the label-free quality and, where there are labels, their metrics),
    alignment.png and, for UVA, each demo's walk (paths.npz, what ``eil filter`` joins
    new demos to)."""
    method = report["method"]
    report = {
        **report,
        "demos": len(alignment.keep),
        "kept_frames": int(sum(k.sum() for k in alignment.keep)),
        "frames": int(sum(len(k) for k in alignment.keep)),
        # label-free: what a user without labels judges the selection by (eil/align/quality.py)
        "quality": quality.summary(alignment.keep),
    }
    if labels:
        report["metrics"] = selection_metrics(alignment.keep, labels)
    with RunDir(out, force=force, inputs=inputs) as run:
        save_selection(
            run.file("selection.npz"), alignment.keep, data, method, report["quality"]["overall"]
        )
        if method == "uva":
            save_paths(run.file("paths.npz"), alignment)
        run.write_json("report.json", report)
        plot_alignment(
            alignment,
            run.file("alignment.png"),
            labels,
            title=f"{_made_by(report)} on {Path(data).name}",
            quality=quality,
        )
        run.log(f"aligned {data} with {method}: kept {report['kept_frames']}/{report['frames']}")
        run.mark_complete()
    return report


def _made_by(report: dict) -> str:
    """The method of an alignment as its picture names it (UVA: what made the selection)."""
    if report["method"] != "uva":
        return report["method"].upper()
    by = made_by(report["options"])
    return by[0].upper() + by[1:]


def save_paths(path: Path, alignment) -> None:
    """Each demo's matched path (rounds, frames, distances) as ``steps_<i>``, ``frames_<i>``
    and ``distances_<i>`` of one .npz, written atomically."""
    arrays = {}
    for i, (st, fr, di) in enumerate(
        zip(alignment.steps, alignment.frames, alignment.distances, strict=True)
    ):
        arrays |= {f"steps_{i}": st, f"frames_{i}": fr, f"distances_{i}": di}
    with atomic_output(path, replace=True) as f:
        np.savez(f, **arrays)


def load_paths(path: Path, demos: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """``save_paths``' file: per demo (steps, frames, distances); refused in one line when
    it does not hold ``demos`` of them."""
    try:
        with np.load(path, allow_pickle=False) as z:
            paths = [
                tuple(z[f"{k}_{i}"] for k in ("steps", "frames", "distances")) for i in range(demos)
            ]
    except (OSError, KeyError, ValueError) as err:
        raise EilError(f"{path}: not the paths of {demos} demos ({err})") from None
    return paths


def report_table(report: dict) -> str:
    """The label metrics' table (or the kept count, without labels), and the label-free
    quality's line."""
    if "metrics" not in report:
        table = f"kept {report['kept_frames']} of {report['frames']} frames (dataset has no labels)"
    else:
        table = format_table({report["method"]: report["metrics"]["overall"]})
    return f"{table}\n{quality_line(report['quality']['overall'])}"
