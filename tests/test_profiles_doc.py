"""docs/profiles.md lists every setting in which the quick and paper profiles differ."""

import re
from pathlib import Path

from eil.config import dotted
from eil.stages.profile import load_profile

DOC = Path(__file__).resolve().parent.parent / "docs" / "profiles.md"


def _differing() -> set[str]:
    keys = set()
    for kind in ("continuous", "discrete"):
        for task in ("reach", "push", "stir"):
            quick, paper = (
                dotted(load_profile(n).with_action_space(kind).for_task(task).model_dump())
                for n in ("quick", "paper")
            )
            for key in set(quick) | set(paper):
                if key != "name" and quick.get(key) != paper.get(key):
                    keys.add("temporal" if key.startswith("temporal") else key)
    return keys


def test_profiles_doc_lists_every_difference():
    rows = [line for line in DOC.read_text().splitlines() if line.startswith("| `")]
    listed = {key for row in rows for key in re.findall(r"`([a-z_.]+)`", row.split("|")[1])}
    differing = _differing()
    assert not differing - listed, f"not in docs/profiles.md: {sorted(differing - listed)}"
    assert not listed - differing, f"no longer differ: {sorted(listed - differing)}"


def test_no_shipped_profile_picks_a_tasks_encoder_or_alignment():
    """The encoder, any temporal head and UVA's options are the same for every task (where
    a profile offers candidates, eil chooses between them without labels,
    eil/align/choose.py): no task's or action space's section sets one."""
    for path in sorted((DOC.parent.parent / "configs" / "profiles").glob("*.yaml")):
        profile = load_profile(str(path))
        for name, sections in [*profile.tasks.items(), *profile.spaces.items()]:
            for stage in ("embed", "temporal", "align"):
                assert stage not in sections, f"{path.name}: {name} sets {stage}"
