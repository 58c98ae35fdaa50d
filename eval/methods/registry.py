"""The one registry of methods, and the plug-in path for a user's own.

Each method is registered once, beside its code, with `register`: its name, the class it builds (whose
answer kinds, `eval.methods.base.answer_kinds`, say which protocols can ask it), its tags (the subsets
every list derives from, as dm_control's suite tags: the protocols' default tables, `llm` for the
methods that need an LLM server, `oracle` for those that see the truth) and what it loads. Every builder
has one signature, `build(context: BuildContext)`; method options are namespaced in
`BuildContext.options` (`{"flowmaps": {"config": "cpu", "solver": "euler", "nfe": 20}, "llm": LLMSettings(...)}`).

A user's method needs no edit to the package: `--method package.module:factory` names any callable
that takes a `BuildContext` and returns a method (or a `MethodEntry`), and an installed package lists its
methods under the `flowmaps_suite.methods` entry-point group (name = "package.module:factory"), so they
appear by name in `--help` and in the tables like the shipped ones. What goes wrong in a plug-in (it does
not import, its factory is missing or raises, it answers nothing, an answer raises mid-run) is a
`PluginError`: one line naming the plug-in, which the commands print before exiting with status 2.
Worked example: docs/examples/hour_prior; the guide: docs/methods.md, "Adding a method".
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

from eval.core.protocol import ANSWERS, answer_kinds

ENTRY_POINT_GROUP = "flowmaps_suite.methods"
# The tags that name a protocol's default table; a method tagged so runs in that protocol's default set.
TABLE_TAGS = ("distributional", "objnav", "belief", "receptacle")
# What each protocol asks: a method answers it when it has any of these kinds.
PROTOCOL_ANSWERS = {
    "distributional": frozenset({"samples"}),
    "objnav": frozenset({"goals", "online", "explores"}),
    "belief": frozenset({"belief"}),
    "receptacle": frozenset({"receptacles", "goals"}),
}


class PluginError(ValueError):
    """A method that cannot be built or cannot answer a protocol; the message is one line naming it."""


# Beside the answers (`ANSWERS`), the batch forms a plug-in may override: guarded the same way.
BATCH_ANSWERS = ("sample_many", "probabilities_many")


def _one_line(exc: BaseException) -> str:
    """An exception as `Type: message`, its message folded onto one line."""
    message = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {message}" if message else type(exc).__name__


@dataclass(frozen=True)
class BuildContext:
    """What a builder gets: the habit, the data set root (FreqPrior's table), the checkpoint roots (first
    that holds a model wins) and the method options, namespaced by method family."""

    habit: int
    data: Path = Path("data")
    checkpoints: tuple[Path, ...] = (Path("runs"), Path("checkpoints"))
    options: Mapping[str, object] = field(default_factory=dict)

    def option(self, namespace: str, default=None):
        return self.options.get(namespace, default)


@dataclass(frozen=True)
class MethodEntry:
    """One registered method: its builder and what it is."""

    name: str
    build: Callable[[BuildContext], object]
    kinds: frozenset[str]  # what it answers (eval.methods.base.ANSWERS)
    tags: frozenset[str] = frozenset()
    loads: str = ""  # what it loads, for --help ("checkpoint <root>/habit<h>/homer")
    summary: str = ""
    options: tuple[str, ...] = ()  # the option namespaces it reads ("flowmaps", "llm")
    source: str = "eval"  # "eval" for the shipped methods, else the plug-in's module:factory

    def answers(self, protocol: str) -> bool:
        return bool(self.kinds & PROTOCOL_ANSWERS[protocol])

    @property
    def needs_llm(self) -> bool:
        return "llm" in self.tags

    @property
    def oracle(self) -> bool:
        return "oracle" in self.tags


_REGISTRY: dict[str, MethodEntry] = {}


def register(name: str, cls: type, *, tags=(), loads: str = "", summary: str = "", options: tuple[str, ...] = ()):
    """Decorator: register `build(context) -> cls instance` as method `name`."""

    def decorate(build: Callable[[BuildContext], object]) -> Callable[[BuildContext], object]:
        if name in _REGISTRY:
            raise ValueError(f"method {name!r} is registered twice")
        unknown = set(tags) - set(TABLE_TAGS) - {"llm", "oracle", "trained"}
        if unknown:
            raise ValueError(f"method {name!r}: unknown tags {sorted(unknown)}")
        _REGISTRY[name] = MethodEntry(
            name, build, answer_kinds(cls), frozenset(tags), loads, summary or cls.__doc__ or "", options=tuple(options)
        )
        return build

    return decorate


def _shipped() -> dict[str, MethodEntry]:
    import eval.methods  # noqa: F401  (imports every method module, which registers its methods)

    return _REGISTRY


def _entry_points() -> dict[str, metadata.EntryPoint]:
    return {ep.name: ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}


def method_names(tag: str | None = None, protocol: str | None = None, plugins: bool = True) -> tuple[str, ...]:
    """The registered methods in registration order with the oracles last (the order of every table),
    those tagged `tag` or able to answer `protocol`; with `plugins`, the installed plug-ins' names after
    them (their kinds are known once loaded)."""
    chosen = [
        entry
        for entry in _shipped().values()
        if (tag is None or tag in entry.tags) and (protocol is None or entry.answers(protocol))
    ]
    names = [entry.name for entry in sorted(chosen, key=lambda entry: entry.oracle)]  # stable: order kept
    if plugins and tag is None:
        names += [name for name in _entry_points() if name not in names]
    return tuple(names)


def _load_reference(reference: str, label: str):
    module_name, _, attribute = reference.partition(":")
    if not module_name or not attribute:
        raise PluginError(f"plug-in {label}: write it as package.module:factory")
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:  # an import error of any kind is the plug-in's: say so in one line
        raise PluginError(f"plug-in {label}: cannot import {module_name} ({_one_line(exc)})") from None
    try:
        return getattr(module, attribute)
    except AttributeError:
        raise PluginError(f"plug-in {label}: {module_name} has no {attribute!r}") from None


def entry(method: str) -> MethodEntry:
    """The entry of a method: a registered name, an installed plug-in's name, or `package.module:factory`."""
    shipped = _shipped()
    if method in shipped:
        return shipped[method]
    plugins = _entry_points()
    if method in plugins:
        reference, label = plugins[method].value, f"{method!r} ({plugins[method].value})"
    elif ":" in method:
        reference, label = method, repr(method)
    else:
        raise PluginError(
            f"unknown method {method!r}; choose from {', '.join(method_names())} "
            "or name your own as package.module:factory"
        )
    factory = _load_reference(reference, label)
    if isinstance(factory, MethodEntry):
        return factory
    if not callable(factory):
        raise PluginError(f"plug-in {label}: {reference} is a {type(factory).__name__}, not a factory")
    name = method if ":" not in method else reference.rpartition(":")[2]
    return MethodEntry(name, factory, frozenset(), frozenset(), "", factory.__doc__ or "", source=reference)


