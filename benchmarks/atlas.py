"""ATLAS inference benchmark: the full d = 512 model predicting 40 frames for a batch of people.

For batches of 1, 4 and 8 people and 1 and 2 CPU threads, times `generate()` (encoders, fusion and
the 40-step autoregressive decoder) four ways:
* eager: the decoder recomputes the whole prefix at every step (no cache);
* KV cache: each decoder layer keeps its keys/values (the default inference path);
* int8: dynamic per-channel int8 quantisation of every nn.Linear (`quantize_int8`: encoders,
  fusion, decoder and output MLP — every projection of ATLAS is an nn.Linear) plus the KV cache,
  with its accuracy change: the largest and mean deviation of the predicted positions from the
  float model (metres, de-normalised with the run's statistics when --run is given);
* int8 + KV, traced: the same with decoder steps 2..40 through a TorchScript trace of one step
  (`generate(traced=True)`, what the live predictor runs on a CPU; the same numbers, checked);
* ONNX Runtime, float32 and int8: the same rollout exported to onnxruntime (`OnnxATLAS`, the
  predictor's `backend="onnx"`; extra `onnx`, skipped with a note without it or with --no-onnx),
  int8 by onnxruntime's dynamic quantisation, with its own deviation from the float model.
On a CUDA machine it also times eager and KV cache on the GPU (float32).

Inputs are real test windows of a session folder when --run and --data are given (the run's
weights and normalisation), otherwise random inputs with random weights (timing does not depend
on the weights; the accuracy change then is in normalised units).

With --profile, the int8 + KV cache call at each batch (first thread count) is also run under
torch.profiler: the operators' own (self) CPU time, the largest of them, and the rest of the
median wall time (Python, dispatch and the profiler-free gaps between operators). The same
model runs 2.5× slower on some CPUs than on others; this breakdown says whether the int8
kernels or the per-call overhead differ (compare the JSON of two machines). It also times one
decoder step's 21 int8 linear layers called in decoder order against each with its weights hot
in cache (`weight_streaming`): whether the step is bound by the kernels or by fetching 11 MB of
weights per step, which the CPU's flags do not say.

    python benchmarks/atlas.py --out out/bench_atlas [--run RUN --data DIR] [--profile]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

from machine import cpu_features, cpu_name  # benchmarks/machine.py, next to this script
from xrdt.prediction.atlas.model import ATLAS, ATLASBatch, ATLASConfig, quantize_int8
from xrdt.prediction.atlas.onnxrt import OnnxATLAS, onnx_available, onnx_version

console = Console()
TARGET_MS_PER_PERSON = 15.0  # at batch 4 on this CPU (the paper: < 5 ms per person on a GPU)


def random_inputs(cfg: ATLASConfig, n: int, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    T, M = cfg.obs, 8
    return {
        "H": torch.randn(n, T, 3, generator=g),
        "P": torch.randn(n, T, M, cfg.person_features, generator=g),
        "P_mask": torch.rand(n, T, M, generator=g) < 0.3,
        "C": torch.randn(n, T, cfg.scene_features, generator=g),
        "C_mask": torch.rand(n, T, generator=g) < 0.95,
        "G": torch.randn(n, T, 2, generator=g),
        "G_mask": torch.rand(n, T, generator=g) < 0.9,
    }


def time_call(fn, reps: int) -> tuple[float, float]:
    fn()  # warm-up
    fn()
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(ts)), float(np.percentile(ts, 90))


def profile_call(fn, wall_ms: float, top: int = 10) -> dict:
    """Operators' self CPU time of one call of `fn` (ms), its largest `top` operators, and the
    part of `wall_ms` (the median unprofiled time) that no operator accounts for."""
    from torch.profiler import ProfilerActivity, profile

    fn()  # warm-up outside the profile
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        fn()
    ev = sorted(prof.key_averages(), key=lambda e: e.self_cpu_time_total, reverse=True)
    ops_ms = sum(e.self_cpu_time_total for e in ev) / 1e3
    return {
        "wall_ms": wall_ms,
        "ops_self_ms": ops_ms,
        "outside_ops_ms": max(wall_ms - ops_ms, 0.0),
        "top": [
            {"op": e.key, "self_ms": e.self_cpu_time_total / 1e3, "calls": e.count}
            for e in ev[:top]
        ],
    }


def _decoder_step_linears(qmodel: ATLAS) -> list[torch.nn.Module]:
    """The quantised linear layers one decoder step calls, in call order (the cross-attention's
    memory projection `kv` runs once per prediction, not per step, and is left out)."""
    mods: list[torch.nn.Module] = [qmodel.embed_out]
    for layer in qmodel._decoder_layers():
        a, c = layer.self_attn, layer.cross_attn
        mods += [a.qkv, a.o, c.q, c.o, layer.ff[0], layer.ff[3]]
    mods += [m for m in qmodel.head.modules() if hasattr(m, "weight") and callable(m.weight)]
    return [m for m in mods if hasattr(m, "weight") and callable(m.weight)]


def weight_streaming(qmodel: ATLAS, batch: int, reps: int = 200) -> dict:
    """Whether one decoder step of the int8 model is bound by its kernels or by fetching its
    weights: the step's linear layers (B, 1, in) called in decoder order ("streamed": each
    layer's weights were last touched a whole step ago, as in `generate`) against each called
    `reps` times in a row ("hot": its weights stay in the core's caches). Streamed ≈ hot: the
    int8 kernels themselves set the speed; streamed ≫ hot: the weights do not stay in cache
    between steps and memory bandwidth sets it (a property of the machine's caches and memory,
    which CPU flags do not show)."""
    mods = _decoder_step_linears(qmodel)
    xs = [torch.randn(batch, 1, m.in_features) for m in mods]
    nbytes = sum(m.weight().numel() for m in mods)  # int8: one byte per weight

    def one_pass() -> None:
        for m, x in zip(mods, xs, strict=True):
            m(x)

    with torch.no_grad():
        one_pass()
        ts = []
        for _ in range(reps // 10):
            t0 = time.perf_counter()
            for _ in range(10):
                one_pass()
            ts.append((time.perf_counter() - t0) / 10 * 1e3)
        streamed = float(np.median(ts))
        hot = 0.0
        for m, x in zip(mods, xs, strict=True):
            m(x)
            t0 = time.perf_counter()
            for _ in range(reps):
                m(x)
            hot += (time.perf_counter() - t0) / reps * 1e3
    return {
        "batch": batch,
        "linears_per_step": len(mods),
        "weights_mb": nbytes / 1e6,
        "streamed_ms_per_step": streamed,
        "hot_ms_per_step": hot,
        "streamed_over_hot": streamed / hot,
        "streamed_gb_per_s": nbytes / (streamed * 1e-3) / 1e9,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("out/bench_atlas"))
    ap.add_argument("--run", type=Path, default=None, help="trained run (d = 512) for weights")
    ap.add_argument("--data", type=Path, default=None, help="session folder for real inputs")
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 4, 8])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--profile", action="store_true", help="operator breakdown of int8 + KV")
    ap.add_argument("--no-onnx", action="store_true", help="leave out the ONNX Runtime rows")
    ap.add_argument(
        "--frames-per-token",
        type=int,
        default=1,
        metavar="K",
        help="random-weight model only: K predicted frames per decoder call (paper 1; "
        "ATLASConfig.frames_per_token)",
    )
    args = ap.parse_args()
    if args.run is not None and args.frames_per_token != 1:
        ap.error("--frames-per-token is the run's own with --run (its config)")

    torch.manual_seed(0)
    norm = None
    if args.run is not None:
        from xrdt.prediction.atlas.run import load_run

        run = load_run(args.run)
        model, cfg, norm = run.model, run.config.model, run.normaliser
    else:
        try:  # the paper's sizes
            cfg = ATLASConfig(frames_per_token=args.frames_per_token)
        except ValueError as e:
            ap.error(str(e))
        model = ATLAS(cfg)
        # The output layer starts at zero ("stand still"): random weights there, so that the
        # int8 deviation below measures something.
        torch.nn.init.normal_(model.head[-1].weight, std=0.02)
    model.eval()
    if cfg.d_model != 512:
        console.print(f"[yellow]note:[/yellow] this run has d = {cfg.d_model}, not 512")
    pool = None
    if args.run is not None and args.data is not None:
        from xrdt.prediction.atlas.data import prepare_sessions

        p = prepare_sessions(
            args.data,
            run.config.model_copy(update={"max_eval_windows": max(args.batches) * 4}),
            autoencoder=run.autoencoder,
            log=lambda _: None,
        )
        pool = p.test
    qmodel = quantize_int8(model)

    def q_generate(b: ATLASBatch | dict[str, torch.Tensor], traced: bool = False) -> torch.Tensor:
        return qmodel.generate(b, use_cache=True, traced=traced)

    onnx = not args.no_onnx and onnx_available()
    onnx_models: dict[tuple[int, bool], OnnxATLAS] = {}

    def ort(threads: int, int8: bool) -> OnnxATLAS:
        # onnxruntime fixes its thread count when a session is made: one export per count
        if (threads, int8) not in onnx_models:
            onnx_models[threads, int8] = OnnxATLAS(model, int8=int8, threads=threads)
        return onnx_models[threads, int8]

    params = sum(p.numel() for p in model.parameters())
    rows = []
    accuracy = {}
    profiles: dict[str, dict] = {}
    for B in args.batches:
        if pool is not None:
            batch, _ = pool.batch(slice(0, B))
        else:
            batch = random_inputs(cfg, B)
        ref = model.generate(batch, use_cache=True)
        q = q_generate(batch)
        scale = norm.std["target"][:2] if norm is not None else np.ones(2)
        unit = "m" if norm is not None else "normalised"

        def deviation(
            y: torch.Tensor, ref: torch.Tensor = ref, scale: np.ndarray = scale
        ) -> np.ndarray:
            """(B, T) distance of predicted positions y from ref's, in `unit`."""
            d = (y - ref).numpy().astype(np.float64)[..., :2]
            return np.linalg.norm(d * scale, axis=-1)

        dpos = deviation(q)
        nocache_gap = float((model.generate(batch, use_cache=False) - ref).abs().max())
        traced_gap = float((q_generate(batch, traced=True) - q).abs().max())
        accuracy[B] = {
            "int8_max_dev": float(dpos.max()),
            "int8_mean_dev": float(dpos.mean()),
            "unit": unit,
            "eager_vs_cache_max_abs": nocache_gap,
            "traced_vs_eager_max_abs": traced_gap,
        }
        if onnx:
            th = args.threads[0]
            d_ort = deviation(ort(th, True).generate(batch))
            accuracy[B] |= {
                "onnx_int8_max_dev": float(d_ort.max()),
                "onnx_int8_mean_dev": float(d_ort.mean()),
                "onnx_float_vs_torch_max_abs": float(
                    (ort(th, False).generate(batch) - ref).abs().max()
                ),
            }
        for th in args.threads:
            torch.set_num_threads(th)
            modes = [
                ("eager (no cache)", lambda b=batch: model.generate(b, use_cache=False)),
                ("KV cache", lambda b=batch: model.generate(b, use_cache=True)),
                ("int8 + KV cache", lambda b=batch: q_generate(b)),
                ("int8 + KV, traced", lambda b=batch: q_generate(b, traced=True)),
            ]
            if onnx:
                modes += [
                    ("ONNX Runtime, float32", lambda b=batch, t=th: ort(t, False).generate(b)),
                    ("ONNX Runtime, int8", lambda b=batch, t=th: ort(t, True).generate(b)),
                ]
            for mode, fn in modes:
                reps = max(3, args.reps // 2) if mode.startswith("eager") else args.reps
                med, p90 = time_call(fn, reps)
                rows.append(
                    {
                        "device": "cpu",
                        "threads": th,
                        "batch": B,
                        "mode": mode,
                        "median_ms": med,
                        "p90_ms": p90,
                        "ms_per_person": med / B,
                    }
                )
                console.print(f"cpu {th} thr, batch {B}, {mode}: {med:.1f} ms ({med / B:.1f}/p.)")
                if args.profile and mode == "int8 + KV cache" and th == args.threads[0]:
                    profiles[str(B)] = profile_call(fn, med) | {
                        "threads": th,
                        "weight_streaming": weight_streaming(qmodel, B),
                    }
    if torch.cuda.is_available():
        gm = ATLAS(cfg).cuda().eval()
        gm.load_state_dict(model.state_dict())
        for B in args.batches:
            batch = {k: v.cuda() for k, v in random_inputs(cfg, B).items()}
            for mode, fn in (
                ("eager (no cache)", lambda b=batch: gm.generate(b, use_cache=False)),
                ("KV cache", lambda b=batch: gm.generate(b, use_cache=True)),
            ):

                def sync_fn(f=fn) -> None:
                    f()
                    torch.cuda.synchronize()

                med, p90 = time_call(sync_fn, args.reps)
                rows.append(
                    {
                        "device": torch.cuda.get_device_name(),
                        "threads": 0,
                        "batch": B,
                        "mode": mode,
                        "median_ms": med,
                        "p90_ms": p90,
                        "ms_per_person": med / B,
                    }
                )

    table = Table(
        title=f"ATLAS inference, d = {cfg.d_model}, {params / 1e6:.1f} M parameters, "
        f"{cfg.pred} frames in {cfg.pred // cfg.frames_per_token} decoder calls"
    )
    for col in ("device", "threads", "batch", "mode", "median ms", "p90 ms", "ms / person"):
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(
            r["device"],
            str(r["threads"]),
            str(r["batch"]),
            r["mode"],
            f"{r['median_ms']:.1f}",
            f"{r['p90_ms']:.1f}",
            f"{r['ms_per_person']:.1f}",
        )
    console.print(table)
    acc = Table(title="int8 dynamic quantisation: deviation of predicted positions from float32")
    cols = ["batch", "max", "mean", "unit", "cache vs no cache", "traced vs not (int8)"]
    if onnx:
        cols += ["ONNX int8: max", "ONNX int8: mean", "ONNX float32 vs torch"]
    for col in cols:
        acc.add_column(col, justify="right")
    for B, a in accuracy.items():
        cells = [
            str(B),
            f"{a['int8_max_dev']:.4f}",
            f"{a['int8_mean_dev']:.4f}",
            a["unit"],
            f"{a['eager_vs_cache_max_abs']:.1e}",
            f"{a['traced_vs_eager_max_abs']:.1e}",
        ]
        if onnx:
            cells += [
                f"{a['onnx_int8_max_dev']:.4f}",
                f"{a['onnx_int8_mean_dev']:.4f}",
                f"{a['onnx_float_vs_torch_max_abs']:.1e}",
            ]
        acc.add_row(*cells)
    console.print(acc)
    for B, pr in profiles.items():
        pt = Table(
            title=f"int8 + KV cache, batch {B}, {pr['threads']} thread(s): {pr['wall_ms']:.1f} ms, "
            f"of which operators {pr['ops_self_ms']:.1f} ms, outside them "
            f"{pr['outside_ops_ms']:.1f} ms"
        )
        for col in ("operator", "self ms", "calls"):
            pt.add_column(col, justify="right" if col != "operator" else "left")
        for o in pr["top"]:
            pt.add_row(o["op"], f"{o['self_ms']:.2f}", str(o["calls"]))
        console.print(pt)
        ws = pr["weight_streaming"]
        console.print(
            f"one decoder step, batch {B}: {ws['linears_per_step']} int8 linear layers, "
            f"{ws['weights_mb']:.1f} MB of weights: {ws['streamed_ms_per_step']:.2f} ms called "
            f"in decoder order ({ws['streamed_gb_per_s']:.1f} GB/s of weights) against "
            f"{ws['hot_ms_per_step']:.2f} ms with each layer's weights hot in cache "
            f"(× {ws['streamed_over_hot']:.2f})"
        )
    best4 = min(
        (r["ms_per_person"] for r in rows if r["device"] == "cpu" and r["batch"] == 4),
        default=float("nan"),
    )
    best_by_threads = {}
    for th in args.threads:
        at4 = [r for r in rows if r["device"] == "cpu" and r["batch"] == 4 and r["threads"] == th]
        if at4:
            r = min(at4, key=lambda r: r["ms_per_person"])
            best_by_threads[str(th)] = {"ms_per_person": r["ms_per_person"], "mode": r["mode"]}
            met = r["ms_per_person"] <= TARGET_MS_PER_PERSON
            console.print(
                f"best CPU time per person at batch 4, {th} thread(s): {r['ms_per_person']:.1f} ms"
                f" ({r['mode']}; target ≤ {TARGET_MS_PER_PERSON} ms): "
                + ("[green]met[/green]" if met else "[red]not met[/red]")
            )
    if not onnx:
        console.print(
            "ONNX Runtime rows left out: "
            + ("--no-onnx" if args.no_onnx else "onnxruntime is not installed (extra `onnx`)")
        )
    args.out.mkdir(parents=True, exist_ok=True)
    feats = cpu_features()
    console.print(
        f"CPU: {cpu_name()}; {', '.join(feats['flags']) or 'none of the int8 flags'}; torch "
        f"dispatch {feats['torch_capability']}, quantised engine {feats['quantized_engine']}"
    )
    payload = {
        "cpu": cpu_name(),
        "cpu_features": feats,
        "torch": torch.__version__,
        "d_model": cfg.d_model,
        "frames_per_token": cfg.frames_per_token,
        "parameters": params,
        "weights": str(args.run) if args.run else "random",
        "inputs": "test windows" if pool is not None else "random",
        "rows": rows,
        "accuracy": {str(k): v for k, v in accuracy.items()},
        "target_ms_per_person_batch4": TARGET_MS_PER_PERSON,
        "best_ms_per_person_batch4": best4,
        "best_batch4_by_threads": best_by_threads,
        "onnxruntime": onnx_version() if onnx else None,
        "profiles": profiles,
    }
    (args.out / "atlas.json").write_text(json.dumps(payload, indent=1))
    console.print(f"wrote {args.out / 'atlas.json'}")


if __name__ == "__main__":
    main()
