"""The paper's Tables 3, 5 and 6 for ``eil run`` folders, the paper's numbers beside ours.

- Table 5: the extraneous content of what UVA keeps, on the embeddings of each encoder
  input set (psi_I, psi_I,A, psi_I,A,S).
- Table 6: the extraneous content of what UVA, DTW and NN keep, on the psi_I,A embeddings;
  DTW and NN align against a perfect reference demo.
- Table 3 (``with_policies``): success of BC, of EIL on each input set's UVA selection and
  of the Oracle, each policy trained with the gripper state and without (the profile's
  policy settings otherwise; "with" gives what the profile's ``state_velocity`` says),
  evaluated as the run evaluates, in ``RUN/tables/policies/`` and ``RUN/tables/eval/``
  (a cell the run trained and evaluated alike, such as its BC, is read from the run's own).

Each input set's encoder is trained as the run trained the encoder its alignment kept (of
the profile's ``embed_candidates``, where it has several; its temporal head, where it has
one), only the inputs changed, in ``RUN/tables/<inputs>/``; that encoder serves its own
inputs. The reference is the first of the run's perfect
demos, embedded by the same encoder. UVA runs as the run's alignment does: with the
profile's options, or the candidate among its ``align_candidates`` that scores best
without labels (``eil/align/choose.py``), with the run's held-out perfect demos, embedded by
the same encoder, as the clean demos of the score's estimates where the run has them.

Counting as the paper counts: UVA's total is the frames it keeps; NN and DTW match one demo
frame per reference frame in every demo, and a frame matched twice counts twice (the paper's
totals are K x the reference's length: 40 x 51 = 2040 for Reach).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from eil import EilError
from eil.align.choose import candidate_options, choose
from eil.align.files import load_selection, save_selection
from eil.align.metrics import selection_metrics
from eil.align.reference import dtw_alignment, nn_alignment
from eil.align.returns import returns_for
from eil.align.uva import Alignment
from eil.data.dataset import Dataset
from eil.embed.encode import encode
from eil.embed.temporal import train_temporal
from eil.embed.train import train as train_encoder
from eil.files import atomic_output
from eil.policy.train import BCTrainConfig, train_policy
from eil.runs import is_complete, read_json, require_complete
from eil.stages.evaluate import EvalConfig, evaluate
from eil.stages.layout import chosen_encoder, encoder_suffix, final_encoder
from eil.stages.paper import (
    INPUTS,
    PAPER_TABLE3,
    PAPER_TABLE5,
    PAPER_TABLE6,
    SYMBOLS,
    TABLE3_COLUMNS,
)
from eil.stages.profile import stored_profile
from eil.stages.run_settings import RunSettings
from eil.training import as_options_now

METHODS = ("uva", "dtw", "nn")
# the policy folder of a run (policies/NAME, eval/NAME) that a Table 3 column may reuse: BC's,
# the Oracle's, and for every encoder-input column the run's EIL, reused only where its
# selection holds the very frames the column's does
RUN_POLICY = {"BC": "bc", "Oracle": "oracle"}


def paper_count(alignment: Alignment, labels: list[np.ndarray], method: str) -> tuple[int, int]:
    """(extraneous, total) of a selection as the paper counts it (module docstring)."""
    if method == "uva":
        kept = [lab[k] for k, lab in zip(alignment.keep, labels, strict=True)]
    else:
        kept = [lab[f] for f, lab in zip(alignment.frames, labels, strict=True)]
    return int(sum(k.sum() for k in kept)), int(sum(len(k) for k in kept))


def _encoder(run: RunSettings, inputs: str, say: Callable[[str], None]) -> Path:
    """The final encoder (temporal head, where the profile has one) for ``inputs``: the
    run's own where it has those inputs, else one trained alike in RUN/tables/INPUTS/."""
    if inputs == run.profile.embed.inputs:  # the encoder the run's alignment kept
        return final_encoder(run.out, encoder_suffix(chosen_encoder(run.out)))
    folder = run.path("tables", inputs)
    if not is_complete(folder / "embed"):
        say(f"[tables {inputs}] training its encoder ...")
        train_encoder(run.embed(inputs=inputs), folder / "embed", force=True)
    if run.profile.temporal is None:
        return folder / "embed"
    if not is_complete(folder / "temporal"):
        say(f"[tables {inputs}] training its temporal head ...")
        train_temporal(run.temporal(encoder=folder / "embed"), folder / "temporal", force=True)
    return folder / "temporal"


