"""Habits: where each dynamic object is, hour by hour, as a Markov model.

Time is integer hours tau in [0, T), T = 672 (four weeks); hour of day tau % 24, weekday
(tau // 24) % 7 with 0 = Monday (5, 6 = the weekend). Every object lives on its candidate receptacles
C_i = `home.compatible_receptacles(cls)`.

The model (one simulated person, shared by all objects of a home):

* Activity z_t in ACTIVITIES, a time-inhomogeneous Markov chain. Its daily and weekly rhythm
  pi_t (`RHYTHM`) is a function of the clock; the habit's persistence rho keeps the current activity:
      A_t[z, z'] = s_t(z) [z = z'] + (1 - s_t(z)) pi_{t+1}(z'),   s_t(z) = rho if pi_{t+1}(z) > 0 else 0.
  A new *episode* starts whenever z changes.
* Background place r^i_t of object i (where it lies when nobody uses it), a "stay or redraw" chain,
  independent of the activity and of the other objects:
      P_t = sigma_t I + (1 - sigma_t) 1 q_{i,j(t+1)}^T,   sigma_t = 1 - m (1 - pi_{t+1}(sleep)),
  m = the habit's move rate; nothing is tidied away while the person sleeps. The day may be cut into
  phases j(t) (`Habit.phase_starts`: preference has day and night, balanced has day, evening and
  night): phase j's redraw q_ij puts `phase_share` on the relevant place of rank j (cycling; rank by
  the weight w below, then the layout order) and spreads the rest as q_i, and as a phase begins an
  unused object is put away with chance `phase_move` (sigma_t = 1 - phase_move there). So the
  balanced person keeps a thing on its first relevant place by day, on its second in the evening and
  on its third at night: time spread over the places, yet the hour tells where. With one phase q_i0 = q_i.
* Use: at the start of every episode of activity z, object i is taken into use with probability
  u_i(z) (`ROUTINES`, per class) and put on y^i ~ h_i(. | z), the places of that activity's stage
  (`STAGES`); it stays there for the whole episode. The object is seen at
      x^i_t = y^i_t if in use else r^i_t.
  So a phone goes to the bedside table for the night, the laptop and the phone to the desk for work.

Class-level routines, home-level layout. q_i and h_i(. | z) are built from one weight per candidate c
      w(c) = compat(cls, type c) * roomweight(cls, room c) * stage(c) * decay^rank(c)
where stage(c) is the activity's affinity for c's type and room (1 for the background), and rank(c) is
c's rank among the candidates of the same type by the layout rule `favour_order` (the side table or
desk nearest a bed, the counter nearest a sink, the coffee table nearest the sofa, else the largest
surface); a genuine tie (within FAVOUR_TOLERANCE) is broken by a per-home seeded permutation, so
irreducible ambiguity of the layout becomes multimodality. The habit then shapes w:
      q(c) or h(c) proportional to w(c)^k [w(c) >= f max w],
with k, f and decay per habit (`HABITS`): preference concentrates on one or two favoured instances,
balanced spreads evenly over the relevant ones, dynamic follows w loosely and moves often. Places a
surface did not admit the object to (`sim.surfaces.surface_plan`, so that room is never short) get
weight 0 and the rest is renormalised.

The model's exact posterior is `sim.posterior`; its runs, drawn hour by hour, are `sim.trajectory`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

from sim import catalog
from sim.homespec import HomeSpec
from sim.surfaces import surface_plan

import numpy as np

T = 672
HOURS_PER_DAY = 24
ACTIVITIES: tuple[str, ...] = ("sleep", "wash", "meal", "work", "relax", "away")
K = len(ACTIVITIES)
SLEEP = ACTIVITIES.index("sleep")


@dataclass(frozen=True)
class Habit:
    """One simulated person's way of living; see the module docstring for where each number enters."""

    id: int
    name: str
    move_rate: float  # m: chance per awake hour that an unused object is put somewhere (redrawn from q)
    persistence: float  # rho: chance per hour that the person carries on with the current activity
    usage: float  # factor on the routine's use probabilities u_i(z)
    sharpness: float  # k: exponent on the weights w(c)
    floor: float  # f: places with w(c) < f * max w are not relevant
    decay: float  # weight factor per rank step among instances of one receptacle type
    # Clock-driven background: the day is cut into phases that begin at these hours (empty: one phase).
    phase_starts: tuple[int, ...] = ()
    phase_share: float = 0.0  # mass that q_j puts on phase j's own place; the rest is spread as q
    phase_move: float = 0.0  # chance that an unused object is put to the new phase's place as it begins

    def phase_of_hour(self) -> np.ndarray:
        """Phase index of every hour tau in [0, T) (hours before the first start: the last phase)."""
        hour = np.arange(T) % HOURS_PER_DAY
        if not self.phase_starts:
            return np.zeros(T, dtype=np.int64)
        return (np.searchsorted(np.array(self.phase_starts), hour, side="right") - 1) % len(self.phase_starts)


