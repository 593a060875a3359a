"""Training, evaluation and the run artifact of ATLAS (`xrdt train`, `xrdt eval`).

A run folder holds everything a planner needs to use the model:

    RUN/config.json                 TrainConfig (with the ATLASConfig) as JSON
    RUN/model.safetensors           best weights (lowest validation ADE)
    RUN/scene_autoencoder.safetensors   the scene autoencoder (when the C stream is used)
    RUN/normaliser.json             normalisation statistics of the training split
    RUN/residuals.json              Σ_h(t) (T_pred, 2, 2) m², measured on the validation split
    RUN/metrics.csv, metrics.json   per-epoch log; loss.png the loss curves
    RUN/checkpoint.pt               last epoch's full state (`--resume` continues from it)
    RUN/manifest.json               SHA-256 of the artifact files and the data kind/folder,
                                    written last; loading checks it (`atlas_run.py`)

Σ_h(t) is the second moment E[e_t e_tᵀ] of the position error at horizon step t in the last
observed pose's heading frame (the mean error is kept in it, which only makes the chance
constraint more conservative). The loss is the paper's: the mean over the horizon of the squared
error ‖ĥ_t − h_t‖² of (x, y, θ) in m and rad (`loss="normalised"` uses the normalised features).
"""

from __future__ import annotations

import csv
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn
from safetensors.torch import load_file, save_file

from xrdt.data.splits import read_manifest
from xrdt.data.windows import Normaliser, WindowSet
from xrdt.prediction.atlas import ATLAS, ATLASConfig, SceneAutoencoder, quantize_int8
from xrdt.prediction.atlas_data import (
    SessionData,
    WindowTensors,
    ethucy_windows,
    fit_normaliser,
    load_sessions,
    session_tensors,
)
from xrdt.prediction.atlas_run import RUN_MARKERS, existing_run, verify_run, write_manifest
from xrdt.viz.atlas import loss_figure


class AutoencoderConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    height: int = Field(48, ge=8, description="input size (maps are resized to it)")
    width: int = Field(64, ge=8)
    classes: int = Field(6, ge=2, description="segmentation classes (synthetic renderer: 6)")
    epochs: int = Field(6, ge=1)
    frames_per_session: int = Field(200, ge=1, description="training frames sampled per session")
    batch_size: int = Field(128, ge=1)
    lr: float = Field(2e-3, gt=0)


class TrainConfig(BaseModel):
    """Training settings; `model` holds the architecture (paper defaults)."""

    model_config = ConfigDict(extra="forbid")

    model: ATLASConfig = Field(default_factory=ATLASConfig)
    autoencoder: AutoencoderConfig = Field(default_factory=AutoencoderConfig)
    data: Literal["auto", "sessions", "ethucy"] = Field(
        "auto", description="sessions: a folder of .mcap with splits.json; ethucy: the split tree"
    )
    ethucy_scene: str = Field("eth", description="left-out test scene for data = ethucy")
    epochs: int = Field(40, ge=1)
    batch_size: int = Field(64, ge=1)
    lr: float = Field(5e-4, gt=0, description="peak AdamW learning rate")
    weight_decay: float = Field(0.01, ge=0)
    warmup_fraction: float = Field(0.05, ge=0, lt=1, description="linear warm-up share of steps")
    min_lr_fraction: float = Field(0.02, ge=0, le=1, description="cosine floor / peak")
    loss: Literal["physical", "normalised", "l2"] = Field(
        "physical",
        description="physical: the paper's mean over t of ‖ĥ_t − h_t‖² in m and rad; normalised: "
        "the same on the normalised features (weights the noisy θ as much as the positions); "
        "l2: the mean over t of ‖ĥ_t − h_t‖ (not squared) in m and rad, i.e. ADE as the loss",
    )
    decoder_inputs: Literal["free", "teacher"] = Field(
        "free",
        description="free: the decoder is fed its own outputs while training, as at inference "
        "(ours; about 2.4× slower per step); teacher: teacher forcing — its loss kept falling "
        "while the rolled-out validation ADE rose (exposure bias), see README",
    )
    loss_weights: tuple[float, float, float] = Field(
        (1.0, 1.0, 1.0),
        description="weights of the x, y, θ terms of the loss (paper: equal; θ is the headset's "
        "yaw, which follows gaze saccades and is much noisier than the walking path)",
    )
    grad_clip: float = Field(1.0, gt=0, description="max gradient norm")
    patience: int = Field(6, ge=1, description="epochs without a better val ADE before stopping")
    min_delta: float = Field(1e-3, ge=0, description="improvement that counts, m")
    seed: int = 0
    stride: int = Field(5, ge=1, description="window stride on the training split, frames")
    eval_stride: int = Field(10, ge=1, description="window stride on val/test, frames")
    max_people: int = Field(8, ge=1)
    max_train_windows: int | None = Field(None, ge=1, description="subsample the training split")
    max_eval_windows: int | None = Field(None, ge=1, description="subsample val and test")
    eval_batch_size: int = Field(256, ge=1)
    device: str = "cpu"
    threads: int | None = Field(None, ge=1, description="torch CPU threads (None: default)")


