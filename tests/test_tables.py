"""`eil tables`: the paper's Tables 5 and 6 for run folders."""

import json

import numpy as np

from eil.align.uva import Alignment
from eil.data.dataset import Dataset
from eil.runs import MARKER
from eil.stages.alignment_results import encoder_recipe
from eil.stages.evaluate import EvalConfig
from eil.stages.paper import INPUTS
from eil.stages.profile import Profile
from eil.stages.tables import _same_eval, paper_count, row_labels, uva_lowest


def test_paper_count_counts_every_reference_frames_match():
    """NN and DTW count one match per reference frame, a frame matched twice twice; UVA
    counts the frames it keeps."""
    labels = [np.array([False, True, True, False]), np.array([False, False, True])]
    alignment = Alignment(
        keep=[np.array([True, True, False, True]), np.array([True, False, True])],
        steps=[np.arange(3), np.arange(3)],
        frames=[np.array([0, 1, 1]), np.array([0, 2, 2])],
        distances=[np.zeros(3), np.zeros(3)],
    )
    assert paper_count(alignment, labels, "nn") == (4, 6)
    assert paper_count(alignment, labels, "dtw") == (4, 6)
    assert paper_count(alignment, labels, "uva") == (2, 5)


def test_encoder_recipe_names_the_action_length_only_where_there_is_one():
    """A continuous action's length kept is named; discrete moves have none to keep."""
    assert encoder_recipe(Profile(name="x")) == "ψ_I,A, TCC, action length kept"
    assert encoder_recipe(Profile(name="x").with_action_space("discrete")) == "ψ_I,A, TCC"
    unit = Profile(name="x", embed={"action_norm": "unit", "lr": 3e-4})
    assert encoder_recipe(unit) == "ψ_I,A, TCC, lr 0.0003"


def test_an_evaluation_is_reused_only_where_it_ran_alike(tmp_path):
    """A Table 3 cell reads the run's evaluation only where that ran the same policy with
    the cell's settings; a complete folder without its config is evaluated again."""
    cell = EvalConfig(task="push", policy=str(tmp_path / "tables/policies/bc-image"))

    def stored(name, cfg):
        folder = tmp_path / name
        folder.mkdir()
        (folder / MARKER).write_text(json.dumps({"complete": True}))
        if cfg is not None:
            (folder / "config.json").write_text(json.dumps(cfg.model_dump(mode="json")))
        return folder

    alike = stored("alike", cell.model_copy(update={"policy": str(tmp_path / "policies/bc")}))
    assert _same_eval(alike, cell, "bc")
    assert not _same_eval(alike, cell, "oracle")  # another policy
    fewer = cell.model_copy(update={"policy": str(tmp_path / "policies/bc"), "episodes": 10})
    assert not _same_eval(stored("fewer", fewer), cell, "bc")
    assert not _same_eval(stored("kept", None), cell, "bc")  # a report kept, no config


def test_runs_of_one_task_are_told_apart_by_their_folder():
    runs = [
        {"task": "stir", "run": "/a/stir-pure"},
        {"task": "stir", "run": "/b/stir-quick"},
        {"task": "reach", "run": "/c/reach-pure"},
    ]
    assert row_labels(runs) == ["stir (`stir-pure`)", "stir (`stir-quick`)", "reach"]


def test_table6_says_where_uva_keeps_less_extraneous_than_dtw_and_nn():
    reach = {"uva": (2, 100), "dtw": (20, 100), "nn": (7, 100)}
    stir = {"uva": (3, 1930), "dtw": (149, 2000), "nn": (0, 2000)}
    runs = [
        {"task": "reach", "run": "/a/r", "table6": reach},
        {"task": "stir", "run": "/b/s", "table6": stir},
    ]
    assert uva_lowest(runs) == (
        "UVA's extraneous share is below DTW's and NN's on reach; "
        "not below on stir (UVA 0.2 %, NN 0.0 %)."
    )
    # where measured, what each kept of the task beside it
    runs[1]["table6_task_kept"] = {"uva": 0.96, "dtw": 0.7, "nn": 0.5}
    assert uva_lowest(runs).endswith(
        "not below on stir (UVA 0.2 %, NN 0.0 %; task frames kept: UVA 96.0 %, NN 50.0 %)."
    )


