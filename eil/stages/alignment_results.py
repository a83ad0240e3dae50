"""The results page's tables of alignments (``eil/stages/results.py``): a run's extraneous
share before and after UVA beside the paper's, the encoders and UVA options its align stage
chose between without labels, and one row per aligned dataset (issue 17's bar), each with
the label-free figures a user without labels has beside the label metrics."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

from eil.align.choose import label_free_score
from eil.align.uva import UVAConfig, made_by
from eil.runs import read_json, read_marker
from eil.stages.differences import reads_action_length
from eil.stages.layout import chosen_encoder, encoder_suffix
from eil.stages.paper import SYMBOLS, paper_extraneous
from eil.stages.profile import EmbedSettings, Profile, stored_profile

EMBED_DEFAULTS = EmbedSettings()  # an encoder setting that differs is named in the tables

# UVA alignments made before this time walked as today's do but for a stalled round, which
# pushed every demo on (today only the demos not ahead of the reference): an align folder
# records when it was made, not which walk made it.
OLDER_WALK_BEFORE = "2026-12-24T11:49:51"
OLDER_WALK = (
    "a stalled round of UVA's walk pushed every demo on (today only those not ahead of the "
    "reference; docs/measured/walk-bound-study.md)"
)


# Demos collected before ``extraneous.start_within_task`` drew a segment's start from
# ``start`` alone: a demo whose expert was done first got the segment at its very end.
OLDER_DRAW = (
    "its demos' segments were drawn to start by `extraneous.start` alone, and a demo done "
    "before its draw ended with the segment (today within the expert's own task; the same "
    "draws where the expert always takes its whole episode, as on continuous Reach and Stir)"
)


def older_draw(info: dict) -> bool:
    """Whether the run's demos (its pipeline.json: ``info``) were collected with the older
    draw of segment starts (``OLDER_DRAW``)."""
    extraneous = (info.get("task_config") or {}).get("extraneous") or {}
    return info.get("data") is None and "start_within_task" not in extraneous


def older_walk(folder: Path, report: dict) -> bool:
    """Whether the run's UVA alignment (its align/report.json: ``report``) was made with the
    older walk (``OLDER_WALK``)."""
    made = (read_marker(Path(folder) / "align") or {}).get("created", "")
    return report.get("method") == "uva" and bool(made) and made < OLDER_WALK_BEFORE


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


def is_chosen(report: dict, candidate: dict) -> bool:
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
        if is_chosen(report, c):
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
            *_estimates(q),
            *labelled,
        ]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n\n"


def align_report(folder: Path) -> dict:
    """The run's align/report.json ({} where there is none)."""
    path = Path(folder) / "align" / "report.json"
    return read_json(path) if path.is_file() else {}


def run_info(folder: Path) -> tuple[dict, Profile]:
    """A run folder's pipeline.json, and the profile it records."""
    path = Path(folder) / "pipeline.json"
    info = read_json(path)
    return info, stored_profile(info.get("profile") or {}, str(path))


def results_of(folder: Path) -> dict:
    """A run's results.json, or nothing for one stopped before its table."""
    path = Path(folder) / "results.json"
    return read_json(path) if path.is_file() else {}


def demos_robot(results: dict, align: dict | None = None) -> str:
    """The robot a run's training demos were collected on, as its results.json or its
    align stage's report.json records it (older runs: the sim's)."""
    return results.get("demos_robot") or (align or {}).get("robot") or "sim"


def is_aligned_run(folder: Path) -> bool:
    """An ``eil run`` folder that got as far as its alignment (``--until align`` or more)."""
    folder = Path(folder)
    return (folder / "pipeline.json").is_file() and (folder / "align" / "report.json").is_file()


