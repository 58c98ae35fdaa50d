import dataclasses
import json

from sim import catalog
from sim.dataset import home_path, load_freq_prior, load_home

import numpy as np
import pytest
import torch

from eval.core.protocol import query_at
from eval.methods.priors import FreqPrior
from eval.methods.sgm import SGM, SGMConfig, SGMNetwork, load_network, train
from eval.methods.sgm.__main__ import main as sgm_main
from eval.methods.sgm.graph import (
    EDGE_DIM,
    FURNITURE,
    NODE_FEATURES,
    OBJECT,
    ON_TOP,
    TIME_SCALE,
    UNDER,
    build_graph,
    change_statistics,
    freq_prior_probabilities,
    home_layout,
)
from eval.methods.sgm.model import HEATConv, collate, segment_softmax, weighted_bce
from flowmaps.checkpoints import CheckpointError

TINY = dataclasses.replace(SGMConfig(), steps=3, graphs_per_batch=2)


@pytest.fixture(scope="module")
def setup(tmp_path_factory, tiny_data):
    torch.set_num_threads(1)
    root = tiny_data(tmp_path_factory.mktemp("data"))
    record = load_home(home_path(root, 1, "val", 1_000_000))
    table = load_freq_prior(root, 1)
    return root, record, table


@pytest.fixture(scope="module")
def trained(setup, tmp_path_factory):
    root, _, _ = setup
    out = tmp_path_factory.mktemp("ckpt") / "habit1" / "sgm"
    network, stats = train(root, 1, TINY, out, progress=False, pool_size=2)
    return network, out


def test_graph_shapes_and_candidate_masking(setup):
    _, record, table = setup
    home = record.home
    layout = home_layout(home, table)
    graph = build_graph(layout, record.assignment[:101], 300)
    n_nodes = 2 + len(home.rooms) + len(home.receptacles) + len(home.objects)
    assert graph.node_features.shape == (n_nodes, len(NODE_FEATURES)) and len(layout.node_types) == n_nodes
    n_pairs = sum(len(home.compatible_receptacles(o.cls)) for o in home.objects)
    n_struct = 1 + len(home.rooms) + len(home.receptacles) + sum(r.parent >= 0 for r in home.receptacles)
    assert graph.edge_index.shape == (2, 2 * (n_struct + n_pairs))
    assert graph.edge_features.shape == (2 * (n_struct + n_pairs), EDGE_DIM)
    assert graph.edge_index.max() < n_nodes and (graph.edge_index[0] != graph.edge_index[1]).all()
    queries = [(0, o) for o in range(len(home.objects))]
    batch = collate([graph], queries, [int(r) for r in record.assignment[300]])
    for q, (_, o) in enumerate(queries):
        compatible = home.compatible_receptacles(home.objects[o].cls)
        assert batch.candidates[q].tolist() == compatible
        n = len(compatible)
        assert batch.mask[q, :n].all() and not batch.mask[q, n:].any()
        nodes = batch.candidate_nodes[q, :n].numpy()
        assert (layout.node_types[nodes] == FURNITURE).all()  # never rooms, objects, house or floor
        assert (nodes == [layout.furniture_node(r) for r in compatible]).all()
        edges = batch.candidate_edges[q, :n].numpy()
        assert (graph.edge_types[edges] == ON_TOP).all()
        assert (graph.edge_index[0, edges] == nodes).all() and (
            graph.edge_index[1, edges] == layout.object_node(o)
        ).all()
        assert (
            batch.labels[q].sum() == 1
            and batch.candidates[q][batch.labels[q, :n].argmax()] == record.assignment[300, o]
        )
    assert (layout.node_types[batch.object_node.numpy()] == OBJECT).all()
    scores = SGMNetwork(SGMConfig(), table).eval()(batch)
    assert scores.shape == batch.mask.shape and (scores[~batch.mask] == 0).all() and (scores[batch.mask] > 0).all()


