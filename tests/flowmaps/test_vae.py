import math

import pytest
import torch

from flowmaps.configs import OptimiserConfig, VAEConfig
from flowmaps.tokens import denormalise_boxes, normalise_boxes
from flowmaps.train import learning_rate
from flowmaps.vae import VAE, LatentStatistics, ciou_loss, compute_latent_statistics, kl_beta, vae_loss


def box(*values):
    return torch.tensor(values, dtype=torch.float64)


def test_ciou_of_identical_boxes_is_zero():
    boxes = torch.stack([box(1, 2, 0.5, 0.3, 1.2, 0.9), box(10, 3, 1, 2.0, 0.1, 0.05)])
    torch.testing.assert_close(ciou_loss(boxes, boxes), torch.zeros(2, dtype=torch.float64), atol=1e-12, rtol=0)


def test_ciou_of_half_overlapping_unit_cubes():
    # IoU = 0.5 / 1.5; centre distance^2 = 0.25; enclosing box 1.5 x 1 x 1, diagonal^2 = 4.25; same shape.
    loss = ciou_loss(box(0.5, 0, 0, 1, 1, 1), box(0, 0, 0, 1, 1, 1))
    assert math.isclose(float(loss), 1 - 1 / 3 + 0.25 / 4.25, rel_tol=1e-9)


def test_ciou_of_disjoint_boxes_exceeds_one():
    # IoU = 0; centre distance^2 = 9; enclosing box 4 x 1 x 1, diagonal^2 = 18.
    loss = ciou_loss(box(3, 0, 0, 1, 1, 1), box(0, 0, 0, 1, 1, 1))
    assert math.isclose(float(loss), 1.5, rel_tol=1e-9)
    assert float(loss) > 1


def test_ciou_aspect_term_for_concentric_boxes_of_different_shape():
    # Same centre, 2 x 1 x 1 around 1 x 1 x 1: IoU = 0.5, distance term 0; the xy and xz faces
    # change aspect ratio from 1 to 2, the yz face keeps it.
    v = 4 / math.pi**2 * 2 * (math.atan(2) - math.atan(1)) ** 2 / 3
    expected = 0.5 + v / (0.5 + v) * v
    loss = ciou_loss(box(0, 0, 0, 2, 1, 1), box(0, 0, 0, 1, 1, 1))
    assert math.isclose(float(loss), expected, rel_tol=1e-9)
    assert math.isclose(float(ciou_loss(box(0, 0, 0, 1, 1, 1), box(0, 0, 0, 2, 1, 1))), expected, rel_tol=1e-9)


def test_kl_beta_rises_linearly_then_holds():
    config = VAEConfig(kl_beta_max=1e-2, kl_warmup_steps=100)
    assert [kl_beta(step, config) for step in (0, 50, 100, 1000)] == [0.0, 5e-3, 1e-2, 1e-2]


def test_vae_decoder_outputs_boxes_in_the_unit_cube_and_41_logits():
    torch.manual_seed(0)  # the weights; large latents could saturate float32's sigmoid at exactly 1.0
    vae = VAE(VAEConfig(width=32, depth=1), latent_dim=4)
    boxes, logits = vae.decode(torch.randn(7, 4, generator=torch.Generator().manual_seed(1)) * 3)
    assert boxes.shape == (7, 6) and logits.shape == (7, 41)
    assert bool(((boxes > 0) & (boxes < 1)).all())


def handful_of_objects():
    """Eight objects on furniture in a 10 m home, each its own class."""
    generator = torch.Generator().manual_seed(3)
    centres = torch.cat([10 * torch.rand(8, 2, generator=generator), 0.4 + torch.rand(8, 1, generator=generator)], 1)
    sizes = 0.05 + 0.4 * torch.rand(8, 3, generator=generator)
    return normalise_boxes(torch.cat([centres, sizes], 1)), torch.arange(8) * 5


def test_vae_overfits_a_handful_of_boxes():
    torch.manual_seed(0)
    boxes, class_ids = handful_of_objects()
    vae = VAE(VAEConfig(width=64, depth=1, dropout=0.0, kl_warmup_steps=1), latent_dim=8)
    optimizer = torch.optim.AdamW(vae.parameters())
    # 800 steps: at 400 the worst box's error ranged 0.07-0.18 m over seeds 0-3 on an AMD EPYC (AVX2),
    # so the test's outcome hung on the machine's float rounding; at 800 it is 0.035-0.088 m.
    schedule = OptimiserConfig(iterations=800, lr=3e-3, warmup_steps=20)
    generator = torch.Generator().manual_seed(0)
    for step in range(schedule.iterations):
        optimizer.param_groups[0]["lr"] = learning_rate(step, schedule)
        loss = vae_loss(vae, boxes, class_ids, step, generator).total
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    vae.eval()
    with torch.no_grad():
        mu, _ = vae.encode(boxes, class_ids)
        decoded, logits = vae.decode(mu)
    centre_error = (denormalise_boxes(decoded)[:, :3] - denormalise_boxes(boxes)[:, :3]).norm(dim=1)
    size_error = (denormalise_boxes(decoded)[:, 3:] - denormalise_boxes(boxes)[:, 3:]).abs()
    assert float(centre_error.max()) < 0.1, centre_error
    assert float(size_error.max()) < 0.05, size_error
    assert torch.equal(logits.argmax(dim=1), class_ids)


def test_latent_statistics_standardise_the_stream_and_invert_exactly():
    vae = VAE(VAEConfig(width=32, depth=1), latent_dim=4).eval()
    generator = torch.Generator().manual_seed(0)
    batches = [
        (torch.rand(64, 6, generator=generator), torch.randint(0, 41, (64,), generator=generator)) for _ in range(4)
    ]
    statistics = compute_latent_statistics(vae, batches, torch.Generator().manual_seed(1))
    # Redraw the same latents and check the statistics standardise them to mean 0, std 1.
    redraw = torch.Generator().manual_seed(1)
    with torch.no_grad():
        z = torch.cat([VAE.sample_latent(*vae.encode(b, c), redraw) for b, c in batches])
    standard = statistics.standardise(z)
    torch.testing.assert_close(standard.mean(0), torch.zeros(4), atol=1e-4, rtol=0)
    torch.testing.assert_close(standard.std(0), torch.ones(4), atol=1e-4, rtol=0)
    torch.testing.assert_close(statistics.destandardise(standard), z, atol=1e-5, rtol=1e-5)


def test_latent_statistics_need_two_samples():
    vae = VAE(VAEConfig(width=32, depth=1), latent_dim=4)
    with pytest.raises(ValueError, match="at least 2 samples"):
        compute_latent_statistics(
            vae, [(torch.rand(1, 6), torch.zeros(1, dtype=torch.long))], torch.Generator().manual_seed(0)
        )


def test_standardise_uses_per_dimension_statistics():
    statistics = LatentStatistics(mean=torch.tensor([1.0, -2.0]), std=torch.tensor([2.0, 0.5]))
    torch.testing.assert_close(statistics.standardise(torch.tensor([[3.0, -1.0]])), torch.tensor([[1.0, 2.0]]))