def test_tables_of_a_tiny_run(tiny_run, tmp_path, eil_cli):
    run = tiny_run
    r = eil_cli("tables", run, "--out", tmp_path / "tables")
    assert r.returncode == 0, r.stderr[-2000:]
    # the run's own encoder serves its inputs; the other two are trained beside it
    trained = sorted(p.name for p in (run / "tables").iterdir() if p.name.startswith("image"))
    assert trained == ["image", "image-action-state"]
    result = json.loads((tmp_path / "tables" / "tables.json").read_text())
    counts = result["runs"][0]
    overall = json.loads((run / "align" / "report.json").read_text())["metrics"]["overall"]
    assert counts["table5"]["original"] == [overall["extraneous"], overall["frames"]]
    assert counts["table5"]["image-action"] == counts["table6"]["uva"]
    # the run's own inputs: UVA chosen as the run's alignment chose it, the same selection
    own = json.loads((run / "pipeline.json").read_text())["profile"]["embed"]["inputs"]
    assert counts["table5"][own] == [overall["kept_extraneous"], overall["kept"]]
    with Dataset(run / "data" / "perfect.h5") as ds:
        reference_length = len(ds[0])
    # NN and DTW: one match per reference frame in each of the 4 demos
    assert counts["table6"]["nn"][1] == counts["table6"]["dtw"][1] == 4 * reference_length
    # and the share of the task each method keeps, each frame once: UVA's as Table 5's
    kept6 = counts["table6_task_kept"]
    assert set(kept6) == {"uva", "dtw", "nn"} and all(0 <= v <= 1 for v in kept6.values())
    md = (tmp_path / "tables" / "tables.md").read_text()
    assert "### Table 5" in md and "### Table 6" in md and "| reach | extraneous % |" in md
    assert "(28.4 %)" in md and "(6.8 %)" in md and "(11.6 %)" in md  # the paper's, beside
    # and the share of the task UVA kept, ours alone (the paper gives none)
    ext, total = counts["table5"][own]
    kept = 100 * (total - ext) / (overall["frames"] - overall["extraneous"])
    assert "| reach | task frames kept | 100.0 % | " in md and f" {kept:.1f} % " in md, md
    ext6, total6 = counts["table6"]["uva"]
    uva6 = 100 * (total6 - ext6) / (overall["frames"] - overall["extraneous"])
    assert abs(100 * kept6["uva"] - uva6) < 1e-9, (kept6, uva6)
    assert md.count("| reach | task frames kept | 100.0 % |") == 2, md  # Tables 5 and 6
    r = eil_cli("results", tmp_path / "tables")  # the results page renders them
    assert r.returncode == 0 and "## Tables 5 and 6" in r.stdout and "(6.8 %)" in r.stdout
    assert "Where these encoders and UVA differ from the paper's" in r.stdout
    assert "- reach: encoder: a small conv net" in r.stdout
    assert "; encoder: psi_A reads each action as recorded" in r.stdout
    # a second call reuses the encoders it trained
    r = eil_cli("tables", run, "--out", tmp_path / "tables")
    assert r.returncode == 0 and "training" not in r.stdout, r.stdout

    # Table 3: BC, EIL on each input set's selection and the Oracle, with and without state
    r = eil_cli("tables", run, "--with-policies", "--out", tmp_path / "tables3")
    assert r.returncode == 0, r.stderr[-2000:]
    counts = json.loads((tmp_path / "tables3" / "tables.json").read_text())["runs"][0]
    assert set(counts["table3"]) == {"state", "image"}
    assert set(counts["table3"]["image"]) == {"BC", "Oracle", *INPUTS}
    with_state = json.loads((run / "tables/policies/eil-image-state/config.json").read_text())
    assert with_state["use_state"] and with_state["selection"].endswith("image/selection.npz")
    oracle = json.loads((run / "tables/policies/oracle-state/config.json").read_text())
    assert oracle["use_state"] and oracle["data"].endswith("perfect.h5")
    # the cells the run trained alike (the tiny profile's policies see no state) are its own
    for method, column in {"bc": "BC", "oracle": "Oracle"}.items():
        assert f"[tables policy {method}-image] the run's own {method} policy" in r.stdout
        assert not (run / "tables" / "policies" / f"{method}-image").exists()
        own = json.loads((run / "eval" / method / "report.json").read_text())
        assert counts["table3"]["image"][column] == own["success_rate"]
    # and its EIL: the tables' alignment of the run's own encoder selects the very frames
    # the run's did (the masks are compared, not the files)
    own = json.loads((run / "pipeline.json").read_text())["profile"]["embed"]["inputs"]
    assert f"[tables policy eil-{own}-image] the run's own eil policy" in r.stdout
    eil = json.loads((run / "eval" / "eil" / "report.json").read_text())
    assert counts["table3"]["image"][own] == eil["success_rate"]
    # EIL on another encoder's selection is not the run's EIL: trained for the table
    assert (run / "tables" / "policies" / "eil-image-image").is_dir()
    md = (tmp_path / "tables3" / "tables.md").read_text()
    assert "### Table 3" in md and "| reach | w/o state |" in md and "(78)" in md
    assert "(the paper's: over 3 training seeds)" in md  # what its ± is not
    velocity = json.loads((run / "tables/policies/oracle-state/config.json").read_text())[
        "state_velocity"
    ]
    seen = "position and velocity" if velocity else "position"
    assert f"W/ state: the policy also sees the gripper's state, reach its {seen} (" in md, md
    r = eil_cli("results", tmp_path / "tables3")  # the page's section names Table 3 too
    assert r.returncode == 0 and "## Tables 3, 5 and 6: success by encoder inputs" in r.stdout
