"""The scene graph of SGM and its temporal counters, built from a Query's observation history.

Nodes, in this order: house, floor (one: the homes have one storey), rooms, furniture (every
receptacle, Plate/Pot/Box included), objects. Node types 0..4 = house, floor, room, furniture,
object (the reference's 5-way type). Relations: floor in house, room in floor, furniture in room,
Plate/Pot/Box onTop their furniture, and object onTop furniture for *every* compatible (object,
receptacle) pair (`HomeSpec.compatible_receptacles`), true or not: the robot observes the whole home
every hour of the history, so each pair's state ("the object lies on it") has been observed
tau + 1 times. Each relation "child R parent" gives two directed message edges, as in the reference
with reverse_edges=True: parent -> child with type R (in / onTop) and child -> parent with the
reciprocal type (contains / under). Edge types 0..4 = onTop, in, contains, under, connected (the
reference's order; connected is unused).

Counters (all from the history hours 0..tau, every node and edge observed every hour):
    time_since_observed        0 (observed at tau)
    times_observed             tau + 1
    time_since_state_change    tau - (last hour t >= 1 whose state differs from hour t - 1);
                               tau + 1 when the state never changed
    times_state_changed        number of such hours
    state_change_freq          times_state_changed / times_observed
  edges only:
    times_state_true           hours the relation held
    freq_true                  times_state_true / times_observed
    last_observed_state        the relation holds at tau
    prior_prob                 FreqPrior's per-instance probability of the receptacle for the object
                               (`eval.methods.priors.FreqPrior.receptacle_probabilities`); 1 for
                               structural edges (the reference: 1 unless the child is an object)
    class_prior                stands in for the reference's cosine similarity of text embeddings
                               (no text model offline): the FreqPrior table's class-level
                               P(receptacle class | object class); 1 for structural edges.
A node's state: an object's receptacle; a furniture's set of objects on it; a room's set of objects
in it; house and floor never change. Hour counts are divided by T = 672 (all features in [0, 1]).

Query conditioning (not in the reference, whose queries are "now"): every edge also carries the
horizon (tau_f - tau) / T, log(1 + horizon) / log(1 + T), and sin/cos of the hour of day and of the
day of week at tau_f and at tau.

Class "text embedding": there is no text model offline, so a node carries a class token (house,
floor, room type, receptacle class or object class; `class_token`) that the network embeds with a
learned table.
"""

from __future__ import annotations

from dataclasses import dataclass

from sim import catalog
from sim.habits import HOURS_PER_DAY, T
from sim.homespec import HomeSpec, fits_on_surface

import numpy as np

HOUSE, FLOOR, ROOM, FURNITURE, OBJECT = range(5)
NODE_TYPES = ("house", "floor", "room", "furniture", "object")
ON_TOP, IN, CONTAINS, UNDER, CONNECTED = range(5)
EDGE_TYPES = ("onTop", "in", "contains", "under", "connected")
RECIPROCAL = {ON_TOP: UNDER, IN: CONTAINS}

NODE_FEATURES = (
    "time_since_observed",
    "times_observed",
    "time_since_state_change",
    "times_state_changed",
    "state_change_freq",
)
EDGE_FEATURES = (
    "class_prior",
    "time_since_observed",
    "time_since_state_change",
    "times_observed",
    "times_state_true",
    "freq_true",
    "times_state_changed",
    "state_change_freq",
    "last_observed_state",
    "prior_prob",
)
QUERY_FEATURES = (
    "horizon",
    "log_horizon",
    "sin_hour_f",
    "cos_hour_f",
    "sin_day_f",
    "cos_day_f",
    "sin_hour",
    "cos_hour",
    "sin_day",
    "cos_day",
)
EDGE_DIM = len(EDGE_FEATURES) + len(QUERY_FEATURES)
TIME_SCALE = float(T)

