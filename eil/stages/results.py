"""``eil results``: the measurements page (``docs/results.md``), generated from ``eil run``
folders, with the paper's numbers beside ours and, for each run, where its setting differs
from the paper's.

Nothing on the page is typed by hand: our figures come from each folder's ``results.json``,
its settings from ``pipeline.json``, the paper's figures from ``eil/stages/paper.py``. The
tables of alignments and of single policies are ``alignment_results.py``'s and
``policy_results.py``'s.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from eil import EilError
from eil.config import UNRECORDED, dotted_changes, load_task_config
from eil.files import atomic_output
from eil.runs import read_json, read_marker, require_complete
from eil.stages.alignment_results import (
    OLDER_DRAW,
    OLDER_WALK,
    align_report,
    alignment_studies_table,
    alignment_table,
    candidates_table,
    demos_robot,
    encoder_recipe,
    is_aligned_run,
    older_walk,
    recipe_tables,
    run_info,
)
from eil.stages.differences import differences, encoder_differences
from eil.stages.layout import split_policy_name
from eil.stages.paper import (
    PAPER_MIN_DISTANCE,
    PAPER_SUCCESS,
    in_paper_order,
    mean_std,
    paper_mean_std,
)
from eil.stages.policy_results import deployments_table, evaluations_table, is_deploy_folder
from eil.stages.profile import Profile, stored_profile
from eil.stages.rerun import changed_since
from eil.stages.tables import row_labels, tables_markdown

# What older runs' scenes were, where it is not today's: their pipeline.json records no task
# configuration.
UNRECORDED_SCENE = {"reach": "its goal drawn as a sphere of 2.5 cm (4 cm today)"}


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


def _figure(png: Path, caption: str, page_dir: Path | None) -> str:
    """A link to ``png``, relative to the page's folder (none without either)."""
    if page_dir is None or not png.is_file():
        return ""
    rel = Path(os.path.relpath(png.resolve(), Path(page_dir).resolve())).as_posix()
    return f"![{caption}]({rel})\n\n"


def _pictures(folder: Path, page_dir: Path | None) -> str:
    """The run's alignment figure, the learning curve of each policy that acted in the sim
    to learn (RL, RIL-Co: their episode returns over training), and RL's reward against the
    task's distance of the frames it visited."""
    alignment = folder / "align" / "alignment.png"
    out = _figure(alignment, "UVA alignment, extraneous frames shaded", page_dir)
    policies = folder / "policies"
    together = {png.stem.removeprefix("returns-") for png in policies.glob("returns-*.png")}
    for png in sorted(policies.glob("returns-*.png")):  # a method's training seeds together
        method = png.stem.removeprefix("returns-")
        out += _figure(png, f"{method}: episode returns over training, each seed", page_dir)
    for png in sorted(policies.glob("*/returns.png")):
        if split_policy_name(png.parent.name)[0] not in together:
            out += _figure(png, f"{png.parent.name}: episode returns over training", page_dir)
    for png in sorted(policies.glob("*/reward.png")):
        out += _figure(png, f"{png.parent.name}: its reward against the task's distance", page_dir)
    return out


def _return_ends(results: dict) -> str:
    """The curves of the methods that acted in the sim to learn, in numbers: each training
    seed's episode return at the start and the end of its training ("" for a run without
    them, or made before eil recorded them)."""
    ends = results.get("return_ends") or {}
    if not ends:
        return ""
    lines = "".join(
        f"- {name}: {', '.join(f'{a:.1f} → {b:.1f}' for a, b in pairs)}\n"
        for name, pairs in ends.items()
    )
    return (
        "Episode return over training, the mean of the first tenth of its episodes → of the "
        f"last tenth, a pair a training seed:\n\n{lines}\n"
    )


def _number(x: float | None, scale: float = 1.0, digits: int = 2) -> str:
    """``x * scale`` to ``digits`` places; "-" for a value JSON stored as null (a NaN)."""
    return "-" if x is None else f"{scale * x:.{digits}f}"


def _reward_check_line(c: dict) -> str:
    """One training seed's ``reward_check`` (eil/stages/rl.py) in words."""
    line = (
        f"rank correlation {_number(c['rank_correlation'])}; the 1 % best-rewarded frames at "
        f"{_number(c['distance_at_best_reward_m'], 100, 1)} cm, the closest at "
        f"{_number(c['closest_m'], 100, 1)} cm; {_number(c['success_share'], 100, 1)} % of "
        f"{c['frames']} frames under the success distance"
    )
    if "action_rank_correlation" in c:
        shortness = _number(c["action_rank_correlation"])
        line += f"; rank correlation with the action's shortness {shortness}"
    return line


