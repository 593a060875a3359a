"""The ATLAS training loop (`xrdt train`): AdamW with warm-up and cosine decay, gradient clipping,
early stopping on the validation ADE, a checkpoint per epoch (`--resume`), logs, then the run
artifact (`run.py`) with Σ_h(t) measured on the validation split."""

from __future__ import annotations

import csv
import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from safetensors.torch import load_file, save_file

from xrdt.prediction.atlas.config import TrainConfig
from xrdt.prediction.atlas.data import Prepared
from xrdt.prediction.atlas.evaluate import (
    _model_inputs,
    errors,
    predict,
    residual_covariance,
    summary,
)
from xrdt.prediction.atlas.model import ATLAS
from xrdt.prediction.atlas.run import FRAMES, RUN_MARKERS, existing_run, write_manifest
from xrdt.viz.atlas import loss_figure


def _lr_lambda(cfg: TrainConfig, total: int) -> Callable[[int], float]:
    warm = max(1, round(cfg.warmup_fraction * total))

    def f(step: int) -> float:
        if step < warm:
            return (step + 1) / warm
        p = min(1.0, (step - warm) / max(1, total - warm))
        return cfg.min_lr_fraction + (1 - cfg.min_lr_fraction) * 0.5 * (1 + math.cos(math.pi * p))

    return f