def load_train_config(path: str | Path | None) -> TrainConfig:
    """A TrainConfig from a YAML, JSON or TOML file (None: defaults)."""
    if path is None:
        return TrainConfig()
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"training config not found: {path}")
    text = path.read_text()
    if path.suffix in (".yaml", ".yml"):
        import yaml

        data = yaml.safe_load(text) or {}
    elif path.suffix == ".toml":
        import tomllib

        data = tomllib.loads(text)
    else:
        data = json.loads(text)
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping of settings")
    return TrainConfig.model_validate(data)


# ------------------------------------------------------------------------------------ data
@dataclass
class Prepared:
    """The three splits as tensors, their normaliser and the scene autoencoder (or None)."""

    train: WindowTensors
    val: WindowTensors
    test: WindowTensors
    normaliser: Normaliser
    autoencoder: SceneAutoencoder | None
    info: dict[str, Any]


def data_kind(folder: Path, cfg: TrainConfig) -> str:
    if cfg.data != "auto":
        return cfg.data
    if (folder / "splits.json").exists():
        return "sessions"
    if (folder / cfg.ethucy_scene).is_dir():
        return "ethucy"
    raise FileNotFoundError(
        f"{folder} is neither a session folder (no splits.json) nor an ETH/UCY tree "
        f"(no {cfg.ethucy_scene}/ folder)"
    )


def train_autoencoder(
    sessions: list[SessionData], cfg: AutoencoderConfig, code: int, seed: int
) -> tuple[SceneAutoencoder, list[float]]:
    """Fit the scene autoencoder (cross-entropy reconstruction) on frames of the training
    sessions; returns it and the per-epoch loss."""
    rng = np.random.default_rng(seed)
    picked = []
    for s in sessions:
        if len(s.frames):
            k = min(cfg.frames_per_session, len(s.frames))
            picked.append(s.frames[rng.choice(len(s.frames), k, replace=False)])
    torch.manual_seed(seed)
    ae = SceneAutoencoder(cfg.classes, cfg.height, cfg.width, code)
    if not picked:
        return ae, []
    frames = torch.as_tensor(np.concatenate(picked))
    opt = torch.optim.Adam(ae.parameters(), lr=cfg.lr)
    losses = []
    for _ in range(cfg.epochs):
        perm = torch.randperm(len(frames))
        total = 0.0
        for i in range(0, len(frames), cfg.batch_size):
            seg = frames[perm[i : i + cfg.batch_size]]
            target = ae.one_hot(seg).argmax(1)
            loss = torch.nn.functional.cross_entropy(ae(seg), target)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(seg)
        losses.append(total / len(frames))
    return ae.eval(), losses


@torch.no_grad()
def scene_codes(ae: SceneAutoencoder, frames: np.ndarray, batch: int = 512) -> np.ndarray:
    """(F, code) codes of (F, H, W) maps."""
    if len(frames) == 0:
        return np.zeros((0, ae.code), np.float32)
    out = [ae.encode(torch.as_tensor(frames[i : i + batch])) for i in range(0, len(frames), batch)]
    return torch.cat(out).numpy()


