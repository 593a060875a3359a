"""ATLAS on ONNX Runtime: `ATLAS.generate` as two ONNX graphs run by onnxruntime (extra `onnx`).

`OnnxATLAS(model)` exports a snapshot of a trained model as
* the prelude: the normalised inputs → the decoder's start token (B, 1, k·F), the frame before it
  (B, 1, F) and every decoder layer's memory keys / values (encoders and fusion: `ATLAS._prelude`);
* one decoder step (`_DecoderStep`, the graph `generate(traced=True)` traces for TorchScript):
  a token, the token before it, the step's positional encoding and the layers' key / value caches
  (B, heads, S, d/heads; S = 0 at the first step) → the next token and the caches grown by one;
then runs the same loop as `ATLAS._traced_rollout` over them, so it is a drop-in for the model in
`ATLASPredictor` (`backend="onnx"`) and `benchmarks/atlas.py`.

int8 (the default) is onnxruntime's dynamic quantisation of every MatMul (weights per output
channel, activations per call): on a CPU without VNNI its u8 × s8 kernels can saturate, so the
weights keep 7 bits (`reduce_range`, onnxruntime's advice for AVX2), positions within a few cm
of the float model (tests, benchmarks/atlas.py). Why a second runtime at all: with the encoders'
GEMMs at the int8 limit of an AVX2 core, onnxruntime's graph (no Python between operators, its
own int8 GEMM) is what is left to gain on such a CPU (README, "ONNX Runtime").
"""

from __future__ import annotations

import logging
import tempfile
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from xrdt.prediction.atlas.model import (
    ATLAS,
    ROBOT_FEATURES,
    ATLASBatch,
    _DecoderStep,
    prediction_steps,
)

# The prelude's inputs, in the order of ATLASBatch; the exporter drops the ones the model does not
# read (an ablation without gaze has no G), and `generate` feeds only what the graph asks for.
_INPUTS = ("H", "P", "P_mask", "C", "C_mask", "G", "G_mask", "R", "R_mask")


def _onnxruntime() -> Any:
    try:
        import onnxruntime
    except ImportError as e:
        raise ImportError(
            "the ONNX Runtime backend needs the `onnx` extra: pip install 'xrdt[onnx]'"
        ) from e
    return onnxruntime


def onnx_available() -> bool:
    """Whether onnxruntime (and onnx, which its quantiser needs) can be imported."""
    import importlib.util

    return all(importlib.util.find_spec(m) is not None for m in ("onnx", "onnxruntime"))


def onnx_version() -> str:
    """onnxruntime's version."""
    return str(_onnxruntime().__version__)


class _Prelude(nn.Module):
    """`ATLAS._prelude` over plain tensors (what the ONNX exporter traces)."""

    def __init__(self, model: ATLAS) -> None:
        super().__init__()
        self.m = model

    def forward(self, *inputs: Tensor) -> tuple[Tensor, ...]:
        batch = ATLASBatch(**dict(zip(_INPUTS, inputs, strict=True)))
        mem, start, before = self.m._prelude(batch)
        return (start, before, *[t for pair in mem for t in pair])


