import json

from sim.dataset import (
    DataError,
    build,
    freq_prior,
    load_freq_prior,
    load_home,
    load_minival,
    main,
    split_files,
    stream_samples,
)

import numpy as np
import pytest


@pytest.fixture(scope="module")
def data_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("data")
    build(root, 2, n_train=4, n_val=2, workers=1)
    return root


def test_layout_minival_and_prior(data_root):
    assert len(split_files(data_root, 2, "train")) == 4 and len(split_files(data_root, 2, "val")) == 2
    assert load_minival(data_root, 2) == [1_000_000, 1_000_001]
    table = load_freq_prior(data_root, 2)
    assert table.shape == (41, 17)
    used = table.sum(1) > 0
    assert np.allclose(table[used].sum(1), 1.0, atol=1e-5) and used.any()
    assert np.allclose(table, freq_prior(data_root, 2), atol=1e-6)


def test_worker_count_does_not_change_the_bytes(data_root, tmp_path):
    build(tmp_path, 2, n_train=4, n_val=2, workers=2)
    for split in ("train", "val"):
        for a, b in zip(split_files(data_root, 2, split), split_files(tmp_path, 2, split)):
            assert a.read_bytes() == b.read_bytes()
    assert (data_root / "habit2" / "freq_prior.json").read_bytes() == (
        tmp_path / "habit2" / "freq_prior.json"
    ).read_bytes()


def test_rerun_resumes(data_root):
    files = split_files(data_root, 2, "train")
    before = load_home(files[1])
    mtimes = [f.stat().st_mtime_ns for f in files]
    files[1].unlink()
    build(data_root, 2, n_train=4, n_val=2)
    after = load_home(files[1])
    assert np.array_equal(before.boxes, after.boxes)
    assert [f.stat().st_mtime_ns for f in files][0] == mtimes[0]  # untouched files are not rewritten


def test_stream_samples(data_root):
    stream = stream_samples(data_root, 2, "train", np.random.default_rng(0), pool_size=2, refresh_every=4)
    records = {load_home(f).receptacle_boxes.tobytes(): load_home(f) for f in split_files(data_root, 2, "train")}
    for _ in range(40):
        s = next(stream)
        assert 0 <= s.tau < s.tau_f <= 671
        record = records[s.receptacle_boxes.tobytes()]
        assert np.array_equal(s.object_boxes, record.boxes[s.tau])
        assert np.array_equal(s.target_box, record.boxes[s.tau_f, s.query])
    a = [next(stream_samples(data_root, 2, "train", np.random.default_rng(5))) for _ in range(2)]
    assert a[0].tau == a[1].tau and a[0].tau_f == a[1].tau_f and a[0].query == a[1].query


def test_stored_home_matches_its_trajectory(data_root):
    record = load_home(split_files(data_root, 2, "val")[0])
    home = record.home
    assert record.boxes.shape == (672, len(home.objects), 6)
    assert np.allclose(record.receptacle_boxes, home.receptacle_boxes())
    json.loads(record.home_json)


def test_bad_input(tmp_path, capsys):
    assert main(["--habit", "7", "--out", str(tmp_path)]) == 2
    assert "unknown habit" in capsys.readouterr().err
    with pytest.raises(FileNotFoundError, match="python -m sim.dataset --habit 3"):
        split_files(tmp_path, 3, "train")


def test_corrupt_or_truncated_file_is_named(data_root, tmp_path, capsys):
    source = split_files(data_root, 2, "train")[0].read_bytes()
    broken = tmp_path / "habit2" / "train" / "0000000.npz"
    broken.parent.mkdir(parents=True)
    broken.write_bytes(source[: len(source) // 2])
    with pytest.raises(DataError, match="0000000.npz: corrupt or truncated"):
        load_home(broken)
    assert main(["--habit", "2", "--train", "1", "--val", "1", "--out", str(tmp_path)]) == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]  # after the progress bar
    assert last.startswith("error: ") and "0000000.npz: corrupt or truncated" in last


def test_ensure_minival_generates_only_what_is_missing(data_root, tmp_path, monkeypatch):
    import sim.dataset as dataset

    assert dataset.ensure_minival(data_root, 2) == [1_000_000, 1_000_001]  # present: untouched
    monkeypatch.setattr(dataset, "MINIVAL_SIZE", 2)
    seeds = dataset.ensure_minival(tmp_path, 2)
    assert seeds == [1_000_000, 1_000_001]
    for a, b in zip(split_files(tmp_path, 2, "val"), split_files(data_root, 2, "val")):
        assert a.read_bytes() == b.read_bytes()


def test_stream_samples_in_runs_that_share_a_scene(data_root):
    rng = np.random.default_rng(4)
    stream = stream_samples(data_root, 2, "train", rng, pool_size=2, refresh_every=3, queries_per_scene=4)
    records = {load_home(f).receptacle_boxes.tobytes(): load_home(f) for f in split_files(data_root, 2, "train")}
    samples = [next(stream) for _ in range(40)]
    for start in range(0, 40, 4):
        run = samples[start : start + 4]
        assert len({s.tau for s in run}) == 1 and all(s.receptacle_boxes is run[0].receptacle_boxes for s in run)
        for s in run:
            record = records[s.receptacle_boxes.tobytes()]
            assert s.tau < s.tau_f and np.array_equal(s.object_boxes, record.boxes[s.tau])
            assert np.array_equal(s.target_box, record.boxes[s.tau_f, s.query])
    assert len({(s.tau_f, s.query) for s in samples}) > 30  # each sample draws its own query and tau_f
    with pytest.raises(ValueError, match="queries_per_scene must be >= 1"):
        next(stream_samples(data_root, 2, "train", rng, queries_per_scene=0))


# Digests of the arrays of train home 0 as the shipped checkpoints' data sets hold them. Generation is
# free to get faster, not to change a single value: a new digest means every data set and model differs.
_PINNED = {1: "5c63688c41fc4d54", 2: "adffac19fc382d2d", 3: "4305d772248b8299"}


@pytest.mark.parametrize("habit", sorted(_PINNED))
def test_generation_reproduces_the_stored_data_sets(habit, tmp_path):
    import hashlib

    from sim.dataset import home_path, write_home

    write_home(tmp_path, habit, "train", 0)
    digest = hashlib.sha256()
    with np.load(home_path(tmp_path, habit, "train", 0)) as arrays:
        for name in sorted(arrays.files):
            digest.update(name.encode())
            digest.update(np.ascontiguousarray(arrays[name]).tobytes())
    assert digest.hexdigest()[:16] == _PINNED[habit]
