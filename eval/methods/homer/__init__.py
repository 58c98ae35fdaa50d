"""HOMER (Patel & Chernova, CoRL 2022): the Graph Translator Network as a learned receptacle-level baseline.

    python -m eval.methods.homer train --habit 1 [--data data] [--out checkpoints] [--steps N] [--seed 0]
    python -m eval.receptacle_accuracy --habit 1 --method homer   # top-1 / top-5 receptacle accuracy on minival

* `config`: `HomerConfig` (stored in checkpoint.json) and the feature constants.
* `graph`: a home's graph, the time context of (tau, tau_f), `HomeTable` (many homes, padded, batched).
* `model`: `GraphTranslator`, `location_loss`, `parent_probabilities`, `build_model`.
* `train`: the training loop (deterministic, resumable) and the checkpoints in <root>/habit<h>/homer/.
* `method`: `Homer(ReceptacleMethod)` with `Homer.from_checkpoint` / `Homer.for_habit`.

The network (as in the public code). Nodes are the home's receptacles, then its dynamic objects,
padded to `MAX_TOKENS` = 32; node features are one-hot catalog classes (17 receptacle + 41 object
classes, so one model serves every home) plus, for receptacles, a one-hot room type (see deviations).
The dense adjacency E [N, N] holds e_ij = 1 when node i stands on node j in the scene at tau (every
object on its receptacle; a Plate/Pot/Box on its furniture). Then
    x_ij   = MLP_inf([n_i, n_j, e_ij])                         Linear(2n+1, 20)-ReLU-Linear(20, 20)
    M(w)_ij = [sum_k w_ik x_ik, sum_k w_ki x_ki, sum_k w_kj x_kj, sum_k w_jk x_jk, x_ij, c]
              (from-from, from-to, to-to, to-from messages, the edge's own influence, the context c)
    a_ij   = MLP_imp(M(E)_ij)                                   edge importance, Linear(->20)-ReLU-Linear(20, 1)
    l_ij   = MLP_edge(M(a)_ij)                                  edge logits, same shape
Immovable edges get -inf: every row of a receptacle (receptacle -> anything), object -> object,
object -> a receptacle it is not compatible with (`sim.homespec.is_compatible`: catalog compatibility,
room type, and the footprint fitting on the surface), and padding. A softmax over each object's row
gives p(parent); the loss is the cross-entropy against the true parent, averaged over every object
of the scene (HOMER's loss over all dynamic nodes), Adam lr 1e-3.

Horizon handling: conditioned, not rolled out. The benchmark asks for the receptacle at tau_f given
the scene at tau, with horizons from 1 h to four weeks. Rolling HOMER's one-step (1 h) model forward
up to 671 times would need the whole graph distribution (the objects' places are coupled through the
shared activity), or a sampled / argmax roll-out whose errors compound, and each step is trained on a
distribution (consecutive hours, mostly "nothing moved") very unlike long horizons. Instead the
time context c holds sine features of both clock times and of the horizon, and the network is trained
directly on (scene at tau, parents at tau_f) pairs drawn like the data set's stream (tau uniform in
[0, T-2], tau_f uniform in (tau, T-1]), which is also how the evaluation draws its pairs. One forward
pass answers any horizon, so the cost is that of HOMER's one step.

Time context (34 values): HOMER's "sine_informed" sin/cos at periods [10, 30, 60, 180, 360, 720, 1440]
minutes (14 values) of the clock at tau, plus sin/cos at one week (10080 min: the habits differ on
weekends), the same 16 for tau_f, and log(h) / log(T), h / T for the horizon h = tau_f - tau hours.
(At whole hours the 10/30/60-minute features are constant; they are kept as published.)

Deviations from the paper, all stated: (1) horizon conditioning as above (the paper predicts one step
ahead with the clock of the current step only); (2) the week period and the room-type features are
extra (a cross-home model needs something to tell apart two side tables beyond the edges, and the
published one-hot *node ids* only make sense for one fixed household); (3) batches of
`batch_homes` scenes per step for `steps` steps (default 64 x 6000 = 384k scenes drawn from the 2706
train homes, about 4.6M object targets, sized to train in <= 10 minutes on one core) instead of batch 1
for 50 epochs;
(4) no node update / class head (HOMER's node-feature branch is unused for location prediction).

Checkpoints (flowmaps.checkpoints' safetensors + JSON layout, no pickle): <out>/habit<h>/homer/.
Training resumes from that directory when its configuration matches (the optimiser moments and the
numpy generator state are saved with it); `--fresh` starts over.
"""

from eval.methods.homer.config import (
    DEFAULT_BATCH,
    DEFAULT_STEPS,
    HORIZON_HOURS,
    N_OBJ_CLASSES,
    N_REC_CLASSES,
    N_ROOM_TYPES,
    PERIODS_MINUTES,
    WEEK_MINUTES,
    HomerConfig,
)
from eval.methods.homer.graph import GraphBatch, HomeGraph, HomeTable, clock_features, home_graph, time_context
from eval.methods.homer.method import Homer
from eval.methods.homer.model import GraphTranslator, build_model, location_loss, parent_probabilities
from eval.methods.homer.train import (
    checkpoint_dir,
    draw_batch,
    find_homer_checkpoint,
    load_homer,
    load_table,
    save_homer,
    train,
    train_step,
)

__all__ = [
    "DEFAULT_BATCH",
    "DEFAULT_STEPS",
    "HORIZON_HOURS",
    "N_OBJ_CLASSES",
    "N_REC_CLASSES",
    "N_ROOM_TYPES",
    "PERIODS_MINUTES",
    "WEEK_MINUTES",
    "GraphBatch",
    "GraphTranslator",
    "Homer",
    "HomeGraph",
    "HomeTable",
    "HomerConfig",
    "build_model",
    "checkpoint_dir",
    "clock_features",
    "draw_batch",
    "find_homer_checkpoint",
    "home_graph",
    "load_homer",
    "load_table",
    "location_loss",
    "parent_probabilities",
    "save_homer",
    "time_context",
    "train",
    "train_step",
]