def test_counters_on_a_hand_made_history(setup):
    _, record, table = setup
    home = record.home
    layout = home_layout(home, table)
    a, b = (int(r) for r in layout.candidates[0][:2])
    base = np.array([layout.candidates[i][0] for i in range(layout.n_objects)])
    history = np.tile(base, (6, 1))
    history[:, 0] = [a, a, b, b, a, a]  # object 0 moves at t = 2 and back at t = 4; tau = 5
    graph = build_graph(layout, history, 9)
    nf = graph.node_features * np.array([1, TIME_SCALE, TIME_SCALE, TIME_SCALE, 1])
    obj0 = layout.object_node(0)
    np.testing.assert_allclose(nf[obj0], [0, 6, 1, 2, 2 / 6], atol=1e-4)
    for o in range(1, layout.n_objects):  # never moved: time since change = tau + 1
        np.testing.assert_allclose(nf[layout.object_node(o)], [0, 6, 6, 0, 0], atol=1e-4)
    np.testing.assert_allclose(nf[0], [0, 6, 6, 0, 0], atol=1e-4)  # the house
    for r in (a, b):  # its contents changed at t = 2 and t = 4
        np.testing.assert_allclose(nf[layout.furniture_node(r)], [0, 6, 1, 2, 2 / 6], atol=1e-4)
    same_room = layout.rec_rooms[a] == layout.rec_rooms[b]
    expected_room = [0, 6, 6, 0, 0] if same_room else [0, 6, 1, 2, 2 / 6]
    np.testing.assert_allclose(nf[layout.room_node(layout.rec_rooms[a])], expected_room, atol=1e-4)

    edges = graph.candidate_edges(0)
    scale = np.array([1, 1, TIME_SCALE, TIME_SCALE, TIME_SCALE, 1, TIME_SCALE, 1, 1, 1])
    ef = graph.edge_features[edges, :10] * scale
    prior = freq_prior_probabilities(table, home, 0)
    for k, r in enumerate(layout.candidates[0]):
        # class_prior, time_since_observed, time_since_state_change, times_observed, times_state_true, freq_true,
        # times_state_changed, state_change_freq, last_observed_state, prior_prob
        true, flips, since, last = {a: (4, 2, 1, 1), b: (2, 2, 1, 0)}.get(r, (0, 0, 6, 0))
        cls_prior = table[catalog.OBJECT_ID[home.objects[0].cls], catalog.RECEPTACLE_ID[home.receptacles[r].cls]]
        np.testing.assert_allclose(
            ef[k],
            [cls_prior, 0, since, 6, true, true / 6, flips, flips / 6, last, prior[r]],
            atol=1e-4,
            err_msg=f"receptacle {r}",
        )
    # The same features on the reciprocal edge (object -> furniture, type under).
    n_rel = graph.edge_index.shape[1] // 2
    assert (graph.edge_types[edges + n_rel] == UNDER).all()
    np.testing.assert_array_equal(graph.edge_features[edges + n_rel], graph.edge_features[edges])
    # Query features: horizon 4 h, tau_f = 9 (09:00 Monday).
    q = graph.edge_features[0, 10:]
    np.testing.assert_allclose(
        q[:4], [4 / 672, np.log1p(4) / np.log1p(672), np.sin(2 * np.pi * 9 / 24), np.cos(2 * np.pi * 9 / 24)], atol=1e-6
    )
    # A one-hour history: nothing can have changed yet.
    count, since = change_statistics(np.zeros((0, 3), dtype=bool), 0)
    assert count.tolist() == [0, 0, 0] and since.tolist() == [1, 1, 1]
    with pytest.raises(ValueError, match="tau_f"):
        build_graph(layout, history, 5)


def test_freq_prior_feature_is_freqprior(setup):
    root, record, table = setup
    prior = FreqPrior(root, 1)
    for target in range(len(record.home.objects)):
        query = query_at(record.home, 1, record.assignment, record.boxes, target, 10, 20)
        np.testing.assert_allclose(
            freq_prior_probabilities(table, record.home, target), prior.receptacle_probabilities(query)[1]
        )


def _heat_by_hand(conv: HEATConv, x, edge_index, node_type, edge_type, edge_attr):
    lrelu = torch.nn.functional.leaky_relu
    xt = torch.stack(
        [x[v] @ conv.hetero_lin.weight[node_type[v]] + conv.hetero_lin.bias[node_type[v]] for v in range(len(x))]
    )
    out = []
    for i in range(len(x)):
        incoming = [e for e in range(edge_index.shape[1]) if edge_index[1, e] == i]
        scores, messages = [], []
        for e in incoming:
            j = edge_index[0, e]
            t = lrelu(conv.edge_type_emb.weight[edge_type[e]], 0.2)
            a = lrelu(conv.edge_attr_emb.weight @ edge_attr[e], 0.2)
            scores.append(lrelu(conv.att.weight[0] @ torch.cat([xt[i], xt[j], t, a]), 0.2))
            messages.append(conv.lin.weight @ torch.cat([xt[j], a]) + conv.lin.bias)
        total = xt[i].clone()
        if incoming:
            alpha = torch.softmax(torch.stack(scores), 0)
            total = total + sum(w * m for w, m in zip(alpha, messages))
        out.append(total)
    return torch.stack(out)


