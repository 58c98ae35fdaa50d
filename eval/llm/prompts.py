"""The paper's prompts for the LLM baselines, verbatim (docs/reference/llm_baselines.md), filled from
a query: the scene at tau as a receptacle list, the hours as timestamps, the elapsed time."""

from __future__ import annotations

import json
import math
import re

from eval.core.protocol import Query

_WEEKDAYS = ("Monday", "Tuesday", "Wednesday", "Thursday", "Friday", "Saturday", "Sunday")

RANKING_SYSTEM = (
    "You are an agent that has to find an object that may have moved from its previous location. You will "
    "be given the layout of receptacles in a scene and the object's previous location. Reason about where "
    "the object is most likely to be now."
)

RANKING_USER = (
    "You are an agent that has to find an object that could have moved from its previous location. You "
    "know that on {tau} the environment has the following layout:\n{layout}.\nAlso, on {tau}, the {target} "
    "{where}. {elapsed} later, it is now {tau_f}. From the list of receptacles above, enumerate the top {top} "
    "most likely receptacles where the {target} can be found on {tau_f}, ordered from most to least likely. "
    "Reply with one receptacle id per line, exactly as written in the list above. No commentary, no "
    "numbering, no extra text."
)


def timestamp(hour: int) -> str:
    """Hour `hour` of the trajectory as `Week W, Weekday HH:00`, from `Week 1, Monday 00:00`."""
    day = hour // 24
    return f"Week {day // 7 + 1}, {_WEEKDAYS[day % 7]} {hour % 24:02d}:00"


def elapsed(hours: int) -> str:
    days, rest = divmod(hours, 24)
    return f"{days} day{'s' if days != 1 else ''} and {rest} hour{'s' if rest != 1 else ''}"


def receptacle_id(query: Query, index: int) -> str:
    return f"{query.home.receptacles[index].cls}_{index}"


def layout(query: Query) -> str:
    """M_tau: one bullet per receptacle with the object categories on it at tau, or "empty"."""
    on: dict[int, list[str]] = {}
    for k, receptacle in enumerate(query.assignment):
        on.setdefault(int(receptacle), []).append(query.home.objects[k].cls)
    return "\n".join(
        f"- {receptacle_id(query, r.index)}: {', '.join(on.get(r.index, [])) or 'empty'}"
        for r in query.home.receptacles
    )


def ranking_prompt(query: Query, top: int) -> tuple[str, str]:
    """(system, user) of LLMPrior (top = 5) and Naive LLM (top = 10)."""
    current = int(query.assignment[query.target])
    where = (
        f"is on {receptacle_id(query, current)}"
        if 0 <= current < len(query.home.receptacles)
        else "is not on any of the listed receptacles"
    )
    return RANKING_SYSTEM, RANKING_USER.format(
        tau=timestamp(query.tau),
        tau_f=timestamp(query.tau_f),
        layout=layout(query),
        target=query.target_class,
        where=where,
        elapsed=elapsed(query.tau_f - query.tau),
        top=top,
    )


_BULLET = re.compile(r"^(?:[-•+>]|\*(?=\s))\s*")  # "- ", "• ", "* " (not the "**" of bold)
_NUMBERING = re.compile(r"^(?:\(\d{1,3}\)|#?\d{1,3}[.):\]])\s*")  # "1. ", "1) ", "(1) ", "1: ", "#1."
_TOKEN = re.compile(r"[A-Za-z0-9_]+")
_MARKUP = "*_"  # bold / italics around an id, counted as a repair
_QUOTES = "`'\""  # quotes around an id: accepted silently, as always


def _entry(text: str, known: dict[str, str], ids: set[str]) -> tuple[str | None, str, dict[str, int]]:
    """One list entry: (the id it names, the text after the id, the repairs it needed), or (None, the
    entry's text, ...) when it names none. The id is the entry's first word, matched exactly, else
    ignoring case."""
    repairs: dict[str, int] = {}
    text = text.strip()
    while True:
        bullet = _BULLET.match(text)
        numbering = None if bullet else _NUMBERING.match(text)
        if not (bullet or numbering):
            break
        if numbering:
            repairs["numbered"] = 1
        text = text[(bullet or numbering).end() :].lstrip()
    lead = len(text) - len(text.lstrip(_MARKUP + _QUOTES))
    if any(c in _MARKUP for c in text[:lead]):
        repairs["markup"] = 1
    match = _TOKEN.match(text, lead)
    word = match.group().strip("_") if match else ""
    rest = text[match.end() :] if match else text[lead:]
    trail = len(rest) - len(rest.lstrip(_MARKUP + _QUOTES))
    if any(c in _MARKUP for c in rest[:trail]) and "markup" not in repairs:
        repairs["markup"] = 1
    rest = rest[trail:].strip()
    if word in ids:
        return word, rest, repairs
    if word.lower() in known:
        repairs["case"] = 1
        return known[word.lower()], rest, repairs
    return None, text[lead:].strip(_MARKUP + _QUOTES + " "), repairs  # no id: the entry's text


