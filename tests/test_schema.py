"""One schema check per file type eil reads (issue 14): every malformed dataset, embeddings
or selection .npz, checkpoint, YAML config and replay key file is refused with one line
naming the file, the demo or key, the value and what was expected; no traceback, no
silently accepted file, nothing allocated that the file does not hold."""

import sys
import zipfile

import h5py
import numpy as np
import pytest
import torch
from cli_runner import run_in_process

from eil import EilError
from eil.align.files import load_embeddings, load_selection
from eil.config import read_yaml
from eil.data.dataset import Dataset, DatasetError, checksum
from eil.data.schema import dataset_problems
from eil.embed import checkpoint as encoder_checkpoint
from eil.embed import head as temporal
from eil.hw.teleop import replay_keys
from eil.policy.train import load_policy
from eil.stages.profile import load_profile

T, SIZE = 6, 8


def write_dataset(path, demos=3, space="continuous", t=T, size=SIZE, seed=0):
    """A small dataset in the documented layout, written with h5py (not eil's writer, so
    that the bad files below are built from the format itself)."""
    rng = np.random.default_rng(seed)
    with h5py.File(path, "w") as f:
        f.attrs.update(
            eil_format="eil-dataset/1",
            eil_version="test",
            task="reach",
            robot="sim",
            action_space=space,
            step_m=0.05,
            image_size=size,
            n_episodes=demos,
        )
        data = f.create_group("data")
        for i in range(demos):
            g = data.create_group(f"demo_{i}")
            obs = g.create_group("obs")
            rgb = rng.integers(0, 255, (t, size, size, 3), dtype=np.uint8)
            obs.create_dataset("rgb", data=rgb, chunks=(min(t, 4) or 1, size, size, 3))
            for key, width in (("ee_pos", 3), ("ee_vel", 3), ("joint_pos", 7)):
                obs.create_dataset(key, data=rng.normal(size=(t, width)).astype(np.float32))
            if space == "continuous":
                actions = rng.uniform(-1, 1, (t, 3)).astype(np.float32)
            else:
                actions = rng.integers(0, 6, t).astype(np.int64)
            g.create_dataset("actions", data=actions)
            g.create_dataset("extraneous", data=np.arange(t) % 3 == 0)
            g.attrs["success"] = True
    return path


def _replace(f, key, data, **kw):
    del f[key]
    f.create_dataset(key, data=data, **kw)


def _zero_length(f):
    g = f["data/demo_1"]
    for key, shape, dtype in (
        ("obs/rgb", (0, SIZE, SIZE, 3), np.uint8),
        ("obs/ee_pos", (0, 3), np.float32),
        ("obs/ee_vel", (0, 3), np.float32),
        ("obs/joint_pos", (0, 7), np.float32),
        ("actions", (0, 3), np.float32),
        ("extraneous", (0,), bool),
    ):
        _replace(g, key, np.zeros(shape, dtype))


def _sparse_frames(f):
    """The 127 KB file that made `eil video` allocate 11.4 GiB: frames declared, never
    written (HDF5 allocates chunks lazily)."""
    del f["data/demo_0/obs/rgb"]
    f["data/demo_0/obs"].create_dataset(
        "rgb", shape=(1_000_000, SIZE, SIZE, 3), dtype=np.uint8, chunks=(16, SIZE, SIZE, 3)
    )


def _sparse_contiguous(f):
    del f["data/demo_0/obs/joint_pos"]
    f["data/demo_0/obs"].create_dataset("joint_pos", shape=(T, 7), dtype=np.float32)


def _nan(key, frame=2):
    def mutate(f):
        a = f[key][()]
        a[frame] = np.nan if key.endswith("actions") else np.inf
        f[key][...] = a

    return mutate