def _reward_checks(results: dict) -> str:
    """How each learned reward leads to the task, over the frames its agent visited, a line
    a training seed ("" for a run without them)."""
    checks = results.get("reward_check") or {}
    lines = "".join(
        f"- {name}, seed {k}: {_reward_check_line(c)}\n"
        for name, seeds in checks.items()
        for k, c in enumerate(seeds)
    )
    if not lines:
        return ""
    return (
        "The learned reward against the task's distance of each frame the agent visited in "
        "training (Reach: the gripper's to the goal; Push: the cube's to the goal, on the "
        "table; Stir: the gripper's to the orbit; the sim's, for scoring only; rank "
        f"correlation 1: the reward orders frames as nearness does):\n\n{lines}\n"
    )


def run_section(folder: Path, page_dir: Path | None = None) -> str:
    """One run folder's section of the page (``page_dir``: where the page is written, for
    the link to the alignment figure)."""
    folder = Path(folder)
    require_complete(folder, "eil results: run")
    results = read_json(folder / "results.json")
    info, profile = run_info(folder)
    task = results["task"]
    made = (read_marker(folder) or {}).get("created", "?")
    align = align_report(folder)
    earlier = _earlier(profile.name, changed_since(profile, task))
    encoders = [
        encoder_recipe(profile.with_encoder(k)) for k in range(len(profile.embed_candidates))
    ]
    profile = profile.as_aligned(align)  # the encoder and UVA options the alignment kept
    real = demos_robot(results) != "sim"
    aligned = results.get("alignment") is not None
    found = differences(profile, results.get("train_seeds", 1), results["methods"], aligned)
    if len(encoders) > 1 and aligned:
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
        f"{profile.eval.seeds} × {profile.eval.episodes} evaluation episodes."
        f"{earlier}"
        f"{_scene(info, task)}{_walk(folder, align)}\n\n"
        f"{method_table(task, results['methods'])}\n\n"
        f"{_alignment(task, results, real)}"
        f"{candidates_table(align, encoders)}"
        f"{_pictures(folder, page_dir)}"
        f"{_return_ends(results)}"
        f"{_reward_checks(results)}"
        f"Where this setting differs from the paper's:\n\n{bullets}\n"
    )


def _earlier(name: str, changed: list[str]) -> str:
    """A sentence for a run made with an earlier version of shipped profile ``name``
    (``changed``: the sections that differ from today's); empty for today's."""
    if not changed:
        return ""
    return (
        f" Made with `{name}` as it was then: its {', '.join(changed)} settings differ from "
        "today's (pipeline.json has them)."
    )


def _scene(info: dict, task: str) -> str:
    """Where the run's scene (its task configuration) is not today's, a sentence saying so."""
    recorded = info.get("task_config")
    if recorded is None:
        older = UNRECORDED_SCENE.get(task)
        return f" Its scene was that of older runs: {older}." if older else ""
    # by dotted key, so that a difference names the one setting that differs
    today = load_task_config(task).model_dump(mode="json")
    changed = [
        f"{k} {then} (today {now})"
        for k, (then, now) in dotted_changes(recorded, today).items()
        if now != UNRECORDED  # a setting retired since is not today's scene
    ]
    return f" Its scene differs from today's: {', '.join(changed)}." if changed else ""


def _walk(folder: Path, align: dict) -> str:
    """Where the run's UVA alignment was made with an older walk, a sentence saying so."""
    if not older_walk(folder, align):
        return ""
    return f" It aligned with the walk of older runs: {OLDER_WALK}."


def _alignment(task: str, results: dict, real: bool) -> str:
    """The run's alignment table, or a line saying it aligned nothing (its methods read no
    encoder)."""
    if results.get("alignment") is None:
        return "No alignment: none of this run's methods reads an encoder.\n\n"
    quality = results.get("alignment_quality")
    return f"{alignment_table(task, results['alignment'], quality, real)}\n\n"


def _demos(info: dict, results: dict, profile: Profile) -> str:
    """Whose demos a run learnt from: the sim's collection of its seed, or those given by
    ``--data`` (the robot they were collected on)."""
    count = results.get("training_demos", profile.collect.episodes)  # older runs: the profile's
    if info.get("data") is None:
        return f"seed {info.get('seed', 0)}; {count} training demos"
    robot = demos_robot(results)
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