def _split_list(line: str, known: dict[str, str], ids: set[str]) -> list[str]:
    """A line's entries: the line itself, or its comma- (semicolon-) separated parts where every part
    starts with an id (`Sofa_1, Bed_2`; not `Sofa_1: on it, mostly`)."""
    parts = [part for part in re.split(r"[,;]", line) if part.strip()]
    if len(parts) > 1 and all(_entry(part, known, ids)[0] is not None for part in parts):
        return parts
    return [line]


def parse_ranking(reply: str, ids: list[str], fallback: list[str], top: int) -> tuple[list[str], dict[str, int]]:
    """The ranked ids of a reply, forgivingly: the common list formats are read (`- X`, `1. X`, `1) X`,
    `**X**`, `X:`, `X (most likely)`, `X - reason`, a lower-case id, `X, Y, Z`), each repair counted by
    kind (numbered, markup, annotated, case, comma_separated); ids not in `ids` and repeats are dropped, a
    short list is completed in `fallback` order (FreqPrior's), a long one cut to `top`. Returns the
    ranking and the repairs made, counted by kind."""
    known_ids = set(ids)
    known = {i.lower(): i for i in ids}
    ranked: list[str] = []
    repairs = {
        "unknown_id": 0,
        "duplicate": 0,
        "completed": 0,
        "truncated": 0,
        "numbered": 0,
        "markup": 0,
        "annotated": 0,
        "case": 0,
        "comma_separated": 0,
    }
    for line in reply.splitlines():
        if not line.strip():
            continue
        parts = _split_list(line, known, known_ids)
        if len(parts) > 1:
            repairs["comma_separated"] += 1
        for part in parts:
            token, rest, fixes = _entry(part, known, known_ids)
            if token is None and not rest:
                continue  # a bare bullet, number, quotes or markup
            if token is None:
                repairs["unknown_id"] += 1
                continue
            for kind, n in fixes.items():
                repairs[kind] += n
            if rest.strip(".,"):  # a trailing period or comma is no annotation (a colon is)
                repairs["annotated"] += 1
            if token in ranked:
                repairs["duplicate"] += 1
            else:
                ranked.append(token)
    if len(ranked) > top:
        repairs["truncated"] = len(ranked) - top
        ranked = ranked[:top]
    for candidate in fallback:
        if len(ranked) >= top:
            break
        if candidate not in ranked:
            ranked.append(candidate)
            repairs["completed"] += 1
    return ranked, repairs


PROBABILITY_SYSTEM = (
    "You are an expert assistant that estimates where household objects are likely to be found. Given a "
    "scene's receptacle list and the object's previous location, you must output a probability for every "
    "receptacle, indicating how likely the object currently rests on it. Probabilities may be unnormalized "
    "but must be non-negative."
)

PROBABILITY_USER = (
    "Behavioral context: {hint}.\n"
    "You are an agent that has to find an object that could have moved from its previous location. On {tau} "
    "the environment has the following layout:\n{layout}.\nAlso, on {tau}, the {target} {where}. {elapsed} "
    "later, it is now {tau_f}. Estimate the probability that the {target} is on each of the receptacles listed "
    "above on {tau_f}. Probabilities may be unnormalized but must be non-negative. Reply with one line per "
    "receptacle in the exact form: `<receptacle_id>\\t<probability>`. Use every receptacle id from the list, "
    "no extra commentary or numbering."
)