def prepare_sessions(
    folder: str | Path,
    cfg: TrainConfig,
    autoencoder: SceneAutoencoder | None = None,
    log: Callable[[str], None] = print,
) -> Prepared:
    """Windows of the session split in `folder/splits.json`; trains the scene autoencoder on the
    training sessions unless one is given (or the model does not use the C stream)."""
    folder = Path(folder)
    manifest = folder / "splits.json"
    if not manifest.exists():
        raise FileNotFoundError(f"{manifest} not found (write one with `xrdt synth`)")
    splits = read_manifest(manifest)
    m = cfg.model
    t0 = time.perf_counter()
    loaded = {
        k: load_sessions(
            folder,
            ids,
            obs=m.obs,
            pred=m.pred,
            stride=cfg.stride if k == "train" else cfg.eval_stride,
            max_people=cfg.max_people,
        )
        for k, ids in splits.items()
    }
    norm = fit_normaliser(loaded["train"])
    ae_losses: list[float] = []
    if autoencoder is None and m.use_scene:
        autoencoder, ae_losses = train_autoencoder(
            loaded["train"], cfg.autoencoder, m.scene_features, cfg.seed
        )
        log(f"scene autoencoder: loss {ae_losses[0]:.3f} → {ae_losses[-1]:.3f}")
    tensors = {}
    for k, sessions in loaded.items():
        parts = [
            session_tensors(
                s,
                norm,
                scene_codes(autoencoder, s.frames) if autoencoder is not None else None,
                m.scene_features,
            )
            for s in sessions
            if len(s.windows)
        ]
        if not parts:
            raise ValueError(f"the {k} split has no complete window")
        tensors[k] = WindowTensors.concat(parts)
    info = {
        "data": "sessions",
        "folder": str(folder),
        "sessions": {k: len(v) for k, v in splits.items()},
        "windows": {k: len(v) for k, v in tensors.items()},
        # recorded time: the synchronised grid spans of the sessions
        "hours": {k: sum(len(s.frames) for s in v) * m.dt / 3600 for k, v in loaded.items()},
        "autoencoder_loss": ae_losses,
        "prepare_s": time.perf_counter() - t0,
    }
    return _subsample(
        Prepared(tensors["train"], tensors["val"], tensors["test"], norm, autoencoder, info), cfg
    )


def prepare_ethucy(root: str | Path, cfg: TrainConfig) -> Prepared:
    """The leave-one-scene-out split of `cfg.ethucy_scene` (train/val of the other scenes, test of
    that scene) with the neighbours as the social stream."""
    from xrdt.data.ethucy import load_split

    m = cfg.model
    if m.use_scene or m.use_gaze:
        raise ValueError("ETH/UCY has no video or gaze: use the H or H+P configuration")
    t0 = time.perf_counter()
    ws = {
        k: load_split(root, cfg.ethucy_scene, k, obs_len=m.obs, pred_len=m.pred)
        for k in ("train", "val", "test")
    }
    sets = {k: ethucy_windows(w.obs, w.future, w.neighbours, cfg.max_people) for k, w in ws.items()}
    norm = Normaliser.fit(sets["train"])
    tens = {}
    for k, s in sets.items():
        tens[k] = session_tensors(
            SessionData(k, s, np.zeros((0, 1, 1), np.uint8)), norm, None, m.scene_features
        )
    info = {
        "data": "ethucy",
        "folder": str(root),
        "scene": cfg.ethucy_scene,
        "windows": {k: len(v) for k, v in tens.items()},
        "prepare_s": time.perf_counter() - t0,
    }
    return _subsample(Prepared(tens["train"], tens["val"], tens["test"], norm, None, info), cfg)


def _subsample(p: Prepared, cfg: TrainConfig) -> Prepared:
    if cfg.max_train_windows:
        p.train = p.train.subset(cfg.max_train_windows, cfg.seed)
    if cfg.max_eval_windows:
        p.val = p.val.subset(cfg.max_eval_windows, cfg.seed + 1)
        p.test = p.test.subset(cfg.max_eval_windows, cfg.seed + 2)
    p.info["windows_used"] = {"train": len(p.train), "val": len(p.val), "test": len(p.test)}
    return p