def is_tables_folder(folder: Path) -> bool:
    """An ``eil tables`` output folder."""
    return (Path(folder) / "tables.json").is_file()


def tables_section(folders: list[Path]) -> str:
    """The paper's Tables 5 and 6 (and 3, where measured) from ``eil tables`` folders
    (their tables.json)."""
    runs = [r for f in folders for r in read_json(Path(f) / "tables.json")["runs"]]
    names = ", ".join(f"`{Path(f).name}`" for f in folders)
    notes = []
    for r, label in zip(runs, row_labels(runs), strict=True):
        if r.get("profile"):  # tables.json of an earlier eil has none
            profile = stored_profile(r["profile"], f"{r['run']}/pipeline.json")
            found = encoder_differences(profile, inputs=False)
            notes.append(f"{label}: " + ("; ".join(found) if found else "none"))
    where = "".join(f"- {n}\n" for n in notes)
    table3 = any("table3" in r for r in runs)
    title = "Tables 3, 5 and 6: success by encoder inputs, and" if table3 else "Tables 5 and 6:"
    return (
        f"## {title} extraneous content after filtering\n\n"
        f"By `eil tables` ({names}), counted as the paper counts (NN and DTW: one match per "
        "reference frame, repeats included, against the first perfect demo); each encoder "
        "trained as its run's profile trains its own, only its inputs changed.\n\n"
        + tables_markdown(runs)
        + (f"\nWhere these encoders and UVA differ from the paper's:\n\n{where}" if where else "")
    )


def _alignment_sections(aligned: list[Path]) -> list[str]:
    """The table of every alignment and, where a profile aligned more than one task and
    action space, its one-recipe tables (none for a single aligned run)."""
    if len(aligned) < 2:
        return []
    out = [
        "## Every alignment\n\n"
        "Each run's dataset of demos with extraneous segments, aligned as its profile "
        "aligns (a run stopped with `--until align` included), scored by its labels "
        "beside the label-free figures a user without labels has and what eil chooses "
        "by (eil/align/choose.py: the score, plus the agreement with the encoders' "
        "consensus where there were several); where it chose between candidates, the last "
        "column is the one the labels rate best (task kept less extraneous left), which "
        "only scores the choice. Issue 17's bar: at most 5 % extraneous frames left, at "
        f'least 85 % of the task kept. "older walk": {OLDER_WALK}. "older draw": '
        f"{OLDER_DRAW}.\n\n"
        f"{alignment_studies_table(aligned)}\n"
    ]
    recipes = recipe_tables(aligned)
    if recipes:
        out.append(
            "## One recipe over tasks and action spaces\n\n"
            "Each profile that aligned the datasets of more than one task and action "
            "space, its datasets side by side (from the table above; for a task, action "
            "space and seed aligned more than once, the last folder given): issue 17 asks "
            "one recipe to meet the bar on 11 of the 12 datasets (Reach, Push, Stir × "
            "continuous, discrete × seeds 0 and 1). The estimates are those a user "
            'without labels has ("clean": against the held-out perfect demos). '
            '"selection" says what made it, of the candidates the profile offers: UVA\'s '
            "walk, the returns (eil/align/returns.py: the stretches after which the "
            "gripper is back where it was), or UVA over the demos with their returns cut "
            "out, and the share of the clean demos' frames that lie in returns (every "
            "such return is a false one). The clean demos' estimates count a dropped "
            "return whose frames look like the task's as task dropped, so beside the "
            "returns they read low.\n\n"
            f"{recipes}\n"
        )
    return out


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
    sections += _alignment_sections(aligned)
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
    profiles = [run_info(f)[1] for f in runs]
    names = in_paper_order(n for r in rows for n in r["methods"])
    lines = [
        "| task (profile) | run | " + " | ".join(names) + " |",
        "|" + "---|" * (len(names) + 2),
    ]
    for f, r, profile in zip(runs, rows, profiles, strict=True):
        kind = profile.collect.action_space
        cells = []
        for name in names:
            m = r["methods"].get(name)
            paper = PAPER_SUCCESS.get(r["task"], {}).get(name)
            ours = "-" if m is None else f"{100 * m['success_rate']['mean']:.0f}"
            cells.append(ours + ("" if paper is None else f" ({paper[0]})"))
        label = ("earlier " if changed_since(profile, r["task"]) else "") + r["profile"]
        label += "" if kind == "continuous" else f", {kind}"
        if demos_robot(r) != "sim":  # the arm's demos, their policies in the sim
            label += f", {demos_robot(r)} demos"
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