# Class tokens: house, floor, the room types, the receptacle classes, the object classes.
_ROOM_TOKEN = 2
_RECEPTACLE_TOKEN = _ROOM_TOKEN + len(catalog.ROOM_TYPES)
_OBJECT_TOKEN = _RECEPTACLE_TOKEN + len(catalog.RECEPTACLE_CLASSES)
N_CLASS_TOKENS = _OBJECT_TOKEN + len(catalog.OBJECT_CLASSES)


def class_token(node_type: int, cls: str | None = None) -> int:
    """The class vocabulary index of a node (house and floor have one token each)."""
    if node_type == HOUSE:
        return 0
    if node_type == FLOOR:
        return 1
    if node_type == ROOM:
        return _ROOM_TOKEN + catalog.ROOM_TYPES.index(cls)
    if node_type == FURNITURE:
        return _RECEPTACLE_TOKEN + catalog.RECEPTACLE_ID[cls]
    return _OBJECT_TOKEN + catalog.OBJECT_ID[cls]


def freq_prior_probabilities(table: np.ndarray, home: HomeSpec, target: int) -> np.ndarray:
    """FreqPrior's per-instance probabilities [N_rec] for object `target` (same rule as FreqPrior)."""
    cls = home.objects[target].cls
    classes = np.array([catalog.RECEPTACLE_ID[r.cls] for r in home.receptacles])
    p_class = table[catalog.OBJECT_ID[cls]][classes]
    if p_class.sum() == 0:
        p_class = np.array([catalog.compatibility(cls, r.cls) for r in home.receptacles])
    counts = np.bincount(classes, minlength=len(catalog.RECEPTACLE_CLASSES))[classes]
    p = p_class / counts
    p = p * [fits_on_surface(home.objects[target].size, r.surface) for r in home.receptacles]
    return p / p.sum()


@dataclass(frozen=True)
class HomeLayout:
    """What does not change with time in a home's scene graph (built once per home)."""

    home: HomeSpec
    n_rooms: int
    rec_rooms: np.ndarray  # [N_rec] room index of each receptacle
    candidates: tuple[np.ndarray, ...]  # per object, its compatible receptacle indices
    class_tokens: np.ndarray  # [N_nodes]
    node_types: np.ndarray  # [N_nodes]
    relations: np.ndarray  # [R, 3] (child node, parent node, type) of the structural relations
    pair_objects: np.ndarray  # [P] object index of each (object, receptacle) relation
    pair_receptacles: np.ndarray  # [P] receptacle index
    pair_class_prior: np.ndarray  # [P]
    pair_instance_prior: np.ndarray  # [P]
    pair_start: np.ndarray  # [N_obj + 1] object i's pairs are pair_start[i]:pair_start[i + 1]

    @property
    def n_receptacles(self) -> int:
        return len(self.rec_rooms)

    @property
    def n_objects(self) -> int:
        return len(self.candidates)

    @property
    def n_nodes(self) -> int:
        return len(self.node_types)

    def room_node(self, room: int) -> int:
        return 2 + room

    def furniture_node(self, receptacle: int) -> int:
        return 2 + self.n_rooms + receptacle

    def object_node(self, obj: int) -> int:
        return 2 + self.n_rooms + self.n_receptacles + obj


