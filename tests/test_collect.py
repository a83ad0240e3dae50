import numpy as np

from eil.data.dataset import Dataset
from eil.stages.collect import collect, make_config


def _arrays(path):
    with Dataset(path) as ds:
        return [
            {k: ep.obs(k) for k in ("rgb", "ee_pos", "ee_vel", "joint_pos")}
            | {"actions": ep.actions, "extraneous": ep.extraneous, "seed": ep.attrs["seed"]}
            for ep in ds
        ]


def test_same_seed_same_arrays_for_1_and_2_workers(tmp_path):
    config = make_config("push", episodes=4, seed=7)
    one = collect(config, tmp_path / "w1.h5", workers=1)
    two = collect(config, tmp_path / "w2.h5", workers=2)
    a, b = _arrays(one), _arrays(two)
    assert len(a) == len(b) == 4
    for x, y in zip(a, b, strict=True):
        for key in x:
            np.testing.assert_array_equal(x[key], y[key], err_msg=key)


def test_different_seed_different_scenes(tmp_path):
    a = _arrays(collect(make_config("reach", episodes=1, seed=1), tmp_path / "a.h5"))
    b = _arrays(collect(make_config("reach", episodes=1, seed=2), tmp_path / "b.h5"))
    assert not np.array_equal(a[0]["actions"], b[0]["actions"])


def test_file_attributes_describe_the_dataset(tmp_path):
    config = make_config("stir", episodes=1, action_space="discrete", image_size=32, seed=3)
    path = collect(config, tmp_path / "s.h5")
    with Dataset(path) as ds:
        a = ds.attrs
        assert a["task"] == "stir" and a["action_space"] == "discrete"
        assert a["image_size"] == 32 and a["step_m"] == config.space.step_m
        assert a["config"]["task"]["name"] == "stir" and a["eil_version"]
        ep = ds[0]
        assert ep.rgb.shape[1:] == (32, 32, 3) and ep.actions.dtype == np.int64
        assert set(ep.attrs) >= {"seed", "success", "metrics", "goal", "start_angle"}
