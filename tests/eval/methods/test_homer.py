"""HOMER (eval/methods/homer/): graph shapes and masking, a tiny overfit, checkpoints, training and its CLI.

Receptacle accuracy: tests/eval/test_receptacle_accuracy.py."""

import json

from sim.dataset import home_path, load_home
from sim.homespec import is_compatible

import numpy as np
import pytest
import torch

from eval.core.protocol import query_at
from eval.methods.homer import (
    Homer,
    HomerConfig,
    build_model,
    draw_batch,
    home_graph,
    load_homer,
    load_table,
    location_loss,
    parent_probabilities,
    save_homer,
    time_context,
    train,
)
from eval.methods.homer.__main__ import main

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def setup(tmp_path_factory, tiny_data):
    root = tiny_data(tmp_path_factory.mktemp("data"))
    config = HomerConfig(steps=4, batch_homes=3)
    table = load_table(root, 1, "train", config, progress=False)
    record = load_home(home_path(root, 1, "val", 1_000_000))
    return root, config, table, record


def test_graph_and_time_context(setup):
    _, config, _, record = setup
    home = record.home
    graph = home_graph(home, config)
    n_rec, n_obj = len(home.receptacles), len(home.objects)
    assert graph.nodes.shape == (32, config.node_features) and graph.movable.shape == (32, 32)
    assert (graph.nodes[: n_rec + n_obj].sum(1) >= 1).all() and not graph.nodes[n_rec + n_obj :].any()
    assert not graph.movable[:n_rec].any() and not graph.movable[:, n_rec:].any()  # only object -> receptacle
    for k, o in enumerate(home.objects):
        assert graph.movable[n_rec + k, :n_rec].tolist() == [
            is_compatible(home, o.cls, o.size, r) for r in home.receptacles
        ]
    context = time_context(np.array([0, 5]), np.array([1, 600]), config)
    assert context.shape == (2, config.context_len) == (2, 34)
    with pytest.raises(ValueError):
        time_context(3, 3, config)


def test_masked_edges_get_no_probability(setup):
    _, config, table, record = setup
    model = build_model(config)
    batch = draw_batch(table, np.random.default_rng(0), 4, config)
    logits = model.run(batch)
    assert logits.shape == (4, 32, 32)
    assert torch.isneginf(logits[~batch.movable]).all() and torch.isfinite(logits[batch.movable]).all()
    probs = parent_probabilities(logits, batch.movable)
    rows = batch.targets >= 0
    assert torch.allclose(probs[rows].sum(-1), torch.ones(int(rows.sum())))
    assert (probs[~batch.movable] == 0).all() and (probs[~rows] == 0).all()
    assert torch.isfinite(location_loss(logits, batch.targets))
    # The method on a query: only compatible receptacles, ranked goals, samples on their surfaces.
    homer = Homer(model, config)
    home = record.home
    query = query_at(home, 1, record.assignment, record.boxes, 2, 100, 400)
    receptacles, p = homer.receptacle_probabilities(query)
    allowed = [is_compatible(home, query.target_class, query.target_size, r) for r in home.receptacles]
    assert p.sum() == pytest.approx(1.0) and (p[~np.array(allowed)] == 0).all() and (p[allowed] > 0).all()
    goals = homer.goals(query, np.zeros(2), np.random.default_rng(0)).goals
    assert 0 < len(goals) <= 10 and all(allowed[g.receptacle] for g in goals)
    assert [g.mass for g in goals] == sorted([g.mass for g in goals], reverse=True)
    samples = homer.sample(query, 8, np.random.default_rng(1))
    assert samples.shape == (8, 3)


def test_tiny_overfit(setup):
    _, _, table, _ = setup
    config = HomerConfig(seed=1)
    batch = draw_batch(table, np.random.default_rng(3), 6, config)
    model = build_model(config)
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-2)
    for _ in range(150):
        loss = location_loss(model.run(batch), batch.targets)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    with torch.no_grad():
        predicted = model.run(batch).argmax(-1)
    rows = batch.targets >= 0
    assert (predicted[rows] == batch.targets[rows]).float().mean() >= 0.95, float(loss)


def test_checkpoint_round_trip_and_errors(setup, tmp_path):
    _, config, table, record = setup
    model = build_model(HomerConfig(seed=5))
    with torch.no_grad():
        for parameter in model.parameters():
            parameter.add_(0.1 * torch.randn_like(parameter))
    directory = save_homer(tmp_path / "ckpt", model, HomerConfig(seed=5), 7)
    loaded = Homer.from_checkpoint(directory)
    fresh = Homer(model, HomerConfig(seed=5))
    for target, (tau, tau_f) in enumerate([(0, 1), (100, 400), (300, 671)]):
        query = query_at(record.home, 1, record.assignment, record.boxes, target, tau, tau_f)
        assert np.array_equal(loaded.receptacle_probabilities(query)[1], fresh.receptacle_probabilities(query)[1])
    with pytest.raises(FileNotFoundError, match=str(tmp_path / "missing")):
        Homer.from_checkpoint(tmp_path / "missing")
    (directory / "checkpoint.json").write_text("{not json")
    with pytest.raises(ValueError, match=str(directory)):
        Homer.from_checkpoint(directory)
    metadata = {
        "format_version": 1,
        "config": {"network": {}},
        "step": 0,
        "modules": ["network"],
        "latent_statistics": False,
        "optimizer_param_groups": None,
        "info": {},
    }
    (directory / "checkpoint.json").write_text(json.dumps(metadata))
    with pytest.raises(ValueError, match="not a HomerConfig checkpoint"):
        Homer.from_checkpoint(directory)


def test_training_is_deterministic_and_resumes(setup, tmp_path):
    root, _, _, _ = setup
    straight = train(root, 1, tmp_path / "a", steps=4, batch_homes=2, save_every=100, progress=False)
    train(root, 1, tmp_path / "b", steps=2, batch_homes=2, save_every=100, progress=False)
    resumed = train(root, 1, tmp_path / "b", steps=4, batch_homes=2, save_every=100, progress=False)
    (a, saved_a), (b, saved_b) = load_homer(straight), load_homer(resumed)
    assert saved_a.step == saved_b.step == 4
    for (name, x), (_, y) in zip(a.state_dict().items(), b.state_dict().items()):
        assert torch.equal(x, y), name


def test_train_cli(setup, tmp_path, capsys):
    root, _, _, _ = setup
    args = [
        "train",
        "--habit",
        "1",
        "--data",
        str(root),
        "--out",
        str(tmp_path / "ck"),
        "--steps",
        "2",
        "--batch",
        "2",
        "--seed",
        "3",
    ]
    assert main(args) == 0
    model, checkpoint = load_homer(tmp_path / "ck" / "habit1" / "homer")
    assert checkpoint.step == 2 and checkpoint.config == HomerConfig(steps=2, batch_homes=2, seed=3)
    assert "habit1/homer" in capsys.readouterr().out
    assert main(args[:-4] + ["--batch", "0"]) == 2
    assert main(["train", "--habit", "1", "--data", str(tmp_path / "no_data"), "--out", str(tmp_path / "x")]) == 2
    assert "no train data for habit 1" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # receptacle accuracy is python -m eval.receptacle_accuracy
        main(["accuracy", "--habit", "1"])
