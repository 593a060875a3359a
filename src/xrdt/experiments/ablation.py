"""The paper's Table I analogue: the five ATLAS configurations and the constant-velocity and
Kalman baselines on the same session split (`xrdt ablation`).

Every configuration trains with the same TrainConfig (only the modality switches differ), the same
windows, seed and scene autoencoder; all are scored on the same test windows. Baselines work from
the observed ego-motion alone (positions rebuilt from H in the last pose's frame):
* CV: the last observed displacement, extrapolated (the ETH/UCY convention);
* CV-3: the mean of the last three displacements (less sensitive to pose noise);
* KF: the constant-velocity Kalman filter over the 20 observed positions.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console

from xrdt.prediction.atlas.config import TrainConfig
from xrdt.prediction.atlas.data import prepare_sessions
from xrdt.prediction.atlas.evaluate import (
    baselines,
    errors,
    observed_positions,
    predict,
    summary,
)
from xrdt.prediction.atlas.model import ABLATIONS, ablation_config
from xrdt.prediction.atlas.run import load_run
from xrdt.prediction.atlas.train import train
from xrdt.viz.atlas import turning_figure


def run_ablation(
    data: str | Path,
    out: str | Path,
    cfg: TrainConfig,
    configs: list[str] | None = None,
    console: Console | None = None,
) -> dict[str, Any]:
    """Train every configuration on the sessions in `data` and write OUT/ablation.{json,md},
    OUT/turning_example.png and one run folder per configuration."""
    console = console or Console()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    names = configs or list(ABLATIONS)
    full = cfg.model_copy(update={"model": ablation_config("ATLAS (TGXA)", **_sizes(cfg))})
    t0 = time.perf_counter()
    prepared = prepare_sessions(data, full, log=console.print)
    console.print(f"data: {prepared.info['windows']} windows, {prepared.info['hours']} h")
    dt = cfg.model.dt
    truth = prepared.normaliser.invert("target", prepared.test.target.numpy().astype(np.float64))
    rows: dict[str, Any] = {}
    preds: dict[str, np.ndarray] = {}
    for name, p in baselines(prepared.test, prepared.normaliser, dt).items():
        err = np.linalg.norm(p - truth[..., :2], axis=-1)
        rows[name] = {**summary(err, dt), "kind": "baseline"}
        preds[name] = p
    for name in names:
        c = cfg.model_copy(update={"model": ablation_config(name, **_sizes(cfg))})
        run = out / "runs" / _slug(name)
        console.rule(f"{name} → {run}")
        result = train(c, prepared, run, overwrite=True, console=console)
        r = load_run(run)
        p = predict(r.model, prepared.test, prepared.normaliser, c.eval_batch_size)
        rows[name] = {
            **summary(errors(p, prepared.test, prepared.normaliser), dt),
            "kind": "atlas",
            "best_epoch": result["best_epoch"],
            "epochs_run": len(result["history"]),
            "train_s": result["train_s"],
            "parameters": result["parameters"],
            "val_ade": result["val"]["ade"],
        }
        preds[name] = p[..., :2]
        console.print(f"{name}: test ADE/FDE {rows[name]['ade']:.3f} / {rows[name]['fde']:.3f} m")
    ref = rows.get("H")
    for r in rows.values():
        if ref is not None:
            r["ade_gain_vs_H"] = 1 - r["ade"] / ref["ade"]
            r["fde_gain_vs_H"] = 1 - r["fde"] / ref["fde"]
    obs = observed_positions(prepared.test, prepared.normaliser)
    fig = turning_figure(obs, truth[..., :2], preds, out / "turning_example.png")
    payload = {
        "rows": rows,
        "data": prepared.info,
        "config": json.loads(cfg.model_dump_json()),
        "wall_s": time.perf_counter() - t0,
        "figure": str(fig),
    }
    (out / "ablation.json").write_text(json.dumps(payload, indent=1))
    (out / "ablation.md").write_text(table_markdown(rows, prepared.info, cfg))
    return payload


def _sizes(cfg: TrainConfig) -> dict[str, Any]:
    """The architecture sizes of cfg.model (the switches come from the ablation row)."""
    keep = set(type(cfg.model).model_fields) - {
        "use_social",
        "use_scene",
        "use_gaze",
        "gaze_fusion",
    }
    return {k: getattr(cfg.model, k) for k in keep}


def _slug(name: str) -> str:
    return name.replace(" ", "_").replace("(", "").replace(")", "").replace("+", "_").lower()


def table_markdown(rows: dict[str, Any], info: dict[str, Any], cfg: TrainConfig) -> str:
    m = cfg.model
    hours = ", ".join(f"{k} {v:.2f} h" for k, v in info["hours"].items())
    lines = [
        f"Synthetic sessions: {info['sessions']} sessions ({hours}), windows "
        f"{info['windows_used']}; d = {m.d_model}, {m.heads} heads, {m.encoder_layers}+"
        f"{m.decoder_layers} layers, at most {cfg.epochs} epochs (patience {cfg.patience}), "
        f"seed {cfg.seed}.",
        "",
        "| Model | H | P | C | G | ADE / FDE (m) | ADE gain vs H | FDE gain vs H "
        "| error at 1 / 2 / 3 / 4 s (m) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in rows.items():
        if r["kind"] == "baseline":
            marks = ["", "", "", ""]
        else:
            sw = ABLATIONS[name]
            g = "" if not sw["use_gaze"] else ("TGXA" if sw.get("gaze_fusion") == "tgxa" else "CXA")
            marks = ["✓", "✓" if sw["use_social"] else "", "✓" if sw["use_scene"] else "", g]
        gains = (
            (
                f"{100 * r['ade_gain_vs_H']:+.1f}%",
                f"{100 * r['fde_gain_vs_H']:+.1f}%",
            )
            if "ade_gain_vs_H" in r
            else ("", "")
        )
        per = " / ".join(f"{v:.2f}" for v in r["per_second"].values())
        lines.append(
            f"| {name} | {' | '.join(marks)} | {r['ade']:.3f} / {r['fde']:.3f} | {gains[0]} | "
            f"{gains[1]} | {per} |"
        )
    return "\n".join(lines) + "\n"
