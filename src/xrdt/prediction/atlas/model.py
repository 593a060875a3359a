"""ATLAS: Attention-based Trajectory Learning with Anticipatory Sensing (paper Sec. IV-C).

Inputs over T_obs frames (B = batch of people, shapes per item):
* H (B, T_obs, 3) ego-displacement (Δx, Δy, Δθ), normalised;
* P (B, T_obs, M, F_p) per-person features of the people in view (17 COCO keypoints × (u, v),
  normalised; on ETH/UCY the neighbours' relative positions), with P_mask (B, T_obs, M);
* C (B, T_obs, F_c) scene codes from `SceneAutoencoder`, with C_mask (B, T_obs) for dropped frames;
* G (B, T_obs, 2) gaze fixation (u, v), normalised, with G_mask (B, T_obs) (blinks, dropouts);
* R (B, T_obs, 4) the robot's pose relative to the last observed pose (x, y, cos, sin of its
  relative heading), normalised, with R_mask (B, T_obs) (no robot): ours, read only with
  `use_robot` (the paper's four streams do not include it).

Each stream: linear embedding to d, sinusoidal positional encoding, a Pre-LN Transformer encoder
→ E_m (B, T_obs, d). People are embedded one by one and mean-pooled over the valid ones per
frame; a frame with nobody in view, or a dropped scene frame, gets a learned "empty" token (it
still says something: the way ahead is clear). Fusion E = CXA(CXA(E_H, E_P), E_C), each a
residual cross-attention. Gaze: TGXA, E += softmax(QKᵀ/√d_k + B)V with Q from E, K, V from E_G,
B (heads, T_obs, T_obs) learned and initialised as a Gaussian bump of width `tgxa_width` frames
(σ, default 3) and height `tgxa_amplitude` (logits, default 2) on the diagonal i − j = Δ
(`tgxa_lag`, default 10 frames = 1 s at 10 Hz): the fused frame i first attends to the gaze Δ
frames before it. Invalid gaze frames are masked out of the keys. With `gaze_fusion="cxa"` the
same block runs without B (the paper's "+G (CXA)" row). With `use_robot`, E = CXA(E, E_R) last,
frames without a robot embedded as a learned "no robot" token.

Decoder: a Pre-LN Transformer decoder (causal self-attention, cross-attention to E, feed-forward)
generating T_pred frames of (x, y, θ) autoregressively — relative to the last observed pose, in its
heading frame, normalised — from a start token at the origin; output MLP to (x, y, θ), by default
as the step from the previous frame (`residual_output`). With `frames_per_token` k > 1 (ours, for
CPU speed) each decoder token holds k frames: the start token is the last k observed poses and
every call emits the next k, so T_pred / k calls. Training uses
teacher forcing (`forward(batch, target)`); inference (`generate`) feeds back its own outputs and
can reuse each layer's keys/values (KV cache) instead of recomputing the prefix.
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Literal, Self

import torch
import torch.nn.functional as F
from pydantic import BaseModel, ConfigDict, Field, model_validator
from torch import Tensor, nn

from xrdt.data.segmentation import CLASSES, NAMES, OBSTACLE, ROBOT

_NEG = -1e9  # finite "minus infinity": fully masked rows stay NaN-free (their output is zeroed)


class ATLASConfig(BaseModel):
    """Model sizes (paper defaults) and modality switches."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True)

    d_model: int = Field(512, ge=8, description="embedding size d (paper: 512)")
    heads: int = Field(8, ge=1, description="attention heads (paper: 8, so d_k = 64)")
    encoder_layers: int = Field(3, ge=1, description="layers per modality encoder (paper: 3)")
    decoder_layers: int = Field(3, ge=1, description="decoder layers (paper: 3)")
    ff_mult: int = Field(4, ge=1, description="feed-forward width / d (not given; ours 4)")
    dropout: float = Field(0.1, ge=0, lt=1, description="dropout (not given; ours 0.1)")
    obs: int = Field(20, ge=2, description="T_obs observed frames (paper: 20 at 10 Hz)")
    pred: int = Field(40, ge=1, description="T_pred predicted frames (paper: 40 at 10 Hz)")
    dt: float = Field(0.1, gt=0, description="frame period, s")
    use_social: bool = Field(True, description="P stream")
    use_scene: bool = Field(True, description="C stream")
    use_gaze: bool = Field(True, description="G stream")
    use_robot: bool = Field(
        False, description="R stream, the robot's pose (ours; not one of the paper's streams)"
    )
    gaze_fusion: Literal["tgxa", "cxa"] = Field("tgxa", description="TGXA or plain CXA")
    ego_features: int = Field(3, ge=1)
    person_features: int = Field(34, ge=1, description="17 keypoints × (u, v)")
    scene_features: int = Field(32, ge=1, description="scene autoencoder code size")
    gaze_features: int = Field(2, ge=1)
    robot_features: int = Field(4, ge=1, description="(x, y, cos, sin) of the robot's pose")
    output_features: int = Field(3, ge=2, description="(x, y, θ)")
    tgxa_lag: float = Field(10.0, ge=0, description="Δ, frames (paper: ≈ 10)")
    tgxa_width: float = Field(3.0, gt=0, description="σ of the initial Gaussian bias, frames")
    tgxa_amplitude: float = Field(2.0, ge=0, description="peak of the initial bias, logits")
    frames_per_token: int = Field(
        1,
        ge=1,
        description="k, predicted frames per decoder token (paper: 1, one frame per step; ours "
        "k > 1: the decoder emits k frames per call, T_pred / k calls instead of T_pred — the "
        "CPU speed route of README; k must divide T_pred and be ≤ T_obs)",
    )
    residual_output: Literal["position", "velocity", "none"] = Field(
        "position",
        description="what the output MLP predicts (ours): position — the step from the previous "
        "frame, ĥ_t = ĥ_{t−1} + MLP (zero-initialised: an untrained model stands still); "
        "velocity — the change of the step, ĥ_t = 2ĥ_{t−1} − ĥ_{t−2} + MLP with ĥ_{−1} the pose "
        "before the last observed one (an untrained model extrapolates the last displacement; "
        "with teacher forcing it drifts when rolled out); none — ĥ_t = MLP",
    )

    @model_validator(mode="after")
    def _heads_divide(self) -> ATLASConfig:
        if self.d_model % self.heads:
            raise ValueError(f"d_model {self.d_model} is not divisible by heads {self.heads}")
        k = self.frames_per_token
        if self.pred % k or k > self.obs:
            raise ValueError(
                f"frames_per_token {k} must divide pred ({self.pred}) and be at most obs "
                f"({self.obs})"
            )
        return self


