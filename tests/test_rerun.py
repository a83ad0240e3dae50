"""A rerun of ``eil run`` keeps what unchanged settings made and refuses to mix settings:
a profile section that changed refuses only where something it shaped is in the folder."""

from __future__ import annotations

import json

import pytest

from eil import EilError
from eil.config import load_task_config
from eil.stages.profile import Profile, load_profile
from eil.stages.rerun import SHAPES, UNSHAPING, check_same_run, continued_run


def _previous(profile: Profile) -> dict:
    return {"task": "reach", "seed": 0, "data": None, "profile": profile.model_dump(mode="json")}


def _with(profile: Profile, section: str, **values) -> Profile:
    changed = getattr(profile, section).model_copy(update=values)
    return profile.model_copy(update={section: changed})


@pytest.fixture
def tiny() -> Profile:
    return load_profile("tiny").for_task("reach")


def test_every_profile_section_says_what_it_shapes():
    assert set(SHAPES) | set(UNSHAPING) == set(Profile.model_fields)


def test_a_run_continues_only_in_a_folder_that_holds_one(tmp_path, tiny):
    out = tmp_path / "run"
    assert continued_run(out, False, "reach", tiny, 0, None) is None  # no folder yet
    out.mkdir()
    assert continued_run(out, False, "reach", tiny, 0, None) is None  # an empty one
    (out / "notes.txt").write_text("mine")
    with pytest.raises(EilError, match=r"holds no eil run \(no pipeline.json\)"):
        continued_run(out, False, "reach", tiny, 0, None)
    assert continued_run(out, True, "reach", tiny, 0, None) is None  # --force starts over
    (out / "pipeline.json").write_text(json.dumps(_previous(tiny)))
    assert continued_run(out, False, "reach", tiny, 0, None) == []
    with pytest.raises(EilError, match="seed 0, not 1"):
        continued_run(out, False, "reach", tiny, 1, None)


def test_a_changed_section_is_taken_while_nothing_it_shaped_exists(tmp_path, tiny):
    (tmp_path / "policies" / "bc").mkdir(parents=True)
    (tmp_path / "eval" / "bc").mkdir(parents=True)
    longer = _with(tiny, "rilco", steps=tiny.rilco.steps * 2)
    assert check_same_run(_previous(tiny), "reach", longer, tmp_path, 0, None) == ["rilco"]
    assert check_same_run(_previous(tiny), "reach", tiny, tmp_path, 0, None) == []


@pytest.mark.parametrize(
    "section, values, made, named",
    [
        ("rilco", {"steps": 128}, "policies/rilco-s1", "rilco.steps 64 -> 128"),
        ("policy", {"epochs": 99}, "eval/eil", "policy.epochs"),  # its policy moved away
        ("embed", {"steps": 7}, "policies/rl", "embed.steps"),  # the RL reward's encoder
        ("eval", {"episodes": 9}, "eval/random", "eval.episodes 2 -> 9"),
    ],
)
def test_a_changed_section_refuses_what_it_shaped(tmp_path, tiny, section, values, made, named):
    (tmp_path / made).mkdir(parents=True)
    changed = _with(tiny, section, **values)
    with pytest.raises(EilError) as e:
        check_same_run(_previous(tiny), "reach", changed, tmp_path, 0, None)
    assert f"{tmp_path}/{made} was made with other {section} settings" in str(e.value)
    assert named in str(e.value) and "--force" in str(e.value)


def test_settings_this_version_cannot_read_are_refused(tmp_path, tiny):
    previous = _previous(tiny)
    previous["profile"]["rilco"]["retired_option"] = 1
    with pytest.raises(EilError, match="settings this version cannot read"):
        check_same_run(previous, "reach", tiny, tmp_path, 0, None)


def test_demos_collected_with_other_task_settings_are_not_reused(tmp_path, tiny):
    """The task's own settings shape the demos: a folder whose data were drawn another way
    (here before extraneous.start_within_task existed) refuses the rerun while its data are
    there, naming the setting, and a run of given demos is not compared."""
    previous = _previous(tiny)
    now = load_task_config("reach").model_dump(mode="json")
    older = json.loads(json.dumps(now))
    del older["extraneous"]["start_within_task"]
    previous["task_config"] = older
    assert check_same_run(previous, "reach", tiny, tmp_path, 0, None) == []  # nothing made yet
    (tmp_path / "data").mkdir()
    with pytest.raises(EilError) as e:
        check_same_run(previous, "reach", tiny, tmp_path, 0, None)
    message = str(e.value)
    assert f"{tmp_path}/data was made with other reach settings" in message
    assert "extraneous.start_within_task unrecorded -> True" in message and "--force" in message
    previous["task_config"] = now
    assert check_same_run(previous, "reach", tiny, tmp_path, 0, None) == []
    previous.update(task_config=older, data="/demos")
    assert check_same_run(previous, "reach", tiny, tmp_path, 0, "/demos") == []