HABITS: dict[int, Habit] = {
    1: Habit(
        1,
        "preference",
        move_rate=0.02,
        persistence=0.9,
        usage=0.6,
        sharpness=3.0,
        floor=0.0,
        decay=0.15,
        phase_starts=(7, 19),
        phase_share=0.6,
        phase_move=0.1,
    ),
    2: Habit(
        2,
        "balanced",
        move_rate=0.05,
        persistence=0.75,
        usage=0.8,
        sharpness=0.0,
        floor=0.15,
        decay=1.0,
        phase_starts=(7, 15, 23),
        phase_share=0.8,
        phase_move=0.5,
    ),
    3: Habit(3, "dynamic", move_rate=0.5, persistence=0.4, usage=1.0, sharpness=1.5, floor=0.0, decay=0.5),
}

# Where each activity takes place: affinity of receptacle types and of room types (missing = never).
STAGES: dict[str, tuple[dict[str, float], dict[str, float]]] = {
    "sleep": ({"SideTable": 4, "Bed": 2, "Dresser": 1}, {"Bedroom": 1}),
    "wash": ({"Sink": 3, "CounterTop": 2, "SideTable": 1, "Dresser": 1, "GarbageCan": 1}, {"Bathroom": 1}),
    "meal": ({"DiningTable": 3, "CounterTop": 2, "Plate": 2, "Sink": 1, "Pot": 1}, {"Kitchen": 2, "LivingRoom": 1}),
    "work": ({"Desk": 4, "DiningTable": 1}, {"Bedroom": 2, "LivingRoom": 1, "Kitchen": 1}),
    "relax": (
        {"Sofa": 3, "CoffeeTable": 2, "ArmChair": 1, "TVStand": 1, "SideTable": 1, "Bed": 1},
        {"LivingRoom": 2, "Bedroom": 1},
    ),
    "away": ({}, {}),
}

# Per class: the chance of being taken into use during an episode of an activity. Classes left out
# (or whose stage has no candidate in a home) only follow their background chain.
ROUTINES: dict[str, dict[str, float]] = {
    "Apple": {"meal": 0.3},
    "Egg": {"meal": 0.4},
    "Fork": {"meal": 0.8},
    "Kettle": {"meal": 0.5},
    "Ladle": {"meal": 0.3},
    "Lettuce": {"meal": 0.3},
    "Pencil": {"work": 0.6},
    "Potato": {"meal": 0.3},
    "SaltShaker": {"meal": 0.6},
    "SoapBottle": {"wash": 0.5, "meal": 0.3},
    "SprayBottle": {"wash": 0.3, "meal": 0.2},
    "Tomato": {"meal": 0.3},
    "WineBottle": {"meal": 0.3},
    "Book": {"relax": 0.5, "sleep": 0.4, "work": 0.3},
    "Bottle": {"meal": 0.4},
    "Knife": {"meal": 0.7},
    "Spatula": {"meal": 0.5},
    "Bread": {"meal": 0.5},
    "ButterKnife": {"meal": 0.5},
    "Candle": {"wash": 0.3, "relax": 0.4},
    "CellPhone": {"sleep": 0.9, "work": 0.8, "relax": 0.7, "meal": 0.3},
    "Newspaper": {"meal": 0.5, "relax": 0.6},
    "AlarmClock": {"sleep": 0.3},
    "KeyChain": {"relax": 0.3},
    "Laptop": {"work": 0.9, "relax": 0.4},
    "Pen": {"work": 0.6},
    "RemoteControl": {"relax": 0.9},
    "Spoon": {"meal": 0.7},
    "Watch": {"sleep": 0.6, "relax": 0.2},
    "BasketBall": {"relax": 0.1},
    "DishSponge": {"meal": 0.6},
    "ToiletPaper": {"wash": 0.3},
    "TissueBox": {"relax": 0.3, "sleep": 0.2},
    "TeddyBear": {"sleep": 0.7},
    "SoapBar": {"wash": 0.7},
    "PaperTowelRoll": {"meal": 0.4},
    "DeskLamp": {"work": 0.3, "sleep": 0.2},
    "Cloth": {"wash": 0.4, "meal": 0.3},
}

