"""``eil results``: the measurements page (``docs/results.md``), generated from ``eil run``
folders, with the paper's numbers beside ours and, for each run, where its setting differs
from the paper's.

Nothing on the page is typed by hand: our figures come from each folder's ``results.json``,
its settings from ``pipeline.json``, the paper's figures from the tables below (Tables 1, 2
and 5 of the paper, its psi_I,A encoder: images and actions).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from eil import EilError
from eil.align.choose import label_free_score
from eil.align.uva import UVAConfig
from eil.files import atomic_output
from eil.runs import read_json, read_marker, require_complete
from eil.stages.differences import differences, encoder_differences, reads_action_length
from eil.stages.layout import chosen_encoder, encoder_suffix
from eil.stages.paper import (
    PAPER_MIN_DISTANCE,
    PAPER_SUCCESS,
    SYMBOLS,
    in_paper_order,
    mean_std,
    paper_extraneous,
    paper_mean_std,
)
from eil.stages.policy_results import deployments_table, evaluations_table, is_deploy_folder
from eil.stages.profile import EmbedSettings, Profile, stored_profile
from eil.stages.tables import tables_markdown

EMBED_DEFAULTS = EmbedSettings()  # an encoder setting that differs is named in the tables


def method_table(task: str, methods: dict[str, dict]) -> str:
    """Ours beside the paper's, one row per method: success (%), minimum distance (cm), and
    what the paper does not report: success at the episode's end (Reach, Push) and the
    orbit deviation (Stir)."""
    final = any("final_success_rate" in m for m in methods.values())
    stir = any("deviation" in m for m in methods.values())
    head = ["method", "success (%)", "paper", "min distance (cm)", "paper"]
    head += ["success at the end (%)"] if final else []
    head += ["orbit deviation (cm)"] if stir else []
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name in in_paper_order(methods):
        m = methods[name]
        row = [
            name,
            mean_std(m.get("success_rate"), 100, 1),
            paper_mean_std(PAPER_SUCCESS.get(task, {}).get(name), 1, 0),
            mean_std(m.get("min_distance"), 100, 2),
            paper_mean_std(PAPER_MIN_DISTANCE.get(task, {}).get(name), 100, 2),
        ]
        row += [mean_std(m.get("final_success_rate"), 100, 1)] if final else []
        row += [mean_std(m.get("deviation"), 100, 2)] if stir else []
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def alignment_table(
    task: str, overall: dict, quality: dict | None = None, real: bool = False
) -> str:
    """The extraneous share before and after UVA and the task frames UVA kept, and beside
    them their label-free estimates and UVA's stability (``eil/align/quality.py``; "-" for
    a run made before eil computed them). ``real``: demos from the arm, beside the paper's
    real-arm shares (Table 4)."""
    paper = paper_extraneous(task, real)
    ours = (
        f"{100 * overall['extraneous_share_before']:.1f} % → "
        f"{100 * overall['extraneous_share_after']:.1f} %"
    )
    estimates = _estimates(quality)
    return (
        "| extraneous share, before → after UVA | paper (ψ_I,A) | task frames kept "
        "| label-free: est. extraneous after | est. task kept | stability |\n"
        "|---|---|---|---|---|---|\n"
        f"| {ours} | {paper} | {100 * overall['task_kept']:.1f} % | {' | '.join(estimates)} |"
    )


def _is_chosen(report: dict, candidate: dict) -> bool:
    """Whether ``candidate`` (a record of ``report["candidates"]``) is the one its align
    stage kept: its encoder and its UVA options."""
    kept = (report.get("encoder_candidate", 0), report["options"])
    return (candidate.get("encoder", 0), candidate["options"]) == kept


def candidates_table(report: dict, encoders: list[str] | None = None) -> str:
    """The encoders (``encoders``: each candidate's recipe; by default the names of their
    embeddings files, where there were several) and sets of UVA options an align stage
    chose between (``eil/align/choose.py``): each pair's label-free score and figures, and
    beside them what the labels say of it ("" when it had none to choose between)."""
    tried = report.get("candidates") or []
    if not tried:
        return ""
    if encoders is None:
        encoders = [f"`{Path(e).name}`" for e in report.get("encoder_embeddings", [])]
    base = tried[0]["options"]
    what = "Encoders and UVA options" if encoders else "UVA options"
    lines = [
        f"{what} chosen between without labels (the label metrics only score):\n",
        "| options | label-free score | agreement | est. extraneous after | est. task kept "
        "| stability | extraneous after (labels) | task kept (labels) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in tried:
        diff = {k: v for k, v in c["options"].items() if v != base[k]}
        name = ", ".join(f"{k} {v}" for k, v in diff.items()) or "the first set of options"
        if encoders:
            name = f"{encoders[c.get('encoder', 0)]}; {name}"
        if _is_chosen(report, c):
            name = f"**{name}** (chosen)"
        q, m = c["quality"], c.get("metrics")
        labelled = (
            [f"{100 * m['extraneous_share_after']:.1f} %", f"{100 * m['task_kept']:.1f} %"]
            if m
            else ["-", "-"]
        )
        row = [
            name,
            f"{c['score']:.3f}",
            f"{c['agreement']:.3f}" if "agreement" in c else "-",
            f"{100 * q['unsupported_kept_share']:.1f} %",
            f"{100 * q['supported_kept']:.1f} %",
            f"{q['stability']:.2f}" if "stability" in q else "-",
            *labelled,
        ]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n\n"


def _figure(png: Path, caption: str, page_dir: Path | None) -> str:
    """A link to ``png``, relative to the page's folder (none without either)."""
    if page_dir is None or not png.is_file():
        return ""
    rel = Path(os.path.relpath(png.resolve(), Path(page_dir).resolve())).as_posix()
    return f"![{caption}]({rel})\n\n"