# id: (how to spoil a sound dataset, what the first error must say)
BAD_DATASETS = {
    "no-rgb": (lambda f: f.__delitem__("data/demo_1/obs/rgb"), "demo_1 has no obs/rgb"),
    "no-extraneous": (lambda f: f.__delitem__("data/demo_0/extraneous"), "demo_0 has no extr"),
    "no-actions": (lambda f: f.__delitem__("data/demo_2/actions"), "demo_2 has no actions"),
    "no-joint-pos": (lambda f: f.__delitem__("data/demo_0/obs/joint_pos"), "no obs/joint_pos"),
    "rgb-is-a-group": (
        lambda f: (f.__delitem__("data/demo_0/obs/rgb"), f.create_group("data/demo_0/obs/rgb")),
        "demo_0/obs/rgb is a Group, expected an array",
    ),
    "group-not-demo-N": (
        lambda f: f.move("data/demo_2", "data/episode_2"),
        "/data/episode_2 is not named demo_<N>",
    ),
    "leading-zero": (lambda f: f.move("data/demo_2", "data/demo_02"), "demo_02 is not named"),
    "numbering-gap": (lambda f: f.move("data/demo_1", "data/demo_5"), "no demo_1"),
    "array-under-data": (
        lambda f: f.create_dataset("data/demo_3", data=[1, 2]),
        "/data/demo_3 is not a group",
    ),
    "actions-2d": (
        lambda f: _replace(f, "data/demo_0/actions", np.zeros((T, 2), np.float32)),
        f"demo_0/actions is ({T}, 2) float32, expected ({T}, 3) float",
    ),
    "actions-short": (
        lambda f: _replace(f, "data/demo_0/actions", np.zeros((T - 2, 3), np.float32)),
        f"demo_0/actions has {T - 2} frames, obs/rgb has {T}",
    ),
    "actions-nan": (_nan("data/demo_1/actions"), "demo_1/actions has 3 non-finite value(s)"),
    "ee-vel-inf": (_nan("data/demo_2/obs/ee_vel"), "demo_2/obs/ee_vel has 3 non-finite"),
    "ee-pos-wide": (
        lambda f: _replace(f, "data/demo_0/obs/ee_pos", np.zeros((T, 4), np.float32)),
        f"demo_0/obs/ee_pos is ({T}, 4) float32, expected ({T}, 3) float",
    ),
    "joint-pos-int": (
        lambda f: _replace(f, "data/demo_0/obs/joint_pos", np.zeros((T, 7), np.int32)),
        f"demo_0/obs/joint_pos is ({T}, 7) int32, expected ({T}, 7) float",
    ),
    "labels-short": (
        lambda f: _replace(f, "data/demo_1/extraneous", np.zeros(T - 1, bool)),
        f"demo_1/extraneous has {T - 1} frames, obs/rgb has {T}",
    ),
    "labels-int": (
        lambda f: _replace(f, "data/demo_0/extraneous", np.zeros(T, np.int64)),
        f"demo_0/extraneous is ({T},) int64, expected ({T},) bool",
    ),
    "zero-length-demo": (_zero_length, "demo_1/obs/rgb has 0 frames, expected at least 1"),
    "grayscale-frames": (
        lambda f: _replace(f, "data/demo_0/obs/rgb", np.zeros((T, SIZE, SIZE), np.uint8)),
        f"demo_0/obs/rgb is ({T}, {SIZE}, {SIZE}), expected (T, {SIZE}, {SIZE}, 3)",
    ),
    "float-frames": (
        lambda f: _replace(f, "data/demo_0/obs/rgb", np.zeros((T, SIZE, SIZE, 3), np.float32)),
        "demo_0/obs/rgb is float32, expected uint8",
    ),
    "image-size-attr-wrong": (
        lambda f: f.attrs.__setitem__("image_size", 84),
        "expected (T, 84, 84, 3) (attr image_size)",
    ),
    "image-size-attr-missing": (
        lambda f: f.attrs.__delitem__("image_size"),
        "attr image_size is missing",
    ),
    "action-space-attr-missing": (
        lambda f: f.attrs.__delitem__("action_space"),
        "attr action_space is missing, expected continuous or discrete",
    ),
    "action-space-attr-wrong": (
        lambda f: f.attrs.__setitem__("action_space", "discrete"),
        f"demo_0/actions is ({T}, 3) float32, expected ({T},) integer",
    ),
    "n-episodes-attr-wrong": (
        lambda f: f.attrs.__setitem__("n_episodes", 5),
        "attr n_episodes is 5, but /data holds 3 demos",
    ),
    "sparse-frames": (
        _sparse_frames,
        "demo_0/obs/rgb declares (1000000, 8, 8, 3) uint8 in 62500 chunks, but the file "
        "stores 0 of them",
    ),
    "sparse-contiguous": (
        _sparse_contiguous,
        f"demo_0/obs/joint_pos declares ({T}, 7) float32 ({T * 28} bytes), but the file "
        "stores 0 bytes",
    ),
}