# The person's day: (first hour, end hour, activity weights); weekdays, then Saturday and Sunday.
_WEEKDAY = (
    (0, 6, {"sleep": 1}),
    (6, 7, {"sleep": 0.5, "wash": 0.5}),
    (7, 8, {"wash": 0.6, "meal": 0.4}),
    (8, 9, {"meal": 0.6, "away": 0.3, "work": 0.1}),
    (9, 12, {"work": 0.55, "away": 0.45}),
    (12, 13, {"meal": 0.6, "work": 0.2, "away": 0.2}),
    (13, 17, {"work": 0.55, "away": 0.45}),
    (17, 19, {"relax": 0.4, "away": 0.3, "meal": 0.3}),
    (19, 20, {"meal": 0.7, "relax": 0.3}),
    (20, 22, {"relax": 0.8, "work": 0.1, "wash": 0.1}),
    (22, 23, {"wash": 0.5, "relax": 0.3, "sleep": 0.2}),
    (23, 24, {"sleep": 0.8, "relax": 0.2}),
)
_WEEKEND = (
    (0, 1, {"sleep": 0.7, "relax": 0.3}),
    (1, 8, {"sleep": 1}),
    (8, 9, {"sleep": 0.4, "wash": 0.6}),
    (9, 11, {"meal": 0.6, "relax": 0.4}),
    (11, 13, {"relax": 0.4, "away": 0.4, "wash": 0.2}),
    (13, 14, {"meal": 0.7, "relax": 0.3}),
    (14, 18, {"away": 0.5, "relax": 0.4, "work": 0.1}),
    (18, 20, {"meal": 0.7, "relax": 0.3}),
    (20, 23, {"relax": 0.9, "wash": 0.1}),
    (23, 24, {"sleep": 0.6, "relax": 0.3, "wash": 0.1}),
)

# Layout rule for the favoured instance of a type: nearest an instance of the anchor type.
FAVOUR_ANCHOR: dict[str, str] = {
    "SideTable": "Bed",
    "Desk": "Bed",
    "Dresser": "Bed",
    "CounterTop": "Sink",
    "Chair": "DiningTable",
    "CoffeeTable": "Sofa",
    "Sofa": "TVStand",
    "ArmChair": "TVStand",
    "TVStand": "Sofa",
}
FAVOUR_TOLERANCE = 0.05  # metres (anchor gaps) or square metres (surface areas) that count as a tie
_TIE_STREAM = 0x7AB1E  # keeps the tie-break draws apart from any other use of the home seed