class OnnxATLAS:
    """A trained ATLAS run by onnxruntime on the CPU (see the module docstring).

    model: the ATLAS to export (left as it is; later changes to its weights are not seen);
    int8: dynamic int8 quantisation (else float32, the same numbers as torch to float rounding);
    threads: onnxruntime's intra-op threads (None: torch's current `get_num_threads()`).
    """

    def __init__(self, model: ATLAS, int8: bool = True, threads: int | None = None) -> None:
        if any(p.device.type != "cpu" for p in model.parameters()):
            raise ValueError("the ONNX Runtime backend runs on the CPU; move the model to 'cpu'")
        ort = _onnxruntime()
        self.cfg, self.int8 = model.cfg, int8
        self.pe_dec = model.pe_dec.detach().numpy().astype(np.float32)  # (T_pred/k, d)
        self.layers = len(model._decoder_layers())
        self.dk = model.cfg.d_model // model.cfg.heads
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads or torch.get_num_threads()
        opts.inter_op_num_threads = 1
        # Its worker threads otherwise spin between calls and take the core the decoder loop's
        # Python needs: on 2 cores, 2 threads took 91 ms a batch-4 call spinning, 43 ms not.
        opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
        opts.log_severity_level = 3  # errors only: its optimiser's notes are not the user's
        with tempfile.TemporaryDirectory(prefix="xrdt-onnx-") as tmp:
            pre, step = _export(model, Path(tmp), int8)
            providers = ["CPUExecutionProvider"]
            self.prelude = ort.InferenceSession(pre.read_bytes(), opts, providers=providers)
            self.step = ort.InferenceSession(step.read_bytes(), opts, providers=providers)
        self._pre_in = [i.name for i in self.prelude.get_inputs()]
        self._step_in = [i.name for i in self.step.get_inputs()]

    def generate(
        self,
        batch: ATLASBatch | Mapping[str, Tensor],
        steps: int | None = None,
        use_cache: bool = True,
        traced: bool = False,
    ) -> Tensor:
        """`ATLAS.generate`: (B, steps, 3) normalised (use_cache and traced are accepted for the
        same signature; this is always the cached rollout)."""
        steps = prediction_steps(self.cfg, steps)
        b = ATLASBatch.of(batch)
        arrays = {n: getattr(b, n).detach().cpu().numpy() for n in _INPUTS}
        out = self.prelude.run(None, {n: arrays[n] for n in self._pre_in})
        tok, before, mem = out[0], out[1], out[2:]
        n, F_ = tok.shape[0], self.cfg.output_features
        kv = [np.zeros((n, self.cfg.heads, 0, self.dk), np.float32)] * (2 * self.layers)
        feeds = {f"mem{i}": m for i, m in enumerate(mem)}
        toks = []
        for t in range(-(-steps // self.cfg.frames_per_token)):
            feeds.update(tok=tok, before=before[..., -F_:], pe=self.pe_dec[t : t + 1])
            feeds.update((f"kv{i}", c) for i, c in enumerate(kv))
            res = self.step.run(None, {k: feeds[k] for k in self._step_in})
            before, tok, kv = tok, res[0], res[1:]
            toks.append(tok)
        frames = np.concatenate(toks, 1).reshape(n, -1, F_)[:, :steps]
        return torch.from_numpy(np.ascontiguousarray(frames))


_CACHE: dict[tuple[str, bool, int], OnnxATLAS] = {}
_CACHE_SIZE = 4


def cached_onnx(model: ATLAS, int8: bool = True, threads: int | None = None) -> OnnxATLAS:
    """`OnnxATLAS(model, int8, threads)`, exported once per process for the same weights: a
    bench builds a predictor per trial, and exporting takes seconds (hashing the weights, a few
    ms at d = 64). Keeps the last few; their sessions are shared, which onnxruntime allows."""
    import hashlib

    h = hashlib.sha1(model.cfg.model_dump_json().encode())
    for name, t in sorted(model.state_dict().items()):
        h.update(name.encode())
        h.update(t.detach().cpu().contiguous().numpy().tobytes())
    key = (h.hexdigest(), int8, threads or torch.get_num_threads())
    if key not in _CACHE:
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = OnnxATLAS(model, int8=int8, threads=key[2])
    return _CACHE[key]


def _export(model: ATLAS, folder: Path, int8: bool) -> tuple[Path, Path]:
    """The prelude and step graphs of `model` in `folder` (quantised when int8)."""
    cfg = model.cfg
    was_training = model.training
    model.eval()
    try:
        n, T = 2, cfg.obs
        example = ATLASBatch(
            H=torch.zeros(n, T, cfg.ego_features),
            P=torch.zeros(n, T, 2, cfg.person_features),
            P_mask=torch.ones(n, T, 2, dtype=torch.bool),
            C=torch.zeros(n, T, cfg.scene_features),
            C_mask=torch.ones(n, T, dtype=torch.bool),
            G=torch.zeros(n, T, 2),
            G_mask=torch.ones(n, T, dtype=torch.bool),
            R=torch.zeros(n, T, ROBOT_FEATURES),
            R_mask=torch.ones(n, T, dtype=torch.bool),
        )
        inputs = tuple(getattr(example, k) for k in _INPUTS)
        layers = len(model._decoder_layers())
        mem_names = [f"mem{i}" for i in range(2 * layers)]
        kv_names = [f"kv{i}" for i in range(2 * layers)]
        batch_axis = {0: "batch"}
        people = {**batch_axis, 2: "people"}  # P, P_mask: (B, T, M, ...)
        pre, step = folder / "prelude.onnx", folder / "step.onnx"
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the TorchScript-based exporter's deprecation notice
            prelude = _Prelude(model)
            outs = prelude(*inputs)
            torch.onnx.export(
                prelude,
                inputs,
                str(pre),
                input_names=list(_INPUTS),
                output_names=["start", "before", *mem_names],
                dynamic_axes={
                    **{k: people if k.startswith("P") else batch_axis for k in _INPUTS},
                    **{k: batch_axis for k in ["start", "before", *mem_names]},
                },
                opset_version=17,
                dynamo=False,
            )
            dk = cfg.d_model // cfg.heads
            caches = [torch.zeros(n, cfg.heads, 1, dk) for _ in kv_names]
            step_in = (outs[0], outs[1], model.pe_dec[1:2], *caches, *outs[2:])
            cache_axes = {0: "batch", 2: "cached"}
            torch.onnx.export(
                _DecoderStep(model),
                step_in,
                str(step),
                input_names=["tok", "before", "pe", *kv_names, *mem_names],
                output_names=["next", *[f"grown{i}" for i in range(2 * layers)]],
                dynamic_axes={
                    **{k: batch_axis for k in ["tok", "before", "next", *mem_names]},
                    **{k: cache_axes for k in kv_names},
                    **{f"grown{i}": {0: "batch", 2: "grown"} for i in range(2 * layers)},
                },
                opset_version=17,
                dynamo=False,
            )
    finally:
        model.train(was_training)
    if not int8:
        return pre, step
    from onnxruntime.quantization import QuantType, quantize_dynamic

    out = []
    # Its advice to pre-process (shape inference) is logged on the root logger: drop only the
    # records onnxruntime logs there, not the process's other logging.
    quiet = _NotFrom("onnxruntime")
    logging.getLogger().addFilter(quiet)
    try:
        for path in (pre, step):
            q = path.with_suffix(".int8.onnx")
            quantize_dynamic(
                str(path), str(q), weight_type=QuantType.QInt8, per_channel=True, reduce_range=True
            )
            out.append(q)
    finally:
        logging.getLogger().removeFilter(quiet)
    return out[0], out[1]


class _NotFrom(logging.Filter):
    """Drops the records whose source file lies in a package folder of that name."""

    def __init__(self, package: str) -> None:
        super().__init__()
        self.part = package

    def filter(self, record: logging.LogRecord) -> bool:
        return self.part not in Path(record.pathname).parts
