import math

import numpy as np
import pytest
import torch

from flowmaps.tokens import (
    CENTRE_MAX,
    CENTRE_MIN,
    LOG_SIZE_RANGE,
    MAX_SIZE,
    OBJECT,
    RECEPTACLE,
    SceneTokens,
    denormalise_boxes,
    normalise_boxes,
    scene_from_arrays,
)


def test_normalisation_round_trip_is_exact_to_float64_precision():
    generator = torch.Generator().manual_seed(0)
    centres = CENTRE_MIN + (CENTRE_MAX - CENTRE_MIN) * torch.rand(200, 3, generator=generator, dtype=torch.float64)
    sizes = 10 ** (-2 + 2.6 * torch.rand(200, 3, generator=generator, dtype=torch.float64))  # 1 cm .. 4 m
    boxes = torch.cat([centres, sizes], dim=1)
    torch.testing.assert_close(denormalise_boxes(normalise_boxes(boxes)), boxes, rtol=1e-12, atol=1e-12)


def test_normalisation_maps_the_bounds_to_the_unit_interval():
    low = torch.tensor([CENTRE_MIN, CENTRE_MIN, CENTRE_MIN, 0.0, 0.0, 0.0], dtype=torch.float64)
    high = torch.tensor([CENTRE_MAX, CENTRE_MAX, CENTRE_MAX, MAX_SIZE, MAX_SIZE, MAX_SIZE], dtype=torch.float64)
    torch.testing.assert_close(normalise_boxes(low), torch.zeros(6, dtype=torch.float64))
    torch.testing.assert_close(normalise_boxes(high), torch.ones(6, dtype=torch.float64))
    one_metre = normalise_boxes(torch.tensor([0, 0, 0, 1.0, 1.0, 1.0], dtype=torch.float64))[3]
    assert math.isclose(float(one_metre), math.log((1 + 1e-4) / 1e-4) / LOG_SIZE_RANGE)


def test_scene_from_arrays_puts_receptacles_first_and_pads():
    receptacles = np.array([[1, 1, 0.4, 1.0, 0.5, 0.8], [3, 2, 0.4, 2.0, 1.0, 0.9]])
    objects = np.array([[1, 1, 0.9, 0.1, 0.1, 0.1]])
    scene = scene_from_arrays(receptacles, [5, 8], objects, [40], tau=100, max_tokens=5)
    assert scene.class_ids.tolist() == [[5, 8, 40, 0, 0]]
    assert scene.type_flags.tolist() == [[RECEPTACLE, RECEPTACLE, OBJECT, RECEPTACLE, RECEPTACLE]]
    assert scene.padding_mask.tolist() == [[False, False, False, True, True]]
    assert scene.tau.tolist() == [100]
    torch.testing.assert_close(
        denormalise_boxes(scene.boxes[0, :3].double()),
        torch.tensor(np.concatenate([receptacles, objects])),
        rtol=1e-5,
        atol=1e-5,
    )


def test_scene_from_arrays_rejects_too_many_tokens_with_the_counts():
    with pytest.raises(ValueError, match=r"3 receptacles \+ 2 objects = 5 tokens exceed max_tokens = 4"):
        scene_from_arrays(np.ones((3, 6)), [0, 1, 2], np.ones((2, 6)), [0, 1], tau=0, max_tokens=4)


def test_scene_from_arrays_rejects_mismatched_ids_and_non_positive_sizes():
    with pytest.raises(ValueError, match="one class id per box"):
        scene_from_arrays(np.ones((2, 6)), [0], np.ones((1, 6)), [0], tau=0)
    bad = np.ones((1, 6))
    bad[0, 4] = 0.0
    with pytest.raises(ValueError, match="sizes must be positive"):
        scene_from_arrays(bad, [0], np.ones((1, 6)), [0], tau=0)


def test_scene_tokens_shape_errors_name_the_field_and_expected_shape(scenes):
    fields = dict(
        boxes=scenes.boxes,
        class_ids=scenes.class_ids,
        type_flags=scenes.type_flags,
        padding_mask=scenes.padding_mask,
        tau=scenes.tau,
    )
    with pytest.raises(ValueError, match=r"boxes must have shape \[B, S, 6\]; got \(4, 12\)"):
        SceneTokens(**{**fields, "boxes": scenes.boxes[..., 0]})
    with pytest.raises(ValueError, match=r"class_ids must have shape \[B, S\] = \[4, 12\]"):
        SceneTokens(**{**fields, "class_ids": scenes.class_ids[:, :5]})
    with pytest.raises(ValueError, match=r"tau must have shape \[B\] = \[4\]"):
        SceneTokens(**{**fields, "tau": scenes.tau[:2]})
    with pytest.raises(ValueError, match="padding_mask must be bool"):
        SceneTokens(**{**fields, "padding_mask": scenes.padding_mask.long()})


def test_scene_tokens_reject_out_of_range_values(scenes):
    fields = dict(
        boxes=scenes.boxes,
        class_ids=scenes.class_ids,
        type_flags=scenes.type_flags,
        padding_mask=scenes.padding_mask,
        tau=scenes.tau,
    )
    receptacle_ids = torch.where(scenes.type_flags == RECEPTACLE, 17, scenes.class_ids)
    with pytest.raises(ValueError, match=r"receptacle class id must lie in \[0, 17\)"):
        SceneTokens(**{**fields, "class_ids": receptacle_ids})
    with pytest.raises(ValueError, match=r"tau \(hour\) must lie in \[0, 672\)"):
        SceneTokens(**{**fields, "tau": torch.full((4,), 672)})
    with pytest.raises(ValueError, match="at least one unpadded token"):
        SceneTokens(**{**fields, "padding_mask": torch.ones_like(scenes.padding_mask)})


def test_cat_and_index_keep_scenes_aligned(scenes):
    both = SceneTokens.cat([scenes, scenes.index(torch.tensor([2, 2]))])
    assert both.batch_size == 6
    assert torch.equal(both.boxes[4], scenes.boxes[2]) and torch.equal(both.class_ids[5], scenes.class_ids[2])
    with pytest.raises(ValueError, match="padded to different lengths"):
        SceneTokens.cat([scenes, scene_from_arrays(np.ones((1, 6)), [0], np.ones((1, 6)), [0], 0, max_tokens=4)])
