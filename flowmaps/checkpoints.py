"""Checkpoints without pickle: a directory with model.safetensors, training_state.safetensors, checkpoint.json.

model.safetensors holds each named module's state dict under "<name>." and the latent statistics
under "latent_statistics."; training_state.safetensors the optimiser moments and the generator
state (to resume); checkpoint.json the configuration, the step and the optimiser's hyper-parameters.

The configuration is FlowMapsConfig by default; any dataclass with `to_dict` / `from_dict` works
(`config_cls`): the HOMER and SGM baselines store their checkpoints in the same layout.
"""

from __future__ import annotations

import dataclasses
import json
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file
from torch import Tensor, nn

from flowmaps.configs import FlowMapsConfig
from flowmaps.vae import LatentStatistics

MODEL_FILE = "model.safetensors"
TRAINING_STATE_FILE = "training_state.safetensors"
METADATA_FILE = "checkpoint.json"
FORMAT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that is missing, corrupt, or does not match the model it is loaded into."""


@dataclass
class Checkpoint:
    config: Any  # a FlowMapsConfig unless another config_cls was asked for
    step: int
    latent_statistics: LatentStatistics | None
    info: dict = field(default_factory=dict)  # the free-form provenance given to save_checkpoint


def save_checkpoint(
    directory: str | Path,
    config: FlowMapsConfig,
    modules: dict[str, nn.Module],
    step: int,
    latent_statistics: LatentStatistics | None = None,
    optimizer: torch.optim.Optimizer | None = None,
    generator: torch.Generator | None = None,
    dtype: torch.dtype | None = None,
    info: dict | None = None,
) -> Path:
    """Write the checkpoint into `directory` (created if needed); returns the directory.

    `dtype` stores the module weights in another precision (float16 halves a shipped checkpoint;
    loading casts back); `info` is free-form provenance kept in checkpoint.json.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    tensors = {
        f"{name}.{key}": value.detach().cpu().clone().to(dtype or value.dtype).contiguous()
        for name, module in modules.items()
        for key, value in module.state_dict().items()
    }
    if latent_statistics is not None:
        tensors["latent_statistics.mean"] = latent_statistics.mean.detach().cpu().contiguous()
        tensors["latent_statistics.std"] = latent_statistics.std.detach().cpu().contiguous()
    training_state: dict[str, Tensor] = {}
    optimizer_groups = None
    if optimizer is not None:
        state = optimizer.state_dict()
        training_state.update(
            {
                f"optimizer.{index}.{key}": value.detach().cpu().clone().contiguous()
                for index, moments in state["state"].items()
                for key, value in moments.items()
            }
        )
        optimizer_groups = state["param_groups"]
    if generator is not None:
        training_state["generator"] = generator.get_state()
    metadata = {
        "format_version": FORMAT_VERSION,
        "config": config.to_dict(),
        "step": step,
        "modules": sorted(modules),
        "latent_statistics": latent_statistics is not None,
        "optimizer_param_groups": optimizer_groups,
        "info": info or {},
    }
    # Tensors are cloned because one module may be saved under two names (network and ema).
    # Write the tensors before the metadata, so a checkpoint.json always describes complete files.
    save_file(tensors, directory / MODEL_FILE)
    save_file(training_state, directory / TRAINING_STATE_FILE)
    (directory / METADATA_FILE).write_text(json.dumps(metadata, indent=1) + "\n")
    return directory


def read_checkpoint_config(directory: str | Path, config_cls: type = FlowMapsConfig):
    """The configuration a checkpoint was trained with (to build matching modules before loading)."""
    directory = Path(directory)
    return _parse_config(directory, _read_metadata(directory), config_cls)


def read_checkpoint_summary(directory: str | Path, config_cls: type = FlowMapsConfig) -> tuple[Any, int, dict]:
    """A checkpoint's configuration, step and free-form provenance (`info`), without reading its tensors."""
    directory = Path(directory)
    metadata = _read_metadata(directory)
    return _parse_config(directory, metadata, config_cls), int(metadata["step"]), metadata.get("info") or {}


