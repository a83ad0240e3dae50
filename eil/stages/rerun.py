"""What a rerun of ``eil run`` in a folder it ran in before may keep.

A rerun continues the run it was: the same task, profile name, run seed and demos. Its
settings may have moved on since (a longer RL budget, say) as long as nothing the changed
settings shape exists yet in the folder: a section of the profile that changed refuses the
rerun only where an output made from it, directly or through a later stage, is there
(``SHAPES``). Outputs of unchanged sections are reused as they are; the folder's
``pipeline.json`` then records the settings of now. The task's own settings (its scene and
how its extraneous segments are drawn, ``pipeline.json``'s ``task_config``) shape the demos
the run collected, and so everything after them, as the profile's collect section does.
"""

from __future__ import annotations

from pathlib import Path

from eil import EilError
from eil.config import dotted_changes, load_task_config
from eil.runs import read_json
from eil.stages.profile import Profile, load_profile, stored_profile

# the outputs of the TCC and TCN encoders and of their selections, and of what learns from them
_ENCODED = ("embed*", "embeddings*.npz", "temporal*", "align*")
_ALIGNED = ("align*", "policies/eil*", "policies/tcn*", "policies/rl*")
_ALIGNED += ("eval/eil*", "eval/tcn*", "eval/rl*")
_CLONED = ("policies/bc*", "policies/eil*", "policies/oracle*", "policies/tcn*")
_CLONED += ("eval/bc*", "eval/eil*", "eval/oracle*", "eval/tcn*")

# each section of a resolved profile, and the outputs (globs in the run folder) it shapes
SHAPES: dict[str, tuple[str, ...]] = {
    "collect": ("data", *_ENCODED, "policies/*", "eval/*"),
    "embed": _ENCODED + _ALIGNED,
    "embed_candidates": _ENCODED + _ALIGNED,
    "temporal": _ENCODED + _ALIGNED,
    "align": _ALIGNED,
    "align_candidates": _ALIGNED,
    "policy": _CLONED,
    "rl": ("policies/rl*", "eval/rl*"),  # the RL reward reads the encoder: see embed
    "rilco": ("policies/rilco*", "eval/rilco*"),
    "eval": ("eval/*",),
}
UNSHAPING = ("name", "tasks", "spaces")  # compared elsewhere, or resolved away


def _dumped(value):
    if hasattr(value, "model_dump"):
        return value.model_dump(mode="json")
    if isinstance(value, list):
        return [_dumped(v) for v in value]
    return value


def changed_keys(section: str, before, now) -> list[str]:
    """``section.key before -> now`` for each key of a profile section that differs."""
    before, now = _dumped(before), _dumped(now)
    if not (isinstance(before, dict) and isinstance(now, dict)):
        return [f"{section} {before} -> {now}"]
    return [
        f"{section}.{key} {before.get(key)} -> {now.get(key)}"
        for key in sorted(set(before) | set(now))
        if before.get(key) != now.get(key)
    ]


def changed_sections(before: Profile, now: Profile) -> list[str]:
    """The sections (``SHAPES``) in which two resolved profiles differ."""
    return [s for s in SHAPES if getattr(before, s) != getattr(now, s)]


def changed_since(profile: Profile, task: str) -> list[str]:
    """The sections in which a run's resolved ``profile`` differs from the shipped profile
    of its name as it is today, resolved the same way: a run made with an earlier ``quick``
    is then not read as today's. ``policy.mirror`` is taken as the run had it, as a run
    turns it off where its demos are not symmetric; none for a profile eil does not ship."""
    try:
        now = load_profile(profile.name)
    except EilError:  # a user's YAML: nothing shipped to compare with
        return []
    now = now.with_action_space(profile.collect.action_space).for_task(task)
    policy = now.policy.model_copy(update={"mirror": profile.policy.mirror})
    return changed_sections(profile, now.model_copy(update={"policy": policy}))