def build(method: str, context: BuildContext, protocol: str | None = None):
    """The method `method` (see `entry`) built for `context`; with `protocol`, checked to answer what that
    protocol asks. Errors are `PluginError` for plug-ins (one line naming them), else the builder's own
    (FileNotFoundError for a missing checkpoint, ValueError for a bad option)."""
    found = entry(method)
    if found.source == "eval":
        built = found.build(context)
    else:
        try:
            built = found.build(context)
        except Exception as exc:  # the plug-in's own failure: one line naming it
            raise PluginError(f"plug-in {method!r}: building it raised {_one_line(exc)}") from None
        if isinstance(built, type):
            raise PluginError(f"plug-in {method!r}: the factory returned the class {built.__name__}, not an instance")
        if not isinstance(getattr(built, "name", None), str):
            raise PluginError(f"plug-in {method!r}: {type(built).__name__} has no name (a str attribute)")
    kinds = answer_kinds(built)
    if not kinds:
        raise PluginError(
            f"{method!r} answers nothing the protocols ask: give it one of {', '.join(ANSWERS)} "
            "(eval.methods.base, docs/methods.md)"
        )
    if protocol is not None and not kinds & PROTOCOL_ANSWERS[protocol]:
        wanted = " or ".join(sorted(PROTOCOL_ANSWERS[protocol]))
        raise PluginError(
            f"{method!r} cannot run the {protocol} protocol: it answers {', '.join(sorted(kinds))}, not {wanted}"
        )
    if found.source != "eval":
        guard(built, method)
    return built


def guard(method, label: str):
    """Make each answer of a plug-in's built method (the attributes of `ANSWERS`, and `BATCH_ANSWERS`
    where it has them) turn an exception raised inside it into a one-line `PluginError` naming the
    plug-in and the answer: the commands print it and exit 2 instead of a traceback from the middle of an
    episode. Done by setting guarded bound functions as instance attributes, so the object keeps its class
    (`isinstance`, `answer_kinds`, `exact_belief`) and the base classes' defaults that call `self.sample` or
    `self.receptacle_probabilities` go through the guard too. An object without an instance `__dict__`
    (`__slots__`) is left as it is. Returns `method`."""
    for attribute in (*ANSWERS.values(), *BATCH_ANSWERS):
        answer = getattr(method, attribute, None)
        if not callable(answer) or getattr(answer, "__plugin_guarded__", False):
            continue
        try:
            object.__setattr__(method, attribute, _guarded(answer, label, attribute))
        except (AttributeError, TypeError):  # no instance dict: nothing to set it on
            return method
    return method


def _guarded(answer: Callable, label: str, attribute: str) -> Callable:
    @functools.wraps(answer)
    def guarded(*args, **kwargs):
        try:
            return answer(*args, **kwargs)
        except PluginError:  # raised by an inner guarded answer (sample -> receptacle_probabilities): it names it
            raise
        except Exception as exc:
            raise PluginError(f"plug-in {label!r}: {attribute} raised {_one_line(exc)}") from exc

    guarded.__plugin_guarded__ = True
    return guarded


def describe_methods(protocol: str) -> str:
    """The `--help` text of a protocol's methods: each name, what it answers and what it needs."""
    lines = []
    for name in method_names(protocol=protocol, plugins=False):
        found = _shipped()[name]
        notes = [n for n, on in (("LLM server", found.needs_llm), ("oracle", found.oracle)) if on]
        lines.append(name + (f" ({', '.join(notes)})" if notes else ""))
    plugins = [name for name in _entry_points() if name not in _shipped()]
    return ", ".join(lines + [f"{name} (plug-in)" for name in plugins])
