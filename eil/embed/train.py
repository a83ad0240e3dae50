"""Embedding training (TCC or the TCN baseline): its batches, its validation (alignment
metrics on held-out demos) and its checkpoint; the loop, resume and DDP are
``eil.training``'s."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import ClassVar

import numpy as np
import torch
from pydantic import Field

from eil import EilError
from eil import distributed as dist
from eil.choices import ActionNorm, AuxReadout, AuxTarget, Backbone, Device, EmbedLoss
from eil.config import Strict
from eil.embed import checkpoint
from eil.embed.data import Demo, check_compatible, dataset_spec, load_demos, state_stats
from eil.embed.encoders import Embedder, EncoderConfig, Inputs
from eil.embed.metrics import alignment_metrics
from eil.embed.targets import aux_target, target_width
from eil.embed.tcc import tcc_loss, tcn_loss
from eil.files import checksum
from eil.nets import augment
from eil.runs import RunDir
from eil.training import LoopConfig, resolve_device, run_training

# TCN triplets: a positive is within this many frames of its anchor, a negative at least
# TCN_NEGATIVE_GAP away
TCN_POSITIVE_WINDOW = 2
TCN_NEGATIVE_GAP = 6


class EmbedTrainConfig(Strict):
    data: Path
    val_data: Path | None = None
    val_demos: int = Field(4, ge=0)  # held out of ``data`` when no ``val_data`` is given
    inputs: Inputs = "image-action"
    # psi_A's continuous input (eil/embed/encoders.py): the action as recorded, its length
    # kept; with unit vectors pure TCC does not learn progress here (docs/results.md)
    action_norm: ActionNorm = "step"
    loss: EmbedLoss = "tcc"
    backbone: Backbone = "conv"
    backbone_weights: Path | None = None
    embed_dim: int = Field(32, ge=2)
    steps: int = Field(1500, ge=1)
    # TCC's soft nearest neighbours over more videos and more frames of each: with 8 x 32
    # instead of 4 x 20, pure TCC on Push reaches held-out tau 0.51 and 0.57 (seeds 0, 1)
    # instead of 0.46, where more steps of 4 x 20 do not (it plateaus from step 500), for
    # about 2.9 times the time (docs/results.md)
    batch_videos: int = Field(8, ge=2)
    frames: int = Field(32, ge=4)
    lr: float = Field(1e-3, gt=0)
    temperature: float = Field(0.1, gt=0)
    # training frames cropped and recoloured (eil.nets.augment), one draw per video so its
    # frames keep their motion (as XIRL trains); the draws come from the batch generator.
    # Off by default: it did not help pure TCC learn Push (docs/results.md)
    augment: bool = False
    # optional self-supervised auxiliary regressed from the embedding, from the recorded
    # gripper positions (no labels); the targets are described in eil/embed/targets.py
    aux: AuxTarget = "none"
    aux_weight: float = Field(1.0, ge=0)
    # how the auxiliary is read from the embedding: a learned linear head, or the first
    # dimensions of the embedding itself (so distances in the embedding, which UVA uses,
    # carry the auxiliary at its own scale instead of a subspace the head may amplify)
    aux_readout: AuxReadout = "linear"
    # aux contact: below this gripper height (m) the gripper is at the table
    contact_height_m: float = Field(0.035, gt=0)
    seed: int = 0
    device: Device = "auto"
    eval_every: int = Field(250, ge=1)
    checkpoint_every: int = Field(500, ge=1)

    # options that are fixed now, with the value each is fixed at: an earlier run's
    # config.json may still name them (a resume drops them: eil.training.as_options_now)
    retired: ClassVar[dict] = {
        "tcc_kind": "regression",
        "variance_lambda": 1e-3,
        "tcn_positive_window": TCN_POSITIVE_WINDOW,
        "tcn_negative_gap": TCN_NEGATIVE_GAP,
        "tcn_margin": 0.2,
        "augment_shift": 0,
    }
    # options added since, with the value every run before them had
    introduced: ClassVar[dict] = {"action_norm": "unit"}


class FirstDims(torch.nn.Module):
    """The auxiliary read straight from the first ``width`` embedding dimensions."""

    def __init__(self, width: int):
        super().__init__()
        self.width = width

    def forward(self, embs: torch.Tensor) -> torch.Tensor:
        return embs[..., : self.width]


class Trainer:
    """An encoder's training, as ``eil.training.fit`` runs it."""

    def __init__(self, cfg: EmbedTrainConfig, run: RunDir | None, world: dist.World = dist.World()):
        self.cfg, self.run, self.world = cfg, run, world
        spec = dataset_spec(cfg.data)
        self.encoder_config = EncoderConfig(
            inputs=cfg.inputs,
            backbone=cfg.backbone,
            action_space=spec["action_space"],
            action_norm=cfg.action_norm,
            image_size=spec["image_size"],
            embed_dim=cfg.embed_dim,
        )
        self.train, self.val = _split_demos(cfg, spec, self.encoder_config)
        self.device = dist.device_for(world, resolve_device(cfg.device))
        torch.manual_seed(cfg.seed)  # the same initial weights on every rank
        self.model = Embedder(self.encoder_config, cfg.backbone_weights).to(self.device)
        self.aux_head = None
        if cfg.aux != "none":
            if world.distributed:
                raise EilError(f"aux {cfg.aux!r} is not supported under torchrun")
            width = target_width(cfg.aux)
            if cfg.aux_readout == "linear":
                self.aux_head = torch.nn.Linear(cfg.embed_dim, width).to(self.device)
            else:
                if cfg.embed_dim <= width:
                    raise EilError(f"aux_readout embedding needs embed_dim > {width}")
                self.aux_head = FirstDims(width)
        params = list(self.model.parameters())
        if self.aux_head is not None:
            params += list(self.aux_head.parameters())  # none for FirstDims
        self.opt = torch.optim.Adam(params, lr=cfg.lr)
        self.sched = None
        self.gen = torch.Generator().manual_seed(cfg.seed + 7919 * world.rank)  # own batches
        self.mean, self.std = state_stats(self.train)
        self.step = 0
        self.data_meta = {"path": str(cfg.data), "sha256": checksum(cfg.data), **spec}
        self.loop = LoopConfig(
            what="embedding training",
            steps=cfg.steps,
            eval_every=cfg.eval_every,
            checkpoint_every=cfg.checkpoint_every,
            curves={"tau": "kendall_tau", "cycle consistency": "cycle_consistency"},
            ylim=(-0.05, 1.05),
        )

    # ---- batches ------------------------------------------------------------------------
    def loss(self, model: torch.nn.Module) -> tuple[torch.Tensor, bool]:
        batch = self._tcc_batch if self.cfg.loss == "tcc" else self._tcn_batch
        return batch(model), False

    def _frames(
        self, parts: list[tuple[Demo, torch.Tensor]], model: torch.nn.Module, train: bool = False
    ) -> list:
        """Embed frames ``idx`` of each (demo, idx) in one forward pass (one pass per
        backward is what DistributedDataParallel expects); one (len(idx), D) per part.
        ``train``: a training batch, augmented if the config says so."""
        d = self.device
        rgb = torch.cat([demo.rgb[idx] for demo, idx in parts])
        if train and self.cfg.augment:
            video = torch.cat([torch.full((len(idx),), k) for k, (_, idx) in enumerate(parts)])
            rgb = augment(rgb, self.gen, groups=video)
        rgb = rgb.to(d)
        actions = None
        if self.encoder_config.uses_action:
            actions = torch.cat([demo.actions[idx] for demo, idx in parts]).to(d)
        states = torch.cat([(demo.states[idx] - self.mean) / self.std for demo, idx in parts])
        out = model(rgb, actions, states.to(d))
        return list(out.split([len(idx) for _, idx in parts]))

    def _tcc_batch(self, model: torch.nn.Module) -> torch.Tensor:
        cfg, g = self.cfg, self.gen
        chosen = torch.randperm(len(self.train), generator=g)[: cfg.batch_videos]
        f = min(cfg.frames, min(len(self.train[i]) for i in chosen))
        parts, times = [], []
        for i in chosen.tolist():
            demo = self.train[i]
            idx = torch.randperm(len(demo), generator=g)[:f].sort().values
            parts.append((demo, idx))
            times.append(idx.float() / len(demo))
        embs = torch.stack(self._frames(parts, model, train=True))
        times = torch.stack(times).to(self.device)
        loss = tcc_loss(embs, times, cfg.temperature)
        if self.aux_head is not None:
            h = cfg.contact_height_m
            target = torch.stack([aux_target(cfg.aux, d.states[:, :3], i, h) for d, i in parts])
            target = target.to(self.device)
            pred = self.aux_head(embs)
            loss = loss + cfg.aux_weight * torch.nn.functional.mse_loss(pred, target)
        return loss

    def _tcn_batch(self, model: torch.nn.Module) -> torch.Tensor:
        cfg, g = self.cfg, self.gen
        chosen = torch.randperm(len(self.train), generator=g)[: cfg.batch_videos]
        parts = []
        for i in chosen.tolist():
            demo = self.train[i]
            t = len(demo)
            a = torch.randint(0, t, (cfg.frames // 2,), generator=g)
            off = torch.randint(1, TCN_POSITIVE_WINDOW + 1, a.shape, generator=g)
            sign = torch.where(torch.rand(a.shape, generator=g) < 0.5, -1, 1)
            p = (a + sign * off).clamp(0, t - 1)
            far = (torch.arange(t)[None, :] - a[:, None]).abs() >= TCN_NEGATIVE_GAP
            far[far.sum(1) == 0] = True  # a very short demo: any frame will do
            n = torch.multinomial(far.float(), 1, generator=g)[:, 0]
            parts.append((demo, torch.cat([a, p, n])))
        losses = [tcn_loss(*e.split(len(e) // 3)) for e in self._frames(parts, model, train=True)]
        return torch.stack(losses).mean()

    # ---- evaluation ---------------------------------------------------------------------
    @torch.no_grad()
    def embed_demo(self, demo: Demo) -> np.ndarray:
        self.model.eval()
        out = [
            self._frames([(demo, torch.arange(s, min(s + 256, len(demo))))], self.model)[0]
            for s in range(0, len(demo), 256)
        ]
        self.model.train()
        return torch.cat(out).cpu().numpy()

    def validate(self) -> dict:
        """Alignment metrics on the held-out demos, task frames only (labels, if any,
        are used here for evaluation and nowhere in training)."""
        if len(self.val) < 2:
            return {}
        embs = []
        for demo in self.val:
            e = self.embed_demo(demo)
            embs.append(e if demo.extraneous is None else e[~demo.extraneous])
        return alignment_metrics(embs)

    # ---- checkpoints and the end ----------------------------------------------------------
    def save(self, path: Path) -> None:
        checkpoint.save(
            path,
            model=self.model,
            step=self.step,
            train_config=self.cfg.model_dump(mode="json"),
            state_mean=self.mean,
            state_std=self.std,
            data=self.data_meta,
            optimizer=self.opt,
            generator=self.gen,
            extra={"aux_head": self.aux_head.state_dict()} if self.aux_head else None,
        )

    def resume_from(self, path: Path) -> None:
        blob = checkpoint.load_blob(path)
        self.model.load_state_dict(blob["model"])
        if self.aux_head is not None:
            self.aux_head.load_state_dict(blob["aux_head"])
        self.opt.load_state_dict(blob["optimizer"])
        self.gen.set_state(blob["generator"])
        self.step = blob["step"]

    def finish(self, history: dict, seconds: float, updates: int) -> dict:
        """``encoder.pt`` (rank 0), and the metrics."""
        if self.run is not None:
            self.save(self.run.file("encoder.pt"))
        frames = updates * self.cfg.batch_videos * self.cfg.frames * self.world.size
        return {
            "steps": self.step,
            "final_loss": history["loss"][-1][1] if history["loss"] else None,
            "val": history["val"][-1] if history["val"] else {},
            "train_seconds": seconds,
            "frames_per_s": frames / seconds if seconds > 0 else None,
            "train_demos": len(self.train),
            "val_demos": len(self.val),
            "world_size": self.world.size,
        }


def _split_demos(cfg: EmbedTrainConfig, spec: dict, encoder: EncoderConfig) -> tuple:
    """The training and validation demos: ``val_data``'s, else the last ``val_demos`` of
    ``data`` (at least 2 are left to train on)."""
    need = encoder.uses_action
    if cfg.val_data is not None:
        where = "training data"
        check_compatible(encoder, cfg.val_data, dataset_spec(cfg.val_data), where, spec["task"])
        train, val = load_demos(cfg.data, need), load_demos(cfg.val_data, need)
    else:
        n = spec["episodes"]
        k = min(cfg.val_demos, n - 2)
        train = load_demos(cfg.data, need, list(range(n - k)))
        val = load_demos(cfg.data, need, list(range(n - k, n))) if k > 0 else []
    if len(train) < 2:
        raise EilError(f"{cfg.data}: needs at least 2 training demos, got {len(train)}")
    return train, val


def train(
    cfg: EmbedTrainConfig,
    out: Path,
    *,
    force: bool = False,
    resume: bool = False,
    on_step: Callable[[int, float], None] | None = None,
    given: set[str] | None = None,
) -> dict:
    """Train an encoder into the run folder ``out``; returns its metrics. Under torchrun,
    every rank trains on its own batches and rank 0 alone writes the folder. ``given``: the
    options set explicitly, which ``resume`` checks against the stored run's."""
    return run_training(
        cfg,
        out,
        force=force,
        resume=resume,
        length_key="steps",
        make_trainer=lambda c, world: Trainer(c, None, world),
        callback=None if on_step is None else lambda t, value: on_step(t.step, value),
        given=given,
    )
