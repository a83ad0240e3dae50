"""``eil run --data DIR``: the pipeline on demos collected elsewhere (the arm's)."""

import json
import shutil

import pytest


@pytest.fixture
def given(tiny_run, tmp_path):
    """A copy of the tiny run's three datasets, as a user's own demos folder."""
    folder = tmp_path / "demos"
    shutil.copytree(tiny_run / "data", folder)
    return folder


def _run(eil_cli, out, *args):
    return eil_cli("run", "--profile", "tiny", "--until", "collect", "--out", out, *args)


def test_run_uses_the_given_demos(given, tmp_path, eil_cli):
    out = tmp_path / "run"
    r = _run(eil_cli, out, "--task", "reach", "--data", given)
    assert r.returncode == 0, r.stderr[-2000:]
    for name in ("extraneous", "perfect", "heldout"):
        assert f"[collect {name}] done" in r.stdout
        assert (out / "data" / f"{name}.h5").read_bytes() == (given / f"{name}.h5").read_bytes()
    assert json.loads((out / "pipeline.json").read_text())["data"] == str(given.resolve())
    r = _run(eil_cli, out, "--task", "reach", "--data", given)  # a rerun reuses the copies
    assert r.returncode == 0 and r.stdout.count("reusing") == 3, r.stdout
    # the rest of the pipeline as on the sim's demos, and the page says whose they were
    more = ["--methods", "random,bc", "--out", out]  # the fewest policies that make a table
    r = eil_cli("run", "--profile", "tiny", "--task", "reach", "--data", given, *more)
    assert r.returncode == 0, r.stderr[-2000:]
    results = json.loads((out / "results.json").read_text())
    assert results["training_demos"] == 4 and results["demos_robot"] == "sim", results
    r = eil_cli("results", out, "--out", tmp_path / "page.md")
    assert r.returncode == 0, r.stderr[-2000:]
    assert (
        "demos collected on sim, given by `--data`; 4 training demos"
        in (tmp_path / "page.md").read_text()
    )
    # a rerun on other demos, or on the sim's own collection, is another run
    other = tmp_path / "other"
    shutil.copytree(given, other)
    r = _run(eil_cli, out, "--task", "reach", "--data", other)
    assert r.returncode == 2 and f"holds a run of the demos of {given.resolve()}" in r.stderr
    r = _run(eil_cli, out, "--task", "reach")
    assert r.returncode == 2 and "not its own collection" in r.stderr
    # --force never deletes the demos it was given, even from inside the run folder
    r = _run(eil_cli, out, "--task", "reach", "--data", out / "data", "--force")
    assert r.returncode == 2 and "holds this command's input" in r.stderr, r.stderr
    assert (out / "data" / "extraneous.h5").is_file()


def _swap(folder, a, b):
    (folder / f"{a}.h5").rename(folder / "x.h5")
    (folder / f"{b}.h5").rename(folder / f"{a}.h5")
    (folder / "x.h5").rename(folder / f"{b}.h5")


@pytest.mark.parametrize(
    "case, args, message",
    [
        ("missing", ["--task", "reach"], "no heldout.h5 (a run's data is extraneous.h5, "),
        ("task", ["--task", "push"], "extraneous.h5: attr task is 'reach', the run needs 'push'"),
        (
            "space",
            ["--task", "reach", "--action-space", "discrete"],
            "extraneous.h5: attr action_space is 'continuous', the run needs 'discrete'",
        ),
        ("kind", ["--task", "reach"], "extraneous.h5: attr perfect is True, this file holds demos"),
        ("schema", ["--task", "reach"], "extraneous.h5: not an HDF5 file"),
    ],
)
def test_given_demos_that_do_not_fit_are_refused_before_any_stage(
    given, tmp_path, eil_cli, case, args, message
):
    if case == "missing":
        (given / "heldout.h5").unlink()
    elif case == "kind":
        _swap(given, "extraneous", "perfect")
    elif case == "schema":
        (given / "extraneous.h5").write_bytes(b"not a dataset")
    out = tmp_path / "run"
    r = _run(eil_cli, out, "--data", given, *args)
    assert r.returncode == 2 and message in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not out.exists()  # nothing was written


def test_attr_mismatches_name_the_attribute_and_both_values():
    from eil.stages.given import attr_mismatches, expected_attrs

    want = expected_attrs("push", "discrete", 0.03, 84)
    good = {**want, "perfect": True, "robot": "franka"}
    assert attr_mismatches("p.h5", good, want, perfect=True) == []
    assert attr_mismatches("p.h5", {**good, "step_m": 0.03 + 1e-12}, want, perfect=True) == []
    for step, shown in ((0.02, "0.02"), ("0.03", "'0.03'"), (None, "None")):
        wrong = attr_mismatches("p.h5", {**good, "step_m": step}, want, perfect=True)
        assert wrong == [f"p.h5: attr step_m is {shown}, the run needs 0.03"], wrong
    wrong = attr_mismatches("p.h5", {**good, "image_size": 32}, want, perfect=False)
    assert wrong == [
        "p.h5: attr image_size is 32, the run needs 84",
        "p.h5: attr perfect is True, this file holds demos with extraneous segments",
    ]