def eil(monkeypatch, capsys, *args) -> tuple[int, str, str]:
    """``eil ARGS`` in this process: exit code, stdout, stderr."""
    r = run_in_process(monkeypatch, capsys, *args)
    return r.returncode, r.stdout, r.stderr


@pytest.fixture
def sound(tmp_path):
    return write_dataset(tmp_path / "sound.h5")


def test_a_sound_dataset_passes_and_opens(sound, monkeypatch, capsys):
    assert dataset_problems(sound) == []
    with Dataset(sound) as ds:
        assert len(ds) == 3 and ds.summary()["frames"] == 3 * T
    code, out, err = eil(monkeypatch, capsys, "info", sound)
    assert code == 0 and "episodes: 3" in out and err == ""
    discrete = write_dataset(sound.with_name("discrete.h5"), space="discrete")
    assert dataset_problems(discrete) == []


@pytest.mark.parametrize("case", list(BAD_DATASETS))
def test_malformed_dataset_is_refused_and_info_lists_it(sound, case, monkeypatch, capsys):
    spoil, message = BAD_DATASETS[case]
    with h5py.File(sound, "a") as f:
        spoil(f)
    with pytest.raises(DatasetError) as err:
        Dataset(sound)
    assert message in str(err.value) and str(sound) in str(err.value)
    assert len(str(err.value).splitlines()) == 1
    code, out, err = eil(monkeypatch, capsys, "info", sound)
    assert code == 2 and "episodes:" not in out, out  # no healthy-looking summary
    lines = err.strip().splitlines()
    assert lines and all(line.startswith(f"error: {sound}: ") for line in lines), err
    assert any(message in line for line in lines), err


def test_a_dataset_without_labels_opens_but_one_labelled_in_part_does_not(
    sound, monkeypatch, capsys
):
    """A user's own demos may have no extraneous labels at all; labels on some demos only
    is a broken file."""
    with h5py.File(sound, "a") as f:
        for i in range(3):
            del f[f"data/demo_{i}/extraneous"]
    assert dataset_problems(sound) == []
    code, out, _ = eil(monkeypatch, capsys, "info", sound)
    assert code == 0 and "episodes: 3" in out, out


def test_every_problem_is_listed_and_counted(sound, monkeypatch, capsys):
    with h5py.File(sound, "a") as f:
        del f["data/demo_0/actions"]
        _replace(f, "data/demo_2/extraneous", np.zeros(2, bool))
        f.attrs["n_episodes"] = 7
    assert len(dataset_problems(sound)) == 3
    with pytest.raises(DatasetError, match=r"\(and 2 more: `eil info .*` lists them\)"):
        Dataset(sound)
    code, out, _ = eil(monkeypatch, capsys, "info", sound, "--json")
    assert code == 2 and '"problems"' in out and "demo_0 has no actions" in out


def _record_reads(monkeypatch) -> list[tuple[str, int]]:
    """Every HDF5 array read from now on, as (name, elements of the array): what a check
    reads, counted rather than timed (these machines are noisy)."""
    reads: list[tuple[str, int]] = []
    getitem, to_array = h5py.Dataset.__getitem__, h5py.Dataset.__array__

    def recorded_getitem(self, *args, **kwargs):
        reads.append((self.name, self.size))
        return getitem(self, *args, **kwargs)

    def recorded_array(self, *args, **kwargs):
        reads.append((self.name, self.size))
        return to_array(self, *args, **kwargs)

    monkeypatch.setattr(h5py.Dataset, "__getitem__", recorded_getitem)
    monkeypatch.setattr(h5py.Dataset, "__array__", recorded_array)
    return reads


