"""Named configurations: tiny factories gathered in `CONFIGS` (`paper` = the appendix values, `cpu`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field

ABLATIONS = ("no_query_class", "no_scene_class", "no_type_emb", "no_scene_encoder", "linear_bbox_emb")
COUPLINGS = ("ot", "independent")  # how the flow pairs noise z0 with data z1 in a training batch
# How the network sees the hours tau and tau_f: "tables" = the paper's two learned T_max x d tables;
# "clock" = Fourier features of the clock (`ClockEmbedding`) plus an embedding of the horizon
# tau_f - tau in the conditioning (`HorizonEmbedding`).
TIME_ENCODINGS = ("tables", "clock")

# Fields added after checkpoints had been saved, with the value those checkpoints were trained with:
# `from_dict` fills them in when a saved config lacks them (section None: a top-level field).
ADDED_FIELDS = {
    ("vae_training", "queries_per_scene"): 1,
    ("flow_training", "queries_per_scene"): 1,
    (None, "coupling"): "ot",
    ("network", "time_encoding"): "tables",
    (None, "rest_on_surfaces"): False,
    ("network", "query_box"): False,
    ("network", "query_token"): False,
}


@dataclass(frozen=True)
class NetworkConfig:
    """Map encoder + CDiT velocity network; the boolean fields are the paper's ablations."""

    width: int = 256
    encoder_depth: int = 8  # N_T
    cdit_depth: int = 8  # N_C
    heads: int = 8
    mlp_ratio: int = 4
    dropout: float = 0.1
    no_query_class: bool = False
    no_scene_class: bool = False
    no_type_emb: bool = False
    no_scene_encoder: bool = False
    linear_bbox_emb: bool = False
    time_encoding: str = "tables"  # one of TIME_ENCODINGS
    # The queried object's own box at tau in the conditioning (`FlowMapsNetwork.conditioning`), beside its
    # class: the paper names the query by class alone, so the network has to find the object among the
    # scene's tokens by attention before it can read where the object is.
    query_box: bool = False
    # The map encoder's output token of the queried object, projected and added to the conditioning
    # (`FlowMapsNetwork.conditioning`): the object's contextualised state picked by its index, where the
    # class alone leaves the network to find the object by attention.
    query_token: bool = False

    def __post_init__(self) -> None:
        if self.time_encoding not in TIME_ENCODINGS:
            raise ValueError(f"time_encoding must be one of {list(TIME_ENCODINGS)}; got {self.time_encoding!r}")


@dataclass(frozen=True)
class VAEConfig:
    """Residual-MLP VAE over one object's (box, class) and its loss weights."""

    width: int = 256
    depth: int = 3
    expansion: int = 4
    dropout: float = 0.1
    linear_bbox_emb: bool = False
    ciou_weight: float = 1.0
    centre_l1_weight: float = 5.0
    centre_l1_beta: float = 1.0  # smooth-L1 transition in metres (torch's default 1.0 = quadratic below 1 m)
    size_l1_weight: float = 5.0
    class_weight: float = 1.0
    kl_beta_max: float = 1e-2
    kl_warmup_steps: int = 10_000


@dataclass(frozen=True)
class OptimiserConfig:
    """AdamW with linear warm-up then cosine decay to 0, and the run length."""

    iterations: int = 30_000
    batch_size: int = 1024  # samples per step
    queries_per_scene: int = 1  # samples that share one scene (and one map-encoder pass); divides batch_size
    lr: float = 1e-4
    betas: tuple[float, float] = (0.95, 0.999)
    eps: float = 1e-8
    weight_decay: float = 1e-6
    warmup_steps: int = 500
    validation_every: int = 2500
    checkpoint_every: int = 2500
    log_every: int = 50


@dataclass(frozen=True)
class EMAConfig:
    """decay_k = min(max_decay, 1 - (1 + k / inv_gamma)^(-power)), from step 0 (no delayed start)."""

    max_decay: float = 0.9999
    inv_gamma: float = 1.0
    power: float = 0.75


