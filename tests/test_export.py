import json

import h5py
import numpy as np
import pytest

from eil import EilError
from eil.align.files import save_selection
from eil.data.dataset import Dataset
from eil.stages.collect import collect, make_config
from eil.stages.export import export


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    root = tmp_path_factory.mktemp("export")
    cont = collect(make_config("reach", episodes=3, image_size=16), root / "c.h5")
    disc = collect(
        make_config("reach", episodes=2, image_size=16, action_space="discrete"), root / "d.h5"
    )
    return cont, disc


def _selection(data, path, empty=None):
    """Keep every other frame of each demo (none of demo ``empty``)."""
    with Dataset(data) as ds:
        keep = [np.arange(len(ep)) % 2 == 0 for ep in ds]
    if empty is not None:
        keep[empty][:] = False
    save_selection(path, keep, data, "uva")
    return keep


def test_kept_frames_in_robomimics_layout(datasets, tmp_path):
    data, _ = datasets
    keep = _selection(data, tmp_path / "s.npz", empty=1)
    out = tmp_path / "clean.hdf5"
    written = export(data, out, tmp_path / "s.npz")
    assert written["demos"] == 2 and written["demos_left_out"] == [1]
    with h5py.File(out) as f, Dataset(data) as ds:
        root = f["data"]
        env = json.loads(root.attrs["env_args"])
        assert env["env_name"] == "eil-reach" and env["env_type"] == 2
        assert env["env_kwargs"]["action_space"] == "continuous"
        assert "m" in json.loads(root.attrs["units"])["obs/ee_pos"]
        assert [n.decode() for n in f["mask/all"][()]] == ["demo_0", "demo_1"]
        total = 0
        for name, source in (("demo_0", 0), ("demo_1", 2)):  # demo 1 kept nothing
            g, ep = root[name], ds[source]
            frames = np.flatnonzero(keep[source])
            assert g.attrs["num_samples"] == len(frames)
            assert json.loads(g.attrs["source"])["demo"] == source
            np.testing.assert_array_equal(g["obs/rgb"][()], ep.rgb[frames])
            np.testing.assert_allclose(g["obs/ee_pos"][()], ep.obs("ee_pos")[frames])
            np.testing.assert_allclose(g["actions"][()], ep.actions[frames])
            assert g["actions"].dtype == np.float32 and g["actions"].shape == (len(frames), 3)
            assert g["dones"][-1] == 1 and g["dones"][:-1].sum() == 0
            assert g["rewards"][-1] == float(ep.attrs["success"])
            np.testing.assert_array_equal(g["extraneous"][()], ep.extraneous[frames])
            assert not g["extraneous_pred"][()].any()
            total += len(frames)
        assert root.attrs["total"] == total


def test_every_frame_with_what_the_selection_dropped(datasets, tmp_path):
    data, _ = datasets
    keep = _selection(data, tmp_path / "s.npz")
    out = tmp_path / "all.hdf5"
    export(data, out, tmp_path / "s.npz", all_frames=True)
    with h5py.File(out) as f:
        for i, k in enumerate(keep):
            np.testing.assert_array_equal(f[f"data/demo_{i}/extraneous_pred"][()], ~k)
        assert f["data"].attrs["eil_frames"] == "all"


def test_discrete_moves_become_unit_vectors(datasets, tmp_path):
    _, data = datasets
    out = tmp_path / "d.hdf5"
    export(data, out)
    with h5py.File(out) as f, Dataset(data) as ds:
        g = f["data/demo_0"]
        moves = ds[0].actions
        np.testing.assert_array_equal(g["actions_discrete"][()], moves)
        # front, back, left, right, up, down: +x, -x, +y, -y, +z, -z
        table = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
        np.testing.assert_allclose(g["actions"][()], table[moves])
        assert "extraneous_pred" not in g


def test_export_never_replaces_what_it_did_not_write(datasets, tmp_path, eil_cli):
    data, _ = datasets
    with pytest.raises(EilError, match="is the dataset being exported"):
        export(data, data, force=True)
    mine = tmp_path / "mine.hdf5"
    mine.write_bytes(b"a user's file")
    r = eil_cli("export", "--data", data, "--out", mine, "--force")
    assert r.returncode == 2 and "not an eil export" in r.stderr, r.stderr
    assert mine.read_bytes() == b"a user's file"
    out = tmp_path / "e.hdf5"
    r = eil_cli("export", "--data", data, "--out", out)
    assert r.returncode == 0 and "robomimic, 3 demos" in r.stdout, r.stderr
    r = eil_cli("export", "--data", data, "--out", out)
    assert r.returncode == 2 and "already exists" in r.stderr
    r = eil_cli("export", "--data", data, "--out", out, "--force")
    assert r.returncode == 0, r.stderr
    r = eil_cli("export", "--data", data, "--out", out, "--force", "--all-frames")
    assert r.returncode == 2 and "give --selection" in r.stderr


def test_lerobot_export_loads_with_lerobots_own_class(datasets, tmp_path):
    """The LeRobotDataset, read back by lerobot's LeRobotDataset: the kept frames' images
    and actions, episode by episode (skipped without the lerobot extra)."""
    pytest.importorskip(
        "lerobot", reason="the lerobot extra is not installed (pip install -e '.[lerobot]')"
    )
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    data, _ = datasets
    keep = _selection(data, tmp_path / "s.npz", empty=1)
    out = tmp_path / "lerobot"
    written = export(data, out, tmp_path / "s.npz", fmt="lerobot")
    assert written["demos"] == 2 and written["demos_left_out"] == [1]
    back = LeRobotDataset("eil/reach", root=out)
    assert back.num_episodes == 2 and back.num_frames == sum(int(k.sum()) for k in keep)
    i = 0
    with Dataset(data) as ds:
        for source in (0, 2):  # demo 1 kept nothing
            ep = ds[source]
            for t in np.flatnonzero(keep[source]):
                item = back[i]
                image = (item["observation.image"].permute(1, 2, 0).numpy() * 255).round()
                np.testing.assert_array_equal(image.astype(np.uint8), ep.rgb[t])
                np.testing.assert_allclose(item["action"].numpy(), ep.actions[t], atol=1e-6)
                np.testing.assert_allclose(
                    item["observation.state"][:3].numpy(), ep.obs("ee_pos")[t], atol=1e-6
                )
                assert int(item["extraneous"]) == int(ep.extraneous[t])
                i += 1
    assert json.loads((out / "meta" / "eil.json").read_text())["frames"] == "kept only"