def test_sparse_file_is_refused_before_anything_is_allocated(sound, monkeypatch, capsys):
    """Refused from the metadata, without reading a frame."""
    with h5py.File(sound, "a") as f:
        _sparse_frames(f)
    reads = _record_reads(monkeypatch)
    code, _, err = eil(monkeypatch, capsys, "video", sound, "--out", sound.with_suffix(".png"))
    assert code == 2 and "declares (1000000, 8, 8, 3)" in err and "Traceback" not in err
    assert not [name for name, _ in reads if name.endswith("/rgb")], reads
    assert not sound.with_suffix(".png").exists()


def test_opening_a_40_demo_dataset_reads_metadata_and_small_arrays_only(tmp_path, monkeypatch):
    path = write_dataset(tmp_path / "d40.h5", demos=40, t=60, size=32)
    reads = _record_reads(monkeypatch)
    Dataset(path).close()
    assert not [name for name, _ in reads if name.endswith("/rgb")], reads
    assert reads and max(size for _, size in reads) <= 60 * 32, reads  # (T, 32) at most


def test_video_refuses_a_negative_episode(sound, monkeypatch, capsys):
    out = sound.with_suffix(".png")
    code, _, err = eil(monkeypatch, capsys, "video", sound, "--episode", "-1", "--out", out)
    assert code == 2 and "--episode -1" in err and "has episodes 0..2" in err
    assert not out.exists()


# .npz: embeddings and selections


def _npz(path, **arrays):
    np.savez(path, **arrays)
    return path


def _embeddings(dataset, path, **override):
    rng = np.random.default_rng(1)
    arrays = {f"demo_{i}": rng.normal(size=(T, 4)).astype(np.float32) for i in range(3)}
    meta = {"dataset_path": str(dataset), "dataset_sha256": checksum(dataset)}
    return _npz(path, **{**arrays, **meta, **override})


def _selection(dataset, path, **override):
    arrays = {f"demo_{i}": np.arange(T) % 3 != 0 for i in range(3)}
    meta = {"dataset_path": str(dataset), "dataset_sha256": checksum(dataset), "method": "uva"}
    return _npz(path, **{**arrays, **meta, **override})


def test_sound_npz_files_load(sound, tmp_path):
    assert len(load_embeddings(_embeddings(sound, tmp_path / "e.npz"), sound)) == 3
    masks = load_selection(_selection(sound, tmp_path / "s.npz"), sound)
    assert [m.dtype for m in masks] == [np.bool_] * 3


def test_empty_npz_is_an_error_not_an_interruption(sound, tmp_path, monkeypatch, capsys):
    """np.load of 0 bytes raises EOFError, which click turns into Abort: "interrupted",
    exit 130."""
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    code, _, err = eil(monkeypatch, capsys, "info", sound, "--selection", empty)
    assert code == 2 and "empty file" in err and "interrupted" not in err, err
    with pytest.raises(EilError, match="empty file"):
        load_embeddings(empty)
    no_demos = _npz(tmp_path / "none.npz", dataset_sha256=checksum(sound))
    with pytest.raises(EilError, match="no demo_<i> arrays"):
        load_selection(no_demos, sound)