def prepare(folder: str | Path, cfg: TrainConfig, **kw: Any) -> Prepared:
    folder = Path(folder)
    kind = data_kind(folder, cfg)
    return prepare_ethucy(folder, cfg) if kind == "ethucy" else prepare_sessions(folder, cfg, **kw)


# ------------------------------------------------------------------------------ evaluation
def _model_inputs(data: WindowTensors, idx: Any, device: str) -> tuple[dict, torch.Tensor]:
    b = data.batch(idx, device)
    return b, b.pop("target")


@torch.no_grad()
def predict(
    model: ATLAS,
    data: WindowTensors,
    norm: Normaliser,
    batch_size: int = 256,
    use_cache: bool = True,
    device: str = "cpu",
) -> np.ndarray:
    """Autoregressive predictions (W, T_pred, 3) in metres / rad, in the target frame."""
    model.eval()
    out = []
    for i in range(0, len(data), batch_size):
        b, _ = _model_inputs(data, slice(i, i + batch_size), device)
        out.append(model.generate(b, use_cache=use_cache).cpu().numpy())
    if not out:
        return np.zeros((0, model.cfg.pred, model.cfg.output_features))
    return norm.invert("target", np.concatenate(out).astype(np.float64))


def errors(pred: np.ndarray, data: WindowTensors, norm: Normaliser) -> np.ndarray:
    """Per-window, per-step position errors (W, T_pred) in m."""
    truth = norm.invert("target", data.target.numpy().astype(np.float64))
    return np.linalg.norm(pred[..., :2] - truth[..., :2], axis=-1)


def residual_covariance(pred: np.ndarray, data: WindowTensors, norm: Normaliser) -> np.ndarray:
    """Σ_h(t) (T_pred, 2, 2): second moment of the position error per horizon step."""
    truth = norm.invert("target", data.target.numpy().astype(np.float64))
    e = truth[..., :2] - pred[..., :2]
    return np.einsum("wti,wtj->tij", e, e) / max(len(e), 1)


def summary(err: np.ndarray, dt: float) -> dict[str, Any]:
    """ADE, FDE and the mean error at each whole second of the horizon."""
    per_step = err.mean(0)
    secs = {
        f"{(k + 1) * dt:.1f}s": float(per_step[k])
        for k in range(len(per_step))
        if abs(((k + 1) * dt) % 1.0) < 1e-6 or abs(((k + 1) * dt) % 1.0 - 1.0) < 1e-6
    }
    return {
        "ade": float(err.mean()),
        "fde": float(err[:, -1].mean()),
        "per_second": secs,
        "windows": len(err),
    }