def checkpoint_tensors(directory: str | Path) -> dict[str, Tensor]:
    """The stored weights by "<module>.<key>", e.g. to size a data-dependent buffer before loading."""
    return _load_tensors(Path(directory) / MODEL_FILE)


def load_checkpoint(
    directory: str | Path,
    modules: dict[str, nn.Module],
    expected_config=None,
    optimizer: torch.optim.Optimizer | None = None,
    generator: torch.Generator | None = None,
    config_cls: type = FlowMapsConfig,
) -> Checkpoint:
    """Load the named modules (and optionally the optimiser and generator) in place; errors name the mismatch."""
    directory = Path(directory)
    metadata = _read_metadata(directory)
    config = _parse_config(directory, metadata, config_cls)
    if expected_config is not None and config != expected_config:
        differences = _config_differences(config.to_dict(), expected_config.to_dict())
        raise CheckpointError(f"{directory}: config does not match: " + "; ".join(differences))
    tensors = _load_tensors(directory / MODEL_FILE)
    missing_modules = sorted(set(modules) - set(metadata["modules"]))
    if missing_modules:
        raise CheckpointError(f"{directory}: no weights for modules {missing_modules}; it holds {metadata['modules']}")
    for name, module in modules.items():
        _load_module(directory, name, module, tensors)
    statistics = None
    if metadata["latent_statistics"]:
        statistics = LatentStatistics(mean=tensors["latent_statistics.mean"], std=tensors["latent_statistics.std"])
    if optimizer is not None or generator is not None:
        training_state = _load_tensors(directory / TRAINING_STATE_FILE)
        if optimizer is not None:
            _load_optimizer(directory, optimizer, metadata["optimizer_param_groups"], training_state)
        if generator is not None:
            if "generator" not in training_state:
                raise CheckpointError(f"{directory}: no generator state saved; cannot resume its random stream")
            generator.set_state(training_state["generator"])
    return Checkpoint(
        config=config, step=int(metadata["step"]), latent_statistics=statistics, info=metadata.get("info") or {}
    )


def _parse_config(directory: Path, metadata: dict, config_cls: type):
    try:
        config = config_cls.from_dict(metadata["config"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(
            f"{directory / METADATA_FILE}: not a {config_cls.__name__} checkpoint (bad config: {exc})"
        ) from None
    problem = _type_problem(config, "config")
    if problem:
        raise CheckpointError(
            f"{directory / METADATA_FILE}: {problem}; the file was edited or damaged: restore it or retrain"
        )
    return config


_TYPE_NAMES = {int: "an integer", float: "a number", bool: "true or false", str: "a string"}
_PLURALS = {int: "integers", float: "numbers", bool: "booleans", str: "strings"}


def _type_problem(config, where: str) -> str | None:
    """The first field of the dataclass `config` (nested ones too) whose value is not of its annotated
    type (int, float, bool, str, tuple[...]), as "config.network.width must be an integer, got 'abc'"."""
    if not dataclasses.is_dataclass(config):
        return None
    hints = typing.get_type_hints(type(config))
    for item in dataclasses.fields(config):
        value, kind, name = getattr(config, item.name), hints.get(item.name), f"{where}.{item.name}"
        if dataclasses.is_dataclass(kind):
            problem = _type_problem(value, name)
        elif typing.get_origin(kind) is tuple:
            args = typing.get_args(kind)
            any_length = len(args) == 2 and args[1] is Ellipsis
            kinds = [args[0]] * len(value) if any_length and isinstance(value, tuple) else list(args)
            if not (isinstance(value, tuple) and len(kinds) == len(value) and all(map(_is, value, kinds))):
                count = "" if any_length else f"{len(args)} "
                shown = list(value) if isinstance(value, tuple) else value
                problem = f"{name} must be a list of {count}{_PLURALS.get(args[0], 'values')}, got {shown!r}"
            else:
                problem = None
        elif kind in _TYPE_NAMES and not _is(value, kind):
            problem = f"{name} must be {_TYPE_NAMES[kind]}, got {value!r}"
        else:
            problem = None
        if problem:
            return problem
    return None


def _is(value, kind) -> bool:
    """Whether a value read from JSON is of the annotated scalar type (an int counts as a float, a bool as
    neither an int nor a float)."""
    if kind is bool:
        return isinstance(value, bool)
    if kind is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if kind is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind is str:
        return isinstance(value, str)
    return True


def _read_metadata(directory: Path) -> dict:
    path = directory / METADATA_FILE
    if not path.is_file():
        raise CheckpointError(
            f"{directory}: not a checkpoint (no {METADATA_FILE}); "
            f"expected {METADATA_FILE}, {MODEL_FILE} and {TRAINING_STATE_FILE}"
        )
    try:
        metadata = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"{path}: corrupt JSON ({exc})") from None
    if metadata.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: format version {metadata.get('format_version')!r}, this code reads version {FORMAT_VERSION}"
        )
    return metadata


