"""The flow network: a map encoder over the scene tokens and a CDiT velocity field over the latent.

Shapes: B conditioning rows (one per (scene, query, t)), M latent samples per row, S scene tokens,
d width, d_z latent size. The M samples of a row share its scene context, its conditioning
c = emb(t) + emb(tau_f) + emb(l_q) (+ emb(tau_f - tau) with the `clock` time encoding, + the queried
object's box or context token with `query_box` or `query_token`), hence its
context modulation and cross-attention keys/values: those are computed once per row, not per sample
(training uses M = 1; sampling uses M = N samples).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from flowmaps.configs import NetworkConfig
from flowmaps.embeddings import (
    BoxEmbedding,
    ClockEmbedding,
    FlowTimeEmbedding,
    HorizonEmbedding,
    HourEmbedding,
    LabelEmbedding,
    SceneClassEmbedding,
    init_weights,
    mlp,
)
from flowmaps.tokens import NUM_OBJECT_CLASSES, SceneTokens


def modulate(x: Tensor, shift: Tensor, scale: Tensor) -> Tensor:
    """adaLN: x (1 + scale) + shift."""
    return torch.addcmul(shift, x, 1 + scale)


def normalise(x: Tensor, eps: float = 1e-6) -> Tensor:
    """LayerNorm over the last axis without affine parameters (adaLN supplies them)."""
    return F.layer_norm(x, x.shape[-1:], eps=eps)


def modulated_norm(x: Tensor, shift: Tensor, scale: Tensor, eps: float = 1e-6) -> Tensor:
    """modulate(normalise(x), shift, scale) for x [B, M, d] and shift, scale [B, 1, d] (scale = 1 + g).

    With one row (B = 1, a single query's samples) the modulation is LayerNorm's own affine
    transform, so it runs as one fused `layer_norm` call.
    """
    if shift.shape[0] == 1:
        return F.layer_norm(x, x.shape[-1:], scale.reshape(-1), shift.reshape(-1), eps=eps)
    return torch.addcmul(shift, normalise(x, eps), scale)


def hour_embedding(config: NetworkConfig) -> nn.Module:
    """The embedding of an hour (tau or tau_f) that `config.time_encoding` names."""
    return ClockEmbedding(config.width) if config.time_encoding == "clock" else HourEmbedding(config.width)


@dataclass
class SceneContext:
    """Map-encoder output: tokens [B, S, d], the padding mask [B, S] (True = ignore) and the hour
    tau [B] each scene was observed at."""

    tokens: Tensor
    padding_mask: Tensor
    tau: Tensor

    def index(self, indices: Tensor) -> SceneContext:
        """The contexts at `indices` (repeats allowed): reuse one encoded scene for many queries."""
        return SceneContext(self.tokens[indices], self.padding_mask[indices], self.tau[indices])

    def gather(self, token_index: Tensor, rows_per_scene: int = 1) -> Tensor:
        """Row b's token at token_index[b] [B] (long) of scene b // rows_per_scene -> [B, d]: a queried
        object's context token, picked from scenes shared by several rows without copying them."""
        rows = self.tokens.shape[0] * rows_per_scene
        if tuple(token_index.shape) != (rows,) or token_index.dtype != torch.long:
            raise ValueError(
                f"token indices must be a torch.long tensor of shape [B] = [{rows}] ({self.tokens.shape[0]} "
                f"scenes x {rows_per_scene} rows); got {token_index.dtype} {tuple(token_index.shape)}"
            )
        scene = torch.arange(rows, device=token_index.device) // rows_per_scene
        return self.tokens[scene, token_index]


class MapEncoder(nn.Module):
    """Scene tokens -> context tokens: token = box + class + type + emb(tau), then pre-norm Transformer.

    No positional encoding, so permuting the tokens permutes the outputs (the set is what matters).
    Ablations: no_scene_class, no_type_emb drop those terms; no_scene_encoder skips the Transformer
    layers (the CDiT then attends to the embedded tokens directly).
    """

    def __init__(self, config: NetworkConfig) -> None:
        super().__init__()
        width = config.width
        self.box_embedding = BoxEmbedding(width, linear=config.linear_bbox_emb)
        self.class_embedding = None if config.no_scene_class else SceneClassEmbedding(width)
        self.type_embedding = None if config.no_type_emb else LabelEmbedding(2, width)
        self.tau_embedding = hour_embedding(config)
        self.transformer = None
        if not config.no_scene_encoder:
            layer = nn.TransformerEncoderLayer(
                width,
                config.heads,
                config.mlp_ratio * width,
                config.dropout,
                activation="gelu",
                batch_first=True,
                norm_first=True,
            )
            self.transformer = nn.TransformerEncoder(layer, config.encoder_depth, enable_nested_tensor=False)
        self.output_norm = nn.LayerNorm(width)

    def forward(self, scene: SceneTokens) -> SceneContext:
        tokens = self.box_embedding(scene.boxes) + self.tau_embedding(scene.tau)[:, None]
        if self.class_embedding is not None:
            tokens = tokens + self.class_embedding(scene.class_ids, scene.type_flags)
        if self.type_embedding is not None:
            tokens = tokens + self.type_embedding(scene.type_flags)
        if self.transformer is not None:
            tokens = self.transformer(tokens, src_key_padding_mask=scene.padding_mask)
        return SceneContext(self.output_norm(tokens), scene.padding_mask, scene.tau)


class CrossAttention(nn.Module):
    """Multi-head attention of query tokens over context tokens, with one learned extra key/value.

    The extra key/value is nn.MultiheadAttention's add_bias_kv: appended after projection and never
    masked. Keys/values are projected by `project_keys_values` so a caller can compute them once
    and attend with many queries.
    """

    def __init__(self, width: int, heads: int) -> None:
        super().__init__()
        if width % heads:
            raise ValueError(f"width {width} must be divisible by heads {heads}")
        self.heads = heads
        self.query, self.key, self.value, self.output = (nn.Linear(width, width) for _ in range(4))
        self.bias_key = nn.Parameter(torch.empty(1, 1, width))
        self.bias_value = nn.Parameter(torch.empty(1, 1, width))
        nn.init.xavier_normal_(self.bias_key)
        nn.init.xavier_normal_(self.bias_value)

    def _split_heads(self, x: Tensor) -> Tensor:
        batch, length, width = x.shape
        return x.view(batch, length, self.heads, width // self.heads).transpose(1, 2)

    def project_keys_values(self, context: Tensor) -> tuple[Tensor, Tensor]:
        """Context [B, S, d] -> keys, values [B, H, S + 1, d / H] (the learned pair last)."""
        batch = context.shape[0]
        keys = torch.cat([self.key(context), self.bias_key.expand(batch, -1, -1)], dim=1)
        values = torch.cat([self.value(context), self.bias_value.expand(batch, -1, -1)], dim=1)
        return self._split_heads(keys), self._split_heads(values)

    @staticmethod
    def attention_mask(padding_mask: Tensor) -> Tensor:
        """padding_mask [B, S] (True = ignore) -> the keep mask [B, 1, 1, S + 1] that `attend` takes."""
        return torch.cat([~padding_mask, padding_mask.new_ones(padding_mask.shape[0], 1)], dim=1)[:, None, None, :]

    def attend(self, queries: Tensor, keys: Tensor, values: Tensor, keep: Tensor | None) -> Tensor:
        """Queries [B, M, d] over projected keys/values with keep = `attention_mask(padding_mask)` -> [B, M, d].

        keep None: every key counts (the keys of padded tokens were left out beforehand).
        """
        batch, length, width = queries.shape
        attended = F.scaled_dot_product_attention(self._split_heads(self.query(queries)), keys, values, attn_mask=keep)
        return self.output(attended.transpose(1, 2).reshape(batch, length, width))

    def attend_modulated(
        self, queries: Tensor, normed: Tensor, scale: Tensor, shift: Tensor, padding_mask: Tensor
    ) -> Tensor:
        """`attend(queries, *project_keys_values(normed * scale + shift), keep)` without projecting the context.

        queries [B, M, d]; normed = LN(context) [G, S, d] and padding_mask [G, S] for G scenes whose rows
        are consecutive, B / G each (training's shared scenes, without copying a scene per row);
        scale, shift [B, 1, d].
        The keys and values are linear in the modulated context, so W_k moves onto the queries and W_v
        after the attention average: with q_h the head-h query and n_j the context tokens,
            q_h . k_hj = ((W_k,h^T q_h) * scale) . n_j + (W_k,h^T q_h) . shift + q_h . b_k,h
            sum_j p_hj v_hj = W_v,h ((sum_j p_hj n_j) * scale + P_h shift) + P_h b_v,h,  P_h = sum_j p_hj.
        Per row this costs about 4 M d^2 + 2 M H S d multiply-adds instead of 2 S d^2 + 2 M d^2 (the
        projected keys/values): far fewer in training, where each row has one sample (M = 1).
        """
        batch, length, width = queries.shape
        heads, head_width = self.heads, width // self.heads
        scenes, tokens = padding_mask.shape
        if batch % scenes:
            raise ValueError(f"{batch} query rows do not split evenly over {scenes} scenes")
        grouped = (scenes, batch // scenes * length, heads)  # a scene's rows and samples on one axis
        w_key = self.key.weight.view(heads, head_width, width)
        w_value = self.value.weight.view(heads, head_width, width)
        q = self.query(queries).view(batch, length, heads, head_width)
        lifted = torch.einsum("bmhe,hed->bmhd", q, w_key)  # W_k,h^T q_h, [B, M, H, d]
        offset = torch.einsum("bmhd,bd->bmh", lifted, shift[:, 0]) + torch.einsum(
            "bmhe,he->bmh", q, self.key.bias.view(heads, head_width)
        )
        scores = torch.einsum("gkhd,gsd->gkhs", (lifted * scale[:, :, None]).reshape(*grouped, width), normed)
        scores = scores.reshape(batch, length, heads, tokens) + offset[..., None]
        row_padding = padding_mask.repeat_interleave(batch // scenes, dim=0)
        scores = scores.masked_fill(row_padding[:, None, None, :], float("-inf"))
        extra = torch.einsum("bmhe,he->bmh", q, self.bias_key.view(heads, head_width))[..., None]
        weights = torch.softmax(torch.cat([scores, extra], dim=-1) / head_width**0.5, dim=-1)
        token_weights, extra_weight = weights[..., :-1], weights[..., -1:]
        mass = token_weights.sum(-1, keepdim=True)  # P_h, [B, M, H, 1]
        averaged = torch.einsum("gkhs,gsd->gkhd", token_weights.reshape(*grouped, tokens), normed)
        averaged = averaged.reshape(batch, length, heads, width) * scale[:, :, None] + mass * shift[:, :, None]
        attended = (
            torch.einsum("bmhd,hed->bmhe", averaged, w_value)
            + mass * self.value.bias.view(heads, head_width)
            + extra_weight * self.bias_value.view(heads, head_width)
        )
        return self.output(attended.reshape(batch, length, width))


class CDiTBlock(nn.Module):
    """Cross-attention DiT block with adaLN-Zero; no self-attention (the samples do not interact).

    (g1, b1, a1, g2, b2, a2, g3, b3) = Linear(SiLU(c)):
        K, V = proj(modulate(LN(context), b3, g3))
        x <- x + a1 CrossAttn(modulate(LN(x), b1, g1), K, V)
        x <- x + a2 FFN(modulate(LN(x), b2, g2))
    Run as `forward_with(x, conditioning_terms(c, context), keep)`: the caller computes the attention
    mask once for all blocks, and the sampler the terms once for all Euler steps.
    """

    def __init__(self, width: int, heads: int, mlp_ratio: int) -> None:
        super().__init__()
        self.attention = CrossAttention(width, heads)
        self.ffn = nn.Sequential(
            nn.Linear(width, mlp_ratio * width), nn.GELU(approximate="tanh"), nn.Linear(mlp_ratio * width, width)
        )
        self.modulation = nn.Sequential(nn.SiLU(), nn.Linear(width, 8 * width))

    def conditioning_terms(self, c: Tensor, context: SceneContext) -> tuple[Tensor, ...]:
        """What the block needs from c [B, d] and the context, independent of x: the six query-side
        modulations [B, 1, d] as (1 + g1, b1, a1, 1 + g2, b2, a2), then the modulated context's keys
        and values [B, H, S + 1, d / H]."""
        g1, b1, a1, g2, b2, a2, g3, b3 = self.modulation(c)[:, None].chunk(8, dim=-1)
        # context.tokens may have one row for all of c's rows (broadcast by the modulation).
        keys, values = self.attention.project_keys_values(modulate(normalise(context.tokens), b3, g3))
        return 1 + g1, b1, a1, 1 + g2, b2, a2, keys, values

    def forward_with(self, x: Tensor, terms: tuple[Tensor, ...], keep: Tensor) -> Tensor:
        """x [B, M, d] given `conditioning_terms` and keep = `CrossAttention.attention_mask(padding)`.

        Functional calls and fused multiply-adds: sampling runs this 20 x N_C times a query on tiny
        matrices, where per-call overhead costs as much as the arithmetic.
        """
        scale1, shift1, gate1, scale2, shift2, gate2, keys, values = terms
        queries = modulated_norm(x, shift1, scale1)
        x = torch.addcmul(x, gate1, self.attention.attend(queries, keys, values, keep))
        return self.feed_forward(x, shift2, scale2, gate2)

    def feed_forward(self, x: Tensor, shift: Tensor, scale: Tensor, gate: Tensor) -> Tensor:
        """x + gate FFN(modulate(LN(x), shift, scale)), the block's second half."""
        first, _, second = self.ffn
        hidden = F.gelu(F.linear(modulated_norm(x, shift, scale), first.weight, first.bias), approximate="tanh")
        return torch.addcmul(x, gate, F.linear(hidden, second.weight, second.bias))

    def forward_folded(self, x: Tensor, c: Tensor, normed: Tensor, padding_mask: Tensor) -> Tensor:
        """The block on x [B, M, d] from c [B, d] and normed = LN(context tokens) [G, S, d] of G scenes
        (B / G consecutive rows each), attending through `CrossAttention.attend_modulated` (no projected
        keys/values): cheaper for few samples a row."""
        g1, b1, a1, g2, b2, a2, g3, b3 = self.modulation(c)[:, None].chunk(8, dim=-1)
        attended = self.attention.attend_modulated(modulated_norm(x, b1, 1 + g1), normed, 1 + g3, b3, padding_mask)
        return self.feed_forward(torch.addcmul(x, a1, attended), b2, 1 + g2, a2)


def folding_pays(samples: int, tokens: int, width: int, heads: int) -> bool:
    """Whether `attend_modulated` costs fewer multiply-adds per row than projecting the keys/values."""
    folded = samples * (4 * width * width + 2 * heads * tokens * width)
    projected = 2 * tokens * width * width + samples * (2 * width * width + 2 * tokens * width)
    return folded < projected


class FinalLayer(nn.Module):
    """adaLN-modulated LayerNorm and a linear head d -> d_z."""

    def __init__(self, width: int, latent_dim: int) -> None:
        super().__init__()
        self.modulation = nn.Sequential(nn.SiLU(), nn.Linear(width, 2 * width))
        self.linear = nn.Linear(width, latent_dim)

    def conditioning_terms(self, c: Tensor) -> tuple[Tensor, Tensor]:
        """(shift, 1 + scale), [B, 1, d] each."""
        shift, scale = self.modulation(c)[:, None].chunk(2, dim=-1)
        return shift, 1 + scale

    def forward_with(self, x: Tensor, shift: Tensor, scale: Tensor) -> Tensor:
        return F.linear(modulated_norm(x, shift, scale), self.linear.weight, self.linear.bias)

    def forward(self, x: Tensor, c: Tensor) -> Tensor:
        return self.forward_with(x, *self.conditioning_terms(c))


class FlowMapsNetwork(nn.Module):
    """v_theta(z_t, t | scene, tau_f, l_q): map encoder + N_C CDiT blocks over the lifted latent."""

    def __init__(self, config: NetworkConfig, latent_dim: int) -> None:
        super().__init__()
        self.config, self.latent_dim = config, latent_dim
        width = config.width
        self.map_encoder = MapEncoder(config)
        self.latent_lift = mlp(latent_dim, width)
        self.time_embedding = FlowTimeEmbedding(width)
        self.tau_f_embedding = hour_embedding(config)
        self.horizon_embedding = HorizonEmbedding(width) if config.time_encoding == "clock" else None
        self.query_class_embedding = None if config.no_query_class else LabelEmbedding(NUM_OBJECT_CLASSES, width)
        self.query_box_embedding = BoxEmbedding(width) if config.query_box else None
        # Standard init, like the other terms of c: adaLN-Zero already makes the untrained field v = 0,
        # and a zero last layer would leave the first one without a gradient until the last has grown.
        self.query_token_projection = mlp(width, width) if config.query_token else None
        self.blocks = nn.ModuleList(CDiTBlock(width, config.heads, config.mlp_ratio) for _ in range(config.cdit_depth))
        self.final_layer = FinalLayer(width, latent_dim)
        self._frozen_graphs: dict[str, Callable] = {}  # `inference.frozen_graph`'s cache; a plain dict, not a submodule
        self.apply(init_weights)
        # adaLN-Zero: every block starts as the identity and the untrained field is v = 0.
        for block in self.blocks:
            nn.init.zeros_(block.modulation[-1].weight)
            nn.init.zeros_(block.modulation[-1].bias)
        for layer in (self.final_layer.modulation[-1], self.final_layer.linear):
            nn.init.zeros_(layer.weight)
            nn.init.zeros_(layer.bias)

    def encode_scene(self, scene: SceneTokens) -> SceneContext:
        """The map encoder's context (`flowmaps.inference.encode_scene` also runs it as a frozen graph)."""
        return self.map_encoder(scene)

    def _apply(self, fn, *args, **kwargs):
        getattr(self, "_frozen_graphs", {}).clear()  # the frozen graphs hold the tensors from before
        return super()._apply(fn, *args, **kwargs)

    def load_state_dict(self, *args, **kwargs):
        self._frozen_graphs.clear()  # assign=True replaces the tensors
        return super().load_state_dict(*args, **kwargs)

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_frozen_graphs": {}}  # copies and pickles trace their own graphs

    def conditioning(
        self,
        t: Tensor,
        tau_f: Tensor,
        query_class: Tensor,
        tau: Tensor,
        query_box: Tensor | None = None,
        object_token: Tensor | None = None,
    ) -> Tensor:
        """c = emb(t) + emb(tau_f) + emb(l_q) [+ emb(tau_f - tau), the `clock` encoding] [+ emb(b_q), the
        queried object's normalised box at tau [B, 6], with `query_box`] [+ MLP(h_q), the queried object's
        context token [B, d] (`SceneContext.gather`), with `query_token`], [B, d]; tau is each row's scene hour."""
        c = self.time_embedding(t) + self.tau_f_embedding(tau_f)
        if self.horizon_embedding is not None:
            c = c + self.horizon_embedding(tau_f - tau)
        if self.query_class_embedding is not None:
            c = c + self.query_class_embedding(query_class)
        if self.query_box_embedding is not None:
            if query_box is None or tuple(query_box.shape) != (c.shape[0], 6):
                got = None if query_box is None else tuple(query_box.shape)
                raise ValueError(
                    f"this network is conditioned on the queried object's box at tau (query_box): pass it as a "
                    f"normalised [B, 6] = [{c.shape[0]}, 6] tensor; got {got}"
                )
            c = c + self.query_box_embedding(query_box)
        if self.query_token_projection is not None:
            if object_token is None or tuple(object_token.shape) != tuple(c.shape):
                got = None if object_token is None else tuple(object_token.shape)
                raise ValueError(
                    f"this network is conditioned on the queried object's context token (query_token): pass "
                    f"query_token, each row's index of the queried object among its scene's tokens [B] = "
                    f"[{c.shape[0]}] (long), or to `conditioning` the tokens [B, d] = {list(c.shape)}; got {got}"
                )
            c = c + self.query_token_projection(object_token)
        return c

    def velocity(
        self,
        z_t: Tensor,
        t: Tensor,
        tau_f: Tensor,
        query_class: Tensor,
        context: SceneContext,
        fold: bool | None = None,
        rows_per_scene: int = 1,
        query_box: Tensor | None = None,
        query_token: Tensor | None = None,
    ) -> Tensor:
        """z_t [B, M, d_z]; t [B] in [0, 1]; tau_f, query_class [B] long; context of B / rows_per_scene
        scenes, row b using scene b // rows_per_scene -> [B, M, d_z]; query_box [B, 6] and query_token
        [B] long (the queried object's index among its scene's tokens: receptacles first, then objects)
        where the configuration conditions on them (`NetworkConfig.query_box`, `NetworkConfig.query_token`).

        fold: attend without projecting the context (`CDiTBlock.forward_folded`; the same function up
        to float rounding); None picks the cheaper path for M samples a row (folded in training, M = 1).
        """
        batch = context.tokens.shape[0] * rows_per_scene
        if z_t.dim() != 3 or z_t.shape[0] != batch or z_t.shape[2] != self.latent_dim:
            raise ValueError(
                f"z_t must have shape [B, M, d_z] = [{batch}, M, {self.latent_dim}] to match the "
                f"context; got {tuple(z_t.shape)} (add a sample axis with z_t[:, None])"
            )
        for name, value in (("t", t), ("tau_f", tau_f), ("query_class", query_class)):
            if tuple(value.shape) != (batch,):
                raise ValueError(f"{name} must have shape [B] = [{batch}]; got {tuple(value.shape)}")
        object_token = None if query_token is None else context.gather(query_token, rows_per_scene)
        tau = context.tau.repeat_interleave(rows_per_scene)
        c = self.conditioning(t, tau_f, query_class, tau, query_box, object_token)
        x = self.latent_lift(z_t)
        if fold is None:
            fold = folding_pays(z_t.shape[1], context.tokens.shape[1], self.config.width, self.config.heads)
        if fold:
            normed = normalise(context.tokens)
            for block in self.blocks:
                x = block.forward_folded(x, c, normed, context.padding_mask)
        else:
            if rows_per_scene > 1:
                context = context.index(torch.arange(batch, device=z_t.device) // rows_per_scene)
            keep = CrossAttention.attention_mask(context.padding_mask)
            for block in self.blocks:
                x = block.forward_with(x, block.conditioning_terms(c, context), keep)
        return self.final_layer(x, c)

    def forward(
        self,
        z_t: Tensor,
        t: Tensor,
        tau_f: Tensor,
        query_class: Tensor,
        scene: SceneTokens,
        query_box: Tensor | None = None,
        query_token: Tensor | None = None,
    ) -> Tensor:
        context = self.encode_scene(scene)
        return self.velocity(z_t, t, tau_f, query_class, context, query_box=query_box, query_token=query_token)
