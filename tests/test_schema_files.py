"""One schema check per file type eil reads (issue 14), besides datasets
(tests/test_schema.py): every malformed embeddings or selection .npz, checkpoint, YAML
config, replay key file and weights file is refused with one line naming the file, the demo
or key, the value and what was expected; no traceback, no silently accepted file, nothing
allocated that the file does not hold."""

import sys
import zipfile

import numpy as np
import pytest
import torch
from schema_builders import T, eil, write_dataset

from eil import EilError
from eil.align.files import load_embeddings, load_selection
from eil.config import read_yaml
from eil.data.dataset import checksum
from eil.embed import checkpoint as encoder_checkpoint
from eil.embed import head as temporal
from eil.embed.encoders import Embedder, EncoderConfig
from eil.hw.teleop import replay_keys
from eil.nets import resnet18_backbone
from eil.policy.train import load_policy
from eil.stages.profile import load_profile


@pytest.fixture
def sound(tmp_path):
    return write_dataset(tmp_path / "sound.h5")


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
    weights = tmp_path / "w.pt"
    weights.write_bytes(content)
    with pytest.raises(EilError, match="not a readable torch weights file"):
        resnet18_backbone(weights)
