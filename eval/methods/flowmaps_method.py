"""FlowMaps (samples from the trained flow) and MeanFlowMaps (their centroid, a point predictor)."""

from __future__ import annotations

from pathlib import Path

from sim import catalog
from sim.placement import rest_on_nearest_surface

import numpy as np
import torch

from eval.core.protocol import Query
from eval.methods.base import Method
from eval.methods.registry import BuildContext, register
from flowmaps.checkpoints import read_checkpoint_config
from flowmaps.flow import DEFAULT_NFE, DEFAULT_SOLVER
from flowmaps.predict import FlowMapsPredictor
from flowmaps.tokens import scene_from_arrays


def find_checkpoint(roots, habit: int, config: str = "cpu") -> Path:
    """The flow checkpoint of a habit under the first root that has one: shipped
    (`<root>/habit<h>/<config>`) or a training run (`<root>/habit<h>/<config>/flow/last`)."""
    roots = [roots] if isinstance(roots, (str, Path)) else list(roots)
    candidates = [
        p
        for root in roots
        for p in (Path(root) / f"habit{habit}" / config, Path(root) / f"habit{habit}" / config / "flow" / "last")
    ]
    for path in candidates:
        if (path / "checkpoint.json").is_file():
            return path
    base, *ablations = config.split("+")
    option = ("" if base == "cpu" else f" --config {base}") + "".join(f" --ablation {a}" for a in ablations)
    raise FileNotFoundError(
        f"no FlowMaps checkpoint for habit {habit} (looked in "
        f"{', '.join(map(str, candidates))}); train one with `python -m sim.dataset --habit {habit} "
        f"--workers 2`, `python -m flowmaps.train_vae --habit {habit}{option}` then "
        f"`python -m flowmaps.train --habit {habit}{option}`"
    )


class FlowMaps(Method):
    name = "flowmaps"

    def __init__(self, checkpoint: Path, solver: str = DEFAULT_SOLVER, nfe: int = DEFAULT_NFE):
        """The flow checkpoint's model, its samples integrated by `solver` with `nfe` velocity evaluations."""
        self.predictor = FlowMapsPredictor.from_checkpoint(checkpoint, solver=solver, nfe=nfe)
        self.checkpoints = (Path(checkpoint),)
        # the configuration's sampling switch: decoded centres moved onto the nearest receptacle top
        self.rest_on_surfaces = read_checkpoint_config(checkpoint).rest_on_surfaces
        self._scene_key, self._scene = None, None

    def scene(self, query: Query):
        """Scene tokens at tau, built once per (home, tau) and reused across queries."""
        key = (query.home.seed, query.tau, query.object_boxes.tobytes())
        if key != self._scene_key:
            home = query.home
            self._scene = scene_from_arrays(
                home.receptacle_boxes(),
                [catalog.RECEPTACLE_ID[r.cls] for r in home.receptacles],
                query.object_boxes,
                [catalog.OBJECT_ID[o.cls] for o in home.objects],
                query.tau,
            )
            self._scene_key = key
        return self._scene

    @staticmethod
    def conditioning(queries: list[Query]) -> dict[str, torch.Tensor]:
        """What the network is asked, for queries of one scene: the queried classes and tau_f, and the queried
        objects' indices among the scene's (for a model conditioned on them; ignored otherwise)."""
        return {
            "query_classes": torch.tensor([catalog.OBJECT_ID[q.target_class] for q in queries]),
            "tau_f": torch.tensor([q.tau_f for q in queries]),
            "query_objects": torch.tensor([q.target for q in queries]),
        }

    def sample(self, query: Query, k: int, rng: np.random.Generator) -> np.ndarray:
        return self.sample_many([query], k, rng)[0]

    def sample_many(self, queries: list[Query], k: int, rng: np.random.Generator) -> list[np.ndarray]:
        """Queries that share a scene (home, tau) go through the network together: one map encoding."""
        generator = torch.Generator().manual_seed(int(rng.integers(2**62)))
        out: list[np.ndarray | None] = [None] * len(queries)
        groups: dict[tuple, list[int]] = {}
        for i, query in enumerate(queries):
            groups.setdefault((query.home.seed, query.tau, query.object_boxes.tobytes()), []).append(i)
        for members in groups.values():
            group = [queries[i] for i in members]
            boxes = self.predictor.sample_boxes(
                self.scene(group[0]), num_samples=k, generator=generator, **self.conditioning(group)
            )
            for row, i in enumerate(members):
                out[i] = boxes[row, :, :3].double().numpy()
                if self.rest_on_surfaces:
                    query = queries[i]
                    out[i] = rest_on_nearest_surface(
                        out[i], query.target_size, [r.surface for r in query.home.receptacles]
                    )
        return out


class MeanFlowMaps(Method):
    """The centroid of 50 FlowMaps samples, repeated: what a unimodal regressor would answer."""

    name = "mean_flowmaps"
    is_point = True

    def __init__(self, flowmaps: FlowMaps, n_samples: int = 50):
        self.flowmaps, self.n_samples = flowmaps, n_samples
        self.checkpoints = flowmaps.checkpoints

    def sample(self, query: Query, k: int, rng: np.random.Generator) -> np.ndarray:
        return self.sample_many([query], k, rng)[0]

    def sample_many(self, queries: list[Query], k: int, rng: np.random.Generator) -> list[np.ndarray]:
        return [np.tile(s.mean(axis=0), (k, 1)) for s in self.flowmaps.sample_many(queries, self.n_samples, rng)]


def _flowmaps_checkpoint(context: BuildContext) -> Path:
    return find_checkpoint(context.checkpoints, context.habit, context.option("flowmaps", {}).get("config", "cpu"))


@register(
    "flowmaps",
    FlowMaps,
    tags=("distributional", "objnav", "belief", "trained"),
    loads="<checkpoints>/habit<h>/<flowmaps config>",
    options=("flowmaps",),
)
def build_flowmaps(context: BuildContext) -> FlowMaps:
    options = context.option("flowmaps", {})
    solver, nfe = options.get("solver", DEFAULT_SOLVER), options.get("nfe", DEFAULT_NFE)
    return FlowMaps(_flowmaps_checkpoint(context), solver, nfe)


@register("mean_flowmaps", MeanFlowMaps, tags=("distributional", "trained"), loads="as flowmaps", options=("flowmaps",))
def build_mean_flowmaps(context: BuildContext) -> MeanFlowMaps:
    return MeanFlowMaps(build_flowmaps(context))
