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
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console

from xrdt.data.splits import read_manifest, split_ids
from xrdt.prediction.atlas.config import TrainConfig
from xrdt.prediction.atlas.data import (
    Prepared,
    WindowTensors,
    load_sessions,
    prepare_sessions,
    split_tensors,
)
from xrdt.prediction.atlas.evaluate import (
    baseline_summaries,
    baselines,
    errors,
    observed_positions,
    predict,
    summary,
)
from xrdt.prediction.atlas.model import ABLATIONS, PAPER_ABLATIONS, ablation_config
from xrdt.prediction.atlas.run import load_run
from xrdt.prediction.atlas.train import train
from xrdt.viz.atlas import turning_figure


def test_windows(
    folder: str | Path, split: str, prepared: Prepared, cfg: TrainConfig
) -> WindowTensors:
    """The windows of `split` of another session folder ("all": every session in its
    splits.json), normalised and encoded as the training data were (its normaliser and scene
    autoencoder), at the evaluation stride."""
    folder = Path(folder)
    ids = split_ids(read_manifest(folder / "splits.json"), split, str(folder))
    m = cfg.model
    sessions = load_sessions(
        folder, ids, obs=m.obs, pred=m.pred, stride=cfg.eval_stride, max_people=cfg.max_people
    )
    return split_tensors(
        sessions,
        prepared.normaliser,
        prepared.autoencoder,
        m.scene_features,
        f"the {split} split of {folder}",
    )


def run_ablation(
    data: str | Path,
    out: str | Path,
    cfg: TrainConfig,
    configs: list[str] | None = None,
    console: Console | None = None,
    tests: Mapping[str, tuple[str | Path, str]] | None = None,
) -> dict[str, Any]:
    """Train every configuration on the sessions in `data` and write OUT/ablation.{json,md},
    OUT/turning_example.png and one run folder per configuration. Each is scored on the test
    split of `data` and on every named extra test set `tests` (name -> (session folder, split
    or "all")), e.g. sessions with a robot or on a floor plan the training never saw."""
    console = console or Console()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    names = configs or list(PAPER_ABLATIONS)  # the robot stream's row only when asked for
    for name in names:
        ablation_config(name)  # an unknown row fails before any training
    full = cfg.model_copy(update={"model": ablation_config("ATLAS (TGXA)", **_sizes(cfg))})
    t0 = time.perf_counter()
    prepared = prepare_sessions(data, full, log=console.print)
    console.print(f"data: {prepared.info['windows']} windows, {prepared.info['hours']} h")
    sets: dict[str, WindowTensors] = {"test": prepared.test}
    where: dict[str, dict[str, str]] = {"test": {"data": str(data), "split": "test"}}
    for tname, (folder, split) in (tests or {}).items():
        sets[tname] = test_windows(folder, split, prepared, full)
        where[tname] = {"data": str(folder), "split": split}
        console.print(f"test set {tname}: {len(sets[tname])} windows of {folder} ({split})")
    dt = cfg.model.dt
    norm = prepared.normaliser
    rows: dict[str, dict[str, Any]] = {k: {} for k in sets}
    preds: dict[str, np.ndarray] = {}
    for tname, w in sets.items():
        for name, r in baseline_summaries(w, norm, dt).items():
            rows[tname][name] = {**r, "kind": "baseline"}
    preds.update(baselines(prepared.test, norm, dt))
    for name in names:
        c = cfg.model_copy(update={"model": ablation_config(name, **_sizes(cfg))})
        run = out / "runs" / _slug(name)
        console.rule(f"{name} → {run}")
        result = train(c, prepared, run, overwrite=True, console=console)
        r = load_run(run)
        info = {
            "kind": "atlas",
            "best_epoch": result["best_epoch"],
            "epochs_run": len(result["history"]),
            "train_s": result["train_s"],
            "parameters": result["parameters"],
            "val_ade": result["val"]["ade"],
        }
        for tname, w in sets.items():
            p = predict(r.model, w, norm, c.eval_batch_size)
            rows[tname][name] = {**summary(errors(p, w, norm), dt), **info}
            if tname == "test":
                preds[name] = p[..., :2]
            got = rows[tname][name]
            console.print(f"{name} on {tname}: ADE/FDE {got['ade']:.3f} / {got['fde']:.3f} m")
    for table in rows.values():
        ref = table.get("H")
        for r in table.values():
            if ref is not None:
                r["ade_gain_vs_H"] = 1 - r["ade"] / ref["ade"]
                r["fde_gain_vs_H"] = 1 - r["fde"] / ref["fde"]
    truth = norm.invert("target", prepared.test.target.numpy().astype(np.float64))
    obs = observed_positions(prepared.test, norm)
    fig = turning_figure(obs, truth[..., :2], preds, out / "turning_example.png")
    payload = {
        "rows": rows["test"],
        "tests": {k: {**where[k], "windows": len(sets[k]), "rows": rows[k]} for k in sets},
        "data": prepared.info,
        "config": json.loads(cfg.model_dump_json()),
        "wall_s": time.perf_counter() - t0,
        "figure": str(fig),
    }
    (out / "ablation.json").write_text(json.dumps(payload, indent=1))
    md = [table_markdown(rows["test"], prepared.info, cfg)]
    for k in list(sets)[1:]:
        md.append(
            f"\nTest set {k}: the {where[k]['split']} split of {where[k]['data']} "
            f"({len(sets[k])} windows)\n\n" + _rows_markdown(rows[k])
        )
    (out / "ablation.md").write_text("".join(md))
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
    head = (
        f"Synthetic sessions: {info['sessions']} sessions ({hours}), windows "
        f"{info['windows_used']}; d = {m.d_model}, {m.heads} heads, {m.encoder_layers}+"
        f"{m.decoder_layers} layers, at most {cfg.epochs} epochs (patience {cfg.patience}), "
        f"seed {cfg.seed}.\n\n"
    )
    return head + _rows_markdown(rows)


def _rows_markdown(rows: dict[str, Any]) -> str:
    lines = [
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
