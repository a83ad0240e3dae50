"""Each stage's settings of one ``eil run``, built (and so checked) in one place.

A run's stages take their settings from its profile (the task's section merged in) and from
where the run folder keeps each stage's inputs (eil/stages/layout.py). ``RunSettings`` turns
those into each stage's validated config, with no side effect, so ``check`` can build every
one of them before any stage runs: a bad key fails when the run starts, not an hour in,
after the stages before it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from eil.config import validate
from eil.embed.temporal import TemporalConfig
from eil.embed.train import EmbedTrainConfig
from eil.policy.train import BCTrainConfig
from eil.stages.evaluate import EvalConfig
from eil.stages.layout import (
    READS_ENCODER,
    chosen_encoder,
    encoder_suffix,
    policy_name,
    split_policy_name,
)
from eil.stages.profile import Profile
from eil.stages.rilco import RILCoConfig
from eil.stages.rl import RLConfig

# where a cloning method reads its demos and selection from, in the run folder
DEMOS = {"oracle": "perfect.h5"}  # the others: extraneous.h5
SELECTION = {"eil": "align", "tcn": "align-tcn"}  # the others: every frame


@dataclass(frozen=True)
class RunSettings:
    """The settings of one run's stages: ``profile`` already for ``task``, ``out`` the run
    folder, ``seeds`` the collection seed of each dataset (eil/stages/run.py), ``methods``
    in table order, ``train_seeds`` policies per method."""

    task: str
    profile: Profile
    out: Path
    device: str
    seeds: Mapping[str, int]
    methods: tuple[str, ...]
    train_seeds: int

    def path(self, *parts: str) -> Path:
        return self.out.joinpath(*parts)

    @property
    def policies(self) -> tuple[str, ...]:
        """Every policy the run trains: policies/NAME, policies/NAME-s1, ..."""
        return tuple(
            policy_name(m, k)
            for m in self.methods
            if m != "random"
            for k in range(self.train_seeds)
        )

    @property
    def evaluated(self) -> tuple[str, ...]:
        """Every policy the run evaluates (Random's acts without training)."""
        return ("random", *self.policies) if "random" in self.methods else self.policies

    @property
    def losses(self) -> list[str]:
        """The suffix of the folders of each objective a method of the run reads: "" (TCC,
        embed/ ...), "-tcn" (embed-tcn/ ...); none for a run of baselines that read no
        encoder, which so trains none."""
        return sorted({READS_ENCODER[m] for m in self.methods if m in READS_ENCODER})

    @property
    def candidates(self) -> range:
        """The profile's encoder candidates (one where it names none)."""
        return range(max(1, len(self.profile.embed_candidates)))

    def check(self) -> None:
        """Every stage's config built once: the first bad key fails here."""
        for loss in self.losses:
            for k in self.candidates:
                self.embed(loss, k)
                if self.profile.with_encoder(k).temporal is not None:
                    self.temporal(loss, k)
        for name in self.policies:
            self.policy(name)
        for name in self.evaluated:
            self.eval(name)

    def embed(self, loss: str = "", k: int = 0, **override) -> EmbedTrainConfig:
        """The k-th encoder candidate's training (``override``: settings of a variant, the
        encoder inputs of Table 3's columns, say)."""
        objective = {"loss": "tcn"} if loss == "-tcn" else {}
        return validate(
            EmbedTrainConfig,
            {
                **self.profile.with_encoder(k).embed.model_dump(),
                **objective,
                **override,
                "data": self.path("data", "extraneous.h5"),
                "val_data": self.path("data", "heldout.h5"),
                "device": self.device,
            },
            "profile embed",
        )

    def temporal(self, loss: str = "", k: int = 0, encoder: Path | None = None) -> TemporalConfig:
        """The temporal head over the k-th candidate's encoder (or over ``encoder``)."""
        return validate(
            TemporalConfig,
            {
                **self.profile.with_encoder(k).temporal.model_dump(),
                "encoder": encoder or self.path(f"embed{encoder_suffix(k, loss)}"),
                "data": self.path("data", "extraneous.h5"),
                "val_data": self.path("data", "heldout.h5"),
            },
            "profile temporal",
        )

    def policy(self, name: str, **override) -> BCTrainConfig | RLConfig | RILCoConfig:
        """Policy ``name``'s training (policies/NAME: a method and its training seed);
        ``override``: settings of a variant (Table 3's clones without the gripper state or
        on another selection, say)."""
        method, k = split_policy_name(name)
        if method == "rl":
            # the reward reads the frames' embeddings of the TCC encoder the alignment kept
            kept = encoder_suffix(chosen_encoder(self.out))
            encoder = self.path(f"embed{kept}")
            return self._acting(RLConfig, "rl", k, encoder=encoder, **override)
        if method == "rilco":
            return self._acting(RILCoConfig, "rilco", k, **override)
        aligned = SELECTION.get(method)
        return validate(
            BCTrainConfig,
            {
                **self.profile.policy.model_dump(),
                "seed": self.profile.policy.seed + k,
                "data": self.path("data", DEMOS.get(method, "extraneous.h5")),
                "selection": None if aligned is None else self.path(aligned, "selection.npz"),
                "device": self.device,
                **override,
            },
            "profile policy",
        )

    def _acting(self, model, section: str, k: int, **more):
        """A baseline that acts in the sim (``section``: its profile section), from its
        k-th training seed, on the run's demos with extraneous segments."""
        c, settings = self.profile.collect, getattr(self.profile, section)
        return validate(
            model,
            {
                **settings.model_dump(),
                "task": self.task,
                "action_space": c.action_space,
                "image_size": c.image_size,
                "data": self.path("data", "extraneous.h5"),
                "seed": settings.seed + k,
                # scenes of their own for each run seed, none a collection or evaluation one
                "scene_seed": settings.scene_seed + self.seeds["extraneous"],
                **more,
            },
            f"profile {section}",
        )

    def eval(self, name: str, policy: Path | None = None) -> EvalConfig:
        """The evaluation of policy ``name`` (of the one in ``policy``, where given)."""
        c = self.profile.collect
        policy = policy or self.path("policies", name)
        return validate(
            EvalConfig,
            {
                **self.profile.eval.model_dump(),
                "task": self.task,
                "policy": "random" if name == "random" else str(policy),
                "action_space": c.action_space if name == "random" else None,
                "image_size": c.image_size,
            },
            "profile eval",
        )
