"""Resumable sweeps: a grid over scenario × method × human model × pedestrian count × σ × K ×
predictor, each grid point (a cell) run over the same seeded trials on any executor.

A cell's rows are written to `<out>/cells/<cell>.json` (atomically) as soon as its last trial
finishes; a restart skips every cell already written, so a sweep stopped by Ctrl-C, a crash or a
lost cluster loses at most the cells that were running. A cell file also records the settings
that made it (trials, seeds, robot, planner, episode, recording, covariance scaling); resuming
with different settings is an error rather than a silent mix.

    xrdt sweep configs/sweep_example.yaml --out out/sweep
    xrdt sweep configs/sweep_example.yaml --out out/sweep --executor ray --address 10.0.0.1:6379
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from xrdt.config_files import load_config
from xrdt.experiments.config import (
    CrowdName,
    EpisodeConfig,
    MethodName,
    PlannerSettings,
    PredictorName,
    RobotName,
    merged,
)

AXES = ("scenario", "method", "human_model", "peds", "sigma", "samples", "predictor")


class SweepGrid(BaseModel):
    """The values of each axis; a sweep runs their product."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    scenario: list[str] = Field(default_factory=lambda: ["corridor"], min_length=1)
    method: list[MethodName] = Field(default_factory=lambda: ["ha-mppi"], min_length=1)
    human_model: list[CrowdName] = Field(default_factory=lambda: ["social_force"], min_length=1)
    peds: list[int] = Field(default_factory=lambda: [2], min_length=1)
    sigma: list[float] = Field(
        default_factory=lambda: [0.05], min_length=1, description="risk.sigma of the planners"
    )
    samples: list[int] = Field(default_factory=lambda: [1024], min_length=1, description="K")
    predictor: list[PredictorName] = Field(
        default_factory=lambda: ["kf"], min_length=1, description="HA-MPPI's live predictor"
    )

    @field_validator("sigma")
    @classmethod
    def _sigmas(cls, v: list[float]) -> list[float]:
        for s in v:
            if not 0.0 < s < 1.0:
                raise ValueError(f"every sigma must lie in (0, 1), got {s}")
        return v

    @field_validator("peds", "samples")
    @classmethod
    def _counts(cls, v: list[int]) -> list[int]:
        if any(n < 0 for n in v):
            raise ValueError(f"counts must be ≥ 0, got {v}")
        return v


class SweepConfig(BaseModel):
    """A sweep file (YAML, TOML or JSON)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    grid: SweepGrid = Field(default_factory=SweepGrid)
    trials: int = Field(10, ge=1, description="seeded trials per cell")
    seed: int = Field(0, description="first trial seed (trials use seed, seed+1, …)")
    robot: RobotName = Field("husky", description="a name of robot.ROBOTS")
    atlas_run: str | None = Field(None, description="trained ATLAS run (predictor: atlas)")
    planner: PlannerSettings = Field(default_factory=dict, description="MPPIConfig settings")
    episode: EpisodeConfig = Field(default_factory=EpisodeConfig)
    record: list[Literal["calibration"]] = Field(
        default_factory=list,
        description="extra per-trial records (calibration: the chance "
        "constraint's counted-safe triples, experiments/calibration.py)",
    )
    cov_scale: dict[str, list[tuple[float, float]]] = Field(
        default_factory=dict,
        description="per predictor name: (along, cross) variance factors per horizon step "
        "applied to HA-MPPI's predicted covariance (xrdt calibrate fits them)",
    )

    def cells(self) -> list[dict[str, Any]]:
        """Every grid point as {axis: value}, in axis order."""
        values = [getattr(self.grid, a) for a in AXES]
        return [dict(zip(AXES, combo, strict=True)) for combo in itertools.product(*values)]

    def settings_digest(self) -> str:
        """Hash of everything but the grid: what makes a cell's rows comparable."""
        data = self.model_dump(mode="json", exclude={"grid"})
        return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]

    def jobs(self, cell: dict[str, Any]) -> list[Any]:
        """The cell's trials as benchmark Jobs."""
        from xrdt.experiments.bench import Job

        scale = self.cov_scale.get(cell["predictor"])
        return [
            Job(
                cell["method"],
                cell["scenario"],
                cell["peds"],
                self.seed + k,
                cell["human_model"],
                samples=cell["samples"],
                predictor=cell["predictor"],
                atlas_run=self.atlas_run,
                episode=self.episode,
                planner=merged(self.planner, {"risk": {"sigma": cell["sigma"]}}),
                robot=self.robot,
                record=tuple(self.record),
                cov_scale=None if scale is None else tuple((float(a), float(c)) for a, c in scale),
            )
            for k in range(self.trials)
        ]