def _listed(paths: list[str], most: int = 4) -> str:
    more = f" and {len(paths) - most} more" if len(paths) > most else ""
    return ", ".join(paths[:most]) + more


def made_outputs(out: Path, section: str) -> list[str]:
    """The outputs in ``out`` that ``section`` of the profile shaped, relative to it, in
    the order of the stages."""
    found = [p.relative_to(out).as_posix() for g in SHAPES[section] for p in sorted(out.glob(g))]
    return list(dict.fromkeys(found))


def check_same_run(
    previous: dict, task: str, profile: Profile, out: Path, seed: int, data: str | None
) -> list[str]:
    """Refuse a rerun of another run, or one whose changed settings shaped an output that
    is there; the profile sections that changed with nothing made by them yet, otherwise
    (settings compared as validated profiles, so how they were written does not matter)."""
    name = (previous.get("profile") or {}).get("name")
    if previous.get("task") != task or name != profile.name:
        raise EilError(
            f"{out} holds a run of another task or profile ({previous.get('task')}, {name}); "
            "use --force or another --out"
        )
    if previous.get("seed", 0) != seed:
        raise EilError(
            f"{out} holds a run of seed {previous.get('seed', 0)}, not {seed} (pipeline.json); "
            "use --force or another --out"
        )
    if previous.get("data") != data:
        raise EilError(
            f"{out} holds a run of the demos of {previous.get('data') or 'its own collection'}, "
            f"not {data or 'its own collection'} (pipeline.json); use --force or another --out"
        )
    if data is None and "task_config" in previous:
        now = load_task_config(task).model_dump(mode="json")
        scene = [
            f"{k} {then} -> {today}"
            for k, (then, today) in dotted_changes(previous["task_config"], now).items()
        ]
        made = made_outputs(out, "collect")
        if scene and made:
            raise EilError(
                f"{out}/{made[0]} was made with other {task} settings than today's "
                f"({'; '.join(scene)}; pipeline.json); move {_listed(made)} away to redo "
                "them, or use --force or another --out"
            )
    try:
        before = stored_profile(previous.get("profile") or {}, str(out))
    except EilError as e:  # settings this version no longer has
        raise EilError(
            f"{out} holds a {task} run of settings this version cannot read ({e}); "
            "use --force or another --out"
        ) from e
    changed = changed_sections(before, profile)
    for section in changed:
        made = made_outputs(out, section)
        if made:
            keys = "; ".join(
                changed_keys(section, getattr(before, section), getattr(profile, section))
            )
            raise EilError(
                f"{out}/{made[0]} was made with other {section} settings than profile "
                f"{name}'s now ({keys}; pipeline.json); move {_listed(made)} away to redo "
                "them, or use --force or another --out"
            )
    return changed


def continued_run(
    out: Path, force: bool, task: str, profile: Profile, seed: int, data: str | None
) -> list[str] | None:
    """None for a fresh run (no folder, an empty one, or ``force``); for a rerun, checked
    before the folder is touched, the profile sections changed since (``check_same_run``),
    refused where ``out`` holds no eil run."""
    if force or not out.is_dir() or not any(out.iterdir()):
        return None
    marker = out / "pipeline.json"
    if not marker.is_file():
        raise EilError(
            f"{out} already exists and holds no eil run (no pipeline.json); choose another --out"
        )
    return check_same_run(read_json(marker), task, profile, out, seed, data)


TIMINGS = "stage_seconds.json"  # the seconds of each stage done, by its name


def earlier_timings(out: Path) -> dict[str, float]:
    """The stage seconds a run folder holds from its earlier runs (a run from before
    stage_seconds.json has them in results.json), so that a rerun which reuses a stage or
    adds a method keeps them; none when neither file is there."""
    if (out / TIMINGS).is_file():
        return dict(read_json(out / TIMINGS))
    if (out / "results.json").is_file():
        return dict(read_json(out / "results.json").get("stage_seconds") or {})
    return {}
