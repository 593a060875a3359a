"""ATLAS's H+P variant on ETH/UCY, leave-one-scene-out (`xrdt ethucy`).

ETH/UCY has no gaze and no video, so only the ego-motion stream (the agent's own displacements)
and the social stream (its neighbours' relative positions and velocities) exist. For every scene,
a model trains on the other scenes' train split, stops early on their val split, and is scored on
the scene's test split (8 observed / 12 predicted frames at 2.5 Hz, single prediction), beside the
constant-velocity baseline on the same windows.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console

from xrdt.data.ethucy import SCENES, ethucy_root
from xrdt.prediction.atlas.config import TrainConfig
from xrdt.prediction.atlas.data import (
    ethucy_split,
    ethucy_to_world,
    prepare_ethucy,
)
from xrdt.prediction.atlas.evaluate import predict
from xrdt.prediction.atlas.run import load_run
from xrdt.prediction.atlas.train import train
from xrdt.prediction.constant_velocity import ConstantVelocityPredictor
from xrdt.prediction.evaluation import predict_windows
from xrdt.prediction.metrics import ade, fde


def run_ethucy(
    root: str | Path | None,
    out: str | Path,
    cfg: TrainConfig,
    scenes: tuple[str, ...] = SCENES,
    console: Console | None = None,
) -> dict[str, Any]:
    console = console or Console()
    root = ethucy_root(root)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows: dict[str, Any] = {}
    for scene in scenes:
        c = cfg.model_copy(update={"ethucy_scene": scene, "data": "ethucy"})
        prepared = prepare_ethucy(root, c)
        console.rule(f"{scene}: windows {prepared.info['windows_used']}")
        result = train(c, prepared, out / "runs" / scene, overwrite=True, console=console)
        run = load_run(out / "runs" / scene)
        # The test split is used whole (max_eval_windows only thins validation during training).
        w, _, tens = ethucy_split(root, c, "test", run.normaliser)
        assert tens is not None
        rel = predict(run.model, tens, run.normaliser, c.eval_batch_size)
        pred = ethucy_to_world(rel, w.obs)
        cv = predict_windows(ConstantVelocityPredictor, w.obs, w.future.shape[1], w.dt)
        rows[scene] = {
            "atlas_hp": {"ade": ade(pred, w.future), "fde": fde(pred, w.future)},
            "cv": {"ade": ade(cv, w.future), "fde": fde(cv, w.future)},
            "windows": len(w),
            "train_windows": prepared.info["windows_used"]["train"],
            "best_epoch": result["best_epoch"],
            "train_s": result["train_s"],
        }
        r = rows[scene]
        console.print(
            f"{scene}: ATLAS H+P {r['atlas_hp']['ade']:.2f}/{r['atlas_hp']['fde']:.2f}, "
            f"CV {r['cv']['ade']:.2f}/{r['cv']['fde']:.2f}"
        )
    avg = {
        k: {m: float(np.mean([r[k][m] for r in rows.values()])) for m in ("ade", "fde")}
        for k in ("atlas_hp", "cv")
    }
    payload = {
        "scenes": rows,
        "average": avg,
        "config": json.loads(cfg.model_dump_json()),
        "wall_s": time.perf_counter() - t0,
    }
    (out / "ethucy.json").write_text(json.dumps(payload, indent=1))
    lines = [
        f"ETH/UCY leave-one-scene-out, {cfg.model.obs} observed / {cfg.model.pred} predicted "
        f"frames at {1 / cfg.model.dt:g} Hz, ADE / FDE (m); ATLAS H+P d = {cfg.model.d_model}.",
        "",
        "| scene | test windows | constant velocity | ATLAS (H+P) |",
        "|---|---:|---:|---:|",
    ]
    for scene, r in rows.items():
        lines.append(
            f"| {scene} | {r['windows']} | {r['cv']['ade']:.2f} / {r['cv']['fde']:.2f} | "
            f"{r['atlas_hp']['ade']:.2f} / {r['atlas_hp']['fde']:.2f} |"
        )
    lines.append(
        f"| avg | | {avg['cv']['ade']:.2f} / {avg['cv']['fde']:.2f} | "
        f"{avg['atlas_hp']['ade']:.2f} / {avg['atlas_hp']['fde']:.2f} |"
    )
    (out / "ethucy.md").write_text("\n".join(lines) + "\n")
    return payload