def load_sweep(path: str | Path) -> SweepConfig:
    return load_config(path, SweepConfig, what="sweep file")


def cell_name(cell: dict[str, Any]) -> str:
    """A readable file stem for a cell (stable across runs; a scenario file is named by its stem
    and a hash of its path)."""
    scenario = str(cell["scenario"])
    if scenario.endswith((".yaml", ".yml", ".toml", ".json")):
        tag = hashlib.sha256(scenario.encode()).hexdigest()[:6]
        scenario = f"{Path(scenario).stem}-{tag}"
    raw = (
        f"{scenario}_{cell['method']}_{cell['human_model']}_{cell['peds']}p_"
        f"s{cell['sigma']:g}_K{cell['samples']}_{cell['predictor']}"
    )
    return re.sub(r"[^A-Za-z0-9_.=-]+", "-", raw)


def _write_atomic(path: Path, data: Any) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, default=float))
    os.replace(tmp, path)  # a reader never sees half a cell


def finished_cells(cfg: SweepConfig, out: Path) -> dict[str, list[dict[str, Any]]]:
    """Rows of the cells of `cfg` already written in `out`, by cell name. ValueError when a cell
    file was written with other settings."""
    digest = cfg.settings_digest()
    done = {}
    for cell in cfg.cells():
        name = cell_name(cell)
        path = out / "cells" / f"{name}.json"
        if not path.is_file():
            continue
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"cell file {path} is damaged ({exc}); delete it to rerun") from exc
        if data.get("settings") != digest:
            raise ValueError(
                f"cell file {path} was written by a sweep with other settings (trials, seed, "
                "robot, planner, episode, record or cov_scale); use another --out"
            )
        done[name] = data["rows"]
    return done


def run_sweep(
    cfg: SweepConfig,
    out: Path,
    executor: Any,
    progress: Callable[[int, int], None] | None = None,
    on_cell: Callable[[str, int, int], None] | None = None,
) -> dict[str, Any]:
    """Run every unfinished cell of `cfg` on `executor` (experiments.executors), writing each cell
    when its trials are done (then `on_cell(name, cells written, cells)`). Returns {"rows": all
    rows in cell order, "ran": trials run now, "skipped_cells": cells found finished,
    "wall_time_s": this run's time}."""
    from xrdt.experiments.bench import run_job
    from xrdt.experiments.benchrun import check_output_folder

    check_output_folder(out)  # a clear error before any trial runs
    (out / "cells").mkdir(exist_ok=True)
    _write_atomic(out / "sweep.json", cfg.model_dump(mode="json"))
    done = finished_cells(cfg, out)
    digest = cfg.settings_digest()
    cells = cfg.cells()
    pending = [c for c in cells if cell_name(c) not in done]
    jobs, owner = [], []
    for c in pending:
        for job in cfg.jobs(c):
            jobs.append(job)
            owner.append(cell_name(c))
    collected: dict[str, list[dict[str, Any]]] = {cell_name(c): [] for c in pending}
    by_name = {cell_name(c): c for c in cells}
    t0 = time.perf_counter()
    for n_done, (i, row) in enumerate(executor.map(run_job, jobs), start=1):
        name = owner[i]
        collected[name].append(row)
        if len(collected[name]) == cfg.trials:
            rows = sorted(collected.pop(name), key=lambda r: r["seed"])
            _write_atomic(
                out / "cells" / f"{name}.json",
                {"cell": by_name[name], "settings": digest, "rows": rows},
            )
            done[name] = rows
            if on_cell:
                on_cell(name, len(done), len(cells))
        if progress:
            progress(n_done, len(jobs))
    wall = time.perf_counter() - t0
    rows_all = [
        dict(r, cell=cell_name(c), sigma=c["sigma"]) for c in cells for r in done[cell_name(c)]
    ]
    return {
        "rows": rows_all,
        "ran": len(jobs),
        "skipped_cells": len(cells) - len(pending),
        "wall_time_s": wall,
    }