def _rhythm_table() -> np.ndarray:
    """pi_t over ACTIVITIES for every hour of the four weeks, [T, K]."""
    table = np.zeros((T, K))
    for tau in range(T):
        day = (tau // HOURS_PER_DAY) % 7
        hour = tau % HOURS_PER_DAY
        for start, end, weights in _WEEKEND if day >= 5 else _WEEKDAY:
            if start <= hour < end:
                for name, w in weights.items():
                    table[tau, ACTIVITIES.index(name)] = w
        table[tau] /= table[tau].sum()
    return table


RHYTHM = _rhythm_table()


def get_habit(habit: int) -> Habit:
    if habit not in HABITS:
        raise ValueError(f"unknown habit {habit!r}; choose one of {', '.join(map(str, HABITS))}")
    return HABITS[habit]


def activity_matrices(habit: int) -> np.ndarray:
    """A_t [T, K, K]: row z at hour t -> activity at hour t + 1 (the last maps into the next week)."""
    rho = get_habit(habit).persistence
    nxt = RHYTHM[(np.arange(T) + 1) % T]  # pi_{t+1}, [T, K]
    stay = np.where(nxt > 0, rho, 0.0)  # s_t(z)
    return stay[:, :, None] * np.eye(K) + (1 - stay)[:, :, None] * nxt[:, None, :]


def background_stay(habit: int) -> np.ndarray:
    """sigma_t [T]: chance that an unused object is left where it is from hour t to t + 1.

    Where hour t + 1 begins a new phase of the day (`Habit.phase_starts`) it is 1 - phase_move.
    """
    h = get_habit(habit)
    nxt = (np.arange(T) + 1) % T
    stay = 1 - h.move_rate * (1 - RHYTHM[nxt, SLEEP])
    if h.phase_starts:
        phase = h.phase_of_hour()
        stay = np.where(phase[nxt] != phase, 1 - h.phase_move, stay)
    return stay


def _rect_gap(a, b) -> float:
    """Euclidean gap between two boxes' floor rectangles (0 when they touch or overlap)."""
    dx = max(0.0, abs(a[0] - b[0]) - (a[3] + b[3]) / 2)
    dy = max(0.0, abs(a[1] - b[1]) - (a[4] + b[4]) / 2)
    return float(np.hypot(dx, dy))


def favour_order(home: HomeSpec) -> np.ndarray:
    """A layout score per receptacle, [N_rec]; within one type, a lower score is more favoured.

    The score is the rank in the type of (layout key, tie-break): the key is the gap to the nearest
    instance of the type's anchor (`FAVOUR_ANCHOR`), else minus the top-surface area; keys within
    FAVOUR_TOLERANCE of the group's first form a tie, ordered by a permutation seeded by the home.
    """
    recs = home.receptacles
    tie_break = np.random.default_rng([home.seed, _TIE_STREAM]).permutation(len(recs))
    order = np.zeros(len(recs), dtype=np.int64)
    for cls in {r.cls for r in recs}:
        members = [r for r in recs if r.cls == cls]
        anchors = [a for a in recs if a.cls == FAVOUR_ANCHOR.get(cls)]
        if anchors:
            keys = {r.index: min(_rect_gap(r.box, a.box) for a in anchors) for r in members}
        else:
            keys = {r.index: -(r.surface[2] - r.surface[0]) * (r.surface[3] - r.surface[1]) for r in members}
        by_key = sorted(members, key=lambda r: keys[r.index])
        groups, start = [], None
        for r in by_key:
            if start is None or keys[r.index] - start > FAVOUR_TOLERANCE:
                groups.append([])
                start = keys[r.index]
            groups[-1].append(r)
        ranked = [r for group in groups for r in sorted(group, key=lambda r: tie_break[r.index])]
        for rank, r in enumerate(ranked):
            order[r.index] = rank
    return order


def place_weights(
    home: HomeSpec, habit: Habit, object_cls: str, candidates, stage: str | None, order: np.ndarray
) -> np.ndarray:
    """The habit-shaped distribution q (stage None) or h(. | stage) over `candidates`; zeros if none.

    `order` is `favour_order(home)`.
    """
    base = _base_weights(home, habit, object_cls, candidates, stage, order)
    if not base.any():
        return base
    relevant = base >= habit.floor * base.max()
    w = np.where(relevant, np.where(base > 0, base, 1.0) ** habit.sharpness, 0.0) * (base > 0)
    return w / w.sum()


def _base_weights(
    home: HomeSpec, habit: Habit, object_cls: str, candidates, stage: str | None, order: np.ndarray
) -> np.ndarray:
    """w(c) = compat * roomweight * stage affinity * decay^rank over `candidates` (module docstring)."""
    type_affinity, room_affinity = STAGES[stage] if stage is not None else (None, None)
    base = np.zeros(len(candidates))
    for k, index in enumerate(candidates):
        rec = home.receptacles[index]
        room_type = home.rooms[rec.room].type
        w = catalog.compatibility(object_cls, rec.cls) * catalog.room_weight(
            catalog.OBJECT_ROOM_WEIGHTS, object_cls, room_type
        )
        if stage is not None:
            w *= type_affinity.get(rec.cls, 0.0) * room_affinity.get(room_type, 0.0)
        base[k] = w
    # Rank among the candidates of the same type that this context uses at all.
    for k, index in enumerate(candidates):
        if base[k] > 0:
            cls = home.receptacles[index].cls
            rank = sum(
                1
                for j, other in enumerate(candidates)
                if base[j] > 0 and home.receptacles[other].cls == cls and order[other] < order[index]
            )
            base[k] *= habit.decay**rank
    return base


def phase_places(
    home: HomeSpec, habit: Habit, object_cls: str, candidates, q: np.ndarray, order: np.ndarray
) -> np.ndarray:
    """q_j [P, n]: the background's redraw distribution in each phase of the day.

    Phase j puts `phase_share` on the relevant place (q > 0) of rank j, cycling when there are fewer
    places than phases (rank: weight w(c) of the background, then `favour_order`, then index), and
    spreads the rest as q. One phase: q itself.
    """
    n_phase = max(1, len(habit.phase_starts))
    if n_phase == 1:
        return q[None].copy()
    base = _base_weights(home, habit, object_cls, candidates, None, order)
    ranked = sorted(np.flatnonzero(q > 0), key=lambda k: (-base[k], order[candidates[k]], candidates[k]))
    out = np.repeat(((1 - habit.phase_share) * q)[None], n_phase, axis=0)
    for j in range(n_phase):
        out[j, ranked[j % len(ranked)]] += habit.phase_share
    return out


@dataclass(frozen=True)
class HabitModel:
    """Everything the chains of one home under one habit need; built once by `habit_model`."""

    habit: Habit
    classes: tuple[str, ...]  # object classes in home order
    candidates: tuple[np.ndarray, ...]  # per object, its candidate receptacle indices [n_i]
    activity_kernels: np.ndarray  # A_t [T, K, K]
    activity_marginals: np.ndarray  # p(z_t) [T, K]
    stay: np.ndarray  # sigma_t [T]
    home_dist: tuple[np.ndarray, ...]  # per object, q_i [n_i]
    usage: np.ndarray  # u_i(z) [N_obj, K]
    use_dist: tuple[np.ndarray, ...]  # per object, h_i(. | z) [K, n_i] (zero rows where u_i(z) = 0)
    phase: np.ndarray  # phase of the day of every hour [T]
    phase_dist: tuple[np.ndarray, ...]  # per object, the redraw distribution of each phase q_ij [P, n_i]
    marginals: tuple[np.ndarray, ...]  # per object, the background marginal m^i_t [T, n_i]

    def object_index(self, object_cls: str) -> int:
        if object_cls not in self.classes:
            raise ValueError(f"this home has no {object_cls!r}; its objects are {', '.join(self.classes)}")
        return self.classes.index(object_cls)

    def background_marginal(self, i: int, tau: int) -> np.ndarray:
        """m^i_tau = m_0 P_0 ... P_{tau-1} (with one phase q_i, which every P_t keeps)."""
        return self.marginals[i][tau]

    def background_from(self, i: int, local: int, tau: int, tau_f: int) -> np.ndarray:
        """Background at tau_f when it was at candidate `local` at tau: S e_x + sum_t w_t q_i,phase(t+1).

        w_t = (1 - sigma_t) prod_{s > t} sigma_s is the chance that the last redraw before tau_f was
        from t to t + 1; with one phase the sum is (1 - S) q_i.
        """
        stay = self.stay[tau:tau_f]
        survive = float(np.prod(stay))
        if len(self.phase_dist[i]) == 1:
            out = (1 - survive) * self.home_dist[i]
        else:
            after = np.append(np.cumprod(stay[::-1])[::-1][1:], 1.0)  # prod_{s > t} sigma_s
            weight = np.bincount(
                self.phase[(np.arange(tau, tau_f) + 1) % T], (1 - stay) * after, minlength=len(self.phase_dist[i])
            )
            out = weight @ self.phase_dist[i]
        out[local] += survive
        return out


@functools.lru_cache(maxsize=64)
def habit_model(home: HomeSpec, habit: int) -> HabitModel:
    """The chains of `home` under `habit` (cached: homes are immutable and hashable)."""
    h = get_habit(habit)
    classes = tuple(o.cls for o in home.objects)
    candidates, home_dist, use_dist = [], [], []
    usage = np.zeros((len(classes), K))
    order = favour_order(home)
    for i, cls in enumerate(classes):
        cand = np.array(home.compatible_receptacles(cls), dtype=np.int64)
        if len(cand) == 0:
            raise ValueError(
                f"{cls} has no compatible receptacle in home {home.seed}; validate the home "
                f"(sim.homespec.validate) before simulating it"
            )
        candidates.append(cand)
        home_dist.append(place_weights(home, h, cls, cand, None, order))
        rows = np.zeros((K, len(cand)))
        for name, u in ROUTINES.get(cls, {}).items():
            z = ACTIVITIES.index(name)
            rows[z] = place_weights(home, h, cls, cand, name, order)
            usage[i, z] = min(1.0, u * h.usage) if rows[z].any() else 0.0
        use_dist.append(rows)
    plan = surface_plan(home)
    allowed = [np.array([(i, int(rec)) in plan.slots for rec in cand]) for i, cand in enumerate(candidates)]
    home_dist = [_restrict(q, ok) for q, ok in zip(home_dist, allowed)]
    use_dist = [_restrict(rows, ok) for rows, ok in zip(use_dist, allowed)]
    usage *= np.array([rows.any(axis=1) for rows in use_dist])
    for cls, q in zip(classes, home_dist):
        if not q.any():
            raise ValueError(
                f"{cls} has no place left under habit {habit} in home {home.seed}: its "
                f"relevant receptacles are reserved by other objects (sim.surfaces.surface_plan)"
            )
    kernels = activity_matrices(habit)
    marginals = np.zeros((T, K))
    marginals[0] = RHYTHM[0]
    for t in range(1, T):
        marginals[t] = marginals[t - 1] @ kernels[t - 1]
    stay = background_stay(habit)
    phase = h.phase_of_hour()
    phase_dist = [phase_places(home, h, cls, cand, q, order) for cls, cand, q in zip(classes, candidates, home_dist)]
    background = [np.broadcast_to(q, (T, len(q))) for q in home_dist]  # one phase: q at every hour
    multi = [i for i, qj in enumerate(phase_dist) if len(qj) > 1]
    if multi:
        # m_t = sigma_{t-1} m_{t-1} + (1 - sigma_{t-1}) q_j(t), for every object with phases at once: the
        # rows are zero-padded to the widest, and each element is the same two products and one sum
        q_all = np.zeros((len(multi), len(phase_dist[multi[0]]), max(len(home_dist[i]) for i in multi)))
        for row, i in enumerate(multi):
            q_all[row, :, : len(home_dist[i])] = phase_dist[i]
        m = np.zeros((T,) + q_all[:, 0].shape)
        m[0] = q_all[:, phase[0]]
        for t in range(1, T):
            m[t] = stay[t - 1] * m[t - 1] + (1 - stay[t - 1]) * q_all[:, phase[t]]
        for row, i in enumerate(multi):
            background[i] = np.ascontiguousarray(m[:, row, : len(home_dist[i])])
    return HabitModel(
        h,
        classes,
        tuple(candidates),
        kernels,
        marginals,
        stay,
        tuple(home_dist),
        usage,
        tuple(use_dist),
        phase,
        tuple(phase_dist),
        tuple(background),
    )


def _restrict(p: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Zero the places not admitted (per row) and renormalise what is left."""
    p = p * ok
    total = p.sum(axis=-1, keepdims=True)
    return np.divide(p, total, out=np.zeros_like(p), where=total > 0)


def transition_matrices(home: HomeSpec, habit: int, object_cls: str) -> np.ndarray:
    """Background chain of one object, P_t [T, n_cand, n_cand] = sigma_t I + (1 - sigma_t) 1 q^T.

    The seen place also depends on the activity chain (`activity_matrices`); see the module docstring.
    """
    model = habit_model(home, habit)
    q = model.phase_dist[model.object_index(object_cls)][model.phase[(np.arange(T) + 1) % T]]  # [T, n]
    n = q.shape[1]
    s = model.stay[:, None, None]
    return s * np.eye(n) + (1 - s) * q[:, None, :]
