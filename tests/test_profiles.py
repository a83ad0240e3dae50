"""Profiles: typed sections, per-task and per-action-space settings, the shipped profiles, and
the paper profile literal where the paper is."""

import pytest

from eil import EilError
from eil.align.uva import PAPER_UVA
from eil.embed.temporal import TemporalConfig
from eil.stages.differences import PAPER_CROP_SCALE, differences
from eil.stages.profile import Profile, load_profile, stored_profile


def test_profile_task_overrides():
    p = Profile(
        name="x",
        embed={"aux": "hindsight", "steps": 5},
        tasks={"reach": {"embed": {"aux": "remaining"}}},
    )
    reach, stir = p.for_task("reach").embed, p.for_task("stir").embed
    assert (reach.aux, reach.steps, stir.aux, stir.steps) == ("remaining", 5, "hindsight", 5)
    with pytest.raises(Exception, match="embedd"):
        Profile(name="x", tasks={"reach": {"embedd": {}}})
    with pytest.raises(Exception, match="unknown task"):
        Profile(name="x", tasks={"reech": {"embed": {}}})
    with pytest.raises(Exception, match="steps"):  # each section typed when it is read
        Profile(name="x", embed={"steps": "many"})
    with pytest.raises(Exception, match="gap_ratio"):
        Profile(name="x", align={"gap_ratio": -1})
    with pytest.raises(EilError, match=r"tasks.stir: unknown key 'embed.stepz'"):  # every task's
        Profile(name="x", tasks={"stir": {"embed": {"stepz": 5}}})
    # a run's pipeline.json from before an option was retired: dropped at its one value

    old = {**Profile(name="x").model_dump(mode="json")}
    old["policy"] = {**old["policy"], "weight_decay": 1e-4}
    assert stored_profile(old, "pipeline.json") == Profile(name="x")
    old["policy"]["weight_decay"] = 0.1
    with pytest.raises(EilError, match="weight_decay 0.1 is no longer an option"):
        stored_profile(old, "pipeline.json")
    # and from before an option was added: the value it ran with then, not today's default
    old["policy"]["weight_decay"] = 1e-4
    del old["embed"]["action_norm"]
    assert stored_profile(old, "pipeline.json").embed.action_norm == "unit"
    assert Profile(name="x").embed.action_norm == "step"
    assert Profile(name="x").temporal is None  # no temporal head unless a profile asks
    assert (
        Profile(name="x", tasks={"push": {"temporal": {"hidden": 8}}})
        .for_task("push")
        .temporal.hidden
        == 8
    )

    # settings per action space (eil run --action-space), then per task
    p = Profile(
        name="x",
        spaces={"discrete": {"policy": {"use_state": True, "steps": 7}}},
        tasks={"push": {"policy": {"steps": 9}}},
    )
    assert not p.for_task("reach").policy.use_state
    d = p.with_action_space("discrete")
    assert d.for_task("reach").collect.action_space == "discrete"
    assert (d.for_task("reach").policy.use_state, d.for_task("reach").policy.steps) == (True, 7)
    assert d.for_task("push").policy.steps == 9  # the task's setting wins
    with pytest.raises(EilError, match=r"discrete actions, tasks.reach: unknown key 'policy.x'"):
        Profile(name="x", spaces={"discrete": {"policy": {"x": 1}}})
    for name in ("quick", "paper", "tiny"):  # every shipped profile resolves for every task
        for task in ("reach", "push", "stir"):
            prof = load_profile(name).for_task(task)
            if prof.temporal is not None:  # its temporal stage's settings are valid
                TemporalConfig(**prof.temporal.model_dump(), encoder=".", data=".")


def test_the_paper_profile_is_the_papers_uva_and_bc():
    """Where the paper (UVA, section 3.2.3) and its released code (BC) are explicit, the
    paper profile is literal, on every task and in both action spaces."""
    for kind in ("continuous", "discrete"):
        for task in ("reach", "push", "stir"):
            prof = load_profile("paper").with_action_space(kind).for_task(task)
            assert prof.align == PAPER_UVA, (task, prof.align)
            assert (prof.embed.aux, prof.temporal) == ("none", None), task
            p = prof.policy
            assert (p.optimizer, p.lr, p.batch_size, p.epochs, p.steps) == (
                "adam",
                3e-4,
                10,
                200,
                None,
            ), (task, p)


def test_the_results_name_the_quick_profiles_augmentation_as_a_difference():
    """Push's shallower crop and mirrored frames are settings the paper does not have, so
    its tables say so; Reach's continuous policies keep the paper profile's augmentation."""
    quick = load_profile("quick")
    push = differences(quick.for_task("push"))
    assert any("random crops of 0.95 to 1" in line for line in push), push
    assert any("mirrored frames too" in line for line in push), push
    reach = differences(quick.for_task("reach"))
    assert not any("policy augmentation" in line for line in reach), reach
    for task in ("reach", "push", "stir"):  # what the sentences name as the paper profile's
        p = load_profile("paper").for_task(task).policy
        assert (p.crop_scale, p.mirror) == (PAPER_CROP_SCALE, False), (task, p)
