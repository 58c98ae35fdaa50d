"""Named configurations: tiny factories gathered in `CONFIGS` (`paper` = the appendix values, `cpu`)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Callable

ABLATIONS = ("no_query_class", "no_scene_class", "no_type_emb", "no_scene_encoder", "linear_bbox_emb")
COUPLINGS = ("ot", "independent")  # how the flow pairs noise z0 with data z1 in a training batch
# How the network sees the hours tau and tau_f: "tables" = the paper's two learned T_max x d tables;
# "clock" = Fourier features of the clock (`ClockEmbedding`) plus an embedding of the horizon
# tau_f - tau in the conditioning (`HorizonEmbedding`).
TIME_ENCODINGS = ("tables", "clock")

# Fields added after checkpoints had been saved, with the value those checkpoints were trained with:
# `from_dict` fills them in when a saved config lacks them (section None: a top-level field).
ADDED_FIELDS = {("vae_training", "queries_per_scene"): 1, ("flow_training", "queries_per_scene"): 1,
                (None, "coupling"): "ot", ("network", "time_encoding"): "tables", (None, "rest_on_surfaces"): False}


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
        nested = {"network": NetworkConfig, "vae": VAEConfig, "vae_training": OptimiserConfig,
                  "flow_training": OptimiserConfig, "ema": EMAConfig}
        expected = {f.name for f in dataclasses.fields(FlowMapsConfig)}
        if set(data) != expected:
            raise ValueError(f"config fields differ from FlowMapsConfig: missing {sorted(expected - set(data))}, "
                             f"unknown {sorted(set(data) - expected)}")
        values = dict(data)
        for key, cls in nested.items():
            names = {f.name for f in dataclasses.fields(cls)}
            if set(values[key]) != names:
                raise ValueError(f"config.{key} fields differ from {cls.__name__}: missing "
                                 f"{sorted(names - set(values[key]))}, unknown {sorted(set(values[key]) - names)}")
            section = dict(values[key])
            if "betas" in section:
                section["betas"] = tuple(section["betas"])
            values[key] = cls(**section)
        return FlowMapsConfig(**values)


def paper() -> FlowMapsConfig:
    """The appendix: d = 256, N_T = N_C = 8, batch 1024 (flow) / 256 (VAE), 30k iterations each."""
    return FlowMapsConfig(name="paper")


def cpu() -> FlowMapsConfig:
    """About 70 minutes per habit on a 2-core CPU: VAE ~8 min, flow ~63 min (torch.set_num_threads(2),
    18000 steps at about 4.8 steps/s); more than twice the issue's "about 30 minutes", the price of
    its habit-1 minFDE@50 item (below, "Run length"; 9000 steps of this network, the trial
    `cpu_short`, miss it: 0.120 against 0.118 m). Two runs side by side with one thread each run
    at about 2.9 steps/s each, so two habits take about 2 hours together, flow ~105 min each
    (`--threads 1`; benchmarks/README.md, sessions 12 and 14).

    Chosen from the measured flow training step (forward + backward + AdamW, OT coupling and the
    frozen VAE encode included; batch 256 of full 32-token scenes; fastest of 6 steps on this shared
    machine), in samples/s:
        d=64  N=4: 1215      d=96 N=4: 787      d=128 N=3: 656 (492 with dropout 0.1)
        d=128 N=4: 541 (385 with dropout 0.1)  d=256 N=8 (paper): 20-60 (two runs)
    d = 128 with N_T = N_C = 4. Dropout is off in the flow network: on CPU the
    Bernoulli masks cost ~30% of the step, and a run this short sees each sample about once.

    The flow's batch is 512 samples in 64 scenes of 8 queries (`queries_per_scene`): each scene at
    tau is encoded once and its 8 samples draw their own query object and tau_f, so every sample has
    the data set's distribution, but the map encoder runs 8x less often. Measured (batch, queries
    per scene -> samples/s, keys/values projected per row): (256, 1) 414-521, (256, 4) 1048,
    (512, 8) 1494-1574, (512, 16) 1876. Training now attends without projecting the context
    (`CrossAttention.attend_modulated`): (512, 8) runs at about 2550 samples/s, 0.2 s a step.

    Run length (habit 1 of session 3's habits, validation loss / minFDE@50): 3000 steps of 256 at
    lr 3e-4 (0.77 M samples) 0.598 / 0.227 m; 4500 of 512 at lr 5e-4 (2.3 M) 0.582 / 0.159 m; 9000 of
    512 (4.6 M, the cosine schedule stretched) 0.577 / 0.122 m. Until session 8 the 9000-step run
    was a separate `cpu_long` configuration and `cpu` had 4500 steps. On the final recipe (the three
    departures below) 9000 steps still left habit 1 at 0.123 m against FreqPrior's 0.118 (about 50
    min a habit); 18000 steps (9.2 M samples; session 11's trial `cpu_long`) reach 0.106 m against
    0.118 (another sampling seed: 0.102 against 0.120), so `cpu` has 18000 steps since session 12
    (benchmarks/README.md).

    Every FFN (map encoder and CDiT) is 2d wide, not 4d (`mlp_ratio=2`; 2.10 M flow parameters
    against 2.62 M; session 13's trial `cpu_mlp2`, the `cpu` of sessions 12-13 had mlp_ratio 4):
    76 % of a sampling step's multiply-adds were the CDiT's FFN. One query x 25 samples took
    16.9-20.4 ms against 21.4-25.7 ms (trained models, alternating rounds, an idle Xeon), a
    training step runs at 2407-2526 samples/s against 1962-2140. Quality, 25 minival homes per habit
    (benchmarks/README.md, session 14): minFDE@50 0.106 / 0.150 / 0.153 against 0.106 / 0.146 /
    0.159 with mlp_ratio 4 (FreqPrior 0.118 / 0.149 / 0.149), ObjNav SR@1 76.3 / 50.7 / 57.9 against
    76.6 / 50.9 / 57.6, mSR about one point lower on every habit (88.8 / 78.1 / 79.2 against 89.8 /
    79.2 / 80.1).

    The VAE (width 128) trains at about 9000 samples/s alone (~4500 with the validation passes), so
    8000 steps of 256 take ~7 minutes. Warm-up and KL annealing are scaled to the shorter runs. The
    centre smooth-L1 switches from quadratic to linear at 1 cm (`centre_l1_beta`), not at torch's
    default 1 m: a quadratic term has almost no gradient at decimetre errors, and the VAE stalled at
    0.10 m mean centre error (5000 steps); with beta = 0.01 m and 8000 steps it reaches 0.032 m.

    The flow's noise is not OT-paired (`coupling="independent"`; `paper` keeps the appendix's
    mini-batch OT). OT over a batch of 512 different conditions (scene, object class, tau_f) skews
    the noise each condition trains on towards its own data (paired z0 and z1 have cosine 0.47 on a
    real batch, 0 unpaired), while sampling draws z0 ~ N(0, I) for every condition: the train/test
    gap of Cheng & Schwing 2025 ("The Curse of Conditions", arXiv 2503.10636). Habit 1, same recipe
    otherwise: minFDE@50 0.159 against 0.157 m, TV 0.629 against 0.748, JS 0.312 against 0.406,
    samples on the true receptacle 37 % against 25 %, ObjNav SR@1 74.2 against 65.0 %.

    The clock time encoding (`NetworkConfig.time_encoding = "clock"`; `paper` keeps the two hour
    tables). With the tables the flow barely read the horizon tau_f - tau: on six habit-1 minival
    homes the share of its samples on the receptacle the object lay on at tau was 44.5 % one hour
    later and 44.4 % after 300+ hours, while the truth is 100 % and 48 %
    (`benchmarks/flowmaps_diagnosis.py`); its hour tables hardly moved from their N(0, 0.02^2) init.
    With clock features and a horizon embedding (habit 1, the same VAE, 9000 steps; session 10):
    that share 57 % and 40 %, validation loss 0.9319 against 0.9334, minFDE@50 0.154 against
    0.159 m, ObjNav SR@1 76.5 / 48.3 / 57.8 against 74.2 / 47.2 / 55.0 on habits 1-3, mSR and TV
    level (benchmarks/results/flowmaps_clock_trial.json).

    Samples rest on receptacle tops (`rest_on_surfaces`; `paper` keeps the decoded boxes): each
    decoded centre goes to the nearest place where the object's footprint fits on a top, standing on
    it. The decoded centres sit a median 5 cm off any top (4 cm of height on the true receptacle).
    Habit 1, the clock model, 25 minival homes: minFDE@50 0.123 against 0.154 m, TV 0.578 against
    0.627, JS 0.276 against 0.312, ObjNav SR@1 / mSR 75.8 / 88.1 against 76.5 / 88.5 (level).
    """
    return FlowMapsConfig(
        name="cpu",
        network=NetworkConfig(width=128, encoder_depth=4, cdit_depth=4, heads=4, mlp_ratio=2, dropout=0.0,
                              time_encoding="clock"),
        vae=VAEConfig(width=128, kl_warmup_steps=2400, centre_l1_beta=0.01),
        vae_training=OptimiserConfig(iterations=8000, batch_size=256, lr=1e-3, warmup_steps=200,
                                     validation_every=500, checkpoint_every=500),
        flow_training=OptimiserConfig(iterations=18_000, batch_size=512, queries_per_scene=8, lr=5e-4,
                                      warmup_steps=200, validation_every=500, checkpoint_every=500),
        coupling="independent",
        rest_on_surfaces=True,
    )


def cpu_short() -> FlowMapsConfig:
    """Trial (session 14): `cpu` with half the flow steps (9000, the cosine schedule shortened with it):
    33 min of flow on two threads (~41 min a habit with the VAE), near the issue's "about 30
    minutes". Habit 1 (benchmarks/results/flowmaps_short_trial_habit1.json): minFDE@50 0.120 against
    FreqPrior's 0.118 (the 4d network of sessions 8-12 had 0.123 after 9000 steps), TV 0.583 against
    0.522 for `cpu`, ObjNav SR@1 75.2 against 76.3; so `cpu` keeps 18000 steps."""
    base = cpu()
    return dataclasses.replace(base, name="cpu_short",
                               flow_training=dataclasses.replace(base.flow_training, iterations=9000))


CONFIGS: dict[str, Callable[[], FlowMapsConfig]] = {"paper": paper, "cpu": cpu, "cpu_short": cpu_short}