def _load_tensors(path: Path) -> dict[str, Tensor]:
    if not path.is_file():
        raise CheckpointError(f"{path}: missing")
    try:
        return load_file(path)
    except (SafetensorError, OSError) as exc:
        raise CheckpointError(f"{path}: corrupt safetensors file ({exc})") from None


def _load_module(directory: Path, name: str, module: nn.Module, tensors: dict[str, Tensor]) -> None:
    prefix = f"{name}."
    saved = {key[len(prefix) :]: value for key, value in tensors.items() if key.startswith(prefix)}
    expected = module.state_dict()
    missing = sorted(set(expected) - set(saved))
    unexpected = sorted(set(saved) - set(expected))
    shapes = [
        f"{prefix}{key}: checkpoint {tuple(saved[key].shape)}, model {tuple(value.shape)}"
        for key, value in expected.items()
        if key in saved and saved[key].shape != value.shape
    ]
    problems = (
        ([f"missing tensors {_first([prefix + key for key in missing])}"] if missing else [])
        + ([f"unexpected tensors {_first([prefix + key for key in unexpected])}"] if unexpected else [])
        + ([f"shape mismatch {_first(shapes)}"] if shapes else [])
    )
    if problems:
        raise CheckpointError(
            f"{directory}: module {name!r} does not match the checkpoint: "
            + "; ".join(problems)
            + ". Build the module from read_checkpoint_config(directory)."
        )
    module.load_state_dict(saved)


def _first(names: list[str], shown: int = 3) -> str:
    """At most `shown` of `names`, then how many more (a width mismatch touches every tensor). The names
    shown come from different submodules where they can ("<module>.<submodule>...": the first of each, in
    order), so the few lines tell how far the mismatch reaches."""
    spread: dict[str, str] = {}
    for name in names:
        spread.setdefault(".".join(name.split(".")[:2]), name)
    picked = list(spread.values())[:shown]
    picked += [name for name in names if name not in picked][: shown - len(picked)]
    picked.sort(key=names.index)
    more = f" ... and {len(names) - len(picked)} more" if len(names) > len(picked) else ""
    return "[" + ", ".join(map(repr, picked)) + more + "]"


def _load_optimizer(
    directory: Path, optimizer: torch.optim.Optimizer, param_groups: list | None, training_state: dict[str, Tensor]
) -> None:
    if param_groups is None:
        raise CheckpointError(f"{directory}: no optimiser state saved; cannot resume training from it")
    state: dict[int, dict[str, Tensor]] = {}
    for key, value in training_state.items():
        if key.startswith("optimizer."):
            _, index, name = key.split(".", 2)
            state.setdefault(int(index), {})[name] = value
    for group in param_groups:
        group["betas"] = tuple(group["betas"])
    try:
        optimizer.load_state_dict({"state": state, "param_groups": param_groups})
    except ValueError as exc:
        raise CheckpointError(f"{directory}: optimiser state does not match ({exc})") from None


def _config_differences(saved: dict, expected: dict, prefix: str = "") -> list[str]:
    differences = []
    for key in sorted(set(saved) | set(expected)):
        a, b = saved.get(key), expected.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            differences += _config_differences(a, b, f"{prefix}{key}.")
        elif a != b:
            differences.append(f"{prefix}{key}: checkpoint {a!r}, expected {b!r}")
    return differences
