"""SGM: the learned scene-graph-memory baseline (Kurenkov et al., ICML 2023, "Modeling Dynamic
Environments with Scene Graph Memory"), adapted to this benchmark's question "which receptacle holds
object i at tau_f, given what was seen up to tau".

    python -m eval.methods.sgm train --habit 1 [--data data] [--out checkpoints] [--steps N] [--seed 0]
    python -m eval.receptacle_accuracy --habit 1 --method sgm   # top-1 / top-5 receptacle accuracy on minival

* `graph`: the scene graph house -> floor -> room -> furniture -> object and the reference's
  temporal node and edge counters, computed from the Query's observation history, assuming the
  robot observes the whole home every hour of the history (so every node and every compatible
  (object, receptacle) relation is observed tau + 1 times). The class "text embedding" is a learned
  embedding of the catalog class (no text model offline); the "cosine similarity" edge feature is
  replaced by the FreqPrior class-level probability P(receptacle class | object class), and
  "prior_prob" is FreqPrior's per-instance probability.
* Horizon (not in the reference, which predicts the present): every edge also carries
  tau_f - tau (linear and log) and the clock at tau_f and at tau (sin/cos of hour of day and day of
  week); the model is trained on (history up to tau, receptacle at tau_f) pairs with tau, tau_f
  drawn like the data set's stream.
* `model`: the public code's HEAT model: node MLP [64, 64] -> 64, edge MLP [64, 64] -> 32, one
  HEATConv 64 -> 64 (5 node types, 5 edge types, edge-type embedding 2, edge-attribute embedding 32,
  1 head, dropout 0.05, written in plain torch), candidate (object, furniture) edges fused as the
  mean of the two node embeddings + the edge embedding (96), a 2-layer Transformer encoder (2 heads,
  dropout 0.25) over one query's candidates, output MLP [64, 64] -> sigmoid; BCE with negatives
  re-weighted by #pos / #neg; Adam lr 1e-4.
* `train`: one cross-home model per habit on the train split; checkpoints/habit<h>/sgm/ in the
  flowmaps.checkpoints format. The default length (SGMConfig.steps) fits 10 minutes on one core
  instead of the reference's 25 epochs.
* `method`: `SGM(Method)` with receptacle_probabilities / sample / goals and `SGM.from_checkpoint`.
"""

from eval.methods.sgm.method import SGM
from eval.methods.sgm.model import SGMConfig, SGMNetwork
from eval.methods.sgm.train import checkpoint_dir, find_checkpoint, load_network, train

__all__ = ["SGM", "SGMConfig", "SGMNetwork", "checkpoint_dir", "find_checkpoint", "load_network", "train"]