def habit_hint(query: Query) -> str:
    """The paper's habit-specific hint, filled from the target's placement history up to tau."""
    history = [int(r) for r in query.history_assignment[:, query.target] if r >= 0]
    target = query.target_class
    if query.habit == 2:
        return f"This {target} doesn't have a favorite spot. It is equally likely to be on any receptacle it can sit on"
    if query.habit == 3:
        recent = list(dict.fromkeys(reversed(history)))[:3]  # the last three distinct places, newest first
        if not recent:
            return (
                f"This {target} moves between receptacles quickly without dwelling. Past placements aren't strong "
                f"predictors of where it is now. It has not been seen on a listed receptacle before"
            )
        return (
            f"This {target} moves between receptacles quickly without dwelling. Past placements aren't strong "
            f"predictors of where it is now. Recently seen at {', '.join(receptacle_id(query, r) for r in recent)}"
        )
    if not history:  # never on a listed receptacle up to tau: no favourite to name
        return f"This {target} has a few favorite places, but it has not been seen on a listed receptacle before"
    counts = sorted(((history.count(r), r) for r in set(history)), key=lambda c: (-c[0], c[1]))[:3]
    shares = [(receptacle_id(query, r), round(100 * n / len(history))) for n, r in counts]
    shares += [shares[-1]] * (3 - len(shares))  # fewer than three places: the last one repeats
    return (
        f"This {target} has a few favorite places. Most often on {shares[0][0]} ({shares[0][1]}%), sometimes "
        f"{shares[1][0]} ({shares[1][1]}%), and occasionally {shares[2][0]} ({shares[2][1]}%)"
    )


def probability_prompt(query: Query) -> tuple[str, str]:
    """(system, user) of OSG+LLM and CEG+LLM: a probability for every receptacle."""
    current = int(query.assignment[query.target])
    where = (
        f"is on {receptacle_id(query, current)}"
        if 0 <= current < len(query.home.receptacles)
        else "is not on any of the listed receptacles"
    )
    return PROBABILITY_SYSTEM, PROBABILITY_USER.format(
        hint=habit_hint(query),
        tau=timestamp(query.tau),
        tau_f=timestamp(query.tau_f),
        layout=layout(query),
        target=query.target_class,
        where=where,
        elapsed=elapsed(query.tau_f - query.tau),
    )


_NUMBER = re.compile(r"^[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?")


def parse_probabilities(reply: str, ids: list[str]) -> tuple[dict[str, float], dict[str, int]]:
    """id -> non-negative weight from `<id>\\t<p>` lines (also `<id>: p`, `1. <id> p`, `**<id>**: p%`, a
    lower-case id; those repairs counted as numbered, markup, case); unknown ids, repeats, unreadable or
    negative numbers are dropped and counted; ids the reply leaves out get 0 (counted as missing)."""
    known_ids, known, weights = set(ids), {i.lower(): i for i in ids}, {}
    repairs = {"unknown_id": 0, "duplicate": 0, "bad_number": 0, "missing": 0, "numbered": 0, "markup": 0, "case": 0}
    for line in reply.splitlines():
        if not line.strip():
            continue
        token, rest, fixes = _entry(line, known, known_ids)
        if token is None:
            if rest:
                repairs["unknown_id"] += 1
            continue
        if token in weights:
            repairs["duplicate"] += 1
            continue
        for kind, n in fixes.items():
            repairs[kind] += n
        number = _NUMBER.match(rest.lstrip(" \t:=|,").lstrip(_MARKUP + _QUOTES))
        value = float(number.group()) if number else float("nan")
        if not value >= 0 or value == float("inf"):
            repairs["bad_number"] += 1
            value = 0.0
        weights[token] = value
    repairs["missing"] = sum(1 for i in ids if i not in weights)
    return {i: weights.get(i, 0.0) for i in ids}, repairs


LGX_SYSTEM = (
    "I am a smart robot trying to find a {target} in my house. The target sometimes moves between receptacles "
    "over time; the lines below record where I have seen it or the scene before, and what I observed as I "
    "walked around. Use this to reason about where it likely is now.\nMemory:\n{memory}"
)

LGX_USER = (
    "I want to find a {target} in my house. Which object from [{visible}] should I go towards? Reply in ONE word."
)


def lgx_prior_memory(query: Query) -> list[str]:
    """TAP-LGX's memory seed: where the target was at every hour up to tau, oldest first."""
    n_receptacles = len(query.home.receptacles)
    return [
        f"[prior {timestamp(t)}] target on "
        f"{receptacle_id(query, int(r)) if 0 <= int(r) < n_receptacles else 'no listed receptacle'}"
        for t, r in enumerate(query.history_assignment[:, query.target])
    ]


def lgx_step_memory(step: int, pose, visible: list[str], outcome: str) -> str:
    """One LGX step's memory entry: where the robot stood, what its scan saw and what it did."""
    x, y, yaw = pose
    seen = ", ".join(visible) if visible else "nothing"
    heading = round(math.degrees(yaw)) % 360
    return f"[step {step}] near ({x:.1f}, {y:.1f}) heading {heading} deg observed [{seen}] -> {outcome}"


