"""One schema check per file type eil reads (issue 14), datasets: every malformed HDF5
dataset is refused with one line naming the file, the demo or key, the value and what was
expected; no traceback, no silently accepted file, nothing allocated that the file does not
hold. The other file types: tests/test_schema_files.py."""

import h5py
import numpy as np
import pytest
from schema_builders import SIZE, T, eil, write_dataset

from eil.data.dataset import Dataset, DatasetError
from eil.data.schema import dataset_problems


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
