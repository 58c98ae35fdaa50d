from sim.dataset import stream_samples

import numpy as np
import pytest
import torch

import flowmaps.data
from flowmaps.data import TrainingBatch, collate
from flowmaps.tokens import denormalise_boxes


def test_collate_keeps_the_sample(data_root):
    samples = [s for s, _ in zip(stream_samples(data_root, 1, "train", np.random.default_rng(0)), range(5))]
    batch = collate(samples)
    assert batch.scene.batch_size == 5
    assert torch.allclose(
        denormalise_boxes(batch.target_boxes.double()),
        torch.tensor(np.stack([s.target_box for s in samples]), dtype=torch.float64),
        atol=1e-4,
    )
    assert batch.tau_f.tolist() == [s.tau_f for s in samples]
    n_rec = len(samples[0].receptacle_classes)
    assert (batch.scene.type_flags[0, :n_rec] == 0).all() and (batch.scene.type_flags[0, n_rec] == 1)
    rows = torch.arange(5)  # each sample's token is its queried object's: the class and box at tau
    assert torch.equal(batch.scene.class_ids[rows, batch.query_tokens], batch.query_class)
    assert torch.equal(batch.scene.boxes[rows, batch.query_tokens], batch.query_boxes)


def test_collate_tokenises_a_shared_scene_once(data_root):
    stream = stream_samples(data_root, 1, "train", np.random.default_rng(1), queries_per_scene=3)
    samples = [next(stream) for _ in range(6)]
    batch = collate(samples, queries_per_scene=3)
    assert batch.size == 6 and batch.scene.batch_size == 2 and batch.scene_index.tolist() == [0, 0, 0, 1, 1, 1]
    assert torch.equal(batch.scene.class_ids[batch.scene_index, batch.query_tokens], batch.query_class)
    alone = collate(samples)
    assert torch.equal(alone.scene.boxes[3], batch.scene.boxes[1]) and torch.equal(alone.tau_f, batch.tau_f)
    with pytest.raises(ValueError, match="do not split into scenes of 4"):
        collate(samples, queries_per_scene=4)
    with pytest.raises(ValueError, match="sample 1 does not share the scene of sample 0"):
        collate(samples[2:6], queries_per_scene=2)
    assert next(flowmaps.data.batches(data_root, 1, "train", 6, np.random.default_rng(1), 3)).scene.batch_size == 2


def test_training_batch_shape_errors_explain_the_contract(scenes):
    with pytest.raises(ValueError, match=r"target_boxes must have shape \[B, 6\] = \[4, 6\] \(normalised"):
        TrainingBatch(scenes, torch.zeros(4, dtype=torch.long), torch.zeros(4, dtype=torch.long), torch.zeros(4, 3))
    with pytest.raises(ValueError, match=r"query_class must be a torch.long tensor of shape \[B\] = \[4\]"):
        TrainingBatch(scenes, torch.zeros(4), torch.zeros(4, dtype=torch.long), torch.zeros(4, 6))
    labels = torch.zeros(4, dtype=torch.long)
    # scene i holds 3 + i receptacles, then 2 + i objects, padded to 12 tokens
    TrainingBatch(scenes, labels, labels, torch.zeros(4, 6), query_tokens=torch.tensor([3, 5, 7, 10]))
    for wrong in (2, 5, 12, -1):  # a receptacle, padding, past the 12 tokens, negative
        with pytest.raises(ValueError, match=r"query_tokens must index an unpadded object token.*samples \[0\] do"):
            TrainingBatch(scenes, labels, labels, torch.zeros(4, 6), query_tokens=torch.tensor([wrong, 5, 7, 10]))