def lgx_prompt(query: Query, memory: list[str], visible: list[str]) -> tuple[str, str]:
    """(system, user) of one TAP-LGX step: the rolling memory and the scan's visible objects."""
    return (
        LGX_SYSTEM.format(target=query.target_class, memory="\n".join(memory)),
        LGX_USER.format(target=query.target_class, visible=", ".join(visible)),
    )


def choice_schema(choices: list[str]) -> dict:
    """The JSON schema that constrains a reply to one of `choices`."""
    return {
        "type": "object",
        "properties": {"object": {"type": "string", "enum": list(choices)}},
        "required": ["object"],
        "additionalProperties": False,
    }


def parse_choice(reply: str, choices: list[str], fallback: str) -> tuple[str, dict[str, int]]:
    """The object a reply picks: `{"object": name}` (the schema's form) or a bare word, matched to
    `choices` ignoring case; anything else takes `fallback`, counted as a repair by kind."""
    repairs = {"not_json": 0, "unknown_object": 0}
    text = reply.strip()
    try:
        value = json.loads(text)
        name = value.get("object") if isinstance(value, dict) else value
    except ValueError:
        repairs["not_json"] = 1
        name = text.split()[0].strip("`'\".,[]{}") if text.split() else ""
    lowered = {choice.lower(): choice for choice in choices}
    if not isinstance(name, str) or name.strip().lower() not in lowered:
        repairs["unknown_object"] = 1
        return fallback, repairs
    return lowered[name.strip().lower()], repairs


SEARCH_REPAIRS = ("nothing_visible",)  # repairs of a search step, not of a reply: no reply counts as repaired
MOSTLY_REPAIRED = 0.5


def _asked(exchange: dict) -> bool:
    return exchange.get("asked", True)


def _repaired(exchange: dict) -> bool:
    return _asked(exchange) and any(n for kind, n in exchange["repairs"].items() if kind not in SEARCH_REPAIRS)


def repair_summary(exchanges: list[dict]) -> dict:
    """A run's LLM exchanges summed up: replies, replies that needed a repair, and the repairs by kind
    (search repairs such as TAP-LGX's nothing_visible included; an entry with `asked: False` carries only
    those and is no reply)."""
    total: dict[str, int] = {}
    for exchange in exchanges:
        for kind, count in exchange["repairs"].items():
            total[kind] = total.get(kind, 0) + count
    return {
        "llm_replies": sum(1 for e in exchanges if _asked(e)),
        "llm_repairs": total,
        "llm_replies_repaired": sum(1 for e in exchanges if _repaired(e)),
    }


def merge_repair_summaries(summaries: list[dict]) -> dict:
    """Several `repair_summary` results (per object, per habit) as one."""
    total: dict[str, int] = {}
    for summary in summaries:
        for kind, count in summary["llm_repairs"].items():
            total[kind] = total.get(kind, 0) + count
    return {
        "llm_replies": sum(s["llm_replies"] for s in summaries),
        "llm_repairs": total,
        "llm_replies_repaired": sum(s["llm_replies_repaired"] for s in summaries),
    }


def repair_warning(summary: dict, share: float = MOSTLY_REPAIRED) -> str | None:
    """The console line for a run whose LLM replies mostly needed a repair (a `repair_summary` or
    `merge_repair_summaries` result; more than `share` of the replies), else None: how many, the most
    frequent repairs, and where to look."""
    replies, repaired = summary.get("llm_replies", 0), summary.get("llm_replies_repaired", 0)
    if not replies or repaired <= share * replies:
        return None
    kinds = sorted(
        ((n, kind) for kind, n in summary.get("llm_repairs", {}).items() if n and kind not in SEARCH_REPAIRS),
        key=lambda c: (-c[0], c[1]),
    )
    return (
        f"warning: {repaired} of {replies} LLM replies ({100 * repaired / replies:.0f}%) were not in the asked "
        f"format and were repaired ({', '.join(f'{kind} {n}' for n, kind in kinds[:4])}); the results lean on "
        "the repairs (FreqPrior's order fills what the replies leave out): check the model's replies "
        "(python eval/inspect_log.py EPISODE.mcap --llm, or the LLM cache)"
    )


def row_repairs(rows: list[dict]) -> dict:
    """The repairs made to the LLM's replies over the run, by kind (empty for other methods)."""
    exchanges = [entry for row in rows for entry in row.get("notes", {}).get("llm", [])]
    return repair_summary(exchanges) if exchanges else {}
