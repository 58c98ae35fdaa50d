"""TAP-LGX: zero-shot LLM exploration with a rolling transit memory (docs/reference/llm_baselines.md).

Each LGX step the robot turns through a 360-degree scan (ground-truth perception: every object and
receptacle of the home with enough pixels in a view), hands the LLM its memory and the names of what
it sees, with the reply constrained to that set by a JSON schema, and advances 2 m toward the chosen
one. The memory holds the last 30 entries: it starts with where the target was at every hour up to tau
and grows by one entry per step. When a scan shows the target (lock-on), the robot drives straight to
it. 30 steps at most; the episode's tick budget and success rule apply as for every method.

A reply that names nothing in the set takes the fallback (the visible receptacle FreqPrior ranks
highest for the target, else the nearest visible thing); a scan that sees nothing sends the robot
toward the nearest receptacle it has not headed for. Both are counted in `repairs`; the run's repair
summary gets the nothing_visible ones on the LLM exchange that follows them (the scans since the
previous request that saw nothing; after the last request: on that one; an episode with no request: an
entry `asked: False` of its own), so every exchange is still one request.
"""

from __future__ import annotations

from collections import Counter, deque

import numpy as np

from eval.core.protocol import Query
from eval.llm.client import LLMClient
from eval.llm.prompts import choice_schema, lgx_prior_memory, lgx_prompt, lgx_step_memory, parse_choice
from eval.methods.base import ExploringMethod, receptacle_point
from eval.methods.priors import FreqPrior, build_freqprior
from eval.methods.registry import BuildContext, register

LGX_STEPS = 30
MEMORY_ENTRIES = 30
ADVANCE_M = 2.0


class TapLGX(ExploringMethod):
    name = "tap_lgx"

    def __init__(
        self,
        client: LLMClient,
        prior: FreqPrior,
        steps: int = LGX_STEPS,
        memory: int = MEMORY_ENTRIES,
        advance_m: float = ADVANCE_M,
    ):
        self.client, self.prior = client, prior
        self.checkpoints = prior.checkpoints
        self.steps, self.memory_entries, self.advance_m = steps, memory, advance_m
        self.repairs: Counter = Counter()

    def explore(self, query: Query, explorer, rng: np.random.Generator) -> None:
        home, target = query.home, query.target
        memory = deque(lgx_prior_memory(query), maxlen=self.memory_entries)
        receptacles, p = self.prior.receptacle_probabilities(query)
        prior = dict(zip((int(r) for r in receptacles), p))
        headed: set[int] = set()
        search = {"steps": 0, "lock_on": False, "nothing_visible": 0}
        unreported = 0  # nothing_visible repairs not yet on an LLM exchange (the run's repair summary)
        exchanges: list[dict] = []
        for step in range(1, self.steps + 1):
            if explorer.over:
                break
            search["steps"] = step
            sighting = explorer.scan()
            if explorer.over:
                break
            visible = self._names(query, sighting)
            names = list(visible)
            if target in sighting.objects:
                search["lock_on"] = True
                memory.append(lgx_step_memory(step, sighting.pose, names, f"saw the {query.target_class}, went to it"))
                explorer.go_to(sighting.objects[target])
                break
            if not names:
                search["nothing_visible"] += 1
                self.repairs["nothing_visible"] += 1
                unreported += 1
                left = [r.index for r in home.receptacles if r.index not in headed] or [
                    r.index for r in home.receptacles
                ]
                nearest = min(
                    left,
                    key=lambda r: (
                        float(np.hypot(*(receptacle_point(home, r, query.target_size)[:2] - sighting.pose[:2]))),
                        r,
                    ),
                )
                headed.add(nearest)
                explorer.advance(receptacle_point(home, nearest, query.target_size), self.advance_m)
                memory.append(lgx_step_memory(step, sighting.pose, [], f"went toward {home.receptacles[nearest].cls}"))
                continue
            fallback = max(
                names,
                key=lambda n: (
                    prior.get(visible[n][1], 0.0) if visible[n][0] == "receptacle" else -1.0,
                    -names.index(n),
                ),
            )
            system, user = lgx_prompt(query, list(memory), names)
            reply = self.client.ask(system, user, json_schema=choice_schema(names))
            choice, repairs = parse_choice(reply, names, fallback)
            self.repairs.update(repairs)
            if unreported:  # the scans since the last request that saw nothing
                repairs = {**repairs, "nothing_visible": unreported}
                unreported = 0
            exchange = {
                "step": step,
                "system": system,
                "prompt": user,
                "reply": reply,
                "choices": names,
                "repairs": repairs,
            }
            exchanges.append(exchange)
            explorer.note("llm", exchange)
            kind, index = visible[choice]
            if kind == "receptacle":
                headed.add(index)
            before = explorer.pose()[:2]
            explorer.advance(
                sighting.receptacles[index] if kind == "receptacle" else sighting.objects[index], self.advance_m
            )
            stuck = float(np.linalg.norm(explorer.pose()[:2] - before)) < 0.25
            memory.append(
                lgx_step_memory(
                    step, sighting.pose, names, f"went toward {choice}" + (" but could not move" if stuck else "")
                )
            )
        if unreported:  # scans after the last request saw nothing: onto that one, else an entry of their own
            if exchanges:
                last = exchanges[-1]["repairs"]
                last["nothing_visible"] = last.get("nothing_visible", 0) + unreported
            else:
                explorer.note(
                    "llm", {"step": None, "asked": False, "choices": [], "repairs": {"nothing_visible": unreported}}
                )
        explorer.set_note("search", search)

    @staticmethod
    def _names(query: Query, sighting) -> dict[str, tuple[str, int]]:
        """The scan's vocabulary, nearest first, one name per class (its nearest instance): name -> (kind, index)."""
        here = np.asarray(sighting.pose[:2])
        entries = [
            (float(np.linalg.norm(c[:2] - here)), query.home.objects[k].cls, "object", k)
            for k, c in sighting.objects.items()
        ]
        entries += [
            (float(np.linalg.norm(c[:2] - here)), query.home.receptacles[r].cls, "receptacle", r)
            for r, c in sighting.receptacles.items()
        ]
        named: dict[str, tuple[str, int]] = {}
        for _, name, kind, index in sorted(entries):
            named.setdefault(name, (kind, index))
        return named


@register("tap_lgx", TapLGX, tags=("objnav", "llm"), loads="an LLM server (--llm-url)", options=("llm",))
def build_tap_lgx(context: BuildContext) -> TapLGX:
    from eval.methods.llm import llm_client

    return TapLGX(llm_client(context), build_freqprior(context))