def test_truncated_or_damaged_npz(sound, tmp_path):
    good = _embeddings(sound, tmp_path / "e.npz").read_bytes()
    truncated = tmp_path / "t.npz"
    truncated.write_bytes(good[: len(good) // 2])
    with pytest.raises(EilError, match="not a readable .npz"):
        load_embeddings(truncated, sound)
    damaged = bytearray(good)
    start = good.index(b"\x93NUMPY", good.index(b"demo_1.npy")) + 200  # inside demo_1's data
    damaged[start : start + 16] = b"\xff" * 16
    (tmp_path / "d.npz").write_bytes(bytes(damaged))
    with pytest.raises(EilError, match="demo_1 is truncated or corrupt"):
        load_embeddings(tmp_path / "d.npz", sound)


def test_npz_with_objects_or_an_npy_or_odd_keys(sound, tmp_path):
    objects = _embeddings(sound, tmp_path / "o.npz", demo_1=np.array([{"a": 1}], dtype=object))
    with pytest.raises(EilError, match="demo_1 holds Python objects"):
        load_embeddings(objects, sound)
    np.save(tmp_path / "single.npy", np.zeros((T, 4), np.float32))
    with pytest.raises(EilError, match="a single .npy array"):
        load_embeddings(tmp_path / "single.npy")
    odd = _embeddings(sound, tmp_path / "k.npz", demo_x=np.zeros((T, 4), np.float32))
    with pytest.raises(EilError, match="'demo_x' is not named demo_<N>"):
        load_embeddings(odd, sound)


def test_npz_header_declaring_more_than_the_file_holds(tmp_path):
    path = tmp_path / "big.npz"
    with zipfile.ZipFile(path, "w") as z, z.open("demo_0.npy", "w") as f:
        np.lib.format.write_array_header_1_0(
            f, {"descr": "<f4", "fortran_order": False, "shape": (100_000_000, 4)}
        )
        f.write(b"\0" * 64)
    with pytest.raises(EilError, match=r"demo_0 declares \(100000000, 4\) float32"):
        load_embeddings(path)


@pytest.mark.parametrize(
    "demo_1, message",
    [
        (np.arange(T * 4).reshape(T, 4), f"demo_1 is ({T}, 4) int64, expected (T, D) float"),
        (np.zeros((T, 4), np.float32), "embeddings of demo_1 are constant: an untrained"),
        (np.full((T, 4), 0.3, np.float32), "embeddings of demo_1 are constant"),
    ],
)
def test_bad_embeddings(sound, tmp_path, demo_1, message):
    with pytest.raises(EilError, match=message.replace("(", r"\(").replace(")", r"\)")):
        load_embeddings(_embeddings(sound, tmp_path / "e.npz", demo_1=demo_1), sound)


def test_npz_without_checksum_is_refused_against_a_dataset(sound, tmp_path):
    emb = _embeddings(sound, tmp_path / "e.npz")
    z = dict(np.load(emb))
    del z["dataset_sha256"]
    bare = _npz(tmp_path / "bare.npz", **z)
    with pytest.raises(EilError, match="no dataset_sha256"):
        load_embeddings(bare, sound)
    assert len(load_embeddings(bare)) == 3  # a reference, checked against nothing


@pytest.mark.parametrize(
    "mask", [np.ones(T, np.float32), np.ones(T, np.int64), np.ones((T, 1), bool)]
)
def test_selection_masks_must_be_1d_bool(sound, tmp_path, mask, monkeypatch, capsys):
    sel = _selection(sound, tmp_path / "s.npz", demo_1=mask)
    with pytest.raises(EilError, match=r"demo_1 is .*, expected a \(T,\) bool keep mask"):
        load_selection(sel, sound)
    code, _, err = eil(monkeypatch, capsys, "info", sound, "--selection", sel)
    assert code == 2 and "bool keep mask" in err and "Traceback" not in err


@pytest.mark.parametrize("quality", ["{not json", "[1, 2]"])
def test_a_selections_quality_entry_must_be_a_json_dict(
    sound, tmp_path, quality, monkeypatch, capsys
):
    sel = _selection(sound, tmp_path / "s.npz", quality=quality)
    code, _, err = eil(monkeypatch, capsys, "info", sound, "--selection", sel)
    assert code == 2 and "s.npz: its quality entry is" in err and "Traceback" not in err


# checkpoints


def test_checkpoints_missing_keys_name_them(tmp_path):
    torch.save({"format": encoder_checkpoint.FORMAT, "model": {}}, tmp_path / "enc.pt")
    with pytest.raises(EilError, match="encoder checkpoint lacks 'encoder_config', 'state_mean'"):
        encoder_checkpoint.load_model(tmp_path / "enc.pt")
    torch.save({"format": "eil-policy/1", "model": {}, "step_m": 0.05}, tmp_path / "pol.pt")
    with pytest.raises(EilError, match="policy checkpoint lacks 'policy_config', 'state_mean'"):
        load_policy(tmp_path / "pol.pt")
    torch.save({"format": temporal.FORMAT, "config": {}}, tmp_path / "temporal.pt")
    with pytest.raises(EilError, match="temporal head checkpoint lacks 'encoder', 'in_dim'"):
        temporal.load_blob(tmp_path / "temporal.pt")


def test_checkpoint_with_a_broken_encoder_config_or_weights(tmp_path):
    from eil.embed.encoders import Embedder, EncoderConfig

    model = Embedder(EncoderConfig(backbone="conv", image_size=32, inputs="image"))
    blob = {
        "format": encoder_checkpoint.FORMAT,
        "encoder_config": {"nonsense": 1},
        "model": model.state_dict(),
        "state_mean": torch.zeros(6),
        "state_std": torch.ones(6),
    }
    torch.save(blob, tmp_path / "enc.pt")
    with pytest.raises(EilError, match="encoder config: unknown key 'nonsense'"):
        encoder_checkpoint.load_model(tmp_path / "enc.pt")
    blob["encoder_config"] = model.config.model_dump(mode="json")
    blob["model"] = {"x": torch.zeros(1)}
    torch.save(blob, tmp_path / "enc.pt")
    with pytest.raises(EilError, match="encoder weights do not fit its config"):
        encoder_checkpoint.load_model(tmp_path / "enc.pt")


# YAML


def _bomb(path, levels: int, width: int = 9):
    """A profile whose free-form ``align`` options hold nested aliases ("billion
    laughs"): ``width ** levels`` strings once expanded."""
    lines = ["name: bomb", "align:", '  a0: &a0 ["lol"]']
    for i in range(1, levels + 1):
        lines.append(f"  a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * width)}]")
    path.write_text("\n".join(lines) + "\n")
    return path


def test_yaml_alias_bomb_is_refused_quickly(tmp_path):
    bomb = _bomb(tmp_path / "bomb.yaml", 8)  # 9^8: 43 million strings, tens of GB
    assert bomb.stat().st_size < 600
    with pytest.raises(EilError, match="expands to more than 10000 YAML nodes"):
        read_yaml(bomb)  # refused while counting nodes: expanded, it would fill the memory
    # 9^5 (today's code validates it whole, in a second, and accepts it)
    with pytest.raises(EilError, match="small.yaml: expands to more than 10000 YAML nodes"):
        load_profile(str(_bomb(tmp_path / "small.yaml", 5)))


def test_yaml_recursive_binary_or_not_a_mapping(tmp_path):
    cases = {
        "recursive.yaml": (b"name: x\nalign: &a {loop: *a}\n", "refers to the node"),
        "binary.yaml": (b"name: x\n\xff\xfe\x00\x01", "not a text file (byte 8 is not UTF-8)"),
        "list.yaml": (b"[]\n", "expected a mapping at the top level, got a list"),
        "number.yaml": (b"0\n", "expected a mapping at the top level, got a int"),
        "nul.yaml": (b"name: \x00\n", "not valid YAML"),
    }
    for name, (content, message) in cases.items():
        path = tmp_path / name
        path.write_bytes(content)
        with pytest.raises(EilError, match=message.replace("(", r"\(").replace(")", r"\)")):
            read_yaml(path)
        with pytest.raises(EilError) as err:
            load_profile(str(path))
        assert str(path) in str(err.value) and len(str(err.value).splitlines()) == 1


def test_shipped_configs_still_load():
    for name in ("quick", "tiny", "paper"):
        assert load_profile(name).name
    assert read_yaml(sys.modules["eil.config"].CONFIG_DIR / "tasks" / "push.yaml")


# replay key files


def test_binary_key_file_is_refused_before_any_key_is_used(tmp_path):
    keys = tmp_path / "keys.txt"
    keys.write_bytes(b"w w \xff\xd8 d")
    with pytest.raises(EilError, match=r"keys.txt: not a text key file \(byte 4 is not UTF-8\)"):
        replay_keys(keys)  # at the call, not at the first key (the arm may be moving then)
    keys.write_text("w d n q")
    assert list(replay_keys(keys)) == ["w", "d", "n", "q", "q"]


@pytest.mark.parametrize("content", [b"", b"\x80\x02garbage", b"PK\x03\x04 truncated zip"])
def test_backbone_weights_that_are_not_a_state_dict_are_one_line(tmp_path, content):
    from eil.nets import resnet18_backbone

    weights = tmp_path / "w.pt"
    weights.write_bytes(content)
    with pytest.raises(EilError, match="not a readable torch weights file"):
        resnet18_backbone(weights)