def test_heatconv_follows_its_equations():
    gen = torch.Generator().manual_seed(0)
    torch.manual_seed(0)
    conv = HEATConv(4, 3, num_node_types=2, num_edge_types=3, edge_type_emb_dim=2, edge_dim=5, edge_attr_emb_dim=2)
    x = torch.randn(4, 4, generator=gen)
    edge_index = torch.tensor([[0, 1, 2, 0, 3], [1, 0, 0, 2, 0]])  # node 3 gets no message
    node_type = torch.tensor([0, 1, 1, 0])
    edge_type = torch.tensor([0, 2, 1, 1, 0])
    edge_attr = torch.randn(5, 5, generator=gen)
    with torch.no_grad():
        got = conv.eval()(x, edge_index, node_type, edge_type, edge_attr)
        want = _heat_by_hand(conv, x, edge_index, node_type, edge_type, edge_attr)
    torch.testing.assert_close(got, want, atol=1e-5, rtol=1e-5)
    # Attention is a softmax over each target's incoming edges.
    alpha = segment_softmax(torch.tensor([[1.0], [2.0], [3.0]]), torch.tensor([0, 0, 1]), 3)
    torch.testing.assert_close(
        alpha[:, 0],
        torch.tensor(
            [np.exp(1) / (np.exp(1) + np.exp(2)), np.exp(2) / (np.exp(1) + np.exp(2)), 1.0], dtype=torch.float32
        ),
    )


def test_heatconv_matches_pyg_when_installed():
    pyg = pytest.importorskip("torch_geometric.nn")
    torch.manual_seed(0)
    ours = HEATConv(6, 4, 5, 5, 2, 3, 3, heads=1, dropout=0.0).eval()
    theirs = pyg.HEATConv(6, 4, 5, 5, 2, 3, 3, heads=1, dropout=0.0).eval()
    theirs.load_state_dict(ours.state_dict())
    x, attr = torch.randn(7, 6), torch.randn(12, 3)
    edge_index = torch.randint(0, 7, (2, 12))
    node_type, edge_type = torch.randint(0, 5, (7,)), torch.randint(0, 5, (12,))
    with torch.no_grad():
        torch.testing.assert_close(
            ours(x, edge_index, node_type, edge_type, attr),
            theirs(x, edge_index, node_type, edge_type, attr),
            atol=1e-5,
            rtol=1e-5,
        )


def test_tiny_overfit(setup):
    _, record, table = setup
    layout = home_layout(record.home, table)
    graphs = [build_graph(layout, record.assignment[: tau + 1], tau_f) for tau, tau_f in ((50, 400), (300, 310))]
    queries = [(g, o) for g in range(2) for o in range(layout.n_objects)]
    targets = [int(record.assignment[tau_f, o]) for tau_f in (400, 310) for o in range(layout.n_objects)]
    batch = collate(graphs, queries, targets)
    torch.manual_seed(0)
    net = SGMNetwork(dataclasses.replace(SGMConfig(), transformer_dropout=0.0, heat_dropout=0.0), table)
    optimizer = torch.optim.Adam(net.parameters(), lr=3e-3)
    first = None
    for _ in range(300):
        loss = weighted_bce(net(batch), batch.labels, batch.mask)
        first = first if first is not None else loss.item()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    net.eval()
    with torch.no_grad():
        scores = net(batch).masked_fill(~batch.mask, -1)
    assert loss.item() < 0.1 * first
    assert (scores.argmax(1) == batch.labels.argmax(1)).all()