ABLATIONS: dict[str, dict[str, object]] = {
    "H": {"use_social": False, "use_scene": False, "use_gaze": False},
    "H+P": {"use_social": True, "use_scene": False, "use_gaze": False},
    "H+P+C": {"use_social": True, "use_scene": True, "use_gaze": False},
    "H+P+C+G (CXA)": {
        "use_social": True,
        "use_scene": True,
        "use_gaze": True,
        "gaze_fusion": "cxa",
    },
    "ATLAS (TGXA)": {
        "use_social": True,
        "use_scene": True,
        "use_gaze": True,
        "gaze_fusion": "tgxa",
    },
    "ATLAS (TGXA) + R": {  # ours: the robot's pose as a fifth stream
        "use_social": True,
        "use_scene": True,
        "use_gaze": True,
        "gaze_fusion": "tgxa",
        "use_robot": True,
    },
}


PAPER_ABLATIONS = ("H", "H+P", "H+P+C", "H+P+C+G (CXA)", "ATLAS (TGXA)")  # xrdt ablation's default


def ablation_config(name: str, **overrides: object) -> ATLASConfig:
    """One of the ablation rows (`ABLATIONS`: the paper's five and ours with the robot stream),
    with size overrides (e.g. d_model)."""
    if name not in ABLATIONS:
        raise ValueError(f"unknown ablation {name!r}; choose from {', '.join(ABLATIONS)}")
    return ATLASConfig(**{**ABLATIONS[name], **overrides})


INPUTS = ("H", "P", "P_mask", "C", "C_mask", "G", "G_mask", "R", "R_mask")
OPTIONAL_INPUTS = ("R", "R_mask")  # a mapping without them: no robot
ROBOT_FEATURES = 4


@dataclass
class ATLASBatch:
    """Normalised inputs of B windows (T = T_obs): H (B, T, 3) ego-motion; P (B, T, M, F_p)
    keypoints of up to M people in view, P_mask (B, T, M); C (B, T, F_c) scene codes, C_mask
    (B, T); G (B, T, 2) gaze, G_mask (B, T); R (B, T, 4) the robot's relative pose, R_mask (B, T).
    Masks are bool, True where the input is present."""

    H: Tensor
    P: Tensor
    P_mask: Tensor
    C: Tensor
    C_mask: Tensor
    G: Tensor
    G_mask: Tensor
    R: Tensor
    R_mask: Tensor

    def __len__(self) -> int:
        return int(self.H.shape[0])

    def to(self, device: str | torch.device) -> Self:
        """The same batch (and any fields a subclass adds) on `device`."""
        return type(self)(**{f.name: getattr(self, f.name).to(device) for f in fields(self)})

    @classmethod
    def of(cls, b: ATLASBatch | Mapping[str, Tensor]) -> ATLASBatch:
        """A batch, or one built from a mapping with the INPUTS keys (other keys ignored; without
        R and R_mask: no robot in any frame)."""
        if isinstance(b, ATLASBatch):
            return b
        missing = [k for k in INPUTS if k not in b and k not in OPTIONAL_INPUTS]
        if missing:
            raise ValueError(f"ATLAS inputs lack {', '.join(missing)}")
        H = b["H"]
        n, T = H.shape[:2]
        R = b.get("R", H.new_zeros(n, T, ROBOT_FEATURES))
        R_mask = b.get("R_mask", torch.zeros(n, T, dtype=torch.bool, device=H.device))
        return cls(**{k: b[k] for k in INPUTS if k not in OPTIONAL_INPUTS}, R=R, R_mask=R_mask)


def prediction_steps(cfg: ATLASConfig, steps: int | None) -> int:
    """The frames a rollout predicts: `steps`, or T_pred for None (ValueError outside 1..T_pred)."""
    steps = cfg.pred if steps is None else steps
    if not 1 <= steps <= cfg.pred:
        raise ValueError(f"steps must be in 1..{cfg.pred}, got {steps}")
    return steps


