"""Metrics: hand-worked cases, the published formulas by brute force, scipy and the `prdc` package."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.spatial.distance import cdist, cityblock, jensenshannon

from eval.core.metrics import (
    EpisodeOutcome,
    density_coverage,
    episode_columns,
    episode_scores,
    floor_histograms,
    jensen_shannon,
    min_fde,
    mspl,
    msr,
    objnav_summary,
    paired_min_fde,
    recall_at_1,
    spl,
    spl_at_k,
    success_at_k,
    total_variation,
)


def on_x_axis(*xs: float) -> np.ndarray:
    """Points (x, 0) on the floor."""
    return np.array([[x, 0.0] for x in xs])


def brute_force_density_coverage(real, fake, k, min_radius):
    """Naeem et al. (2020) written out over the full distance matrices, radii floored."""
    radii = np.sort(cdist(real, real), axis=1)[:, k]  # column 0 is the point itself
    radii = np.maximum(radii, min_radius)
    inside = cdist(real, fake) < radii[:, None]
    return inside.sum() / (k * len(fake)), inside.any(axis=1).mean()


def clustered_cloud(rng, n, dim):
    """Tight clusters and a sparse background, so that some radii are floored and some are not."""
    centres = rng.uniform(-4, 4, size=(3, dim))
    tight = centres[rng.integers(3, size=n // 2)] + rng.normal(scale=0.1, size=(n // 2, dim))
    return np.concatenate([tight, rng.uniform(-5, 5, size=(n - n // 2, dim))])


# ----------------------------------------------------------------------------------------------
# minFDE and Rec@1


def test_min_fde_is_the_3d_distance_to_the_closest_sample():
    samples = [[0, 0, 0], [1, 2, 2], [3, 0, 0]]
    assert min_fde(samples, [1, 2, 4]) == pytest.approx(2.0)  # height counts


def test_recall_at_1_uses_the_floor_plane_and_includes_the_radius():
    samples = np.array([[0.0, 0.0, 5.0], [3.0, 3.0, 0.0]])
    assert recall_at_1(samples, [0.0, 1.0, 0.0]) == 1.0  # 1 m on the floor, 5 m in height
    assert recall_at_1(samples, [0.0, 1.01, 0.0]) == 0.0
    assert recall_at_1(samples[:, :2], [0.0, 1.01], radius=1.1) == 1.0


def test_point_metrics_reject_wrong_shapes():
    with pytest.raises(ValueError, match=r"samples must have shape \[N, d\]"):
        min_fde(np.zeros((50, 2)), np.zeros(3))
    with pytest.raises(ValueError, match=r"truth must have shape \[d\]"):
        min_fde(np.zeros((50, 3)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="samples must have shape"):
        recall_at_1(np.zeros((0, 3)), np.zeros(3))


# ----------------------------------------------------------------------------------------------
# Density and coverage


def test_paired_min_fde_difference_its_error_and_share():
    a = {("h", 7, f"o{k}"): v for k, v in enumerate([0.1, 0.2, 0.5])}
    b = {("h", 7, f"o{k}"): v for k, v in enumerate([0.2, 0.4, 0.4, 9.0])}  # o3: only b has it
    result = paired_min_fde(a, b)
    assert result["objects"] == 3 and result["a_better_share"] == pytest.approx(2 / 3, abs=1e-3)
    assert result["a_minus_b_mean"] == pytest.approx(-0.2 / 3, abs=1e-4)
    assert result["standard_error"] == pytest.approx(0.15275 / 3**0.5, abs=1e-4)  # sd of (-0.1, -0.2, 0.1)


def test_paired_min_fde_needs_two_common_objects():
    with pytest.raises(ValueError, match="1 keys in common"):
        paired_min_fde({"o0": 0.1, "o1": 0.2}, {"o1": 0.3, "o2": 0.4})
    with pytest.raises(ValueError, match="0 keys in common"):
        paired_min_fde({"o0": 0.1}, {})


def test_density_coverage_hand_worked_three_point_cloud():
    # Real x = 0, 1, 3 with k = 1: radii 1, 1, 2. Fakes at 0.5 fall in the balls of x = 0 and x = 1;
    # the fake at 10 in none. density = (2 + 2 + 0) / (1 * 3); x = 3 is not covered.
    real = on_x_axis(0, 1, 3)
    density, coverage = density_coverage(real, on_x_axis(0.5, 0.5, 10), k=1, min_radius=0.0)
    assert density == pytest.approx(4 / 3)
    assert coverage == pytest.approx(2 / 3)


def test_density_coverage_inequalities_are_strict():
    # A fake on top of x = 1 lies exactly on the spheres of x = 0 (r = 1) and x = 3 (r = 2).
    density, coverage = density_coverage(on_x_axis(0, 1, 3), on_x_axis(1), k=1, min_radius=0.0)
    assert density == pytest.approx(1.0)
    assert coverage == pytest.approx(1 / 3)


def test_density_coverage_radii_are_floored():
    # Radii are 0.1 without the floor; a fake at 0.45 is then in no ball, with the 0.5 m floor in all.
    real, fake = on_x_axis(0.0, 0.1, 0.2), on_x_axis(0.45)
    assert density_coverage(real, fake, k=1, min_radius=0.0) == (0.0, 0.0)
    assert density_coverage(real, fake, k=1) == pytest.approx((3.0, 1.0))


@pytest.mark.parametrize("seed", range(6))
def test_density_coverage_matches_the_formulas_on_random_clouds(seed):
    rng = np.random.default_rng(seed)
    dim = 2 + seed % 2
    real = clustered_cloud(rng, 60 + 10 * seed, dim)
    # Copies of real points put fakes exactly on other points' spheres, exercising the ties.
    fake = np.concatenate([clustered_cloud(rng, 80, dim), real[:10]])
    for k, min_radius in [(5, 0.5), (3, 0.0), (5, 2.0)]:
        expected = brute_force_density_coverage(real, fake, k, min_radius)
        assert density_coverage(real, fake, k, min_radius) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_density_coverage_matches_prdc_without_the_floor(seed):
    prdc = pytest.importorskip("prdc")
    rng = np.random.default_rng(100 + seed)
    real, fake = rng.normal(size=(200, 3)), rng.normal(loc=0.3, size=(150, 3))
    reference = prdc.compute_prdc(real, fake, nearest_k=5)
    density, coverage = density_coverage(real, fake, k=5, min_radius=0.0)
    assert density == pytest.approx(reference["density"], abs=1e-12)
    assert coverage == pytest.approx(reference["coverage"], abs=1e-12)


def test_density_coverage_needs_more_real_points_than_k():
    with pytest.raises(ValueError, match="more than k=5 real points, got 5"):
        density_coverage(np.zeros((5, 2)), np.zeros((10, 2)))
    with pytest.raises(ValueError, match=r"fake must have shape \[N, d\]"):
        density_coverage(np.zeros((10, 2)), np.zeros((10, 3)))


# ----------------------------------------------------------------------------------------------
# Floor histograms, TV and JS


def test_floor_histograms_hand_worked():
    a = [[0.1, 0.1], [0.6, 0.1], [0.7, 0.2], [0.1, 0.9]]
    b = [[0.2, 0.2, 3.0]]  # height is ignored
    p, q = floor_histograms(a, b)
    np.testing.assert_allclose(p, [[0.25, 0.25], [0.5, 0.0]])
    np.testing.assert_allclose(q, [[1.0, 0.0], [0.0, 0.0]])
    assert total_variation(p, q) == pytest.approx(0.75)


def test_floor_histograms_grid_is_world_aligned():
    # (-0.1, -0.6) is in cell (-1, -2), (0.3, 0.0) in cell (0, 0): a 2 x 3 grid from (-0.5, -1.0).
    p, q = floor_histograms([[-0.1, -0.6]], [[0.3, 0.0]])
    assert p.shape == (2, 3)
    assert p[0, 0] == 1.0 and q[1, 2] == 1.0


def test_floor_histograms_bounds_fix_the_grid():
    bounds = ((0.0, 10.0), (0.0, 5.0))
    p, q = floor_histograms([[10.0, 5.0]], [[0.2, 0.2]], bounds=bounds)
    assert p.shape == q.shape == (20, 10)
    assert p[19, 9] == 1.0 and q[0, 0] == 1.0  # the upper bound is in the last cell
    with pytest.raises(ValueError, match="a has points outside bounds"):
        floor_histograms([[10.1, 0.0]], [[0.2, 0.2]], bounds=bounds)


def test_identical_clouds_have_zero_divergence():
    cloud = np.random.default_rng(0).uniform(-3, 3, size=(300, 3))
    p, q = floor_histograms(cloud, cloud[::-1])
    assert total_variation(p, q) == 0.0
    assert jensen_shannon(p, q) == 0.0


def test_disjoint_clouds_have_maximal_divergence():
    rng = np.random.default_rng(1)
    p, q = floor_histograms(rng.uniform(0, 2, size=(100, 2)), rng.uniform(5, 7, size=(100, 2)))
    assert total_variation(p, q) == pytest.approx(1.0)
    assert jensen_shannon(p, q) == pytest.approx(math.log(2))
    assert jensen_shannon(p, q) <= math.log(2)


@pytest.mark.parametrize("seed", range(5))
def test_tv_and_js_agree_with_scipy_on_random_histograms(seed):
    rng = np.random.default_rng(seed)
    shape = (8, 6)
    # Sparse histograms: many empty cells, some empty in one and not the other.
    p = rng.dirichlet(np.full(48, 0.3)).reshape(shape) * (rng.random(shape) < 0.6)
    q = rng.dirichlet(np.full(48, 0.3)).reshape(shape) * (rng.random(shape) < 0.6)
    p, q = p / p.sum(), q / q.sum()
    assert total_variation(p, q) == pytest.approx(0.5 * cityblock(p.ravel(), q.ravel()))
    expected_js = jensenshannon(p.ravel(), q.ravel(), base=math.e) ** 2
    assert jensen_shannon(p, q) == pytest.approx(expected_js, rel=1e-9)
    assert 0.0 <= jensen_shannon(p, q) <= math.log(2)
    assert jensen_shannon(p, q) == pytest.approx(jensen_shannon(q, p))


def test_divergences_reject_unnormalised_or_mismatched_inputs():
    with pytest.raises(ValueError, match="p sums to 2, not 1"):
        total_variation([1.0, 1.0], [0.5, 0.5])
    with pytest.raises(ValueError, match="same shape"):
        jensen_shannon(np.ones((2, 2)) / 4, np.ones(4) / 4)


# ----------------------------------------------------------------------------------------------
# Object navigation


def test_spl_hand_worked():
    assert spl(True, shortest=5.0, travelled=10.0) == 0.5  # twice the shortest path
    assert spl(True, shortest=5.0, travelled=4.0) == 1.0  # never above 1
    assert spl(False, shortest=5.0, travelled=5.0) == 0.0
    assert spl(True, shortest=0.0, travelled=0.0) == 1.0  # started where it succeeded
    with pytest.raises(ValueError, match="path lengths must be >= 0"):
        spl(True, shortest=-1.0, travelled=2.0)


def four_episodes() -> list[EpisodeOutcome]:
    return [
        EpisodeOutcome(found_depth=1, shortest_path=4.0, path_length=4.0, steps=100),  # SPL 1
        EpisodeOutcome(found_depth=3, shortest_path=5.0, path_length=10.0, steps=300),  # SPL 0.5
        EpisodeOutcome(found_depth=None, shortest_path=3.0, path_length=20.0, steps=1000),
        EpisodeOutcome(found_depth=10, shortest_path=2.0, path_length=8.0, steps=800),  # SPL 0.25
    ]


def test_success_and_spl_at_depth():
    episodes = four_episodes()
    depths = [e.found_depth for e in episodes]
    assert [success_at_k(depths, k) for k in (1, 2, 3, 9, 10)] == [0.25, 0.25, 0.5, 0.5, 0.75]
    assert [spl_at_k(episodes, k) for k in (1, 3, 10)] == [0.25, 0.375, 0.4375]


def test_means_over_depths_one_to_ten():
    episodes = four_episodes()
    # SR@K is 0.25 for K = 1, 2; 0.5 for K = 3..9; 0.75 for K = 10.
    assert msr([e.found_depth for e in episodes]) == pytest.approx((2 * 0.25 + 7 * 0.5 + 0.75) / 10)
    assert mspl(episodes) == pytest.approx((2 * 0.25 + 7 * 0.375 + 0.4375) / 10)
    assert msr([1, None], max_depth=1) == 0.5


def test_objnav_summary_has_the_paper_columns():
    summary = objnav_summary(four_episodes())
    assert summary == pytest.approx(
        {
            "episodes": 4,
            "SR@1": 0.25,
            "SR@5": 0.5,
            "SR@10": 0.75,
            "mSR": 0.475,
            "SPL@1": 0.25,
            "SPL@5": 0.375,
            "SPL@10": 0.4375,
            "mSPL": 0.35625,
            "path_length_m": 10.5,
            "steps": 550.0,
        }
    )


def test_episode_scores_average_to_the_run_rates():
    episodes = [
        *four_episodes(),
        EpisodeOutcome(found_depth=12, shortest_path=3.0, path_length=30.0, steps=900),
        EpisodeOutcome(found_depth=10, shortest_path=2.0, path_length=8.0, steps=400),
    ]
    scores = [episode_scores(e.found_depth, spl(True, e.shortest_path, e.path_length)) for e in episodes]
    summary = objnav_summary(episodes)
    for column in ("SR@1", "mSR", "mSPL"):
        assert np.mean([s[column] for s in scores]) == pytest.approx(summary[column])
    # found at the last counted depth: one depth of ten, at its SPL; deeper than ten: nothing
    assert scores[-1] == pytest.approx({"SR@1": 0.0, "mSR": 0.1, "mSPL": 0.025})
    assert scores[-2] == {"SR@1": 0.0, "mSR": 0.0, "mSPL": 0.0}


def test_episode_columns_average_to_every_summary_column():
    episodes = [*four_episodes(), EpisodeOutcome(found_depth=12, shortest_path=3.0, path_length=30.0, steps=900)]
    columns = episode_columns(episodes)
    summary = objnav_summary(episodes)
    assert list(columns) == [c for c in summary if c != "episodes"]
    means = {c: float(np.mean(v)) for c, v in columns.items()}
    assert means == pytest.approx({c: v for c, v in summary.items() if c != "episodes"})
    # the third episode (never found) and the fifth (deeper than ten) count nowhere; the second from SR@3 on
    assert columns["mSR"].tolist() == pytest.approx([1.0, 0.8, 0.0, 0.1, 0.0])
    curves = episode_columns(episodes, depths=range(1, 11))
    assert [float(np.mean(curves[f"SR@{k}"])) for k in (1, 3, 10)] == pytest.approx([0.2, 0.4, 0.6])


def test_episode_outcome_is_frozen_and_validated():
    outcome = four_episodes()[0]
    with pytest.raises(dataclasses.FrozenInstanceError):
        outcome.found_depth = 2
    with pytest.raises(ValueError, match="found_depth is 1-based"):
        EpisodeOutcome(found_depth=0, shortest_path=1.0, path_length=1.0, steps=1)
    with pytest.raises(ValueError, match="path lengths must be >= 0"):
        EpisodeOutcome(found_depth=None, shortest_path=1.0, path_length=-1.0, steps=1)
    with pytest.raises(ValueError, match="at least one episode"):
        objnav_summary([])
    with pytest.raises(ValueError, match="depth K must be >= 1"):
        success_at_k([1], 0)


def test_receptacle_log_loss_and_brier():
    from eval.core.metrics import receptacle_brier, receptacle_log_loss

    belief = {3: 0.5, 7: 0.25, 9: 0.25}
    assert receptacle_log_loss(belief, 3) == pytest.approx(np.log(2))
    assert receptacle_log_loss(belief, 4) == float("inf")
    assert receptacle_brier(belief, 3) == pytest.approx(0.25 + 0.0625 + 0.0625)
    assert receptacle_brier({3: 1.0}, 3) == 0.0 and receptacle_brier({3: 1.0}, 4) == pytest.approx(2.0)