def run_tables(run: Path, say: Callable[[str], None] = print, with_policies: bool = False) -> dict:
    """The tables of one run folder: {"task", "table5": {inputs: (extraneous, total)},
    "table6": {method: (extraneous, total)}} with "original" in each, and with
    ``with_policies`` "table3": {"state" | "image": {"BC" | inputs | "Oracle": success}}."""
    run = Path(run)
    require_complete(run / "align", "eil tables: the run's alignment")
    info = read_json(run / "pipeline.json")
    profile = stored_profile(info.get("profile") or {}, str(run / "pipeline.json"))
    profile = profile.with_encoder(chosen_encoder(run))
    task = info["task"]
    settings = RunSettings(task, profile, run, "auto", info.get("collection_seeds", {}), (), 1)
    data, perfect, heldout = (
        run / "data" / f"{n}.h5" for n in ("extraneous", "perfect", "heldout")
    )
    with Dataset(data) as ds:
        labels = [ep.extraneous for ep in ds]
    if any(lab is None for lab in labels):
        raise EilError(f"{data}: has no extraneous labels to count the tables by")
    original = (int(sum(lab.sum() for lab in labels)), int(sum(len(lab) for lab in labels)))
    table5, table6, table6_task = {"original": original}, {"original": original}, {}
    selections = {}
    options = candidate_options(profile.align, profile.align_candidates)
    found = returns_for(options, data, heldout if heldout.is_file() else None)
    returns = found and found.masks
    for inputs in INPUTS:
        encoder = _encoder(settings, inputs, say)
        say(f"[tables {inputs}] aligning ...")
        embeddings = encode(encoder, data)
        clean = [encode(encoder, heldout)] if heldout.is_file() else None
        best, tried = choose([embeddings], options, clean=clean, returns=returns)
        alignment = tried[best].alignment
        table5[inputs] = paper_count(alignment, labels, "uva")
        if inputs == "image-action":
            reference = encode(encoder, perfect)[0]
            by_method = {
                "uva": alignment,
                "dtw": dtw_alignment(embeddings, reference),
                "nn": nn_alignment(embeddings, reference),
            }
            for method, a in by_method.items():
                table6[method] = paper_count(a, labels, method)
            # each frame once (NN and DTW: the frames matched at least once)
            table6_task = {
                m: selection_metrics(a.keep, labels)["overall"]["task_kept"]
                for m, a in by_method.items()
            }
        if with_policies:
            selections[inputs] = run / "tables" / inputs / "selection.npz"
            selections[inputs].parent.mkdir(parents=True, exist_ok=True)
            save_selection(selections[inputs], alignment.keep, data, "uva")
    out = {
        "task": task,
        "run": str(run),
        "profile": profile.model_dump(mode="json"),  # with the encoder the run kept
        "table5": table5,
        "table6": table6,
        "table6_task_kept": table6_task,
    }
    if with_policies:
        out["table3"] = _table3(settings, selections, say)
    return out


def _table3(settings: RunSettings, selections: dict, say) -> dict:
    """Table 3's success rates: BC, EIL on each selection, the Oracle, each trained with the
    gripper state and without, trained and evaluated in RUN/tables/ (reused when done). A
    cell the run itself trained and evaluated alike (its first training seed) is read from
    the run's policies/ and eval/, not trained again."""
    run = settings.out
    columns = {"BC": {}, "Oracle": {}} | {k: {"selection": s} for k, s in selections.items()}
    table: dict[str, dict] = {}
    for variant in ("state", "image"):
        table[variant] = {}
        for column, override in columns.items():
            own = RUN_POLICY.get(column, "eil")  # the run's policy the column is trained as
            name = f"{own if own != 'eil' else f'eil-{column}'}-{variant}"
            policy, evaluation = run / "tables" / "policies" / name, run / "tables" / "eval" / name
            cfg = settings.policy(own, use_state=variant == "state", **override)
            eval_cfg = settings.eval(own, policy=policy)
            if _same_policy(run / "policies" / own, cfg) and _same_eval(
                run / "eval" / own, eval_cfg, own
            ):
                say(f"[tables policy {name}] the run's own {own} policy, trained alike")
                evaluation = run / "eval" / own
            if not is_complete(evaluation) and not is_complete(policy):
                say(f"[tables policy {name}] training ...")
                train_policy(cfg, policy, force=True)
            if not is_complete(evaluation):
                say(f"[tables policy {name}] evaluating ...")
                evaluate(eval_cfg, evaluation, force=True)
            table[variant][column] = read_json(evaluation / "report.json")["success_rate"]
    return table