def _pictures(folder: Path, page_dir: Path | None) -> str:
    """The run's alignment figure, and the learning curve of each policy that acted in the
    sim to learn (RL, RIL-Co: their episode returns over training)."""
    alignment = folder / "align" / "alignment.png"
    out = _figure(alignment, "UVA alignment, extraneous frames shaded", page_dir)
    for png in sorted((folder / "policies").glob("*/returns.png")):
        out += _figure(png, f"{png.parent.name}: episode returns over training", page_dir)
    return out


def _align_report(folder: Path) -> dict:
    """The run's align/report.json ({} where there is none)."""
    path = Path(folder) / "align" / "report.json"
    return read_json(path) if path.is_file() else {}


def _run_info(folder: Path) -> tuple[dict, Profile]:
    """A run folder's pipeline.json, and the profile it records."""
    path = Path(folder) / "pipeline.json"
    info = read_json(path)
    return info, stored_profile(info.get("profile") or {}, str(path))


def run_section(folder: Path, page_dir: Path | None = None) -> str:
    """One run folder's section of the page (``page_dir``: where the page is written, for
    the link to the alignment figure)."""
    folder = Path(folder)
    require_complete(folder, "eil results: run")
    results = read_json(folder / "results.json")
    info, profile = _run_info(folder)
    task = results["task"]
    made = (read_marker(folder) or {}).get("created", "?")
    align = _align_report(folder)
    encoders = [
        encoder_recipe(profile.with_encoder(k)) for k in range(len(profile.embed_candidates))
    ]
    profile = profile.as_aligned(align)  # the encoder and UVA options the alignment kept
    real = _demos_robot(results) != "sim"
    found = differences(profile, results.get("train_seeds", 1), results["methods"])
    if len(encoders) > 1:
        found.insert(
            0,
            f"encoder: the best of {len(encoders)} candidates by the label-free score and "
            "the agreement with their consensus, each trained (the paper trains one)",
        )
    bullets = "\n".join(f"- {d}" for d in found)
    return (
        f"## {task.capitalize()} ({profile.name} profile, {profile.collect.action_space} "
        "actions)\n\n"
        f"Run folder `{folder.name}`, made {made}, {_demos(info, results, profile)}, "
        f"{profile.eval.seeds} × {profile.eval.episodes} evaluation episodes.\n\n"
        f"{method_table(task, results['methods'])}\n\n"
        f"{alignment_table(task, results['alignment'], results.get('alignment_quality'), real)}"
        "\n\n"
        f"{candidates_table(align, encoders)}"
        f"{_pictures(folder, page_dir)}"
        f"Where this setting differs from the paper's:\n\n{bullets}\n"
    )