def _write_log(out: Path, history: list[dict[str, float]]) -> None:
    with open(out / "metrics.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(history[0]))
        w.writeheader()
        w.writerows(history)


def train(
    cfg: TrainConfig,
    data: Prepared,
    out: str | Path,
    *,
    resume: bool = False,
    overwrite: bool = False,
    console: Console | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Train on data.train with early stopping on data.val ADE; writes the run artifact to out
    and returns {"history", "best", "val", "test", "sigma_h"}.

    OUT holding a run is an error unless `resume` (continue it: the config must equal the
    saved one) or `overwrite` (replace it); on any such error nothing in OUT is changed."""
    out = Path(out)
    check_output(out, cfg, resume=resume, overwrite=overwrite)
    out.mkdir(parents=True, exist_ok=True)
    if overwrite and not resume:
        for name in RUN_MARKERS:
            (out / name).unlink(missing_ok=True)
    console = console or Console()
    device = cfg.device
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError("device 'cuda' requested but CUDA is not available")
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    if len(data.train) == 0 or len(data.val) == 0:
        raise ValueError("training needs non-empty train and val splits")
    torch.manual_seed(cfg.seed)
    model = ATLAS(cfg.model).to(device)
    norm = data.normaliser
    model.set_normalisation(
        torch.as_tensor(norm.mean["target"]),
        torch.as_tensor(norm.std["target"]),
        torch.as_tensor(norm.mean["H"]),
        torch.as_tensor(norm.std["H"]),
    )
    scale = (
        torch.as_tensor(norm.std["target"], dtype=torch.float32, device=device)
        if cfg.loss in ("physical", "l2")
        else torch.ones(cfg.model.output_features, device=device)
    )
    scale = scale * torch.as_tensor(cfg.loss_weights, dtype=torch.float32, device=device).sqrt()

    def loss_fn(out: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        sq = (((out - target) * scale) ** 2).sum(-1)
        return (sq + 1e-9).sqrt().mean() if cfg.loss == "l2" else sq.mean()

    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    steps_per_epoch = math.ceil(len(data.train) / cfg.batch_size)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, _lr_lambda(cfg, cfg.epochs * steps_per_epoch))
    history: list[dict[str, float]] = []
    best, best_epoch, start_epoch = math.inf, -1, 0
    gen = torch.Generator().manual_seed(cfg.seed)
    ckpt = out / "checkpoint.pt"
    (out / "config.json").write_text(cfg.model_dump_json(indent=2))
    (out / "normaliser.json").write_text(json.dumps(norm.to_json(), indent=2))
    if data.autoencoder is not None:
        save_file(data.autoencoder.state_dict(), str(out / "scene_autoencoder.safetensors"))
    if resume and ckpt.exists():
        state = torch.load(ckpt, map_location=device, weights_only=False)
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["opt"])
        sched.load_state_dict(state["sched"])
        gen.set_state(state["gen"])
        history, best, best_epoch = state["history"], state["best"], state["best_epoch"]
        start_epoch = state["epoch"] + 1
        console.print(f"resuming {out} after epoch {state['epoch']} (best val ADE {best:.3f} m)")
    stale = (start_epoch - 1 - best_epoch) if history else 0
    t_start = time.perf_counter()
    # Bars with an ETA on a terminal; elsewhere (a log file, CI) one line per epoch.
    bars = progress and console.is_terminal
    with Progress(
        "[progress.description]{task.description}",
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        "ETA",
        TimeRemainingColumn(),
        "{task.fields[status]}",
        console=console,
        disable=not bars,
    ) as prog:
        ep_task = prog.add_task("epochs", total=cfg.epochs, completed=start_epoch, status="")
        for epoch in range(start_epoch, cfg.epochs):
            if stale >= cfg.patience:
                break
            model.train()
            perm = torch.randperm(len(data.train), generator=gen)
            total, n = 0.0, 0
            b_task = prog.add_task(f"epoch {epoch}", total=steps_per_epoch, status="")
            t0 = time.perf_counter()
            for i in range(0, len(perm), cfg.batch_size):
                batch, target = _model_inputs(data.train, perm[i : i + cfg.batch_size], device)
                out_ = (
                    model.rollout(batch) if cfg.decoder_inputs == "free" else model(batch, target)
                )
                loss = loss_fn(out_, target)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
                opt.step()
                sched.step()
                total += float(loss.detach()) * len(target)
                n += len(target)
                prog.advance(b_task)
            prog.remove_task(b_task)
            train_s = time.perf_counter() - t0
            model.eval()
            with torch.no_grad():
                vl, outs = 0.0, []
                for i in range(0, len(data.val), cfg.eval_batch_size):
                    b, tg = _model_inputs(data.val, slice(i, i + cfg.eval_batch_size), device)
                    o = model.rollout(b) if cfg.decoder_inputs == "free" else model(b, tg)
                    vl += float(loss_fn(o, tg)) * len(tg)
                    outs.append(o.cpu().numpy())
            if cfg.decoder_inputs == "free":
                vpred = norm.invert("target", np.concatenate(outs).astype(np.float64))
            else:
                vpred = predict(model, data.val, norm, cfg.eval_batch_size, device=device)
            err = errors(vpred, data.val, norm)
            vn = len(data.val)
            row = {
                "epoch": epoch,
                "step": (epoch + 1) * steps_per_epoch,
                "lr": float(sched.get_last_lr()[0]),
                "train_loss": total / max(n, 1),
                "val_loss": vl / max(vn, 1),
                "val_ade": float(err.mean()),
                "val_fde": float(err[:, -1].mean()),
                "train_s": train_s,
                "epoch_s": time.perf_counter() - t0,
            }
            history.append(row)
            if row["val_ade"] < best - cfg.min_delta:
                best, best_epoch, stale = row["val_ade"], epoch, 0
                save_file(model.state_dict(), str(out / "model.safetensors"))
            else:
                stale += 1
            torch.save(
                {
                    "model": model.state_dict(),
                    "opt": opt.state_dict(),
                    "sched": sched.state_dict(),
                    "gen": gen.get_state(),
                    "history": history,
                    "best": best,
                    "best_epoch": best_epoch,
                    "epoch": epoch,
                },
                ckpt,
            )
            _write_log(out, history)
            if progress and not bars:
                done = epoch + 1 - start_epoch
                left = (cfg.epochs - epoch - 1) * (time.perf_counter() - t_start) / done
                console.print(
                    f"epoch {epoch + 1}/{cfg.epochs}: loss {row['train_loss']:.4f}, val ADE "
                    f"{row['val_ade']:.3f} m (best {best:.3f} at epoch {best_epoch + 1}), "
                    f"{row['epoch_s']:.0f} s, at most {left / 60:.1f} min left",
                    highlight=False,
                    soft_wrap=True,  # one line per epoch in a log, however wide
                )
            prog.update(
                ep_task,
                completed=epoch + 1,
                status=f"loss {row['train_loss']:.4f} val ADE {row['val_ade']:.3f} m "
                f"(best {best:.3f} @ {best_epoch + 1})",
            )
    model.load_state_dict(load_file(str(out / "model.safetensors"), device=device))
    val_pred = predict(model, data.val, norm, cfg.eval_batch_size, device=device)
    sigma = residual_covariance(val_pred, data.val, norm)
    (out / "residuals.json").write_text(
        json.dumps(
            {
                "sigma_h": sigma.tolist(),
                "dt": cfg.model.dt,
                "windows": len(data.val),
                "frame": FRAMES["walking"],
            },
            indent=1,
        )
    )
    test_pred = predict(model, data.test, norm, cfg.eval_batch_size, device=device)
    result = {
        "history": history,
        "best_epoch": best_epoch,
        "best_val_ade": best,
        "val": summary(errors(val_pred, data.val, norm), cfg.model.dt),
        "test": summary(errors(test_pred, data.test, norm), cfg.model.dt),
        "train_s": time.perf_counter() - t_start,
        "parameters": sum(p.numel() for p in model.parameters()),
        "data": data.info,
    }
    (out / "metrics.json").write_text(json.dumps(result, indent=1))
    write_manifest(out, cfg.model.use_scene, data.info)
    loss_figure(
        history,
        out / "loss.png",
        f"ATLAS d={cfg.model.d_model}, decoder fed {cfg.decoder_inputs} inputs while training",
    )
    return result


# What a resumed run may change: how long and where it trains, not what it is.
RESUME_MAY_CHANGE = {"epochs", "patience", "device", "threads", "eval_batch_size"}


def check_output(out: Path, cfg: TrainConfig, *, resume: bool, overwrite: bool) -> None:
    """Refuse to clobber a run (see `train`); checks only, writes nothing."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file, not a run folder")
    found = existing_run(out)
    if resume and overwrite:
        raise ValueError("--resume and --overwrite exclude each other")
    if resume:
        if not (out / "checkpoint.pt").exists():
            raise FileNotFoundError(f"--resume: {out} has no checkpoint.pt to continue from")
        if (out / "config.json").exists():
            saved = json.loads((out / "config.json").read_text())
            new = json.loads(cfg.model_dump_json())
            diff = [d for d in _config_diff(saved, new) if d.split(":")[0] not in RESUME_MAY_CHANGE]
            if diff:
                raise ValueError(
                    f"--resume: the config differs from the one {out} was trained with ("
                    + "; ".join(diff[:6])
                    + (f"; {len(diff) - 6} more" if len(diff) > 6 else "")
                    + "); nothing was changed"
                )
    elif found and not overwrite:
        raise ValueError(
            f"{out} already holds a run ({', '.join(found)}): pass --resume to continue it or "
            "--overwrite to replace it, or choose another --out"
        )


def _config_diff(a: Any, b: Any, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two JSON trees, as 'key: old → new'."""
    if isinstance(a, dict) and isinstance(b, dict):
        out: list[str] = []
        for k in sorted(set(a) | set(b)):
            out += _config_diff(a.get(k), b.get(k), f"{prefix}{k}.")
        return out
    return [] if a == b else [f"{prefix.rstrip('.')}: {a!r} → {b!r}"]