def sinusoidal_encoding(length: int, d: int) -> Tensor:
    """(length, d) sinusoidal positional encoding (Vaswani et al. 2017)."""
    pos = torch.arange(length, dtype=torch.float32)[:, None]
    div = torch.exp(torch.arange(0, d, 2, dtype=torch.float32) * (-math.log(10000.0) / d))
    pe = torch.zeros(length, d)
    pe[:, 0::2] = torch.sin(pos * div)
    pe[:, 1::2] = torch.cos(pos * div)[:, : d // 2]
    return pe


def tgxa_bias_init(heads: int, length: int, lag: float, width: float, amplitude: float) -> Tensor:
    """(heads, length, length) bias: amplitude · exp(−((i − j) − lag)² / (2 width²))."""
    i = torch.arange(length, dtype=torch.float32)[:, None]
    j = torch.arange(length, dtype=torch.float32)[None, :]
    b = amplitude * torch.exp(-(((i - j) - lag) ** 2) / (2 * width**2))
    return b.expand(heads, length, length).clone()


def _safe_padding(pad: Tensor | None) -> tuple[Tensor | None, Tensor | None]:
    """Key padding mask (True = ignore) with fully padded rows unmasked, and the rows' validity."""
    if pad is None:
        return None, None
    any_valid = (~pad).any(-1)
    return pad & any_valid[:, None], any_valid


class Attention(nn.Module):
    """Multi-head attention with quantisable nn.Linear projections, an optional additive bias per
    head, key padding and a key/value cache for incremental decoding.

    Self-attention (`fused=True`) has one (d → 3d) projection stacked q, k, v — the layout of
    nn.MultiheadAttention's in_proj — so a token costs one matrix product; cross-attention has q
    (d → d) for the queries and kv (d → 2d) for the memory, which is projected once per sequence.
    Hand-written (not nn.MultiheadAttention) because its packed in_proj is a bare parameter that
    dynamic int8 quantisation cannot reach, and it cannot take keys and values already projected
    (the KV cache, the decoder's memory projected once).
    """

    def __init__(self, d: int, heads: int, dropout: float, fused: bool) -> None:
        super().__init__()
        self.h, self.dk = heads, d // heads
        if fused:
            self.qkv = nn.Linear(d, 3 * d)
        else:
            self.q, self.kv = nn.Linear(d, d), nn.Linear(d, 2 * d)
        self.o = nn.Linear(d, d)
        self.dropout = dropout

    def _heads(self, x: Tensor, n: int) -> tuple[Tensor, ...]:
        """(B, T, n·d) → n tensors (B, h, T, dk)."""
        B, T, _ = x.shape
        return x.view(B, T, n, self.h, self.dk).permute(2, 0, 3, 1, 4).unbind(0)

    def project(self, x: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Self-attention q, k, v (B, h, T, dk) of x (B, T, d)."""
        return self._heads(self.qkv(x), 3)  # type: ignore[return-value]

    def queries(self, x: Tensor) -> Tensor:
        """Cross-attention queries (B, h, T, dk) of x (B, T, d)."""
        return self._heads(self.q(x), 1)[0]

    def keys_values(self, m: Tensor) -> tuple[Tensor, Tensor]:
        """Cross-attention keys and values (B, h, S, dk) of the memory m (B, S, d)."""
        return self._heads(self.kv(m), 2)  # type: ignore[return-value]

    def attend(
        self,
        q: Tensor,
        k: Tensor,
        v: Tensor,
        *,
        bias: Tensor | None = None,
        pad: Tensor | None = None,
        causal: bool = False,
    ) -> Tensor:
        """q (B, h, T, dk) against k, v (B, h, S, dk) → (B, T, d); bias (h, T, S); pad (B, S)."""
        mask = None
        if bias is not None or pad is not None:
            B, T, S = q.shape[0], q.shape[2], k.shape[2]
            mask = torch.zeros(B, 1, T, S, dtype=q.dtype, device=q.device)
            if bias is not None:
                mask = mask + bias[None]
            if pad is not None:
                mask = mask.masked_fill(pad[:, None, None, :], _NEG)
        p = self.dropout if self.training else 0.0
        out = F.scaled_dot_product_attention(q, k, v, attn_mask=mask, dropout_p=p, is_causal=causal)
        B, _, T, _ = out.shape
        return self.o(out.transpose(1, 2).reshape(B, T, self.h * self.dk))


def feed_forward(cfg: ATLASConfig) -> nn.Sequential:
    """Linear(d, ff_mult·d) → GELU → dropout → Linear(ff_mult·d, d)."""
    d = cfg.d_model
    return nn.Sequential(
        nn.Linear(d, cfg.ff_mult * d),
        nn.GELU(),
        nn.Dropout(cfg.dropout),
        nn.Linear(cfg.ff_mult * d, d),
    )


class EncoderLayer(nn.Module):
    """Pre-LN Transformer encoder layer, x + SA(LN(x)), then x + FF(LN(x)): the computation of
    nn.TransformerEncoderLayer(norm_first=True, activation="gelu"), with `Attention` so that
    every projection is an nn.Linear (see `Attention`)."""

    def __init__(self, cfg: ATLASConfig) -> None:
        super().__init__()
        d = cfg.d_model
        self.n1, self.n2 = nn.LayerNorm(d), nn.LayerNorm(d)
        self.self_attn = Attention(d, cfg.heads, cfg.dropout, fused=True)
        self.ff = feed_forward(cfg)
        self.drop = nn.Dropout(cfg.dropout)

    def forward(self, x: Tensor, pad: Tensor | None = None) -> Tensor:
        """x (B, T, d); pad (B, T) True = ignore (no row fully padded)."""
        x = x + self.drop(self.self_attn.attend(*self.self_attn.project(self.n1(x)), pad=pad))
        return x + self.drop(self.ff(self.n2(x)))


class ModalityEncoder(nn.Module):
    pe: Tensor  # (T_obs, d) buffer
    """Positional encoding + `encoder_layers` Pre-LN encoder layers + a final LayerNorm over
    already embedded tokens (B, T, d)."""

    def __init__(self, cfg: ATLASConfig) -> None:
        super().__init__()
        self.layers = nn.ModuleList(EncoderLayer(cfg) for _ in range(cfg.encoder_layers))
        self.norm = nn.LayerNorm(cfg.d_model)
        self.register_buffer("pe", sinusoidal_encoding(cfg.obs, cfg.d_model), persistent=False)

    def forward(self, tokens: Tensor, pad: Tensor | None = None) -> Tensor:
        pad, _ = _safe_padding(pad)
        x = tokens + self.pe[: tokens.shape[1]]
        for layer in self.layers:
            x = layer(x, pad)
        return self.norm(x)


class CrossAttentionFusion(nn.Module):
    """E + Attn(LN(E), LN(M)): CXA, or TGXA with a learned (heads, T, T) temporal bias."""

    def __init__(self, cfg: ATLASConfig, temporal_bias: bool = False) -> None:
        super().__init__()
        d = cfg.d_model
        self.nq, self.nkv = nn.LayerNorm(d), nn.LayerNorm(d)
        self.attn = Attention(d, cfg.heads, cfg.dropout, fused=False)
        self.drop = nn.Dropout(cfg.dropout)
        self.bias = (
            nn.Parameter(
                tgxa_bias_init(cfg.heads, cfg.obs, cfg.tgxa_lag, cfg.tgxa_width, cfg.tgxa_amplitude)
            )
            if temporal_bias
            else None
        )

    def forward(self, E: Tensor, M: Tensor, pad: Tensor | None = None) -> Tensor:
        pad, any_valid = _safe_padding(pad)
        k, v = self.attn.keys_values(self.nkv(M))
        bias = None if self.bias is None else self.bias[:, : E.shape[1], : M.shape[1]]
        out = self.attn.attend(self.attn.queries(self.nq(E)), k, v, bias=bias, pad=pad)
        if any_valid is not None:  # nothing to attend to: leave E unchanged
            out = out * any_valid[:, None, None].to(out.dtype)
        return E + self.drop(out)


class DecoderLayer(nn.Module):
    """Pre-LN decoder layer. Hand-written because nn.TransformerDecoder has no incremental
    (KV-cached) decoding."""

    def __init__(self, cfg: ATLASConfig) -> None:
        super().__init__()
        d = cfg.d_model
        self.n1, self.n2, self.n3 = nn.LayerNorm(d), nn.LayerNorm(d), nn.LayerNorm(d)
        self.self_attn = Attention(d, cfg.heads, cfg.dropout, fused=True)
        self.cross_attn = Attention(d, cfg.heads, cfg.dropout, fused=False)
        self.ff = feed_forward(cfg)
        self.drop = nn.Dropout(cfg.dropout)

    def forward(
        self,
        x: Tensor,
        memory_kv: tuple[Tensor, Tensor],
        cache: dict[str, Tensor] | None = None,
    ) -> Tensor:
        """x (B, L, d): the whole prefix (cache None, causal) or the newest token(s) (cache)."""
        q, k, v = self.self_attn.project(self.n1(x))
        if cache is not None:
            if "k" in cache:
                k = torch.cat([cache["k"], k], 2)
                v = torch.cat([cache["v"], v], 2)
            cache["k"], cache["v"] = k, v
            causal = x.shape[1] > 1 and k.shape[2] == x.shape[1]
        else:
            causal = True
        return self._attend(x, q, k, v, causal, memory_kv)

    def _attend(
        self,
        x: Tensor,
        q: Tensor,
        k: Tensor,
        v: Tensor,
        causal: bool,
        memory_kv: tuple[Tensor, Tensor],
    ) -> Tensor:
        x = x + self.drop(self.self_attn.attend(q, k, v, causal=causal))
        x = x + self.drop(self.cross_attn.attend(self.cross_attn.queries(self.n2(x)), *memory_kv))
        return x + self.drop(self.ff(self.n3(x)))

    def step(
        self, x: Tensor, memory_kv: tuple[Tensor, Tensor], k_cache: Tensor, v_cache: Tensor
    ) -> tuple[Tensor, Tensor, Tensor]:
        """One new token x (B, 1, d) after the cached keys / values (B, h, S, dk): the output and
        the caches with the token's appended. `forward` with a filled cache, without its dict
        and Python branches, so that it traces (`ATLAS.rollout(traced=True)`)."""
        q, k, v = self.self_attn.project(self.n1(x))
        k, v = torch.cat([k_cache, k], 2), torch.cat([v_cache, v], 2)
        return self._attend(x, q, k, v, False, memory_kv), k, v


class _DecoderStep(nn.Module):
    """Decoder steps 2..T_pred of `ATLAS.rollout` as one traceable call: (token, the token before
    it, the step's positional encoding, every layer's k / v cache, then every layer's memory k / v)
    → (prediction, the caches grown by one)."""

    def __init__(self, model: ATLAS) -> None:
        super().__init__()
        self.m = model

    def forward(self, tok: Tensor, before: Tensor, pe: Tensor, *kv: Tensor) -> tuple[Tensor, ...]:
        m = self.m
        n = len(kv) // 4
        x = m.embed_out(tok) + pe
        grown: list[Tensor] = []
        for i, layer in enumerate(m._decoder_layers()):
            x, k, v = layer.step(
                x, (kv[2 * n + 2 * i], kv[2 * n + 2 * i + 1]), kv[2 * i], kv[2 * i + 1]
            )
            grown += [k, v]
        return (m._residual(tok, before, m.head(m.final_norm(x))), *grown)


# nn.TransformerEncoderLayer's parameter names → EncoderLayer's (same tensors, same layout).
_LEGACY_ENCODER = {
    "self_attn.in_proj_weight": "self_attn.qkv.weight",
    "self_attn.in_proj_bias": "self_attn.qkv.bias",
    "self_attn.out_proj.weight": "self_attn.o.weight",
    "self_attn.out_proj.bias": "self_attn.o.bias",
    "linear1.weight": "ff.0.weight",
    "linear1.bias": "ff.0.bias",
    "linear2.weight": "ff.3.weight",
    "linear2.bias": "ff.3.bias",
    "norm1.weight": "n1.weight",
    "norm1.bias": "n1.bias",
    "norm2.weight": "n2.weight",
    "norm2.bias": "n2.bias",
}
_LEGACY_ENC_KEY = re.compile(r"^(.*enc_[a-z]+)\.encoder\.(?:layers\.(\d+)\.)?(.+)$")
_LEGACY_QKV_KEY = re.compile(r"^(.*)\.([qkv])\.(weight|bias)$")


def upgrade_state_dict(state: Mapping[str, Tensor]) -> dict[str, Tensor]:
    """Today's parameter names for a state dict saved before the encoders and the attention
    projections were fused (encoders as nn.TransformerEncoder; separate q, k, v projections).
    The computation is unchanged, so old runs predict exactly as before; current state dicts
    pass through as they are. `ATLAS.load_state_dict` applies it."""
    renamed: dict[str, Tensor] = {}
    for key, value in state.items():
        m = _LEGACY_ENC_KEY.match(key)
        if m is None:
            renamed[key] = value
        elif m[2] is None:  # the encoder's final norm
            renamed[f"{m[1]}.{m[3]}"] = value
        else:
            renamed[f"{m[1]}.layers.{m[2]}.{_LEGACY_ENCODER.get(m[3], m[3])}"] = value
    out: dict[str, Tensor] = {}
    for key, value in renamed.items():
        m = _LEGACY_QKV_KEY.match(key)
        if m is None:
            out[key] = value
            continue
        base, proj, leaf = m[1], m[2], m[3]
        if base.endswith("self_attn"):  # decoder self-attention: one stacked q, k, v
            if proj == "q":
                parts = [renamed[f"{base}.{p}.{leaf}"] for p in "qkv"]
                out[f"{base}.qkv.{leaf}"] = torch.cat(parts)
        elif proj == "q":  # cross-attention: q stays, k and v are stacked
            out[key] = value
        elif proj == "k":
            out[f"{base}.kv.{leaf}"] = torch.cat([value, renamed[f"{base}.v.{leaf}"]])
    return out


def _upgrade_hook(module: nn.Module, state: dict[str, Tensor], prefix: str, *_: object) -> None:
    if not any(k.startswith(prefix) and (".encoder." in k or ".k." in k) for k in state):
        return
    mine = {k[len(prefix) :]: state.pop(k) for k in list(state) if k.startswith(prefix)}
    state.update({prefix + k: v for k, v in upgrade_state_dict(mine).items()})


class ATLAS(nn.Module):
    """The ATLAS model (see the module docstring). Batch dict keys: H, P, P_mask, C, C_mask, G,
    G_mask (unused streams may be absent)."""

    # buffers (register_buffer in __init__)
    pe_dec: Tensor
    target_mean: Tensor
    target_std: Tensor
    ego_mean: Tensor
    ego_std: Tensor

    def __init__(self, cfg: ATLASConfig) -> None:
        super().__init__()
        self.cfg = cfg
        d = cfg.d_model
        self.embed_h = nn.Linear(cfg.ego_features, d)
        self.enc_h = ModalityEncoder(cfg)
        if cfg.use_social:
            self.embed_p = nn.Linear(cfg.person_features, d)
            self.empty_p = nn.Parameter(torch.zeros(d))
            self.enc_p = ModalityEncoder(cfg)
            self.fuse_p = CrossAttentionFusion(cfg)
        if cfg.use_scene:
            self.embed_c = nn.Linear(cfg.scene_features, d)
            self.empty_c = nn.Parameter(torch.zeros(d))
            self.enc_c = ModalityEncoder(cfg)
            self.fuse_c = CrossAttentionFusion(cfg)
        if cfg.use_gaze:
            self.embed_g = nn.Linear(cfg.gaze_features, d)
            self.enc_g = ModalityEncoder(cfg)
            self.fuse_g = CrossAttentionFusion(cfg, temporal_bias=cfg.gaze_fusion == "tgxa")
        if cfg.use_robot:
            self.embed_r = nn.Linear(cfg.robot_features, d)
            self.empty_r = nn.Parameter(torch.zeros(d))
            self.enc_r = ModalityEncoder(cfg)
            self.fuse_r = CrossAttentionFusion(cfg)
        self.memory_norm = nn.LayerNorm(d)
        k, f = cfg.frames_per_token, cfg.output_features
        self.embed_out = nn.Linear(k * f, d)
        self.decoder = nn.ModuleList(DecoderLayer(cfg) for _ in range(cfg.decoder_layers))
        self.final_norm = nn.LayerNorm(d)
        self.head = nn.Sequential(nn.Linear(d, d), nn.GELU(), nn.Linear(d, k * f))
        if cfg.residual_output != "none":  # start as the residual's prior (see the config)
            last = self.head[-1]
            assert isinstance(last, nn.Linear)
            nn.init.zeros_(last.weight)
            nn.init.zeros_(last.bias)
        self.register_buffer("pe_dec", sinusoidal_encoding(cfg.pred // k, d), persistent=False)
        # The decoder starts from the last observed pose, the origin of the target frame; the
        # statistics that map it (and the last displacement) to normalised units are buffers set
        # from the training split.
        self.register_buffer("target_mean", torch.zeros(f))
        self.register_buffer("target_std", torch.ones(f))
        self.register_buffer("ego_mean", torch.zeros(cfg.ego_features))
        self.register_buffer("ego_std", torch.ones(cfg.ego_features))
        self.register_load_state_dict_pre_hook(_upgrade_hook)  # runs saved by older versions

    def set_normalisation(
        self, target_mean: Tensor, target_std: Tensor, ego_mean: Tensor, ego_std: Tensor
    ) -> None:
        """The training split's statistics of the target and of H (normalised = (x − μ)/σ)."""
        for name, v in (
            ("target_mean", target_mean),
            ("target_std", target_std),
            ("ego_mean", ego_mean),
            ("ego_std", ego_std),
        ):
            getattr(self, name).copy_(torch.as_tensor(v, dtype=torch.float32))

    @property
    def start(self) -> Tensor:
        """(F,) the origin in normalised units."""
        return -self.target_mean / self.target_std

    def _start_token(self, batch: ATLASBatch) -> Tensor:
        """(B, 1, k·F) the decoder's first token: the last k observed poses, oldest first, in the
        last pose's frame, normalised (k = 1: the origin). H holds the displacements in that
        frame, so the poses are minus their sums back from the last one."""
        k, F_ = self.cfg.frames_per_token, self.cfg.output_features
        n = batch.H.shape[0]
        if k == 1:
            return self.start.expand(n, 1, -1)
        f = min(F_, self.cfg.ego_features)
        d = batch.H[:, -(k - 1) :, :f] * self.ego_std[:f] + self.ego_mean[:f]  # (B, k−1, f)
        back = -torch.flip(torch.cumsum(torch.flip(d, [1]), 1), [1])  # poses T−k .. T−2
        poses = torch.zeros(n, k, F_, dtype=d.dtype, device=d.device)
        poses[:, :-1, :f] = back
        return ((poses - self.target_mean) / self.target_std).reshape(n, 1, k * F_)

    def _before_start(self, batch: ATLASBatch) -> Tensor:
        """(B, 1, F) the pose one frame before the last observed one, normalised: minus the last
        displacement (H is in the last pose's frame)."""
        f = min(self.cfg.output_features, self.cfg.ego_features)
        d = batch.H[:, -1, :f] * self.ego_std[:f] + self.ego_mean[:f]
        prev = torch.zeros(d.shape[0], self.cfg.output_features, dtype=d.dtype, device=d.device)
        prev[:, :f] = -d
        return ((prev - self.target_mean) / self.target_std)[:, None]

    # ------------------------------------------------------------------ encoder
    def encode(self, batch: ATLASBatch | Mapping[str, Tensor]) -> Tensor:
        """Fused memory E (B, T_obs, d)."""
        cfg = self.cfg
        batch = ATLASBatch.of(batch)
        E = self.enc_h(self.embed_h(batch.H))
        if cfg.use_social:
            m = batch.P_mask.to(E.dtype)  # (B, T, M)
            per = self.embed_p(batch.P)  # (B, T, M, d)
            n = m.sum(-1, keepdim=True)
            pooled = (per * m[..., None]).sum(2) / n.clamp(min=1)
            tok = torch.where(n > 0, pooled, self.empty_p.expand_as(pooled))
            E = self.fuse_p(E, self.enc_p(tok))
        if cfg.use_scene:
            ok = batch.C_mask[..., None]
            emb = self.embed_c(batch.C)
            tok = torch.where(ok, emb, self.empty_c.expand_as(emb))
            E = self.fuse_c(E, self.enc_c(tok))
        if cfg.use_gaze:
            pad = ~batch.G_mask
            E = self.fuse_g(E, self.enc_g(self.embed_g(batch.G), pad), pad)
        if cfg.use_robot:
            ok = batch.R_mask[..., None]
            emb = self.embed_r(batch.R)
            E = self.fuse_r(E, self.enc_r(torch.where(ok, emb, self.empty_r.expand_as(emb))))
        return self.memory_norm(E)

    def _memory_kv(self, E: Tensor) -> list[tuple[Tensor, Tensor]]:
        return [layer.cross_attn.keys_values(E) for layer in self._decoder_layers()]

    def _decoder_layers(self) -> list[DecoderLayer]:
        return [layer for layer in self.decoder if isinstance(layer, DecoderLayer)]

    def _decode(
        self,
        tokens: Tensor,
        before: Tensor,
        mem: list[tuple[Tensor, Tensor]],
        offset: int,
        caches: list[dict[str, Tensor]] | None,
    ) -> Tensor:
        """tokens (B, L, k·F): the frames before the ones predicted; before (B, L, F): the frame
        before each token's last one (used when k = 1); → (B, L, k·F)."""
        x = self.embed_out(tokens) + self.pe_dec[offset : offset + tokens.shape[1]]
        for i, layer in enumerate(self.decoder):
            x = layer(x, mem[i], None if caches is None else caches[i])
        return self._residual(tokens, before, self.head(self.final_norm(x)))

    def _residual(self, tokens: Tensor, before: Tensor, y: Tensor) -> Tensor:
        """The k frames after each token's last frame ĥ (B, L, k·F) from the MLP's y: position,
        ĥ + y_i; velocity, ĥ + (i + 1)(ĥ − ĥ_prev) + y_i (constant-velocity prior); none, y."""
        k, F_ = self.cfg.frames_per_token, self.cfg.output_features
        if self.cfg.residual_output == "none":
            return y
        last = tokens[..., -F_:]
        if self.cfg.residual_output == "position":
            return last.repeat(1, 1, k) + y
        if k == 1:
            return 2 * tokens - before + y
        prev = tokens[..., -2 * F_ : -F_]
        i = torch.arange(1, k + 1, dtype=y.dtype, device=y.device).repeat_interleave(F_)
        return last.repeat(1, 1, k) + i * (last - prev).repeat(1, 1, k) + y

    def _frames(self, chunks: Tensor) -> Tensor:
        """(B, L, k·F) → (B, L·k, F)."""
        return chunks.reshape(chunks.shape[0], -1, self.cfg.output_features)

    # ------------------------------------------------------------------ entry points
    def forward(self, batch: ATLASBatch | Mapping[str, Tensor], target: Tensor) -> Tensor:
        """Teacher-forced prediction (B, T_pred, 3) of the normalised target (B, T_pred, 3)."""
        batch = ATLASBatch.of(batch)
        E = self.encode(batch)
        k, F_ = self.cfg.frames_per_token, self.cfg.output_features
        chunks = target.reshape(target.shape[0], -1, k * F_)
        tokens = torch.cat([self._start_token(batch), chunks[:, :-1]], 1)
        before = torch.cat([self._before_start(batch), tokens[:, :-1, -F_:]], 1)
        return self._frames(self._decode(tokens, before, self._memory_kv(E), 0, None))

    @torch.no_grad()
    def generate(
        self,
        batch: ATLASBatch | Mapping[str, Tensor],
        steps: int | None = None,
        use_cache: bool = True,
        traced: bool = False,
    ) -> Tensor:
        """Autoregressive prediction (B, steps, 3), normalised (steps ≤ T_pred).

        traced: steps 2..T through a TorchScript trace of one decoder step (`_DecoderStep`): the
        same operators on the same tensors, so the same numbers, without the Python between
        them, which is most of a small model's CPU time (benchmarks/atlas.py). Traced on first
        use per device (about 0.4 s for d = 64; the trace takes any batch size) and kept
        (`clear_traces()` after changing the weights); eval mode only. Hand-made rather than
        torch.compile: the decoder loop grows its caches every step, and compiling it took over
        a minute for 15 % (README)."""
        if traced and use_cache and not self.training:
            return self._traced_rollout(ATLASBatch.of(batch), self._steps(steps))
        return self.rollout(batch, steps, use_cache)

    def clear_traces(self) -> None:
        """Forget the traced decoder steps (after loading weights or moving the model)."""
        self.__dict__["_traces"] = {}

    def _steps(self, steps: int | None) -> int:
        return prediction_steps(self.cfg, steps)

    def _prelude(self, batch: ATLASBatch) -> tuple[list[tuple[Tensor, Tensor]], Tensor, Tensor]:
        """What every rollout starts from: the decoder layers' memory keys / values, the start
        token (B, 1, k·F) and the frame before its last one (B, 1, F)."""
        E = self.encode(batch)
        return self._memory_kv(E), self._start_token(batch), self._before_start(batch)

    def _tokens(self, steps: int) -> int:
        """Decoder calls for `steps` frames."""
        return -(-steps // self.cfg.frames_per_token)

    def _traced_rollout(self, batch: ATLASBatch, steps: int) -> Tensor:
        F_ = self.cfg.output_features
        mem, before, prior = self._prelude(batch)
        caches: list[dict[str, Tensor]] = [{} for _ in self.decoder]
        tok = self._decode(before, prior, mem, 0, caches)[:, -1:]
        outs = [tok]
        kv = [t for c in caches for t in (c["k"], c["v"])]
        flat_mem = [t for pair in mem for t in pair]
        if self._tokens(steps) > 1:
            traces = self.__dict__.setdefault("_traces", {})
            key = str(tok.device)
            if key not in traces:
                example = (tok, before[..., -F_:], self.pe_dec[1:2], *kv, *flat_mem)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # TorchScript's deprecation notices
                    traces[key] = torch.jit.trace(_DecoderStep(self), example, check_trace=False)
            step = traces[key]
            for t in range(1, self._tokens(steps)):
                res = step(tok, before[..., -F_:], self.pe_dec[t : t + 1], *kv, *flat_mem)
                before, tok, kv = tok, res[0], list(res[1:])
                outs.append(tok)
        return self._frames(torch.cat(outs, 1))[:, :steps]

    def rollout(
        self,
        batch: ATLASBatch | Mapping[str, Tensor],
        steps: int | None = None,
        use_cache: bool = True,
    ) -> Tensor:
        """`generate` with autograd (free-running training: the decoder is fed its own outputs,
        so training sees the inputs inference will see)."""
        steps = self._steps(steps)
        F_ = self.cfg.output_features
        mem, tokens, prior = self._prelude(ATLASBatch.of(batch))
        outs = []
        caches: list[dict[str, Tensor]] | None = [{} for _ in self.decoder] if use_cache else None
        for t in range(self._tokens(steps)):
            if use_cache:
                bef = prior if t == 0 else tokens[:, -2:-1, -F_:]
                y = self._decode(tokens[:, -1:], bef, mem, t, caches)[:, -1:]
            else:
                before = torch.cat([prior, tokens[:, :-1, -F_:]], 1)
                y = self._decode(tokens, before, mem, 0, None)[:, -1:]
            outs.append(y)
            tokens = torch.cat([tokens, y], 1)
        return self._frames(torch.cat(outs, 1))[:, :steps]


class SceneAutoencoder(nn.Module):
    """Convolutional autoencoder of one-hot segmentation maps (classes, height, width) → code.

    Three stride-2 convolutions (16, 32, 64 channels) and a linear layer to `code` features; the
    decoder mirrors it with transposed convolutions to per-pixel class logits. Maps of another
    size are resized (nearest) to (height, width), which must be multiples of 8.
    """

    def __init__(
        self, classes: int = CLASSES, height: int = 48, width: int = 64, code: int = 32
    ) -> None:
        super().__init__()
        if height % 8 or width % 8:
            raise ValueError(f"height and width must be multiples of 8, got {height}×{width}")
        self.classes, self.height, self.width, self.code = classes, height, width, code
        flat = 64 * (height // 8) * (width // 8)
        self.enc = nn.Sequential(
            nn.Conv2d(classes, 16, 3, 2, 1),
            nn.ReLU(),
            nn.Conv2d(16, 32, 3, 2, 1),
            nn.ReLU(),
            nn.Conv2d(32, 64, 3, 2, 1),
            nn.ReLU(),
            nn.Flatten(),
            nn.Linear(flat, code),
        )
        self.dec_in = nn.Linear(code, flat)
        self.dec = nn.Sequential(
            nn.ReLU(),
            nn.ConvTranspose2d(64, 32, 4, 2, 1),
            nn.ReLU(),
            nn.ConvTranspose2d(32, 16, 4, 2, 1),
            nn.ReLU(),
            nn.ConvTranspose2d(16, classes, 4, 2, 1),
        )

    def one_hot(self, seg: Tensor) -> Tensor:
        """(N, H, W) integer class map (`xrdt.data.segmentation`) → (N, classes, height, width)
        float. An autoencoder trained before the robot class sees a robot as an obstacle."""
        seg = seg.long()
        if seg.ndim != 3:
            raise ValueError(f"segmentation must be (N, H, W), got {tuple(seg.shape)}")
        if self.classes <= ROBOT:
            seg = torch.where(seg == ROBOT, OBSTACLE, seg)
        if int(seg.max()) >= self.classes or int(seg.min()) < 0:
            raise ValueError(
                f"segmentation classes must be in 0..{self.classes - 1} "
                f"({', '.join(NAMES[: self.classes])}), got {int(seg.min())}..{int(seg.max())}"
            )
        x = F.one_hot(seg, self.classes).permute(0, 3, 1, 2).float()
        if x.shape[-2:] != (self.height, self.width):
            x = F.interpolate(x, size=(self.height, self.width), mode="nearest")
        return x

    def encode(self, seg: Tensor) -> Tensor:
        """(N, H, W) class map → (N, code)."""
        return self.enc(self.one_hot(seg))

    def forward(self, seg: Tensor) -> Tensor:
        """Class logits (N, classes, height, width)."""
        z = self.encode(seg)
        h = self.dec_in(z).view(-1, 64, self.height // 8, self.width // 8)
        return self.dec(h)


def quantize_int8(model: ATLAS) -> ATLAS:
    """A copy of `model` with every nn.Linear dynamically quantised to int8 (per output channel
    weights, activations quantised per call) for CPU inference; `model` is left as it is.

    All projections — encoders, fusion, decoder and output MLP — are nn.Linear (see `Attention`),
    so all of them are quantised; the positions change by a few centimetres (benchmarks/atlas.py
    measures it). CPU only: quantised kernels (fbgemm) do not run on CUDA.
    """
    if any(p.device.type != "cpu" for p in model.parameters()):
        raise ValueError("int8 quantisation runs on the CPU only; move the model to 'cpu' first")
    import copy

    try:  # eager-mode dynamic quantisation, deprecated in favour of torchao but still the one
        # with fast small-batch CPU kernels; fail clearly if a future torch drops it
        from torch.ao.quantization import per_channel_dynamic_qconfig, quantize_dynamic
    except ImportError as e:  # pragma: no cover - depends on the torch version
        raise RuntimeError(f"this torch ({torch.__version__}) has no quantize_dynamic") from e
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=DeprecationWarning)
        warnings.filterwarnings("ignore", message=".*quantize_per_channel.*")
        warnings.filterwarnings("ignore", message=".*deprecated.*")
        traces = model.__dict__.pop("_traces", None)  # the float model's, not the copy's
        try:
            q = quantize_dynamic(
                copy.deepcopy(model).eval(),
                {nn.Linear: per_channel_dynamic_qconfig},
                dtype=torch.qint8,
            )
        finally:
            if traces is not None:
                model.__dict__["_traces"] = traces
    return q