def _stored_if_same(folder: Path, cfg, paths: tuple[str, ...]) -> dict | None:
    """The stored config.json of ``folder`` when it is a complete run whose config, read in
    today's options (``as_options_now``), is ``cfg``'s but for the keys ``paths``; None
    otherwise (a config no longer runnable is not the same)."""
    if not is_complete(folder):
        return None
    try:  # a kept run folder may hold a report and no config: not the same
        stored = read_json(folder / "config.json")
        theirs = as_options_now(type(cfg), stored, str(folder))
    except EilError:
        return None
    ours = cfg.model_dump(mode="json")
    same = {k: v for k, v in theirs.items() if k not in paths} == {
        k: v for k, v in ours.items() if k not in paths
    }
    return stored if same else None


def _same_eval(folder: Path, cfg: EvalConfig, policy: str) -> bool:
    """Whether the evaluation ``folder`` ran the policy named ``policy`` as ``cfg`` asks
    (the policy compared by its folder's name: ``cfg``'s lies in RUN/tables/; the action
    space is read for ``--policy random`` only)."""
    stored = _stored_if_same(folder, cfg, ("policy", "action_space"))
    return stored is not None and Path(stored["policy"]).name == policy


def _same_policy(folder: Path, cfg: BCTrainConfig) -> bool:
    """Whether the policy run ``folder`` was trained as ``cfg`` asks: the same settings and
    demos, and the same frames selected (whichever file holds the selection). Its stored
    paths are absolute, so the policies of a run folder moved since are trained again."""
    theirs = _stored_if_same(folder, cfg, ("data", "selection", "device"))  # device: where it ran
    if theirs is None or Path(theirs["data"]).resolve() != Path(cfg.data).resolve():
        return False
    if theirs["selection"] is None or cfg.selection is None:
        return theirs["selection"] is None and cfg.selection is None
    mine = load_selection(cfg.selection, cfg.data)
    try:
        other = load_selection(Path(theirs["selection"]), cfg.data)
    except EilError:  # gone, or of demos changed since: the policy is not of these
        return False
    return len(mine) == len(other) and all(map(np.array_equal, mine, other))


def _share(pair) -> float:
    """The extraneous share of an (extraneous, total) count (nan where nothing is kept)."""
    return pair[0] / pair[1] if pair[1] else float("nan")


def _cells(ours: dict, paper: dict | None, keys) -> list[list[str]]:
    """The rows extraneous / total / extraneous % over ``keys``, ours with the paper's."""

    def share(pair):
        return f"{100 * _share(pair):.1f} %" if pair[1] else "-"

    rows = []
    for label, fmt in (("extraneous", lambda p: str(p[0])), ("total", lambda p: str(p[1]))):
        rows.append([label] + [_beside(fmt(ours[k]), paper, k, fmt) for k in keys])
    rows.append(["extraneous %"] + [_beside(share(ours[k]), paper, k, share) for k in keys])
    return rows


def _task_kept(table: dict, key: str) -> str:
    """The share of the original task frames a UVA selection kept (ours; the paper gives
    none)."""
    (ext0, total0), (ext, total) = table["original"], table[key]
    return f"{100 * (total - ext) / (total0 - ext0):.1f} %" if total0 > ext0 else "-"


def _percent(share: float) -> str:
    return f"{100 * share:.1f} %"


def _beside(value: str, paper: dict | None, key: str, fmt) -> str:
    return value if paper is None or key not in paper else f"{value} ({fmt(paper[key])})"


