"""Profiles: the settings of every stage of ``eil run`` (``configs/profiles/*.yaml``).

A profile sizes each stage (its section: the stage config's fields but those the pipeline
fills in), may offer encoder recipes and sets of UVA options for eil to choose between
without labels (``embed_candidates``, ``align_candidates``: eil/align/choose.py), and may set
stage settings per action space (``spaces``) and per task (``tasks``), which ``for_task``
merges in. A run records its resolved profile in ``pipeline.json``; ``stored_profile`` reads
it back in today's options.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import Field, model_validator

from eil import EilError
from eil.align.choose import candidate_options
from eil.align.uva import UVAConfig
from eil.choices import ActionKind
from eil.config import CONFIG_DIR, TASK_CONFIGS, Strict, read_yaml, settings_of, validate
from eil.embed.temporal import TemporalConfig
from eil.embed.train import EmbedTrainConfig
from eil.policy.train import BCTrainConfig
from eil.stages.evaluate import EvalConfig
from eil.stages.rilco import RILCoConfig
from eil.stages.rl import RLConfig
from eil.training import as_options_now


class CollectStage(Strict):
    episodes: int = Field(40, ge=2)
    perfect_episodes: int = Field(40, ge=2)
    heldout_episodes: int = Field(16, ge=2)
    image_size: int = Field(84, ge=16)
    action_space: ActionKind = "continuous"
    workers: int = Field(2, ge=1)


# each stage's section of a profile: its config's fields but those the pipeline fills in
EmbedSettings = settings_of(EmbedTrainConfig, "data", "val_data", "device")
TemporalSettings = settings_of(TemporalConfig, "encoder", "data", "val_data")
PolicySettings = settings_of(BCTrainConfig, "data", "selection", "device")
EvalSettings = settings_of(EvalConfig, "task", "policy", "action_space", "image_size")
RLSettings = settings_of(RLConfig, "task", "action_space", "image_size", "encoder", "data")
RILCoSettings = settings_of(RILCoConfig, "task", "action_space", "image_size", "data")
Stage = Literal["collect", "embed", "temporal", "align", "policy", "eval"]


class EncoderCandidate(Strict):
    """One encoder recipe of ``Profile.embed_candidates``: embedding settings over the
    profile's ``embed``, and the profile's temporal head (``profile``), none (``none``) or
    one of its own (its settings)."""

    embed: dict[str, Any] = {}
    temporal: dict[str, Any] | Literal["profile", "none"] = "profile"


class Profile(Strict):
    name: str
    collect: CollectStage = CollectStage()
    embed: EmbedSettings = EmbedSettings()
    temporal: TemporalSettings | None = None  # None: no temporal head (UVA aligns frames)
    # encoder recipes to choose between by the same label-free score as the UVA options
    # (eil/align/choose.py): each is trained, UVA with every set of options aligns each
    # one's embeddings, and the best-scoring pair is kept; empty: ``embed`` alone
    embed_candidates: list[EncoderCandidate] = []
    align: UVAConfig = UVAConfig()
    # sets of UVA options, each over ``align``, to choose between by the label-free score
    # (eil/align/choose.py); empty: ``align`` alone
    align_candidates: list[dict[str, Any]] = []
    policy: PolicySettings = PolicySettings()
    rl: RLSettings = RLSettings()  # the rl method's (eil/stages/rl.py)
    rilco: RILCoSettings = RILCoSettings()  # the rilco method's (eil/stages/rilco.py)
    eval: EvalSettings = EvalSettings()
    # per action space, per stage: settings for runs that collect in that space (applied
    # before a task's)
    spaces: dict[ActionKind, dict[Stage, dict]] = {}
    # per task, per stage: settings that replace the ones above for that task only
    tasks: dict[str, dict[Stage, dict]] = {}

    @model_validator(mode="after")
    def _known_tasks(self) -> Profile:
        unknown = sorted(set(self.tasks) - set(TASK_CONFIGS))
        if unknown:
            raise ValueError(f"tasks: unknown task(s) {unknown} (known: {sorted(TASK_CONFIGS)})")
        candidate_options(self.align, self.align_candidates)  # refused now, not at align
        encoders = [self.with_encoder(k) for k in range(len(self.embed_candidates))]
        recipes = [(e.embed, e.temporal) for e in encoders]
        if any(recipes[i] in recipes[:i] for i in range(len(recipes))):
            raise ValueError("embed_candidates: two of them are the same encoder recipe")
        # each task's and space's settings checked now, not when they run (a resolved
        # profile has neither, and is not resolved again)
        if self.tasks or self.spaces:
            for kind in {self.collect.action_space, *self.spaces}:
                for task in self.tasks or ["reach"]:
                    self._resolved(kind, task)
        return self

    def with_encoder(self, k: int) -> Profile:
        """This profile with the settings of its k-th encoder candidate merged in (and no
        candidates); itself when it has none (k 0)."""
        if not self.embed_candidates and k == 0:
            return self
        if not 0 <= k < len(self.embed_candidates):
            raise EilError(
                f"profile {self.name}: no encoder candidate {k} "
                f"(it has {len(self.embed_candidates)})"
            )
        c = self.embed_candidates[k]
        merged = self.model_dump()
        merged["embed"] = {**merged["embed"], **c.embed}
        if c.temporal != "profile":
            merged["temporal"] = None if c.temporal == "none" else c.temporal
        merged["embed_candidates"] = []
        return validate(Profile, merged, f"profile {self.name}, embed_candidates[{k}]")

    def as_aligned(self, report: dict) -> Profile:
        """This profile as its run's align stage (``report``: its report.json) ran it: the
        encoder candidate and the set of UVA options it kept."""
        chosen = self.with_encoder(report.get("encoder_candidate", 0))
        if not report.get("candidates"):
            return chosen
        return chosen.model_copy(update={"align": UVAConfig(**report["options"])})

    def with_action_space(self, kind: ActionKind) -> Profile:
        """This profile collecting (and so training and evaluating) in the ``kind`` space."""
        merged = self.model_dump()
        merged["collect"]["action_space"] = kind
        return validate(Profile, merged, f"profile {self.name}, action space {kind}")

    def for_task(self, task: str) -> Profile:
        """This profile with the settings of its action space (``spaces``), then of
        ``tasks[task]``, merged in (and both dropped)."""
        return self._resolved(self.collect.action_space, task)

    def _resolved(self, kind: ActionKind, task: str) -> Profile:
        merged = self.model_dump(exclude={"tasks", "spaces"})
        merged["collect"]["action_space"] = kind
        for section in (self.spaces.get(kind, {}), self.tasks.get(task, {})):
            for stage, values in section.items():
                merged[stage] = {**(merged[stage] or {}), **values}
        return validate(Profile, merged, f"profile {self.name}, {kind} actions, tasks.{task}")


def stored_profile(data: dict, where: str) -> Profile:
    """A profile as a run's ``pipeline.json`` holds it, in today's options
    (``eil.training.as_options_now``: one retired since is dropped at the one value it
    always had, one added since takes the value the run had before it)."""
    data = dict(data)
    for section, model in (
        ("embed", EmbedTrainConfig),
        ("temporal", TemporalConfig),
        ("policy", BCTrainConfig),
    ):
        if isinstance(data.get(section), dict):
            data[section] = as_options_now(model, data[section], f"{where}: {section}")
    return validate(Profile, data, where)


def load_profile(name_or_path: str) -> Profile:
    path = Path(name_or_path)
    if not path.suffix:
        path = CONFIG_DIR / "profiles" / f"{name_or_path}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in (CONFIG_DIR / "profiles").glob("*.yaml"))
        raise EilError(f"unknown profile {name_or_path!r} (known: {', '.join(known)})")
    return validate(Profile, read_yaml(path), str(path))
