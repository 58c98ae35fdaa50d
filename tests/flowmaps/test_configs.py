import dataclasses
import json

import pytest

from flowmaps.configs import ABLATIONS, CONFIGS, FlowMapsConfig, NetworkConfig, recipe_of


def test_paper_config_holds_the_appendix_values():
    config = CONFIGS["paper"]()
    network, vae = config.network, config.vae
    assert (network.width, network.encoder_depth, network.cdit_depth) == (256, 8, 8)
    assert (network.heads, network.mlp_ratio) == (8, 4)
    assert network.dropout == 0.1 and config.latent_dim == 32
    assert (vae.width, vae.depth, vae.expansion, vae.dropout) == (256, 3, 4, 0.1)
    assert (vae.ciou_weight, vae.centre_l1_weight, vae.size_l1_weight, vae.class_weight) == (1.0, 5.0, 5.0, 1.0)
    assert (vae.kl_beta_max, vae.kl_warmup_steps) == (1e-2, 10_000)
    for schedule, batch in ((config.flow_training, 1024), (config.vae_training, 256)):
        assert (
            schedule.iterations,
            schedule.batch_size,
            schedule.lr,
            schedule.betas,
            schedule.eps,
            schedule.weight_decay,
            schedule.warmup_steps,
        ) == (30_000, batch, 1e-4, (0.95, 0.999), 1e-8, 1e-6, 500)
    assert config.flow_training.validation_every == 2500
    assert (config.ema.max_decay, config.ema.inv_gamma, config.ema.power) == (0.9999, 1.0, 0.75)


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_configs_survive_a_json_round_trip(name):
    config = CONFIGS[name]().with_ablations("no_query_class")
    assert FlowMapsConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config


def test_ablations_switch_fields_and_are_named():
    config = CONFIGS["cpu"]().with_ablations(*ABLATIONS)
    assert config.name == "cpu+" + "+".join(ABLATIONS)
    assert all(getattr(config.network, name) for name in ABLATIONS) and config.vae.linear_bbox_emb
    assert not CONFIGS["cpu"]().network.no_query_class
    with pytest.raises(ValueError, match=r"unknown ablations \['no_vae'\]"):
        CONFIGS["cpu"]().with_ablations("no_vae")


def test_from_dict_names_unknown_and_missing_fields():
    data = CONFIGS["paper"]().to_dict()
    data["network"]["depth"] = 3
    del data["network"]["heads"]
    with pytest.raises(ValueError, match=r"config.network fields differ.*missing \['heads'\], unknown \['depth'\]"):
        FlowMapsConfig.from_dict(data)


def test_from_dict_fills_fields_added_after_checkpoints_were_saved():
    data = CONFIGS["cpu"]().to_dict()
    for section in ("vae_training", "flow_training"):
        del data[section]["queries_per_scene"]
    del data["coupling"]
    del data["network"]["time_encoding"]
    del data["rest_on_surfaces"]
    config = FlowMapsConfig.from_dict(data)
    assert config.vae_training.queries_per_scene == config.flow_training.queries_per_scene == 1
    assert config.coupling == "ot"
    assert config.network.time_encoding == "tables"
    assert config.rest_on_surfaces is False
    assert config.flow_training.batch_size == CONFIGS["cpu"]().flow_training.batch_size


def test_coupling_is_one_of_the_known_ones():
    assert CONFIGS["paper"]().coupling == "ot"
    with pytest.raises(ValueError, match=r"coupling must be one of \['ot', 'independent'\]; got 'sinkhorn'"):
        FlowMapsConfig(name="x", coupling="sinkhorn")


def test_time_encoding_is_one_of_the_known_ones():
    assert CONFIGS["paper"]().network.time_encoding == "tables" and CONFIGS["cpu"]().network.time_encoding == "clock"
    assert not CONFIGS["paper"]().rest_on_surfaces and CONFIGS["cpu"]().rest_on_surfaces
    with pytest.raises(ValueError, match=r"time_encoding must be one of \['tables', 'clock'\]; got 'sinusoid'"):
        NetworkConfig(time_encoding="sinusoid")


def test_a_saved_config_is_its_recipe_or_an_earlier_one_shipped_under_its_name():
    assert recipe_of(CONFIGS["cpu"]()) == "cpu"
    earlier = dataclasses.replace(CONFIGS["cpu_without_box"](), name="cpu")
    assert recipe_of(earlier) == "cpu_without_box"
    changed = dataclasses.replace(earlier, latent_dim=16)
    with pytest.raises(ValueError, match="neither the cpu recipe nor one shipped under its name"):
        recipe_of(changed)
    with pytest.raises(ValueError):
        recipe_of(dataclasses.replace(CONFIGS["cpu_without_box"](), name="paper"))


def test_the_length_trial_differs_from_cpu_only_in_its_steps():
    base, long = CONFIGS["cpu"](), CONFIGS["cpu_long"]()
    assert long.flow_training.iterations == 27_000 and base.flow_training.iterations == 18_000
    assert dataclasses.replace(long, name="cpu", flow_training=base.flow_training) == base


def test_the_depth_trial_differs_from_its_base_only_in_its_blocks():
    base, deep = CONFIGS["cpu_without_box"](), CONFIGS["cpu_deep"]()
    assert (deep.network.encoder_depth, deep.network.cdit_depth) == (6, 6)
    assert (base.network.encoder_depth, base.network.cdit_depth) == (4, 4)
    assert dataclasses.replace(deep, name="cpu_without_box", network=base.network) == base
