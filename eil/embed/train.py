"""Embedding training (TCC or the TCN baseline) with validation, checkpoints and resume."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from pydantic import Field

from eil import EilError
from eil import distributed as dist
from eil.config import Strict
from eil.embed import checkpoint
from eil.embed.data import Demo, check_compatible, dataset_spec, load_demos, state_stats
from eil.embed.encoders import Embedder, EncoderConfig, Inputs
from eil.embed.metrics import alignment_metrics
from eil.embed.targets import TargetName, aux_target, target_width
from eil.embed.tcc import tcc_loss, tcn_loss
from eil.files import checksum
from eil.runs import RunDir
from eil.training import check_finite, plot_history, resolve_device, run_training


class EmbedTrainConfig(Strict):
    data: Path
    val_data: Path | None = None
    val_demos: int = Field(4, ge=0)  # held out of ``data`` when no ``val_data`` is given
    inputs: Inputs = "image-action"
    loss: Literal["tcc", "tcn"] = "tcc"
    tcc_kind: Literal["regression", "classification"] = "regression"
    backbone: Literal["conv", "resnet18"] = "conv"
    backbone_weights: Path | None = None
    embed_dim: int = Field(32, ge=2)
    steps: int = Field(1500, ge=1)
    batch_videos: int = Field(4, ge=2)
    frames: int = Field(20, ge=4)
    lr: float = Field(3e-4, gt=0)
    temperature: float = Field(0.1, gt=0)
    variance_lambda: float = Field(1e-3, ge=0)
    tcn_positive_window: int = Field(2, ge=1)
    tcn_negative_gap: int = Field(6, ge=2)
    tcn_margin: float = Field(0.2, gt=0)
    augment_shift: int = Field(0, ge=0)  # random image shift of up to this many pixels
    # optional self-supervised auxiliary regressed from the embedding, from the recorded
    # gripper positions (no labels); the targets are described in eil/embed/targets.py
    aux: Literal["none", TargetName] = "none"
    aux_weight: float = Field(1.0, ge=0)
    # how the auxiliary is read from the embedding: a learned linear head, or the first
    # dimensions of the embedding itself (so distances in the embedding, which UVA uses,
    # carry the auxiliary at its own scale instead of a subspace the head may amplify)
    aux_readout: Literal["linear", "embedding"] = "linear"
    # aux contact: below this gripper height (m) the gripper is at the table
    contact_height_m: float = Field(0.035, gt=0)
    seed: int = 0
    device: Literal["auto", "cpu", "cuda"] = "auto"
    eval_every: int = Field(250, ge=1)
    checkpoint_every: int = Field(500, ge=1)


class FirstDims(torch.nn.Module):
    """The auxiliary read straight from the first ``width`` embedding dimensions."""

    def __init__(self, width: int):
        super().__init__()
        self.width = width

    def forward(self, embs: torch.Tensor) -> torch.Tensor:
        return embs[..., : self.width]


class Trainer:
    def __init__(self, cfg: EmbedTrainConfig, run: RunDir | None, world: dist.World = dist.World()):
        self.cfg, self.run, self.world = cfg, run, world
        spec = dataset_spec(cfg.data)
        self.encoder_config = EncoderConfig(
            inputs=cfg.inputs,
            backbone=cfg.backbone,
            action_space=spec["action_space"],
            image_size=spec["image_size"],
            embed_dim=cfg.embed_dim,
        )
        need = self.encoder_config.uses_action
        n = spec["episodes"]
        if cfg.val_data is not None:
            check_compatible(
                self.encoder_config,
                cfg.val_data,
                dataset_spec(cfg.val_data),
                "training data",
                spec["task"],
            )
            self.train = load_demos(cfg.data, need)
            self.val = load_demos(cfg.val_data, need)
        else:
            k = min(cfg.val_demos, n - 2)
            self.train = load_demos(cfg.data, need, list(range(n - k)))
            self.val = load_demos(cfg.data, need, list(range(n - k, n))) if k > 0 else []
        if len(self.train) < 2:
            raise EilError(f"{cfg.data}: needs at least 2 training demos, got {len(self.train)}")
        self.device = dist.device_for(world, resolve_device(cfg.device))
        torch.manual_seed(cfg.seed)  # the same initial weights on every rank
        self.model = Embedder(self.encoder_config, cfg.backbone_weights).to(self.device)
        self.ddp = dist.wrap(self.model, world)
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
        self.gen = torch.Generator().manual_seed(cfg.seed + 7919 * world.rank)  # own batches
        self.mean, self.std = state_stats(self.train)
        self.step = 0
        self.data_meta = {"path": str(cfg.data), "sha256": checksum(cfg.data), **spec}

    # ---- batches ------------------------------------------------------------------------
    def _frames(self, parts: list[tuple[Demo, torch.Tensor]], train: bool = True) -> list:
        """Embed frames ``idx`` of each (demo, idx) in one forward pass (one pass per
        backward is what DistributedDataParallel expects); one (len(idx), D) per part."""
        d = self.device
        rgb = torch.cat([demo.rgb[idx] for demo, idx in parts]).to(d)
        if train and self.cfg.augment_shift > 0:
            rgb = random_shift(rgb, self.cfg.augment_shift, self.gen)
        actions = None
        if self.encoder_config.uses_action:
            actions = torch.cat([demo.actions[idx] for demo, idx in parts]).to(d)
        states = torch.cat([(demo.states[idx] - self.mean) / self.std for demo, idx in parts])
        model = self.ddp if train else self.model
        out = model(rgb, actions, states.to(d))
        return list(out.split([len(idx) for _, idx in parts]))

    def _tcc_batch(self) -> torch.Tensor:
        cfg, g = self.cfg, self.gen
        chosen = torch.randperm(len(self.train), generator=g)[: cfg.batch_videos]
        f = min(cfg.frames, min(len(self.train[i]) for i in chosen))
        parts, times = [], []
        for i in chosen.tolist():
            demo = self.train[i]
            idx = torch.randperm(len(demo), generator=g)[:f].sort().values
            parts.append((demo, idx))
            times.append(idx.float() / len(demo))
        embs, times = torch.stack(self._frames(parts)), torch.stack(times).to(self.device)
        loss = tcc_loss(embs, times, cfg.temperature, cfg.variance_lambda, cfg.tcc_kind)
        if self.aux_head is not None:
            h = cfg.contact_height_m
            target = torch.stack([aux_target(cfg.aux, d.states[:, :3], i, h) for d, i in parts])
            target = target.to(self.device)
            pred = self.aux_head(embs)
            loss = loss + cfg.aux_weight * torch.nn.functional.mse_loss(pred, target)
        return loss

    def _tcn_batch(self) -> torch.Tensor:
        cfg, g = self.cfg, self.gen
        chosen = torch.randperm(len(self.train), generator=g)[: cfg.batch_videos]
        parts = []
        for i in chosen.tolist():
            demo = self.train[i]
            t = len(demo)
            a = torch.randint(0, t, (cfg.frames // 2,), generator=g)
            off = torch.randint(1, cfg.tcn_positive_window + 1, a.shape, generator=g)
            sign = torch.where(torch.rand(a.shape, generator=g) < 0.5, -1, 1)
            p = (a + sign * off).clamp(0, t - 1)
            far = (torch.arange(t)[None, :] - a[:, None]).abs() >= cfg.tcn_negative_gap
            far[far.sum(1) == 0] = True  # a very short demo: any frame will do
            n = torch.multinomial(far.float(), 1, generator=g)[:, 0]
            parts.append((demo, torch.cat([a, p, n])))
        losses = [tcn_loss(*e.split(len(e) // 3), cfg.tcn_margin) for e in self._frames(parts)]
        return torch.stack(losses).mean()

    # ---- evaluation ---------------------------------------------------------------------
    @torch.no_grad()
    def embed_demo(self, demo: Demo) -> np.ndarray:
        self.model.eval()
        out = [
            self._frames([(demo, torch.arange(s, min(s + 256, len(demo))))], train=False)[0]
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

    # ---- loop ---------------------------------------------------------------------------
    def save(self, name: str) -> Path:
        return checkpoint.save(
            self.run.file(name),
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

    def fit(self, on_step: Callable[[int, float], None] | None = None) -> dict:
        cfg, run, world = self.cfg, self.run, self.world
        batch = self._tcc_batch if cfg.loss == "tcc" else self._tcn_batch
        history = {"loss": [], "val": []}
        if run is not None and run.file("history.json").exists():
            history = run.read_json("history.json")
        self.model.train()
        t0, start = time.perf_counter(), self.step
        while self.step < cfg.steps:
            loss = batch()
            value = check_finite(loss.item(), self.step + 1, "embedding training")
            self.opt.zero_grad()
            loss.backward()
            self.opt.step()
            self.step += 1
            history["loss"].append([self.step, value])
            if on_step is not None:
                on_step(self.step, value)
            if run is None:  # other ranks only train; rank 0 validates and writes
                continue
            if self.step % cfg.eval_every == 0 or self.step == cfg.steps:
                val = self.validate()
                history["val"].append({"step": self.step, **val})
                run.log(f"step {self.step} loss {value:.4f} val {val}")
            if self.step % cfg.checkpoint_every == 0 or self.step == cfg.steps:
                self.save(f"checkpoint_{self.step:06d}.pt")
                run.write_json("history.json", history)
        elapsed = time.perf_counter() - t0
        frames = (self.step - start) * cfg.batch_videos * cfg.frames * world.size
        final = history["val"][-1] if history["val"] else {}
        metrics = {
            "steps": self.step,
            "final_loss": history["loss"][-1][1] if history["loss"] else None,
            "val": final,
            "train_seconds": elapsed,
            "frames_per_s": frames / elapsed if elapsed > 0 else None,
            "train_demos": len(self.train),
            "val_demos": len(self.val),
            "world_size": world.size,
        }
        if run is not None:
            self.save("encoder.pt")
            run.write_json("history.json", history)
            run.write_json("metrics.json", metrics)
            plot_history(
                history,
                run.file("loss.png"),
                {"tau": "kendall_tau", "cycle consistency": "cycle_consistency"},
                ylim=(-0.05, 1.05),
            )
        return metrics


def random_shift(rgb: torch.Tensor, pad: int, gen: torch.Generator) -> torch.Tensor:
    """(N, H, W, 3) images, each shifted by up to ``pad`` pixels (edge-padded, then cropped
    back to H x W at a random offset): the augmentation of DrQ (Kostrikov et al. 2020)."""
    n, h, w, _ = rgb.shape
    padded = torch.nn.functional.pad(rgb.permute(0, 3, 1, 2).float(), (pad,) * 4, "replicate")
    dy, dx = torch.randint(0, 2 * pad + 1, (2, n), generator=gen)
    rows = (torch.arange(h)[None, :] + dy[:, None]).to(rgb.device)  # (N, H)
    cols = (torch.arange(w)[None, :] + dx[:, None]).to(rgb.device)  # (N, W)
    out = padded[torch.arange(n)[:, None, None], :, rows[:, :, None], cols[:, None, :]]
    return out.to(rgb.dtype)  # (N, H, W, 3)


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

    def last(folder: Path) -> Path | None:
        ckpts = sorted(folder.glob("checkpoint_*.pt"))
        return ckpts[-1] if ckpts else None

    return run_training(
        cfg,
        out,
        force=force,
        resume=resume,
        length_key="steps",
        make_trainer=lambda c, world: Trainer(c, None, world),
        last_checkpoint=last,
        callback=on_step,
        given=given,
    )