def _demos_robot(results: dict) -> str:
    """The robot a run's training demos were collected on (older runs: the sim's)."""
    return results.get("demos_robot", "sim")


def _results_of(folder: Path) -> dict:
    """A run's results.json, or nothing for one stopped before its table."""
    path = Path(folder) / "results.json"
    return read_json(path) if path.is_file() else {}


def _demos(info: dict, results: dict, profile: Profile) -> str:
    """Whose demos a run learnt from: the sim's collection of its seed, or those given by
    ``--data`` (the robot they were collected on)."""
    count = results.get("training_demos", profile.collect.episodes)  # older runs: the profile's
    if info.get("data") is None:
        return f"seed {info.get('seed', 0)}; {count} training demos"
    robot = _demos_robot(results)
    said = f"demos collected on {robot}, given by `--data`; {count} training demos"
    if robot != "sim":  # the arm's demos, judged in the sim below and on the arm in Table 4's
        said += (
            " (the table below is their policies in the PyBullet sim, whose arm covers about "
            "60 % of each move where the arm covers all of it; their trials on the arm are "
            "under Deployments)"
        )
    return said


def is_run_folder(folder: Path) -> bool:
    """An ``eil run`` folder that got to its table (else one stopped after a stage, or an
    ``eil eval`` or ``eil tables`` folder)."""
    return (Path(folder) / "pipeline.json").is_file() and (Path(folder) / "results.json").is_file()


def is_aligned_run(folder: Path) -> bool:
    """An ``eil run`` folder that got as far as its alignment (``--until align`` or more)."""
    folder = Path(folder)
    return (folder / "pipeline.json").is_file() and (folder / "align" / "report.json").is_file()


def _estimates(quality: dict | None) -> list[str]:
    """The label-free figures' cells ("-" for a run made before eil computed them)."""
    if quality is None:
        return ["-", "-", "-"]
    return [
        f"{100 * quality['unsupported_kept_share']:.1f} %",
        f"{100 * quality['supported_kept']:.1f} %",
        f"{quality['stability']:.2f}" if "stability" in quality else "-",
    ]


def encoder_recipe(profile: Profile) -> str:
    """A profile's encoder in a few words: inputs, objective, how psi_A reads an action,
    any temporal head, a learning rate other than the default."""
    e = profile.embed
    parts = [SYMBOLS[e.inputs]]
    parts.append("TCC" if e.aux == "none" else f"TCC + {e.aux} ({e.aux_weight:g}, {e.aux_readout})")
    if reads_action_length(profile):
        parts.append("action length kept")
    if e.lr != EMBED_DEFAULTS.lr:
        parts.append(f"lr {e.lr:g}")
    if profile.temporal is not None:
        parts.append(f"GRU ({profile.temporal.target})")
    return ", ".join(parts)


def _heldout(folder: Path) -> str:
    """The encoder the run's alignment kept, on its held-out perfect demos: Kendall's tau
    and cycle-consistency ("-" where the folder does not keep its metrics.json)."""
    path = Path(folder) / f"embed{encoder_suffix(chosen_encoder(folder))}" / "metrics.json"
    val = read_json(path).get("val", {}) if path.is_file() else {}
    if "kendall_tau" not in val:
        return "-"
    return f"{val['kendall_tau']:.2f} / {val['cycle_consistency']:.2f}"


def _labels_pick(report: dict) -> str:
    """Where an align stage chose between candidates: the one the labels rate best (task
    kept less extraneous left, the label-free score's counterpart), as "left / kept", to
    judge the label-free choice by ("-" without candidates)."""
    rated = [c["metrics"] for c in report.get("candidates") or [] if "metrics" in c]
    if not rated:
        return "-"
    best = max(rated, key=lambda m: m["task_kept"] - m["extraneous_share_after"])
    return f"{100 * best['extraneous_share_after']:.1f} % / {100 * best['task_kept']:.1f} %"


