import json
import re
from pathlib import Path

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


def test_ensure_split_generates_only_what_is_missing(data_root, tmp_path, monkeypatch):
    import sim.dataset as dataset

    assert dataset.ensure_split(data_root, 2) == [1_000_000, 1_000_001]  # present: untouched
    monkeypatch.setattr(dataset, "MINIVAL_SIZE", 2)
    assert dataset.ensure_split(tmp_path, 2, homes=1) == [1_000_000]  # a quick look: one home, no list yet
    assert not (tmp_path / "habit2" / "minival.json").exists()
    seeds = dataset.ensure_split(tmp_path, 2)
    assert seeds == [1_000_000, 1_000_001] and load_minival(tmp_path, 2) == seeds
    for a, b in zip(split_files(tmp_path, 2, "val"), split_files(data_root, 2, "val")):
        assert a.read_bytes() == b.read_bytes()


def test_the_splits_are_disjoint():
    """Train, validation, minival, the development homes (benchmarks/val100.json) and test: the test homes
    share no seed with any other split, and the committed list is the test split's first TEST_SIZE seeds."""
    from sim.dataset import (
        MINIVAL_SIZE,
        TEST_SEED_BASE,
        TEST_SEEDS_FILE,
        TEST_SIZE,
        VAL_SEED_BASE,
        home_split,
        load_seeds,
        split_seeds,
    )

    train, val = set(split_seeds("train", 2706)), set(split_seeds("val", 918))
    minival = set(split_seeds("val", MINIVAL_SIZE))
    val100 = set(load_seeds(Path(__file__).resolve().parents[2] / "benchmarks" / "val100.json"))
    test = load_seeds(TEST_SEEDS_FILE)
    assert test == split_seeds("test", TEST_SIZE) and json.loads(TEST_SEEDS_FILE.read_text())["split"] == "test"
    assert minival <= val and val100 <= val and len(val100) == 100 and not minival & val100
    assert not train & val and not set(test) & (train | val | minival | val100)
    assert {home_split(s) for s in test} == {"test"} and {home_split(s) for s in val | val100} == {"val"}
    assert max(val) < TEST_SEED_BASE and max(train) < VAL_SEED_BASE
    with pytest.raises(ValueError, match="would reach the next split's seeds"):
        split_seeds("train", VAL_SEED_BASE + 1)


def test_the_test_split_is_the_same_bytes_on_one_and_two_workers_and_resumes(tmp_path, monkeypatch, capsys):
    """`python -m sim.dataset --split test` on a two-home test list: the same files on 1 and 2 workers, and a
    rerun writes nothing that is there."""
    import sim.dataset as dataset

    short = tmp_path / "test.json"
    short.write_text(json.dumps({"split": "test", "seeds": [2_000_000, 2_000_001]}))
    monkeypatch.setattr(dataset, "TEST_SEEDS_FILE", short)
    for workers, out in (("1", tmp_path / "w1"), ("2", tmp_path / "w2")):
        assert main(["--habit", "3", "--split", "test", "--workers", workers, "--out", str(out)]) == 0
    assert "habit 3: 2 test homes under" in capsys.readouterr().out
    one, two = split_files(tmp_path / "w1", 3, "test"), split_files(tmp_path / "w2", 3, "test")
    assert [f.name for f in one] == ["2000000.npz", "2000001.npz"] == [f.name for f in two]
    assert all(a.read_bytes() == b.read_bytes() for a, b in zip(one, two))
    assert load_home(one[1]).seed == 2_000_001 and not (tmp_path / "w1" / "habit3" / "train").exists()
    mtimes = [f.stat().st_mtime_ns for f in one]
    assert main(["--habit", "3", "--split", "test", "--out", str(tmp_path / "w1")]) == 0
    assert [f.stat().st_mtime_ns for f in one] == mtimes
    assert main(["--habit", "3", "--split", "test", "--train", "4", "--out", str(tmp_path / "w1")]) == 2
    assert "drop them with --split" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        ("[2000003, 2000001]", [2_000_003, 2_000_001]),
        ('{"split": "test", "rule": "any", "seeds": [2000002]}', [2_000_002]),
        ("[1, 1]", "home seed 1 is listed twice"),
        ('{"seeds": []}', "'seeds' is not a list of home seeds"),
        ('{"homes": [1]}', "'seeds' is not a list of home seeds"),
        ("[1.5]", "'seeds' is not a list of home seeds"),
        ("[1,", "corrupt JSON"),
    ],
)
def test_a_seed_file_is_a_list_or_an_object_with_one(tmp_path, content, expected):
    from sim.dataset import load_seeds

    path = tmp_path / "seeds.json"
    path.write_text(content)
    if isinstance(expected, list):
        assert load_seeds(path) == expected
        return
    with pytest.raises(DataError) as error:
        load_seeds(path)
    assert str(error.value).startswith(f"{path}: ") and expected in str(error.value) and "\n" not in str(error.value)


def test_an_evaluation_runs_only_on_homes_of_its_split(data_root):
    from sim.dataset import evaluation_seeds

    assert evaluation_seeds(data_root, 2, "test")[:2] == [2_000_000, 2_000_001]
    assert evaluation_seeds(data_root, 2, "test", [2_000_007]) == [2_000_007]
    assert evaluation_seeds(data_root, 2, "minival", (1_000_030,)) == [1_000_030]  # any validation home
    for split, seed, message in (
        ("test", 1_000_030, "home 1000030 is not one of the test split's homes"),
        ("test", 2_000_100, "home 2000100 is not one of the test split's homes"),
        ("minival", 2_000_000, "home 2000000 is not a validation home (seeds 1000000..1999999)"),
        ("minival", 7, "it is a train home"),
    ):
        with pytest.raises(DataError, match=re.escape(message)):
            evaluation_seeds(data_root, 2, split, [seed])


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