def home_layout(home: HomeSpec, prior_table: np.ndarray) -> HomeLayout:
    n_rooms, n_rec, n_obj = len(home.rooms), len(home.receptacles), len(home.objects)
    tokens = (
        [class_token(HOUSE), class_token(FLOOR)]
        + [class_token(ROOM, r.type) for r in home.rooms]
        + [class_token(FURNITURE, r.cls) for r in home.receptacles]
        + [class_token(OBJECT, o.cls) for o in home.objects]
    )
    types = [HOUSE, FLOOR] + [ROOM] * n_rooms + [FURNITURE] * n_rec + [OBJECT] * n_obj
    room0, rec0 = 2, 2 + n_rooms
    relations = [(1, 0, IN)] + [(room0 + k, 1, IN) for k in range(n_rooms)]
    relations += [(rec0 + r.index, room0 + r.room, IN) for r in home.receptacles]
    relations += [(rec0 + r.index, rec0 + r.parent, ON_TOP) for r in home.receptacles if r.parent >= 0]
    candidates = tuple(np.array(home.compatible_receptacles(o.cls), dtype=np.int64) for o in home.objects)
    rec_classes = np.array([catalog.RECEPTACLE_ID[r.cls] for r in home.receptacles])
    pair_objects = np.concatenate([np.full(len(c), i) for i, c in enumerate(candidates)]).astype(np.int64)
    pair_receptacles = np.concatenate(candidates).astype(np.int64)
    instance = np.stack([freq_prior_probabilities(prior_table, home, i) for i in range(n_obj)])
    class_prior = prior_table[[catalog.OBJECT_ID[o.cls] for o in home.objects]][:, rec_classes]
    return HomeLayout(
        home,
        n_rooms,
        np.array([r.room for r in home.receptacles], dtype=np.int64),
        candidates,
        np.array(tokens, dtype=np.int64),
        np.array(types, dtype=np.int64),
        np.array(relations, dtype=np.int64).reshape(-1, 3),
        pair_objects,
        pair_receptacles,
        class_prior[pair_objects, pair_receptacles].astype(np.float32),
        instance[pair_objects, pair_receptacles].astype(np.float32),
        np.concatenate([[0], np.cumsum([len(c) for c in candidates])]).astype(np.int64),
    )


@dataclass(frozen=True)
class SceneGraph:
    """One home's scene graph at tau for a question about tau_f, as arrays."""

    layout: HomeLayout
    tau: int
    tau_f: int
    node_features: np.ndarray  # [N_nodes, len(NODE_FEATURES)] float32
    edge_index: np.ndarray  # [2, E] (source, target) node indices
    edge_types: np.ndarray  # [E]
    edge_features: np.ndarray  # [E, EDGE_DIM] float32
    pair_edge: np.ndarray  # [P] the edge (furniture -> object, type onTop) of each (object, receptacle) pair

    def candidate_edges(self, obj: int) -> np.ndarray:
        """Edge indices of object `obj`'s candidate (object, receptacle) relations."""
        start, end = self.layout.pair_start[obj], self.layout.pair_start[obj + 1]
        return self.pair_edge[start:end]


def change_statistics(changed: np.ndarray, tau: int) -> tuple[np.ndarray, np.ndarray]:
    """(times_state_changed, time_since_state_change) from `changed` [tau, ...]: row t - 1 says
    whether the state at hour t differs from hour t - 1. Never changed -> time since = tau + 1."""
    count = changed.sum(axis=0)
    if changed.shape[0] == 0:
        return count, np.full(count.shape, tau + 1)
    last = changed.shape[0] - 1 - np.argmax(changed[::-1], axis=0)  # row of the last change
    since = np.where(count > 0, tau - (last + 1), tau + 1)
    return count, since