def _estimates(quality: dict | None) -> list[str]:
    """The label-free figures' cells: the extraneous share left and the task kept as the
    clean demos estimate them where there were clean demos (marked "clean"), else as
    support does, and the stability ("-" for a run made before eil computed them)."""
    if quality is None:
        return ["-", "-", "-"]
    left, kept, mark = "unsupported_kept_share", "supported_kept", ""
    if "clean_task_kept" in quality:
        left, kept, mark = "clean_extraneous_left", "clean_task_kept", " (clean)"
    return [
        f"{100 * quality[left]:.1f} %{mark}",
        f"{100 * quality[kept]:.1f} %{mark}",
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
        if "agreement" in c and is_chosen(report, c)
    ]
    several = "encoder_candidate" in report and agreement
    return f"{label_free_score(q):.3f}" + (f" + {agreement[0]:.3f}" if several else "")


def alignment_studies_table(folders: list[Path]) -> str:
    """One row per run's aligned dataset: the label metrics, the label-free figures and
    score beside them, the UVA options it ran with where they differ from ``UVAConfig``'s
    defaults and its encoder (chosen without labels where its profile offered candidates,
    with the candidate the labels would have picked beside), and the paper's share (its
    Table 5, or Table 4's for a run on the arm's demos)."""
    lines = [
        "| run | task | actions | seed | extraneous, before → after | task kept | ≤ 5 % and ≥ 85 % "
        "| paper (ψ_I,A) | est. extraneous after | est. task kept | stability "
        "| label-free score (+ agreement) "
        "| UVA options | encoder | held-out τ / cycle | labels' pick: left / kept |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for f in folders:
        info, profile = run_info(f)
        report = align_report(f)
        m, q = report["metrics"]["overall"], (report.get("quality") or {}).get("overall")
        default = UVAConfig()
        options = {k: v for k, v in report["options"].items() if v != getattr(default, k)}
        good = m["extraneous_share_after"] <= 0.05 and m["task_kept"] >= 0.85
        chosen = " (chosen)" if report.get("candidates") else ""
        several = len(profile.embed_candidates)
        profile = profile.as_aligned(report)
        row = [
            f"`{Path(f).name}`" + (" (older draw)" if older_draw(info) else ""),
            info["task"],
            profile.collect.action_space,
            str(info.get("seed", 0)),
            f"{100 * m['extraneous_share_before']:.1f} % → "
            f"{100 * m['extraneous_share_after']:.1f} %",
            f"{100 * m['task_kept']:.1f} %",
            "yes" if good else "no",
            paper_extraneous(info["task"], demos_robot(results_of(f), report) != "sim"),
            *_estimates(q),
            _choice(report),
            (", ".join(f"{k} {v}" for k, v in options.items()) or "defaults")
            + chosen
            + (", older walk" if older_walk(f, report) else ""),
            encoder_recipe(profile) + (f" (chosen of {several})" if several > 1 else ""),
            _heldout(f),
            _labels_pick(report),
        ]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


# issue 17's bar for one recipe over the 12 datasets (3 tasks x 2 action spaces x 2 seeds)
BAR_LEFT, BAR_KEPT = 0.05, 0.85
FLOOR_LEFT, FLOOR_KEPT = 0.08, 0.75
ISSUE_SEEDS = (0, 1)  # the run seeds of issue 17's twelve datasets
# the sections of a resolved profile that make its alignment recipe: runs of one profile
# name whose recipe changed between them are not one recipe
RECIPE = ("embed", "embed_candidates", "temporal", "align", "align_candidates")


def _recipe_title(names: list[str], seen: Counter, variants: Counter) -> str:
    """The title of a recipe's table: its profile's name, or the names it ran under (one
    recipe in profiles of other names); a name whose runs hold other recipes too says which
    of them this is."""

    def named(n: str) -> str:
        return f"`{n}`" + (f" (its settings {seen[n]} of {variants[n]})" if variants[n] > 1 else "")

    if len(names) == 1:
        return f"Profile {named(names[0])}"
    return f"Profiles {', '.join(named(n) for n in names[:-1])} and {named(names[-1])} (one recipe)"


def _selection(report: dict) -> str:
    """What made a run's selection: UVA, the returns alone or UVA over the demos with their
    returns cut (eil/align/returns.py), with the share of the clean demos' frames that lie in
    returns where they were found (a return there is a false one)."""
    chosen = made_by(report.get("options") or {})
    share = (report.get("returns") or {}).get("clean_share")
    return chosen + ("" if share is None else f" ({100 * share:.1f} % of clean in returns)")


def _recipe_table(title: str, runs: dict[tuple, Path], infos: dict[Path, dict]) -> str:
    """One recipe's table (``recipe_tables``): its datasets by (task, action space, seed),
    how many of issue 17's meet the bar, and the worst of them against the floor."""
    rows, worst_left, worst_kept = [], 0.0, 1.0
    meet, count = Counter(), Counter()  # by whether the seed is one of issue 17's
    for (task, space, seed), f in sorted(runs.items()):
        report = align_report(f)
        m, q = report["metrics"]["overall"], (report.get("quality") or {}).get("overall")
        left, kept = m["extraneous_share_after"], m["task_kept"]
        meets = left <= BAR_LEFT and kept >= BAR_KEPT
        ours = seed in ISSUE_SEEDS
        meet[ours], count[ours] = meet[ours] + meets, count[ours] + 1
        if ours:  # the floor is of the twelve
            worst_left, worst_kept = max(worst_left, left), min(worst_kept, kept)
        draw = " (older draw)" if older_draw(infos[f]) else ""
        rows.append(
            f"| {task} | {space} | {seed} | `{f.name}`{draw} | {_selection(report)} "
            f"| {100 * left:.1f} % | {100 * kept:.1f} % | {'yes' if meets else 'no'} | "
            + " | ".join(_estimates(q)[:2])
            + " |"
        )
    floor = worst_left <= FLOOR_LEFT and worst_kept >= FLOOR_KEPT
    more = f"; on seeds tuned on nothing, {meet[False]} of {count[False]}" if count[False] else ""
    return (
        f"### {title}\n\n"
        f"{meet[True]} of {count[True]} datasets of seeds "
        f"{' and '.join(map(str, ISSUE_SEEDS))} meet the bar (at most "
        f"{100 * BAR_LEFT:.0f} % extraneous left, at least {100 * BAR_KEPT:.0f} % of the "
        f"task kept){more}; on those two seeds the worst leaves "
        f"{100 * worst_left:.1f} % and the worst keeps {100 * worst_kept:.1f} % "
        f"({'within' if floor else 'beyond'} issue 17's floor of "
        f"{100 * FLOOR_LEFT:.0f} % / {100 * FLOOR_KEPT:.0f} %).\n\n"
        "| task | actions | seed | run | selection | extraneous after | task kept "
        "| meets the bar | est. extraneous after | est. task kept |\n"
        "|---|---|---|---|---|---|---|---|---|---|\n" + "\n".join(rows) + "\n"
    )


def recipe_tables(folders: list[Path]) -> str:
    """Per recipe (the settings ``RECIPE`` of a profile, whatever its name) that aligned
    datasets of more than one task and action space, one table of its datasets (the last
    folder given for each task, action space and seed): the label metrics, the label-free
    estimates beside them, and how many meet issue 17's bar; "" when no recipe did."""
    groups: dict[str, dict[tuple, Path]] = {}
    names: dict[str, list[str]] = {}
    infos: dict[Path, dict] = {}
    for f in folders:
        info, profile = run_info(f)
        if demos_robot(results_of(f), align_report(f)) != "sim":
            continue
        key = (info["task"], profile.collect.action_space, int(info.get("seed", 0)))
        recipe = json.dumps([profile.model_dump(mode="json")[s] for s in RECIPE], sort_keys=True)
        groups.setdefault(recipe, {})[key] = Path(f)
        names.setdefault(recipe, [])
        names[recipe] += [] if profile.name in names[recipe] else [profile.name]
        infos[Path(f)] = info
    variants = Counter(n for ns in names.values() for n in ns)
    seen: Counter = Counter()
    out = []
    for recipe, runs in groups.items():
        seen.update(names[recipe])
        if len({k[:2] for k in runs}) >= 2:
            title = _recipe_title(names[recipe], seen, variants)
            out.append(_recipe_table(title, runs, infos))
    return "\n".join(out)