# -------------------------------------------------------------------------------- training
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
    with Progress(
        "[progress.description]{task.description}",
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        "{task.fields[status]}",
        console=console,
        disable=not progress,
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
            prog.update(
                ep_task,
                completed=epoch + 1,
                status=f"loss {row['train_loss']:.4f} val ADE {row['val_ade']:.3f} m "
                f"(best {best:.3f} @ {best_epoch})",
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
                "frame": "last observed pose heading frame (x forward, y left), m²",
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


# ------------------------------------------------------------------------------------ runs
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


@dataclass
class Run:
    """A loaded run artifact."""

    config: TrainConfig
    model: ATLAS
    autoencoder: SceneAutoencoder | None
    normaliser: Normaliser
    sigma_h: np.ndarray  # (T_pred, 2, 2) m², heading frame of the last observed pose
    data: dict[str, Any] = field(default_factory=dict)  # kind and folder it was trained on


def load_run(run: str | Path, device: str = "cpu") -> Run:
    """Load RUN (see the module docstring). Raises FileNotFoundError naming a missing file and
    ValueError naming a damaged one (checked against RUN/manifest.json)."""
    run = Path(run)
    if not run.is_dir():
        raise FileNotFoundError(f"ATLAS run folder not found: {run}")
    if not (run / "config.json").is_file():
        raise FileNotFoundError(f"{run} is not a complete ATLAS run: config.json is missing")
    try:
        cfg = TrainConfig.model_validate_json((run / "config.json").read_text())
    except ValueError as exc:
        raise ValueError(f"{run}/config.json is not a valid training config: {exc}") from exc
    manifest = verify_run(run, cfg.model.use_scene)
    model = ATLAS(cfg.model)
    model.load_state_dict(_load_weights(run / "model.safetensors"))
    model.to(device).eval()
    ae = None
    if cfg.model.use_scene:
        a = cfg.autoencoder
        ae = SceneAutoencoder(a.classes, a.height, a.width, cfg.model.scene_features)
        ae.load_state_dict(_load_weights(run / "scene_autoencoder.safetensors"))
        ae.eval()
    try:
        norm = Normaliser.from_json(json.loads((run / "normaliser.json").read_text()))
        sigma = np.asarray(json.loads((run / "residuals.json").read_text())["sigma_h"])
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{run}: normaliser.json or residuals.json is damaged ({exc})") from exc
    return Run(cfg, model, ae, norm, sigma, (manifest or {}).get("data", {}))


def _load_weights(path: Path) -> dict[str, torch.Tensor]:
    try:
        return load_file(str(path))
    except Exception as exc:  # safetensors raises its own SafetensorError (and OSError)
        raise ValueError(f"{path} is not a readable safetensors file ({exc})") from exc


def evaluate_run(
    run: str | Path, data: str | Path | None = None, split: str = "test", int8: bool = False
) -> dict[str, Any]:
    """ADE/FDE and per-second error of a run on one split of a data folder (int8: of its
    dynamically int8-quantised copy, `quantize_int8`). Without `data`, the folder the run was
    trained on (from its manifest). The data must be of the kind the run was trained on."""
    r = load_run(run)
    cfg = r.config
    trained_kind = r.data.get("data") or (cfg.data if cfg.data != "auto" else None)
    if data is None:
        if "folder" not in r.data:
            raise ValueError(
                f"give the data to evaluate {run} on (--data): its manifest does not "
                "record the training data"
            )
        data = Path(r.data["folder"])
        if not data.exists():
            raise FileNotFoundError(
                f"{run} was trained on {data}, which does not exist from here: give --data"
            )
    folder = Path(data)
    if not folder.is_dir():
        raise FileNotFoundError(f"data folder not found: {folder}")
    kind = data_kind(folder, cfg.model_copy(update={"data": "auto"}))
    if trained_kind and kind != trained_kind:
        raise ValueError(
            f"{run} was trained on {trained_kind} data, but {folder} holds {kind} data"
        )
    if kind == "ethucy":
        raw = ethucy_windows_raw(folder, cfg, split)
        empty = np.zeros((0, 1, 1), np.uint8)
        # The run's normalisation statistics, not ones fitted here.
        windows = session_tensors(
            SessionData(split, raw, empty), r.normaliser, None, cfg.model.scene_features
        )
    else:
        splits = read_manifest(folder / "splits.json")
        sessions = load_sessions(
            folder,
            splits[split],
            obs=cfg.model.obs,
            pred=cfg.model.pred,
            stride=cfg.eval_stride,
            max_people=cfg.max_people,
        )
        parts = [
            session_tensors(
                s,
                r.normaliser,
                scene_codes(r.autoencoder, s.frames) if r.autoencoder is not None else None,
                cfg.model.scene_features,
            )
            for s in sessions
            if len(s.windows)
        ]
        if not parts:
            raise ValueError(f"the {split} split of {folder} has no complete window")
        windows = WindowTensors.concat(parts)
    model = quantize_int8(r.model) if int8 else r.model
    pred = predict(model, windows, r.normaliser, cfg.eval_batch_size)
    return {**summary(errors(pred, windows, r.normaliser), cfg.model.dt), "data": str(folder)}


def ethucy_windows_raw(root: Path, cfg: TrainConfig, split: str) -> WindowSet:
    from xrdt.data.ethucy import load_split

    w = load_split(root, cfg.ethucy_scene, split, obs_len=cfg.model.obs, pred_len=cfg.model.pred)
    return ethucy_windows(w.obs, w.future, w.neighbours, cfg.max_people)