def summarise_cells(cfg: SweepConfig, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per cell: outcome rates, robot duration over successes, human duration, min distance
    (mean and 95% CI over trials) and the mean wall time of a trial."""
    import numpy as np

    from xrdt.experiments.bench import _stats

    out = []
    for cell in cfg.cells():
        sel = [r for r in rows if r.get("cell") == cell_name(cell)]
        if not sel:
            continue
        entry: dict[str, Any] = dict(cell, trials=len(sel))
        for key in ("success", "collision", "timeout"):
            entry[f"{key}_rate"] = float(np.mean([bool(r[key]) for r in sel]))
        ok = [r for r in sel if r["success"]]
        for key, use in (
            ("robot_duration_s", ok),
            ("human_duration_s", sel),
            ("min_distance_m", sel),
            ("wall_s", sel),
        ):
            m, _, hw, n = _stats(np.array([r[key] for r in use], dtype=float))
            entry[key] = {"mean": m, "ci95": hw, "n": n}
        out.append(entry)
    return out


def sweep_outputs(
    cfg: SweepConfig,
    out: Path,
    executor: Any,
    progress: Callable[[int, int], None] | None = None,
    on_cell: Callable[[str, int, int], None] | None = None,
) -> dict[str, Any]:
    """`run_sweep`, then results.json (every row and the per-cell summary) and table.md; the
    result adds the cell summaries, the executor and the mean per-trial cost."""
    run = run_sweep(cfg, out, executor, progress, on_cell)
    cells = summarise_cells(cfg, run["rows"])
    for c in cells:
        c["name"] = cell_name(c)
    trial_s = [r["wall_s"] for r in run["rows"]]
    result = {
        "cells": cells,
        "ran": run["ran"],
        "skipped_cells": run["skipped_cells"],
        "wall_time_s": run["wall_time_s"],
        "workers": executor.workers,
        "executor": executor.name,
        "trial_s_mean": sum(trial_s) / len(trial_s) if trial_s else float("nan"),
        "trials_total": len(run["rows"]),
    }
    # Trials are independent and each takes one core: the sweep's cost on C cores is about
    # trials × mean trial time / C (plus the slowest trial at the end).
    cost = result["trial_s_mean"] * len(trial_s)
    result["core_s"] = cost
    result["projected_s"] = {str(c): cost / c for c in (2, 16, 64, 256)}
    rows = [
        {k: v for k, v in r.items() if k not in ("trajectory", "calibration")} for r in run["rows"]
    ]
    (out / "results.json").write_text(
        json.dumps(
            {"sweep": cfg.model_dump(mode="json"), **result, "trials": rows},
            indent=1,
            default=float,
        )
    )
    (out / "table.md").write_text(sweep_markdown(result))
    return result


def sweep_markdown(result: dict[str, Any]) -> str:
    lines = [
        "| cell | trials | success / collision / timeout | robot dur. (s, successes) | "
        "human dur. (s) | min dist. (m) | trial (s) |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in result["cells"]:
        rd, hd, md = c["robot_duration_s"], c["human_duration_s"], c["min_distance_m"]
        lines.append(
            f"| {c['name']} | {c['trials']} | {c['success_rate']:.2f} / {c['collision_rate']:.2f}"
            f" / {c['timeout_rate']:.2f} | "
            + ("–" if rd["n"] == 0 else f"{rd['mean']:.2f} ± {rd['ci95']:.2f}")
            + f" | {hd['mean']:.2f} ± {hd['ci95']:.2f} | {md['mean']:.2f} ± {md['ci95']:.2f} | "
            f"{c['wall_s']['mean']:.2f} |"
        )
    lines += [
        "",
        "± : 95% CI half-width over trials. "
        f"{result['trials_total']} trials; this run: {result['ran']} trials in "
        f"{result['wall_time_s']:.1f} s on {result['workers']} workers ({result['executor']}). "
        f"All {result['trials_total']} trials cost {result['core_s']:.0f} core-seconds "
        f"({result['trial_s_mean']:.1f} s each): about "
        + ", ".join(f"{v / 60:.1f} min on {c} cores" for c, v in result["projected_s"].items())
        + ".",
    ]
    return "\n".join(lines) + "\n"
