"""``eil report``: one self-contained HTML page for an ``eil run`` or ``eil align`` folder,
for a person who would rather look than read arrays.

The page holds, each where the folder has it: the results (``eil results``' section of the
run: ours beside the paper's, and where the setting differs), the alignment table and the
UVA candidates chosen between, the alignment figure, for each demo a strip of its frames
with the ones the selection dropped washed out and the labelled extraneous ones framed in
red (so a bright red frame is extraneous and kept, a washed-out one without red a task frame
dropped), the rollout videos and the training curves. Every picture and video is embedded
(base64), so the one file can be mailed or archived. A line of script sets the page's title
to how many of its images loaded, which the browser test reads.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

import imageio.v3 as iio
import markdown
import numpy as np

from eil import EilError
from eil.align.files import load_selection
from eil.data.dataset import Dataset
from eil.data.video import contact_sheet, mark_frames
from eil.files import atomic_output
from eil.runs import read_json, require_complete
from eil.stages.align import report_table
from eil.stages.alignment_results import candidates_table
from eil.stages.results import run_section

MARKER = "<!-- eil report -->"  # the first line of every page: what --force may replace
THUMB = 42  # pixels: the side of each frame in a demo's strip
# learning curves besides policies/*: every encoder (embed/, embed-tcn/, embed-c1/, ...) and
# temporal head
CURVES = ("embed*", "temporal*")
STYLE = """
body { font-family: sans-serif; margin: 2em; max-width: 1400px; }
table { border-collapse: collapse; margin: 1em 0; }
th, td { border: 1px solid #bbb; padding: 3px 8px; text-align: left; }
.strip { overflow-x: auto; margin: 0.2em 0 1em; }
.strip img { image-rendering: pixelated; display: block; }
figure { display: inline-block; margin: 0.5em; }
.figure img { max-width: 100%; height: auto; }
"""
SCRIPT = """
window.addEventListener("load", () => {
  const images = Array.from(document.images);
  const broken = images.filter((i) => !i.complete || i.naturalWidth === 0).length;
  document.title = "eil report: " + images.length + " images, " + broken + " broken";
});
"""


def _data_uri(data: bytes, mime: str) -> str:
    return f"data:{mime};base64,{base64.b64encode(data).decode()}"


def _png(array: np.ndarray) -> str:
    return _data_uri(iio.imwrite("<bytes>", array, extension=".png"), "image/png")


def _img(path: Path, alt: str) -> str:
    return f'<img alt="{html.escape(alt)}" src="{_data_uri(path.read_bytes(), "image/png")}">'


def demo_strips(data: Path, keep: list[np.ndarray]) -> str:
    """Per demo one row of its frames: dropped ones washed out, labelled extraneous ones
    framed red, with a caption counting where selection and labels disagree."""
    parts = []
    with Dataset(data) as ds:
        for i, (ep, k) in enumerate(zip(ds, keep, strict=True)):
            rgb = ep.rgb[()]
            stride = max(1, rgb.shape[1] // THUMB)
            labels = ep.extraneous
            frames = mark_frames(rgb[:, ::stride, ::stride], labels, 1, 2, dropped=~k)
            caption = f"demo_{i}: kept {int(k.sum())} of {len(k)} frames"
            if labels is not None:
                caption += (
                    f"; extraneous kept {int((k & labels).sum())}, "
                    f"task dropped {int((~k & ~labels).sum())}"
                )
            strip = _png(contact_sheet(frames, columns=len(frames)))
            parts.append(
                f'<div>{html.escape(caption)}</div><div class="strip">'
                f'<img alt="demo_{i} frames" src="{strip}"></div>'
            )
    return "\n".join(parts)


def _videos(folder: Path) -> str:
    videos = sorted((folder / "eval").glob("*/rollout_*.mp4"))
    return "\n".join(
        f'<figure><video controls muted src="{_data_uri(v.read_bytes(), "video/mp4")}">'
        f"</video><figcaption>{html.escape(v.parent.name)}: {v.stem}</figcaption></figure>"
        for v in videos
    )


def _curves(folder: Path) -> str:
    runs = [r for pattern in CURVES for r in sorted(folder.glob(pattern)) if r.is_dir()]
    runs += sorted((folder / "policies").glob("*"))
    return "\n".join(
        f"<figure>{_img(r / 'loss.png', r.name)}<figcaption>{html.escape(r.name)}</figcaption>"
        "</figure>"
        for r in runs
        if (r / "loss.png").is_file()
    )


def _sections(folder: Path) -> tuple[str, list[tuple[str, str]]]:
    """The page's title and its (heading, HTML) sections for a run or an align folder."""
    if (folder / "pipeline.json").is_file():
        require_complete(folder, "eil report: run")
        align = folder / "align"
        results = markdown.markdown(run_section(folder), extensions=["tables"])
        sections = [("Results", results)]
        data = folder / "data" / "extraneous.h5"
    elif (folder / "selection.npz").is_file() and (folder / "report.json").is_file():
        require_complete(folder, "eil report: alignment")
        align = folder
        rep = read_json(folder / "report.json")
        text = f"{report_table(rep)}\n\n{candidates_table(rep)}"
        sections = [("Alignment", markdown.markdown(text, extensions=["tables"]))]
        data = Path(rep["data"])
    else:
        raise EilError(f"{folder}: neither an eil run folder nor an eil align folder")
    if (align / "alignment.png").is_file():
        figure = _img(align / "alignment.png", "alignment")
        sections.append(("Alignment figure", f'<div class="figure">{figure}</div>'))
    if (align / "selection.npz").is_file():
        keep = load_selection(align / "selection.npz", data)
        title = "Each demo: dropped frames washed out, extraneous labels in red"
    else:  # a run of methods that read no encoder aligns nothing
        with Dataset(data) as ds:
            keep = [np.ones(len(ep), dtype=bool) for ep in ds]
        title = "Each demo (not aligned): extraneous labels in red"
    sections.append((title, demo_strips(data, keep)))
    videos, curves = _videos(folder), _curves(folder)
    sections += [("Rollouts", videos)] if videos else []
    sections += [("Training curves", curves)] if curves else []
    return f"eil report: {folder.name}", sections


def page(title: str, sections: list[tuple[str, str]]) -> str:
    body = "\n".join(f"<h2>{html.escape(h)}</h2>\n{content}" for h, content in sections)
    return (
        f'{MARKER}\n<!DOCTYPE html>\n<html><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{STYLE}</style></head>\n"
        f"<body><h1>{html.escape(title)}</h1>\n{body}\n<script>{SCRIPT}</script></body></html>\n"
    )


def report(folder: Path, out: Path | None = None, force: bool = False) -> Path:
    """Write the page for ``folder`` to ``out`` (default FOLDER/report.html, replaced on
    each call; elsewhere, an existing file only with ``force`` and only an earlier page)."""
    folder = Path(folder)
    out = Path(out) if out is not None else folder / "report.html"
    own = out.resolve() == (folder / "report.html").resolve()
    if out.exists() and not own:
        if not force:
            raise EilError(f"{out} already exists (use --force to replace it)")
        with open(out, "rb") as f:
            if f.read(len(MARKER)) != MARKER.encode():
                raise EilError(f"{out} is not an eil report: --force replaces only those")
    title, sections = _sections(folder)
    with atomic_output(out, replace=True) as f:
        f.write(page(title, sections).encode())
    return out