def query_features(tau: int, tau_f: int) -> np.ndarray:
    horizon = tau_f - tau
    angles = [
        2 * np.pi * (tau_f % HOURS_PER_DAY) / HOURS_PER_DAY,
        2 * np.pi * ((tau_f // HOURS_PER_DAY) % 7) / 7,
        2 * np.pi * (tau % HOURS_PER_DAY) / HOURS_PER_DAY,
        2 * np.pi * ((tau // HOURS_PER_DAY) % 7) / 7,
    ]
    return np.array(
        [horizon / TIME_SCALE, np.log1p(horizon) / np.log1p(TIME_SCALE)]
        + [f(a) for a in angles for f in (np.sin, np.cos)],
        dtype=np.float32,
    )


def build_graph(layout: HomeLayout, history: np.ndarray, tau_f: int) -> SceneGraph:
    """The scene graph from the observation history [tau + 1, N_obj] (receptacle per hour and object)."""
    history = np.asarray(history, dtype=np.int64)
    if history.ndim != 2 or history.shape[1] != layout.n_objects or len(history) == 0:
        raise ValueError(f"history must be [tau + 1, {layout.n_objects}] receptacle indices, got shape {history.shape}")
    tau = len(history) - 1
    if tau_f <= tau:
        raise ValueError(f"tau_f ({tau_f}) must come after tau ({tau})")
    n_obs = tau + 1
    n_rec, n_rooms = layout.n_receptacles, layout.n_rooms

    # Node counters. Objects: the receptacle; furniture and rooms: which objects are on / in them.
    on = history[:, :, None] == np.arange(n_rec)  # [L, N_obj, N_rec]
    in_room = layout.rec_rooms[history][:, :, None] == np.arange(n_rooms)  # [L, N_obj, N_rooms]
    flips = on[1:] != on[:-1]
    obj_changes, obj_since = change_statistics(history[1:] != history[:-1], tau)
    rec_changes, rec_since = change_statistics(flips.any(axis=1), tau)
    room_changes, room_since = change_statistics((in_room[1:] != in_room[:-1]).any(axis=1), tau)
    changes = np.concatenate([[0, 0], room_changes, rec_changes, obj_changes]).astype(np.float64)
    since = np.concatenate([[n_obs, n_obs], room_since, rec_since, obj_since]).astype(np.float64)
    node_features = np.stack(
        [
            np.zeros(layout.n_nodes),
            np.full(layout.n_nodes, n_obs / TIME_SCALE),
            since / TIME_SCALE,
            changes / TIME_SCALE,
            changes / n_obs,
        ],
        axis=1,
    )

    # Edge counters: structural relations always hold; (object, receptacle) pairs from the history.
    po, pr = layout.pair_objects, layout.pair_receptacles
    pair_on = on[:, po, pr]  # [L, P]
    pair_changes, pair_since = change_statistics(flips[:, po, pr], tau)
    true = pair_on.sum(axis=0)
    n_struct = len(layout.relations)
    struct = np.tile(
        np.array([1.0, 0.0, n_obs / TIME_SCALE, n_obs / TIME_SCALE, n_obs / TIME_SCALE, 1.0, 0.0, 0.0, 1.0, 1.0]),
        (n_struct, 1),
    )
    pairs = np.stack(
        [
            layout.pair_class_prior,
            np.zeros(len(po)),
            pair_since / TIME_SCALE,
            np.full(len(po), n_obs / TIME_SCALE),
            true / TIME_SCALE,
            true / n_obs,
            pair_changes / TIME_SCALE,
            pair_changes / n_obs,
            pair_on[-1].astype(np.float64),
            layout.pair_instance_prior,
        ],
        axis=1,
    )
    relation_features = np.concatenate([struct, pairs]).astype(np.float32)
    relation_features = np.concatenate(
        [relation_features, np.tile(query_features(tau, tau_f), (len(relation_features), 1))], axis=1
    )

    # Relation "child R parent" -> edges parent -> child (type R) and child -> parent (reciprocal).
    child = np.concatenate([layout.relations[:, 0], np.array([layout.object_node(o) for o in po], dtype=np.int64)])
    parent = np.concatenate([layout.relations[:, 1], np.array([layout.furniture_node(r) for r in pr], dtype=np.int64)])
    kind = np.concatenate([layout.relations[:, 2], np.full(len(po), ON_TOP)])
    reciprocal = np.where(kind == ON_TOP, UNDER, CONTAINS)
    edge_index = np.stack([np.concatenate([parent, child]), np.concatenate([child, parent])])
    return SceneGraph(
        layout,
        tau,
        tau_f,
        node_features.astype(np.float32),
        edge_index,
        np.concatenate([kind, reciprocal]),
        np.concatenate([relation_features, relation_features]),
        n_struct + np.arange(len(po)),
    )