def write_tables(results: list[dict], out: Path) -> tuple[Path, Path]:
    """``out``/tables.md and tables.json (each written atomically)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with atomic_output(out / "tables.md", replace=True) as f:
        f.write(tables_markdown(results).encode())
    paper = {"table3": PAPER_TABLE3, "table5": PAPER_TABLE5, "table6": PAPER_TABLE6}
    with atomic_output(out / "tables.json", replace=True) as f:
        f.write(json.dumps({"runs": results, "paper": paper}, indent=2).encode())
    return out / "tables.md", out / "tables.json"


def row_labels(results: list[dict]) -> list[str]:
    """Each run's label in the tables: its task, and its run folder's name where another
    run of the same task is in them."""
    tasks = [r["task"] for r in results]
    return [
        f"{r['task']} (`{Path(r['run']).name}`)" if tasks.count(r["task"]) > 1 else r["task"]
        for r in results
    ]


def table3_markdown(results: list[dict]) -> str:
    """Table 3 of the runs that have one: success (%) mean +- std over evaluation seeds,
    the paper's in brackets."""
    heads = ["BC", *(f"EIL({SYMBOLS[i]})" for i in INPUTS), "Oracle"]
    lines = [
        "### Table 3: success (%) by encoder inputs, policies with and without the gripper "
        "state; paper in brackets",
        "",
        "| task | IL trained | " + " | ".join(heads) + " |",
        "|---|---|" + "---|" * len(heads),
    ]
    for r, run in zip(results, row_labels(results), strict=True):
        if "table3" not in r:
            continue
        for variant, label in (("state", "w/ state"), ("image", "w/o state")):
            paper = PAPER_TABLE3.get(r["task"], {}).get(variant, {})
            cells = []
            for c in TABLE3_COLUMNS:
                s = r["table3"][variant][c]
                ours = f"{100 * s['mean']:.1f} ± {100 * s['std']:.1f}"
                cells.append(f"{ours} ({paper[c]})" if c in paper else ours)
            lines.append(f"| {run} | {label} | " + " | ".join(cells) + " |")
    with_state = "; ".join(
        f"{run} its {_state_inputs(r)}"
        for r, run in zip(results, row_labels(results), strict=True)
        if "table3" in r
    )
    lines += [
        "",
        "Each cell one policy, trained as its run's profile trains its policies, ± over its "
        "evaluation seeds (the paper's: over 3 training seeds). W/ state: the policy also "
        f"sees the gripper's state, {with_state} (as the run's profile's `state_velocity` "
        "says).",
    ]
    return "\n".join(lines)


def _state_inputs(result: dict) -> str:
    """What a run's "w/ state" policies see of the gripper, from its stored profile."""
    policy = result.get("profile", {}).get("policy", {})
    velocity = policy.get("state_velocity", BCTrainConfig.model_fields["state_velocity"].default)
    return "position and velocity" if velocity else "position"


def tables_markdown(results: list[dict]) -> str:
    """Tables 5 and 6 (and 3, where measured) of every run, ours with the paper's in
    brackets."""
    parts = [table3_markdown(results)] if any("table3" in r for r in results) else []
    for number, name, keys, heads in (
        (5, "table5", ("original", *INPUTS), ["original", *(SYMBOLS[i] for i in INPUTS)]),
        (6, "table6", ("original", *METHODS), ["original", "UVA", "DTW", "NN"]),
    ):
        paper_of = PAPER_TABLE5 if number == 5 else PAPER_TABLE6
        what = "by encoder inputs (UVA)" if number == 5 else "by method (ψ_I,A embeddings)"
        lines = [
            f"### Table {number}: extraneous content after filtering, {what}; paper in brackets",
            "",
            "| task | quantity | " + " | ".join(heads) + " |",
            "|---|---|" + "---|" * len(heads),
        ]
        for r, run in zip(results, row_labels(results), strict=True):
            rows = _cells(r[name], paper_of.get(r["task"]), keys)
            if number == 5:  # UVA keeps each frame once: what share of the task it kept
                rows.append(["task frames kept"] + [_task_kept(r[name], k) for k in keys])
            elif "table6_task_kept" in r:  # NN and DTW count repeats: their frames once
                kept = r["table6_task_kept"]
                rows.append(
                    ["task frames kept"] + ["100.0 %"] + [_percent(kept[m]) for m in METHODS]
                )
            for row in rows:
                lines.append(f"| {run} | " + " | ".join(row) + " |")
        if number == 6:
            lines += ["", uva_lowest(results)]
        parts.append("\n".join(lines))
    return "\n\n".join(parts) + "\n"


def uva_lowest(results: list[dict]) -> str:
    """Where UVA's extraneous share of Table 6 is below both DTW's and NN's, as in the
    paper, and where it is not, with the shares that make it so and, where measured, the
    share of the task each keeps."""
    below, not_below = [], []
    for r, run in zip(results, row_labels(results), strict=True):
        t = r["table6"]
        uva = _share(t["uva"])
        over = [m for m in METHODS[1:] if not uva < _share(t[m])]
        if not over:
            below.append(run)
            continue
        what = ", ".join(f"{m.upper()} {_percent(_share(t[m]))}" for m in over)
        kept = r.get("table6_task_kept")
        if kept:
            of = ", ".join(f"{m.upper()} {_percent(kept[m])}" for m in ("uva", *over))
            what += f"; task frames kept: {of}"
        not_below.append(f"{run} (UVA {_percent(uva)}, {what})")
    said = [f"below DTW's and NN's on {', '.join(below)}"] if below else []
    if not_below:
        said.append(f"not below on {'; '.join(not_below)}")
    return "UVA's extraneous share is " + "; ".join(said) + "."