def _choice(report: dict) -> str:
    """The label-free score of a run's selection and, where it was chosen among several
    encoders, its agreement with their consensus (``eil/align/choose.py``)."""
    q = (report.get("quality") or {}).get("overall")
    if q is None:
        return "-"
    agreement = [
        c["agreement"]
        for c in report.get("candidates") or []
        if "agreement" in c and _is_chosen(report, c)
    ]
    several = "encoder_candidate" in report and agreement
    return f"{label_free_score(q):.3f}" + (f" + {agreement[0]:.3f}" if several else "")


def alignment_studies_table(folders: list[Path]) -> str:
    """One row per run's aligned dataset: the label metrics, the label-free figures and
    score beside them, the UVA options it ran with where they differ from ``UVAConfig``'s
    defaults and its encoder (chosen without labels where its profile offered candidates,
    with the candidate the labels would have picked beside), and the paper's Table 5
    share."""
    lines = [
        "| run | task | actions | seed | extraneous, before → after | task kept | ≤ 5 % and ≥ 85 % "
        "| paper (ψ_I,A) | est. extraneous after | est. task kept | stability "
        "| label-free score (+ agreement) "
        "| UVA options | encoder | held-out τ / cycle | labels' pick: left / kept |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for f in folders:
        info, profile = _run_info(f)
        report = _align_report(f)
        m, q = report["metrics"]["overall"], (report.get("quality") or {}).get("overall")
        default = UVAConfig()
        options = {k: v for k, v in report["options"].items() if v != getattr(default, k)}
        good = m["extraneous_share_after"] <= 0.05 and m["task_kept"] >= 0.85
        chosen = " (chosen)" if report.get("candidates") else ""
        several = len(profile.embed_candidates)
        profile = profile.as_aligned(report)
        row = [
            f"`{Path(f).name}`",
            info["task"],
            profile.collect.action_space,
            str(info.get("seed", 0)),
            f"{100 * m['extraneous_share_before']:.1f} % → "
            f"{100 * m['extraneous_share_after']:.1f} %",
            f"{100 * m['task_kept']:.1f} %",
            "yes" if good else "no",
            paper_extraneous(info["task"], _demos_robot(_results_of(f)) != "sim"),
            *_estimates(q),
            _choice(report),
            (", ".join(f"{k} {v}" for k, v in options.items()) or "defaults") + chosen,
            encoder_recipe(profile) + (f" (chosen of {several})" if several > 1 else ""),
            _heldout(f),
            _labels_pick(report),
        ]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def is_tables_folder(folder: Path) -> bool:
    """An ``eil tables`` output folder."""
    return (Path(folder) / "tables.json").is_file()


def tables_section(folders: list[Path]) -> str:
    """The paper's Tables 5 and 6 from ``eil tables`` folders (their tables.json)."""
    runs = [r for f in folders for r in read_json(Path(f) / "tables.json")["runs"]]
    names = ", ".join(f"`{Path(f).name}`" for f in folders)
    notes = []
    for r in runs:
        if r.get("profile"):  # tables.json of an earlier eil has none
            profile = stored_profile(r["profile"], f"{r['run']}/pipeline.json")
            found = encoder_differences(profile, inputs=False)
            notes.append(f"{r['task']}: " + "; ".join(found) if found else f"{r['task']}: none")
    where = "".join(f"- {n}\n" for n in notes)
    return (
        "## Tables 5 and 6: extraneous content after filtering\n\n"
        f"By `eil tables` ({names}), counted as the paper counts (NN and DTW: one match per "
        "reference frame, repeats included, against the first perfect demo); each encoder "
        "trained as its run's profile trains its own, only its inputs changed.\n\n"
        + tables_markdown(runs)
        + (f"\nWhere these encoders and UVA differ from the paper's:\n\n{where}" if where else "")
    )


def results_page(folders: list[Path], command: str, page_dir: Path | None = None) -> str:
    """The whole page: a header saying how it was made, one section per run, then one
    table of the evaluation folders among ``folders`` (studies of single policies)."""
    if not folders:
        raise EilError("eil results: give at least one eil run or eil eval folder")
    runs = [f for f in folders if is_run_folder(f)]
    aligned = [f for f in folders if is_aligned_run(f)]
    tables = [f for f in folders if is_tables_folder(f)]
    deployed = [f for f in folders if is_deploy_folder(f)]
    evals = [f for f in folders if f not in runs + aligned + tables + deployed]
    sections = [run_section(f, page_dir) for f in runs]
    if len(aligned) > 1:
        sections.append(
            "## Every alignment\n\n"
            "Each run's dataset of demos with extraneous segments, aligned as its profile "
            "aligns (a run stopped with `--until align` included), scored by its labels "
            "beside the label-free figures a user without labels has and what eil chooses "
            "by (eil/align/choose.py: the score, plus the agreement with the encoders' "
            "consensus where there were several); where it chose between candidates, the last "
            "column is the one the labels rate best (task kept less extraneous left), which "
            "only scores the choice. Issue 17's bar: at most 5 % extraneous frames left, at "
            "least 85 % of the task kept.\n\n"
            f"{alignment_studies_table(aligned)}\n"
        )
    if tables:
        sections.append(tables_section(tables))
    if evals:
        sections.append(
            "## Policy evaluations\n\n"
            "Single policies evaluated by `eil eval` on scenes no collection seed makes (seeds "
            "× episodes), each trained as its report records.\n\n"
            f"{evaluations_table(evals)}\n"
        )
    if deployed:
        sections.append(
            "## Deployments\n\n"
            "Policies run by `eil deploy --episodes N` (trials from scene seeds `--seed`, "
            "`--seed` + 1, ...), on the sim or on the Franka backend against "
            "franky-sim with the sim camera: the paper's Table 4 setting (the real arm, six "
            "discrete moves, 20 trials), judged as the sim judges success.\n\n"
            f"{deployments_table(deployed)}\n"
        )
    head = (
        "# Results\n\n"
        f"Generated by `{command}` on {time.strftime('%Y-%m-%d')} from the run folders below; "
        "do not edit by hand. Paper: Tables 1 (success), 2 (minimum distance), 4 (the real "
        "arm, beside deployments) and 5 (extraneous share after UVA, its ψ_I,A encoder).\n"
    )
    return "\n".join([head, *sections])


def summary_table(folders: list[Path]) -> str:
    """One row per run (its folder, from where the runs' folders part): each method's
    success (%), ours with the paper's in brackets."""
    runs = [Path(f) for f in folders if is_run_folder(f)]
    if not runs:
        raise EilError("eil results --readme: no eil run folder among the folders given")
    common = Path(os.path.commonpath([f.resolve().parent for f in runs]))
    rows = [read_json(f / "results.json") for f in runs]
    kinds = [_run_info(f)[1].collect.action_space for f in runs]
    names = in_paper_order(n for r in rows for n in r["methods"])
    lines = [
        "| task (profile) | run | " + " | ".join(names) + " |",
        "|" + "---|" * (len(names) + 2),
    ]
    for f, r, kind in zip(runs, rows, kinds, strict=True):
        cells = []
        for name in names:
            m = r["methods"].get(name)
            paper = PAPER_SUCCESS.get(r["task"], {}).get(name)
            ours = "-" if m is None else f"{100 * m['success_rate']['mean']:.0f}"
            cells.append(ours + ("" if paper is None else f" ({paper[0]})"))
        label = r["profile"] + ("" if kind == "continuous" else f", {kind}")
        if _demos_robot(r) != "sim":  # the arm's demos, their policies in the sim
            label += f", {_demos_robot(r)} demos"
        where = f.resolve().relative_to(common).as_posix()
        lines.append(f"| {r['task']} ({label}) | `{where}` | " + " | ".join(cells) + " |")
    return "\n".join(lines)


BEGIN, END = "<!-- results: generated by eil results -->", "<!-- results: end -->"


def with_summary(text: str, table: str, where: Path) -> str:
    """``text`` (a README) with the block between the results markers replaced by
    ``table``."""
    if BEGIN not in text or END not in text:
        raise EilError(f"{where}: no block to update (the lines {BEGIN} and {END})")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{BEGIN}\n{table}\n{END}{tail}"


def write_text(out: Path, text: str) -> Path:
    with atomic_output(Path(out), replace=True) as f:
        f.write(text.encode())
    return Path(out)