@dataclass(frozen=True)
class FlowMapsConfig:
    name: str
    latent_dim: int = 32
    network: NetworkConfig = field(default_factory=NetworkConfig)
    vae: VAEConfig = field(default_factory=VAEConfig)
    vae_training: OptimiserConfig = field(default_factory=lambda: OptimiserConfig(batch_size=256))
    flow_training: OptimiserConfig = field(default_factory=OptimiserConfig)
    ema: EMAConfig = field(default_factory=EMAConfig)
    # "ot": exact mini-batch OT over the whole batch (the paper); "independent": z0 ~ N(0, I) unpaired.
    coupling: str = "ot"
    # Sampling only: move each decoded centre to the nearest place on a receptacle top where the object
    # could rest (`sim.placement.rest_on_nearest_surface`); False keeps the decoded boxes as they are.
    rest_on_surfaces: bool = False

    def __post_init__(self) -> None:
        if self.coupling not in COUPLINGS:
            raise ValueError(f"coupling must be one of {list(COUPLINGS)}; got {self.coupling!r}")

    def with_ablations(self, *names: str) -> FlowMapsConfig:
        """This configuration with the named ablation switches turned on."""
        unknown = sorted(set(names) - set(ABLATIONS))
        if unknown:
            raise ValueError(f"unknown ablations {unknown}; choose from {list(ABLATIONS)}")
        network = dataclasses.replace(self.network, **{name: True for name in names})
        vae = dataclasses.replace(self.vae, linear_bbox_emb=self.vae.linear_bbox_emb or "linear_bbox_emb" in names)
        suffix = "".join(f"+{name}" for name in names)
        return dataclasses.replace(self, name=self.name + suffix, network=network, vae=vae)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @staticmethod
    def from_dict(data: dict) -> FlowMapsConfig:
        """Inverse of `to_dict`; an unknown or missing field raises an error that names it."""
        data = dict(data)
        for (section, name), value in ADDED_FIELDS.items():
            if section is None:
                data = {name: value, **data}
            elif isinstance(data.get(section), dict):
                data[section] = {name: value, **data[section]}
        nested = {
            "network": NetworkConfig,
            "vae": VAEConfig,
            "vae_training": OptimiserConfig,
            "flow_training": OptimiserConfig,
            "ema": EMAConfig,
        }
        expected = {f.name for f in dataclasses.fields(FlowMapsConfig)}
        if set(data) != expected:
            raise ValueError(
                f"config fields differ from FlowMapsConfig: missing {sorted(expected - set(data))}, "
                f"unknown {sorted(set(data) - expected)}"
            )
        values = dict(data)
        for key, cls in nested.items():
            names = {f.name for f in dataclasses.fields(cls)}
            if set(values[key]) != names:
                raise ValueError(
                    f"config.{key} fields differ from {cls.__name__}: missing "
                    f"{sorted(names - set(values[key]))}, unknown {sorted(set(values[key]) - names)}"
                )
            section = dict(values[key])
            if "betas" in section:
                section["betas"] = tuple(section["betas"])
            values[key] = cls(**section)
        return FlowMapsConfig(**values)


def paper() -> FlowMapsConfig:
    """The appendix: d = 256, N_T = N_C = 8, batch 1024 (flow) / 256 (VAE), 30k iterations each."""
    return FlowMapsConfig(name="paper")


def cpu() -> FlowMapsConfig:
    """A recipe that trains on a 2-core CPU in about 70 minutes a habit (VAE ~8 min, flow ~63 min; the flow
    takes about two hours on one thread of a 2-core AMD EPYC beside a second training).

    Network: d = 128, N_T = N_C = 4, 4 heads, every FFN (map encoder and CDiT) 2d wide
    (`mlp_ratio=2`), no dropout. VAE: width 128, 8000 steps of 256 at lr 1e-3, KL warm-up 2400
    steps, centre smooth-L1 linear above 1 cm (`centre_l1_beta=0.01`). Flow: 18000 steps of 512
    samples in 64 scenes of 8 queries (`queries_per_scene`), lr 5e-4, 200 warm-up steps.

    It departs from the paper's appendix in four places, each a switch that `paper` leaves off:
    unpaired noise (`coupling="independent"` instead of mini-batch OT), Fourier clock features plus
    a horizon embedding (`time_encoding="clock"` instead of the two learned hour tables), samples
    that rest on receptacle tops (`rest_on_surfaces`), and the queried object's box at tau in the
    conditioning beside its class (`NetworkConfig.query_box`). The measured reasons for each, for the
    run length and for the FFN width: docs/cpu_recipe.md and docs/flowmaps_development.md.
    """
    return dataclasses.replace(
        cpu_without_box(), name="cpu", network=dataclasses.replace(cpu_without_box().network, query_box=True)
    )


