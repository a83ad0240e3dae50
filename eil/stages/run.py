"""``eil run``: the whole EIL pipeline for one task, stage by stage, in one run folder.

    data/extraneous.h5   demos with extraneous segments (what EIL and BC learn from)
    data/perfect.h5      perfect demos (what the Oracle learns from)
    data/heldout.h5      perfect demos the encoder is validated on
                         (collected in the sim, or copied from ``--data``: eil/stages/given.py)
    embed/               encoder run (TCC)            embeddings.npz: every frame embedded
                         (the encoder and alignment folders only where a method reads
                         them: eil, tcn, rl); heldout-embeddings.npz: the held-out demos',
                         the clean demos of the alignment's estimates (eil/align/quality.py)
    temporal/            temporal head over the encoder (profiles with a ``temporal`` stage;
                         embeddings.npz is then the head's outputs)
    embed-c1/, temporal-c1/, embeddings-c1.npz, ...
                         the profile's other encoder candidates (``embed_candidates``)
    align/               UVA selection, report (which encoder and UVA options it kept),
                         alignment.png
    embed-tcn/, temporal-tcn/, embeddings-tcn.npz, align-tcn/ (and -tcn-c1, ...)
                         the same with a TCN encoder (method ``tcn``, paper 4.1)
    policies/{eil,bc,oracle,tcn}/   policy runs       eval/{...,random}/  reports
    policies/rl/         the RL baseline (method ``rl``: SB3 in the sim, embedding reward)
    policies/rilco/      the RIL-Co baseline (method ``rilco``: low-level states, the sim)
    policies/NAME-s1/, returns-rl.png, ...   further training seeds (--train-seeds), and the
                         returns of each seed of rl and rilco in one figure
    results.md, results.json    the table in the paper's format
    stage_seconds.json   how long each stage took (kept across reruns)

A stage whose outputs exist is reused on a rerun (so an interrupted run continues where it
stopped), unless settings that shaped it changed since (eil/stages/rerun.py); ``force``
starts over. Profiles (``configs/profiles/*.yaml``) size every stage.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, get_args

from eil import EilError
from eil.align.choose import candidate_options
from eil.align.uva import made_by
from eil.choices import DEFAULT_METHODS, MethodName, Until
from eil.config import load_task_config
from eil.data.dataset import Dataset
from eil.embed.encode import encode, save_embeddings
from eil.embed.temporal import train_temporal
from eil.embed.train import train as train_encoder
from eil.files import atomic_output
from eil.policy.train import mirror_refusal, train_policy
from eil.runs import RunDir, is_complete, read_json
from eil.stages.align import align as align_stage
from eil.stages.collect import collect as collect_dataset
from eil.stages.collect import make_config
from eil.stages.evaluate import (
    EVAL_SEED_BASE,
    SUMMARIES,
    format_results,
    over_training_seeds,
)
from eil.stages.evaluate import evaluate as evaluate_policy
from eil.stages.given import DATA_FILES, check_given, copy_dataset, expected_attrs
from eil.stages.layout import encoder_suffix, policy_name
from eil.stages.profile import Profile
from eil.stages.rerun import TIMINGS, continued_run, earlier_timings
from eil.stages.rilco import TITLE as RILCO_TITLE
from eil.stages.rilco import RILCoConfig, train_rilco
from eil.stages.rl import TITLE as RL_TITLE
from eil.stages.rl import RLConfig, plot_returns, return_ends, train_rl
from eil.stages.run_settings import RunSettings

SEED_STRIDE = 3000  # run seed S collects from S * 3000 + (0, 1000, 2000)


def collection_seeds(seed: int, eval_seeds: int) -> dict[str, int]:
    """The collection seed of each dataset of run seed ``seed`` (0: 0, 1000 and 2000), none
    of them an evaluation seed (EVAL_SEED_BASE, ... + ``eval_seeds`` - 1)."""
    base = SEED_STRIDE * seed
    seeds = {"extraneous": base, "perfect": base + 1000, "heldout": base + 2000}
    clash = [k for k, v in seeds.items() if 0 <= v - EVAL_SEED_BASE < eval_seeds]
    if clash:
        raise EilError(
            f"run seed {seed} collects {clash[0]} demos from seed {seeds[clash[0]]}, one of the "
            f"evaluation seeds {EVAL_SEED_BASE}..{EVAL_SEED_BASE + eval_seeds - 1}: choose another"
        )
    return seeds


# each method's label in the tables
METHODS = dict(
    zip(get_args(MethodName), ("Random", "BC", "EIL", "Oracle", "TCN", "RL", "RIL-Co"), strict=True)
)


def check_methods(methods: tuple[str, ...]) -> tuple[str, ...]:
    """``methods`` in table order, refused in one line when one is unknown or none given."""
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        raise EilError(
            f"--methods: unknown {', '.join(map(repr, unknown)) or 'none given'} "
            f"(known: {', '.join(METHODS)})"
        )
    return tuple(m for m in METHODS if m in methods)


def _done(output: Path) -> bool:
    """A stage's file output exists (files are written atomically), or its run folder is
    complete (a stage killed halfway is done again)."""
    return output.exists() if output.suffix else is_complete(output)


def _train(cfg, out: Path, force: bool):
    """A policy of any method: RL and RIL-Co act in the sim, the others clone."""
    trainer = {RLConfig: train_rl, RILCoConfig: train_rilco}.get(type(cfg), train_policy)
    return trainer(cfg, out, force=force)


class Pipeline:
    """One run folder's stages, in order; each stage's settings come from ``settings``
    (eil/stages/run_settings.py), each stage is skipped where its output is complete."""

    def __init__(
        self,
        task: str,
        profile: Profile,
        out: Path,
        *,
        force: bool = False,
        device: str = "auto",
        log: Callable[[str], None] = print,
        inputs: tuple[Path, ...] = (),
        seed: int = 0,
        methods: tuple[str, ...] = DEFAULT_METHODS,
        train_seeds: int = 1,
        data: Path | None = None,
    ):
        """``inputs``: files the run reads besides its own (a profile YAML), which
        ``force`` never deletes; ``seed``: every collection seed derives from it;
        ``data``: a folder of the run's three datasets, collected elsewhere (the arm's:
        eil/stages/given.py), copied in place of the collect stage;
        ``methods``: the rows of the table (``METHODS``; a rerun may add some);
        ``train_seeds``: policies per method, from policy seeds s, s + 1, ... (s: the
        profile's), in policies/NAME, policies/NAME-s1, ... (a rerun may add some)."""
        self.task, self.profile, self.out = task, profile.for_task(task), Path(out)
        self.methods = check_methods(tuple(methods))
        if train_seeds < 1:
            raise EilError(f"--train-seeds must be at least 1, got {train_seeds}")
        self.train_seeds, self.say = train_seeds, log
        self.given = None if data is None else check_given(Path(data), self._data_attrs())
        refusal = self._mirror_refusal() if self.profile.policy.mirror else None
        if refusal is not None:
            # a profile mirrors where the demos allow it (a task's scene and camera
            # symmetric): not Stir's, not a real camera's
            self.say(f"[run] policy.mirror off: {refusal}")
            policy = self.profile.policy.model_copy(update={"mirror": False})
            self.profile = self.profile.model_copy(update={"policy": policy})
        profile = self.profile
        self.seeds = collection_seeds(seed, profile.eval.seeds)
        self.settings = RunSettings(
            task, profile, self.out, device, self.seeds, self.methods, train_seeds
        )
        self.settings.check()  # a bad key fails now, not after the stages before it ran
        info = {
            "task": task,
            "seed": seed,
            "data": None if data is None else str(Path(data).resolve()),
            "collection_seeds": self.seeds,
            "methods": list(self.methods),
            "train_seeds": train_seeds,
            "profile": profile.model_dump(mode="json"),
            "task_config": load_task_config(task).model_dump(mode="json"),  # the scene
        }
        changed = continued_run(self.out, force, task, profile, seed, info["data"])
        again = changed is not None  # a rerun continues the run the folder holds
        if changed:
            said = ", ".join(changed)
            self.say(f"[run] settings changed since this run, none used yet: {said}")
        inputs = (*inputs, *(self.given or {}).values())
        self.folder = RunDir(self.out, force=force, resume=again, inputs=inputs)
        self.folder.write_json("pipeline.json", info)
        self.timings = earlier_timings(self.out) if again else {}

    def path(self, *parts: str) -> Path:
        return self.out.joinpath(*parts)

    def _stage(self, name: str, output: Path, fn: Callable[[], Any]) -> None:
        if _done(output):
            self.say(f"[{name}] reusing {output.relative_to(self.out)}")
            return
        self.say(f"[{name}] ...")
        t0 = time.perf_counter()
        fn()
        self.timings[name] = time.perf_counter() - t0
        self.folder.write_json(TIMINGS, self.timings)  # each as it ends: a kill loses none
        self.say(f"[{name}] done in {self.timings[name]:.0f} s")

    # ---- stages -------------------------------------------------------------------------
    def _data_attrs(self) -> dict:
        """What the run's datasets say of themselves, as its collect stage makes them."""
        c = self.profile.collect
        space = make_config(self.task, action_space=c.action_space).space
        return expected_attrs(self.task, space.kind, space.step_m, c.image_size)

    def _mirror_refusal(self) -> str | None:
        """Why the run's demos may not be mirrored (``mirror_refusal``), or None: each given
        file's recorded task config, or the one the collect stage records."""
        if self.given is None:
            c = self.profile.collect
            config = make_config(self.task, action_space=c.action_space)
            return mirror_refusal(Path(self.task), {"config": config.model_dump(mode="json")})
        for path in self.given.values():
            with Dataset(path) as ds:
                refusal = mirror_refusal(path, ds.attrs)
            if refusal is not None:
                return refusal
        return None

    def collect(self) -> None:
        c = self.profile.collect
        self.path("data").mkdir(exist_ok=True)
        if self.given is not None:
            for name in DATA_FILES:
                out, source = self.path("data", f"{name}.h5"), self.given[name]
                self._stage(f"collect {name}", out, lambda o=out, s=source: copy_dataset(s, o))
            return
        sets = {
            "extraneous": {"episodes": c.episodes, "perfect": False},
            "perfect": {"episodes": c.perfect_episodes, "perfect": True},
            "heldout": {"episodes": c.heldout_episodes, "perfect": True},
        }
        for name, kw in sets.items():
            out = self.path("data", f"{name}.h5")
            cfg = make_config(
                self.task,
                image_size=c.image_size,
                action_space=c.action_space,
                seed=self.seeds[name],
                **kw,
            )
            self._stage(
                f"collect {name}",
                out,
                lambda cfg=cfg, out=out: collect_dataset(cfg, out, workers=c.workers),
            )

    def embed(self) -> None:
        for loss in self.settings.losses:
            for k in self.settings.candidates:
                self._embed(loss, k)

    def _embed(self, loss: str, k: int) -> None:
        suffix = encoder_suffix(k, loss)
        cfg, embed = self.settings.embed(loss, k), self.path(f"embed{suffix}")
        self._stage(f"embed{suffix} train", embed, lambda: train_encoder(cfg, embed, force=True))
        data = self.path("data", "extraneous.h5")
        encoder = embed
        if self.profile.with_encoder(k).temporal is not None:
            tcfg, encoder = self.settings.temporal(loss, k), self.path(f"temporal{suffix}")
            self._stage(
                f"embed{suffix} temporal",
                encoder,
                lambda: train_temporal(tcfg, encoder, force=True),
            )
        for name, demos in (("", data), ("heldout-", self.path("data", "heldout.h5"))):
            out = self.path(f"{name}embeddings{suffix}.npz")
            self._stage(
                f"embed{suffix} encode" + (" heldout" if name else ""),
                out,
                lambda out=out, demos=demos: save_embeddings(
                    out, encode(encoder, demos), demos, encoder.name
                ),
            )

    def heldout(self) -> Path | None:
        """The held-out perfect demos' dataset, where the run collected one."""
        path = self.path("data", "heldout.h5")
        return path if path.is_file() else None

    def align(self) -> None:
        for loss in self.settings.losses:
            out = self.path(f"align{loss}")
            embeddings, clean = (
                [
                    self.path(f"{name}embeddings{encoder_suffix(k, loss)}.npz")
                    for k in self.settings.candidates
                ]
                for name in ("", "heldout-")
            )
            self._stage(
                f"align{loss}",
                out,
                lambda out=out, embeddings=embeddings, clean=clean: align_stage(
                    self.path("data", "extraneous.h5"),
                    out,
                    "uva",
                    embeddings=embeddings if len(embeddings) > 1 else embeddings[0],
                    force=True,
                    uva=self.profile.align,
                    candidates=candidate_options(self.profile.align, self.profile.align_candidates)
                    if self.profile.align_candidates
                    else None,
                    clean=clean,
                    clean_data=self.heldout(),
                ),
            )

    def _each(self, label: str, folder: str, names, config, run) -> None:
        """One stage per name: ``run(config(name), folder/name, force=True)``."""
        for name in names:
            cfg, out = config(name), self.path(folder, name)
            self._stage(f"{label} {name}", out, lambda c=cfg, o=out: run(c, o, force=True))

    def policies(self) -> None:
        s = self.settings
        self._each("train", "policies", s.policies, s.policy, _train)

    def evaluate(self) -> None:
        s = self.settings
        self._each("eval", "eval", s.evaluated, s.eval, evaluate_policy)

    def _acting_metrics(self) -> dict[str, list[dict]]:
        """Each acting method's (RL, RIL-Co) metrics.json, one a training seed."""
        return {
            method: [
                read_json(self.path("policies", policy_name(method, k), "metrics.json"))
                for k in range(self.train_seeds)
            ]
            for method in ("rl", "rilco")
            if method in self.methods
        }

    def _returns_figures(self, returns: dict[str, list[list[float]]]) -> None:
        """With several training seeds, one figure of each acting method's episode returns
        (``returns``), a line a seed (policies/returns-rl.png, ...), beside each policy's own."""
        titles = {"rl": RL_TITLE, "rilco": RILCO_TITLE}
        for method, seeds in returns.items():
            if self.train_seeds < 2:
                continue
            curves = {f"seed {k}": r for k, r in enumerate(seeds)}
            task = load_task_config(self.task)
            length = task.episode_length(self.settings.policy(method).length_factor)
            out = self.path("policies", f"returns-{method}.png")
            plot_returns(curves, length, out, titles[method])

    def results(self) -> dict:
        acting = self._acting_metrics()
        returns = {m: [seed["episode_returns"] for seed in seeds] for m, seeds in acting.items()}
        self._returns_figures(returns)
        seeds = {m: 1 if m == "random" else self.train_seeds for m in self.methods}
        reports = {
            METHODS[m]: over_training_seeds(
                [read_json(self.path("eval", policy_name(m, k), "report.json")) for k in range(n)]
            )
            for m, n in seeds.items()
        }
        with Dataset(self.path("data", "extraneous.h5")) as ds:
            demos = {"training_demos": len(ds), "demos_robot": ds.attrs.get("robot", "sim")}
            labelled = all(ep.has("extraneous") for ep in ds)
            before = ds.summary()["extraneous_share"] if labelled else None
        shares = {"BC": "-" if before is None else f"{100 * before:.1f} %", "Oracle": "0.0 %"}
        head = f"{self.task} ({self.profile.name} profile)"
        alignments, align = {}, {}
        for loss, method in (("", "EIL"), ("-tcn", "TCN")):
            if loss not in self.settings.losses:
                continue
            report = read_json(self.path(f"align{loss}", "report.json"))
            overall = report["metrics"]["overall"]
            shares[method] = f"{100 * overall['extraneous_share_after']:.1f} %"
            alignments[f"alignment{loss.replace('-', '_')}"] = overall
            if not loss:
                align = report
                by = made_by(report.get("options") or {})
                head += f"; {by} kept {100 * overall['task_kept']:.1f} % of task frames"
        text = f"{head}\n\n{format_results(reports, shares)}\n"
        with atomic_output(self.path("results.md"), replace=True) as f:
            f.write(text.encode())
        summary = {
            "task": self.task,
            "profile": self.profile.name,
            "collection_seeds": self.seeds,
            **demos,
            "train_seeds": self.train_seeds,
            "methods": {
                k: {key: v[key] for key in (*SUMMARIES, "training_seeds") if key in v}
                for k, v in reports.items()
            },
            "alignment": None,  # a run whose methods read no encoder aligns nothing
            **alignments,
            "alignment_quality": (align.get("quality") or {}).get("overall"),  # older runs: none
            # each curve in numbers, a (start, end) pair a training seed
            "return_ends": {METHODS[m]: [return_ends(r) for r in rs] for m, rs in returns.items()},
            # how a learned reward leads to the task (eil/stages/rl.py), a dict a training seed
            "reward_check": {
                METHODS[m]: [seed["reward_check"] for seed in seeds]
                for m, seeds in acting.items()
                if all("reward_check" in seed for seed in seeds)
            },
            "stage_seconds": self.timings,
        }
        self.folder.write_json("results.json", summary)
        return {"table": text, **summary}

    def run(self, until: Until | None = None) -> dict:
        """Every stage, or those up to ``until`` (the run is then left incomplete, and a
        later run without it goes on from there): the results, or {"until": stage}."""
        stages = {
            "collect": self.collect,
            "embed": self.embed,
            "align": self.align,
            "policy": self.policies,
            "eval": self.evaluate,
        }
        try:
            for name, stage in stages.items():
                stage()
                if name == until:
                    self.say(f"[{name}] stopped here (--until {until}); rerun without it to go on")
                    return {"until": until}
            result = self.results()
            self.folder.mark_complete()
            return result
        finally:
            self.folder.close()