def test_training_is_deterministic_and_checkpoint_round_trips(setup, trained, tmp_path):
    root, record, table = setup
    network, out = trained
    again, _ = train(root, 1, TINY, None, progress=False, pool_size=2)
    for (name, a), (_, b) in zip(network.state_dict().items(), again.state_dict().items()):
        assert torch.equal(a, b), name
    loaded = SGM.from_checkpoint(out)
    assert loaded.network.config == TINY
    np.testing.assert_array_equal(loaded.network.prior_table.numpy(), table)
    queries = [query_at(record.home, 1, record.assignment, record.boxes, t, 100, 400) for t in range(3)]
    for (r1, p1), (r2, p2) in zip(SGM(network).probabilities_many(queries), loaded.probabilities_many(queries)):
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(p1, p2)


def test_bad_checkpoints_name_the_path(trained, tmp_path):
    _, out = trained
    with pytest.raises(CheckpointError, match=str(tmp_path / "missing")):
        SGM.from_checkpoint(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(CheckpointError, match="empty"):
        SGM.from_checkpoint(tmp_path / "empty")
    bad = tmp_path / "bad"
    bad.mkdir()
    for f in out.iterdir():
        (bad / f.name).write_bytes(f.read_bytes())
    metadata = json.loads((bad / "checkpoint.json").read_text())
    metadata["config"] = {"name": "paper"}
    (bad / "checkpoint.json").write_text(json.dumps(metadata))
    with pytest.raises(CheckpointError, match="not a SGMConfig checkpoint"):
        SGM.from_checkpoint(bad)
    (bad / "model.safetensors").write_bytes(b"garbage")
    metadata["config"] = json.loads((out / "checkpoint.json").read_text())["config"]
    (bad / "checkpoint.json").write_text(json.dumps(metadata))
    with pytest.raises(CheckpointError, match="model.safetensors"):
        SGM.from_checkpoint(bad)


def test_sgm_method_answers(setup, trained):
    _, record, _ = setup
    sgm = SGM(trained[0])
    home = record.home
    queries = [
        query_at(home, 1, record.assignment, record.boxes, t, tau, tau_f)
        for t in range(len(home.objects))
        for tau, tau_f in ((0, 5), (200, 600))
    ]
    batched = sgm.probabilities_many(queries)
    for query, (recs, p) in zip(queries, batched):
        assert recs.tolist() == home.compatible_receptacles(query.target_class)
        assert p.sum() == pytest.approx(1.0) and (p > 0).all()
        _, p1 = sgm.receptacle_probabilities(query)  # alone = in a batch (padding does not leak)
        np.testing.assert_allclose(p1, p, rtol=1e-5, atol=1e-6)
    goals = sgm.goals(queries[1], np.zeros(2), np.random.default_rng(0)).goals
    recs, p = batched[1]
    best_first = sorted(range(len(recs)), key=lambda k: (-p[k], recs[k]))[:10]
    assert [g.receptacle for g in goals] == [int(recs[k]) for k in best_first]  # the top 10 by score
    assert [g.mass for g in goals] == sorted([g.mass for g in goals], reverse=True)
    samples = sgm.sample(queries[1], 8, np.random.default_rng(0))
    assert samples.shape == (8, 3)
    assert [s.shape for s in sgm.sample_many(queries[:3], 4, np.random.default_rng(0))] == [(4, 3)] * 3


def test_cli_train(setup, tmp_path, capsys):
    root, _, _ = setup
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
        "3",
        "--seed",
        "4",
    ]
    assert sgm_main(args) == 0
    network, metadata = load_network(tmp_path / "ck" / "habit1" / "sgm")
    assert network.config == dataclasses.replace(SGMConfig(), steps=2, graphs_per_batch=3, seed=4)
    assert metadata["step"] == 2 and "habit1/sgm" in capsys.readouterr().out
    assert sgm_main(args[:-6] + ["--steps", "0"]) == 2
    assert sgm_main(["train", "--habit", "1", "--data", str(tmp_path / "no_data"), "--out", str(tmp_path / "x")]) == 2
    assert capsys.readouterr().err.startswith("error: ")
    with pytest.raises(SystemExit):  # receptacle accuracy is python -m eval.receptacle_accuracy
        sgm_main(["accuracy", "--habit", "1"])


def test_find_checkpoint(trained, tmp_path):
    from eval.methods.sgm import find_checkpoint

    _, out = trained
    root = out.parent.parent
    assert find_checkpoint([tmp_path, root], 1) == out
    with pytest.raises(FileNotFoundError, match="no SGM checkpoint for habit 2"):
        find_checkpoint(root, 2)