def cpu_without_box() -> FlowMapsConfig:
    """The `cpu` recipe before the queried object's box (`query_box` off): the recipe of the shipped
    models that predate it and of the ablation study, the base the trials were measured against."""
    return FlowMapsConfig(
        name="cpu_without_box",
        network=NetworkConfig(
            width=128, encoder_depth=4, cdit_depth=4, heads=4, mlp_ratio=2, dropout=0.0, time_encoding="clock"
        ),
        vae=VAEConfig(width=128, kl_warmup_steps=2400, centre_l1_beta=0.01),
        vae_training=OptimiserConfig(
            iterations=8000, batch_size=256, lr=1e-3, warmup_steps=200, validation_every=500, checkpoint_every=500
        ),
        flow_training=OptimiserConfig(
            iterations=18_000,
            batch_size=512,
            queries_per_scene=8,
            lr=5e-4,
            warmup_steps=200,
            validation_every=500,
            checkpoint_every=500,
        ),
        coupling="independent",
        rest_on_surfaces=True,
    )


def cpu_query_token() -> FlowMapsConfig:
    """`cpu_without_box` with the map encoder's output token of the queried object in the conditioning
    (`NetworkConfig.query_token`) instead: a trial, measured against the box on the development homes
    (docs/flowmaps_development.md)."""
    base = cpu_without_box()
    return dataclasses.replace(
        base, name="cpu_query_token", network=dataclasses.replace(base.network, query_token=True)
    )


def cpu_long() -> FlowMapsConfig:
    """`cpu` with 27000 flow steps instead of 18000 (the cosine schedule stretched with it): the run length that
    fills 3 hours of a habit on the 2-core machine beside a second training. A trial (docs/flowmaps_development.md)."""
    base = cpu()
    return dataclasses.replace(
        base, name="cpu_long", flow_training=dataclasses.replace(base.flow_training, iterations=27_000)
    )


def cpu_deep() -> FlowMapsConfig:
    """`cpu_without_box` (the recipe of habit 3's shipped model) with six map-encoder and six CDiT blocks
    instead of four each (N_T = N_C = 6; width, heads and run length kept): about 1.5 times the compute a
    step, what 3 hours a habit allow beside a second training. A trial on habit 3, whose learning curve is
    flat from 10800 steps and on which the box did not help (docs/flowmaps_development.md)."""
    base = cpu_without_box()
    return dataclasses.replace(
        base, name="cpu_deep", network=dataclasses.replace(base.network, encoder_depth=6, cdit_depth=6)
    )


def ablation() -> FlowMapsConfig:
    """The shared recipe of the ablation study: `cpu_without_box` with a quarter of the flow steps (4500,
    the cosine schedule shortened with it), so that one habit's base and five ablations train in about
    90 minutes (two runs side by side, one thread each, ~25 min a flow). Every
    ablated row differs from this base by the ablated part alone (`python -m flowmaps.ablations`)."""
    base = cpu_without_box()
    return dataclasses.replace(
        base, name="ablation", flow_training=dataclasses.replace(base.flow_training, iterations=4500)
    )


CONFIGS: dict[str, Callable[[], FlowMapsConfig]] = {
    "paper": paper,
    "cpu": cpu,
    "cpu_without_box": cpu_without_box,
    "cpu_query_token": cpu_query_token,
    "cpu_long": cpu_long,
    "cpu_deep": cpu_deep,
    "ablation": ablation,
}
# The other recipes a shipped checkpoint of a configuration may hold (under that configuration's name): each
# habit's model is replaced only where a recipe measured better on that habit's development homes, so the
# habits' `cpu` models differ (docs/flowmaps_development.md#where-the-shipped-models-stand).
SHIPPED_RECIPES: dict[str, tuple[str, ...]] = {"cpu": ("cpu_without_box", "cpu_long")}


def recipe_of(config: FlowMapsConfig) -> str:
    """The configuration a saved config is, value for value: its own name's, or another recipe shipped under
    that name (`SHIPPED_RECIPES`); a ValueError where it is neither."""
    for name in (config.name, *SHIPPED_RECIPES.get(config.name, ())):
        if name in CONFIGS and dataclasses.replace(CONFIGS[name](), name=config.name) == config:
            return name
    raise ValueError(
        f"the saved {config.name} config is neither the {config.name} recipe nor one shipped under its name"
    )
