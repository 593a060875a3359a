"""`xrdt calibrate`: measure the chance constraint's calibration in closed loop, fit a per-axis
covariance scaling on held-out episodes, and measure again with it.

Three resumable sweeps (experiments/sweeps.py) under the output folder:

1. `fit/`: HA-MPPI with each predictor at σ = `fit_sigma` on seeds `fit_seed…` (disjoint from the
   evaluation seeds); their residuals give each predictor's (along, cross) variance factor per
   horizon step (`calibration.fit_scales`), written to `scales.json`.
2. `raw/`: every predictor × σ on the evaluation seeds, as shipped.
3. `calibrated/`: the same trials with the fitted scaling (`residuals.ScaledCovariance`).

Two calibrations of σ itself run in `raw/` at other nominal σ': the largest nominal whose fit
episodes kept the observed rate ≤ the target ("σ-calibrated"), and the isotonic recalibration of
the predicted probability fitted on every fit episode ("isotonic", `fit_recalibration`: the
constraint g(P) ≤ σ is P ≤ σ'; its reliability diagram is drawn in g(P)), written to
`recalibration.json`.

Writes `calibration.json` (everything), `calibration.md` (the table), `reliability.png` and
`coverage.png`.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from xrdt.experiments.calibration import (
    SIGMAS,
    fit_recalibration,
    on_diagonal,
    recalibrated_nominal,
    recalibrated_reliability,
    summarise_calibration,
)
from xrdt.experiments.config import (
    CrowdName,
    EpisodeConfig,
    MethodName,
    PlannerSettings,
    PredictorName,
    RobotName,
)
from xrdt.experiments.sweeps import SweepConfig, SweepGrid, cell_name, run_sweep


class CalibrateConfig(BaseModel):
    """What `xrdt calibrate` measures (defaults: the paper's corridor with 2 people)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    scenario: str = "corridor"
    peds: int = Field(2, ge=1)
    human_model: CrowdName = "social_force"
    method: MethodName = "ha-mppi"
    predictors: list[PredictorName] = Field(default_factory=lambda: ["kf", "kf-own"], min_length=1)
    sigmas: list[float] = Field(default_factory=lambda: list(SIGMAS), min_length=1)
    trials: int = Field(10, ge=1, description="evaluation episodes per (predictor, σ)")
    seed: int = 0
    fit_trials: int = Field(10, ge=1, description="held-out episodes per predictor for the fit")
    fit_seed: int = Field(1000, description="first seed of the fit episodes")
    fit_sigma: float = Field(0.05, gt=0, lt=1, description="σ of the fit for the variance scaling")
    fit_sigmas: list[float] = Field(
        default_factory=lambda: [0.05, 0.1, 0.2, 0.3, 0.5],
        min_length=1,
        description="nominal σ run on the fit seeds, from which the σ calibration picks",
    )
    samples: int = Field(1024, ge=2, description="K")
    robot: RobotName = "husky"
    atlas_run: str | None = None
    planner: PlannerSettings = Field(default_factory=dict)
    episode: EpisodeConfig = Field(default_factory=EpisodeConfig)

    @model_validator(mode="after")
    def _fit_sigma_is_run(self) -> CalibrateConfig:
        if self.fit_sigma not in self.fit_sigmas:
            raise ValueError(
                f"fit_sigma {self.fit_sigma} must be one of fit_sigmas {self.fit_sigmas}"
            )
        for s in (*self.sigmas, *self.fit_sigmas):
            if not 0.0 < s < 1.0:
                raise ValueError(f"every σ must lie in (0, 1), got {s}")
        return self

    def sweep(self, sigmas: list[float], trials: int, seed: int, **extra: Any) -> SweepConfig:
        return SweepConfig(
            grid=SweepGrid(
                scenario=[self.scenario],
                method=[self.method],
                human_model=[self.human_model],
                peds=[self.peds],
                sigma=sigmas,
                samples=[self.samples],
                predictor=self.predictors,
            ),
            trials=trials,
            seed=seed,
            robot=self.robot,
            atlas_run=self.atlas_run,
            planner=self.planner,
            episode=self.episode,
            record=["calibration"],
            **extra,
        )


def pick_nominal(fits: dict[float, dict[str, Any]], target: float) -> float | None:
    """The largest nominal σ' whose fit episodes had no collision and whose observed violation
    rate among counted-safe triples, upper end of its 95% CI included, is ≤ `target` (None when
    no nominal qualifies). fits: nominal σ' -> {"calibration": summary, "collisions": int}."""
    ok = [
        s
        for s, f in fits.items()
        if f["collisions"] == 0
        and f["calibration"]["safe_triples"] > 0
        and f["calibration"]["violation_rate"] <= target
        and f["calibration"]["violation_ci95"][1] <= target
    ]
    return max(ok) if ok else None


def _records(rows: list[dict[str, Any]], cell: str) -> list[dict[str, Any]]:
    return [r["calibration"] for r in rows if r["cell"] == cell]


def _outcomes(rows: list[dict[str, Any]]) -> dict[str, Any]:
    from xrdt.experiments.bench import _stats

    ok = [r for r in rows if r["success"]]
    m, _, hw, n = _stats(np.array([r["robot_duration_s"] for r in ok], dtype=float))
    hm, _, hhw, _ = _stats(np.array([r["human_duration_s"] for r in rows], dtype=float))
    return {
        "trials": len(rows),
        "success": sum(bool(r["success"]) for r in rows),
        "collision": sum(bool(r["collision"]) for r in rows),
        "timeout": sum(bool(r["timeout"]) for r in rows),
        "robot_duration_s": {"mean": m, "ci95": hw, "n": n},
        "human_duration_s": {"mean": hm, "ci95": hhw},
        "min_distance_m": float(np.min([r["min_distance_m"] for r in rows])),
    }


def run_calibration(
    cfg: CalibrateConfig,
    out: Path,
    executor: Any,
    progress: Callable[[str, int, int], None] | None = None,
    on_cell: Callable[[str, int, int], None] | None = None,
) -> dict[str, Any]:
    """The three sweeps, the fit, the table and the figures; returns calibration.json's content."""
    from xrdt.experiments.benchrun import check_output_folder
    from xrdt.viz.calibration import coverage_plot, reliability_diagram

    check_output_folder(out)

    def stage(name: str, sweep: SweepConfig) -> dict[str, Any]:
        cb = None if progress is None else (lambda i, n: progress(name, i, n))
        return run_sweep(sweep, out / name, executor, cb, on_cell)

    fit_cfg = cfg.sweep(cfg.fit_sigmas, cfg.fit_trials, cfg.fit_seed)
    fit = stage("fit", fit_cfg)
    scales: dict[str, list[tuple[float, float]]] = {}
    nominal: dict[str, dict[float, float | None]] = {}
    recal: dict[str, dict[str, list[float]]] = {}
    iso_nominal: dict[str, dict[float, float | None]] = {}
    fit_table: list[dict[str, Any]] = []
    for pred in cfg.predictors:
        fits: dict[float, dict[str, Any]] = {}
        for c in fit_cfg.cells():
            if c["predictor"] != pred:
                continue
            name = cell_name(c)
            summary = summarise_calibration(_records(fit["rows"], name))
            rows = [r for r in fit["rows"] if r["cell"] == name]
            fits[c["sigma"]] = {
                "calibration": summary,
                "collisions": sum(bool(r["collision"]) for r in rows),
            }
            fit_table.append(
                {"predictor": pred, "sigma": c["sigma"], "outcomes": _outcomes(rows)}
                | {
                    k: summary[k]
                    for k in ("safe_triples", "safe_events", "violation_rate", "violation_ci95")
                }
            )
            if c["sigma"] == cfg.fit_sigma:
                scales[pred] = [(float(a), float(c2)) for a, c2 in summary["scales"]]
        nominal[pred] = {t: pick_nominal(fits, t) for t in cfg.sigmas}
        recal[pred] = fit_recalibration(
            [r["calibration"] for r in fit["rows"] if r["predictor"] == pred]
        )
        iso_nominal[pred] = {
            t: float(f"{recalibrated_nominal(recal[pred], t):.3g}") for t in cfg.sigmas
        }
    (out / "recalibration.json").write_text(
        json.dumps(
            {
                p: {"map": recal[p], "nominal": {f"{t:g}": v for t, v in iso_nominal[p].items()}}
                for p in cfg.predictors
            },
            indent=1,
        )
    )
    (out / "scales.json").write_text(json.dumps(scales, indent=1))
    (out / "nominal_sigma.json").write_text(
        json.dumps({p: {f"{t:g}": v for t, v in m.items()} for p, m in nominal.items()}, indent=1)
    )
    raw_cfg = cfg.sweep(cfg.sigmas, cfg.trials, cfg.seed)
    raw = stage("raw", raw_cfg)
    cal_cfg = cfg.sweep(cfg.sigmas, cfg.trials, cfg.seed, cov_scale=scales)
    cal = stage("calibrated", cal_cfg)

    # σ calibration: each target σ runs at its nominal σ' on the evaluation seeds. Same settings
    # as the raw sweep, so cells it already holds (σ' among the targets) are reused.
    def run_picks(picks: dict[str, dict[float, float | None]]) -> dict[str, Any]:
        """Each predictor's sweep at the nominal σ' its targets picked (None: no pick)."""
        runs = {}
        for pred in cfg.predictors:
            chosen = sorted({v for v in picks[pred].values() if v is not None})
            if chosen:
                sweep = cfg.model_copy(update={"predictors": [pred]}).sweep(
                    chosen, cfg.trials, cfg.seed
                )
                runs[pred] = (stage("raw", sweep), sweep)
        return runs

    runs_nominal = run_picks(nominal)
    runs_iso = run_picks(iso_nominal)

    table: list[dict[str, Any]] = []
    pooled: dict[str, dict[str, dict[str, Any]]] = {p: {} for p in cfg.predictors}

    def row_of(
        pred: str, variant: str, run: dict[str, Any], cell: dict[str, Any], target: float
    ) -> list[dict[str, Any]]:
        name = cell_name(cell)
        recs = _records(run["rows"], name)
        rows = [r for r in run["rows"] if r["cell"] == name]
        s = summarise_calibration(recs)
        s.pop("scales")
        table.append(
            {
                "predictor": pred,
                "variant": variant,
                "target_sigma": target,
                **s,
                "outcomes": _outcomes(rows),
            }
        )
        return recs

    for variant, run, sweep in (("raw", raw, raw_cfg), ("variance-scaled", cal, cal_cfg)):
        for pred in cfg.predictors:
            recs_all = []
            for cell in sweep.cells():
                if cell["predictor"] == pred:
                    recs_all += row_of(pred, variant, run, cell, cell["sigma"])
            pooled[pred][variant] = summarise_calibration(recs_all)

    def rows_at_picks(
        variant: str, runs: dict[str, Any], picks: dict[str, dict[float, float | None]]
    ) -> dict[str, list[dict[str, Any]]]:
        """A table row per (predictor, target σ) at its picked nominal σ'; returns each
        predictor's records, every episode once (targets sharing a σ' share its episodes)."""
        pooled_recs: dict[str, list[dict[str, Any]]] = {}
        for pred, (run, sweep) in runs.items():
            recs_all, seen = [], set()
            for target in cfg.sigmas:
                nom = picks[pred][target]
                if nom is None:
                    continue
                cell = next(c for c in sweep.cells() if c["sigma"] == nom)
                recs = row_of(pred, variant, run, cell, target)
                if variant == "isotonic":
                    table[-1]["recalibrated"] = recalibrated_reliability(recs, recal[pred])
                if nom not in seen:
                    seen.add(nom)
                    recs_all += recs
            pooled_recs[pred] = recs_all
        return pooled_recs

    for pred, recs in rows_at_picks("σ-calibrated", runs_nominal, nominal).items():
        pooled[pred]["σ-calibrated"] = summarise_calibration(recs)
    for pred, recs in rows_at_picks("isotonic", runs_iso, iso_nominal).items():
        iso = summarise_calibration(recs)
        iso["reliability"] = recalibrated_reliability(recs, recal[pred])
        pooled[pred]["isotonic (in g(P))"] = iso
    figures = [reliability_diagram(pooled, out), coverage_plot(pooled, out)]
    fit_scales_summary = {
        p: {
            "along_mean": float(np.mean([a for a, _ in s])),
            "cross_mean": float(np.mean([c for _, c in s])),
            "along_at_1s_2s_4s": [s[min(k, len(s) - 1)][0] for k in (9, 19, 39)],
            "cross_at_1s_2s_4s": [s[min(k, len(s) - 1)][1] for k in (9, 19, 39)],
        }
        for p, s in scales.items()
    }
    result = {
        "config": cfg.model_dump(mode="json"),
        "table": table,
        "fit": fit_table,
        "nominal_sigma": {p: {f"{t:g}": v for t, v in m.items()} for p, m in nominal.items()},
        "isotonic_nominal_sigma": {
            p: {f"{t:g}": v for t, v in m.items()} for p, m in iso_nominal.items()
        },
        "pooled": pooled,
        "scales": fit_scales_summary,
        "wall_time_s": {
            "fit": fit["wall_time_s"],
            "raw": raw["wall_time_s"],
            "variance-scaled": cal["wall_time_s"],
            "σ-calibrated": sum(r["wall_time_s"] for r, _ in runs_nominal.values()),
            "isotonic": sum(r["wall_time_s"] for r, _ in runs_iso.values()),
        },
        "trials_run": fit["ran"]
        + raw["ran"]
        + cal["ran"]
        + sum(r["ran"] for r, _ in runs_nominal.values())
        + sum(r["ran"] for r, _ in runs_iso.values()),
        "trial_s_mean": float(
            np.mean([r["wall_s"] for r in fit["rows"] + raw["rows"] + cal["rows"]])
        ),
        "figures": [str(f) for f in figures],
    }
    every = fit["rows"] + raw["rows"] + cal["rows"]
    in_raw = {r["cell"] for r in raw["rows"]}  # nominal cells the raw sweep already holds
    # Cells of the σ calibrations the raw sweep does not hold, each trial once (both σ
    # calibrations may pick the same nominal σ').
    extra = {
        (r["cell"], r["seed"]): r
        for run, _ in (*runs_nominal.values(), *runs_iso.values())
        for r in run["rows"]
        if r["cell"] not in in_raw
    }
    every += list(extra.values())
    core_s = float(sum(r["wall_s"] for r in every))
    result["core_s"] = core_s
    result["trials_total"] = len(every)
    result["projected_s"] = {str(c): core_s / c for c in (2, 16, 64, 256)}
    (out / "calibration.json").write_text(json.dumps(result, indent=1, default=float))
    (out / "calibration.md").write_text(calibration_markdown(result))
    return result


def _fmt_rate(r: dict[str, Any]) -> str:
    lo, hi = r["violation_ci95"]
    return f"{r['violation_rate']:.1e} [{lo:.1e}, {hi:.1e}]"


def calibration_markdown(result: dict[str, Any]) -> str:
    """The calibration tables: per predictor, variant and target σ; the fit; coverage; scales."""
    cfg = result["config"]
    lines = [
        f"Chance-constraint calibration in closed loop: {cfg['method']}, {cfg['scenario']}, "
        f"{cfg['peds']} people ({cfg['human_model']}), {cfg['trials']} episodes per row "
        f"(seeds {cfg['seed']}–{cfg['seed'] + cfg['trials'] - 1}); fits on {cfg['fit_trials']} "
        f"held-out episodes (seeds {cfg['fit_seed']}…). Observed rate: events among the triples "
        "the executed plan counted safe (P ≤ nominal σ'), 95% CI by episode bootstrap; expected: "
        "Σ P over those triples (what the model itself expects). raw: nominal σ' = target σ; "
        "variance-scaled: Σ scaled per axis and horizon step by the fitted factors; σ-calibrated: "
        "the largest nominal σ' whose fit episodes kept the observed rate (CI included) ≤ target; "
        "isotonic: σ' = the largest P whose isotonic recalibration g(P), fitted on all fit "
        "episodes, is ≤ target.",
        "",
        "| predictor | variant | target σ | nominal σ' | counted-safe triples | events | "
        "observed rate [95% CI] | expected events | success / coll. / timeout | "
        "robot dur. (s, successes) | human dur. (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in result["table"]:
        o = r["outcomes"]
        rd = o["robot_duration_s"]
        hd = o["human_duration_s"]
        lines.append(
            f"| {r['predictor']} | {r['variant']} | {r['target_sigma']:g} | {r['sigma']:g} | "
            f"{r['safe_triples']} | {r['safe_events']} | {_fmt_rate(r)} | "
            f"{r['expected_safe_events']:.1f} | {o['success']} / {o['collision']} / "
            f"{o['timeout']} | {rd['mean']:.2f} ± {rd['ci95']:.2f} | "
            f"{hd['mean']:.2f} ± {hd['ci95']:.2f} |"
        )
    lines += ["", "Fit episodes per nominal σ' (what the σ calibration chose from):", ""]
    lines.append(
        "| predictor | nominal σ' | counted-safe triples | events | observed rate "
        "[95% CI] | success / coll. / timeout |"
    )
    lines.append("|---|---|---|---|---|---|")
    for r in result.get("fit", []):
        o = r["outcomes"]
        lines.append(
            f"| {r['predictor']} | {r['sigma']:g} | {r['safe_triples']} | {r['safe_events']} | "
            f"{_fmt_rate(r)} | {o['success']} / {o['collision']} / {o['timeout']} |"
        )
    picks = "; ".join(
        f"{p}: " + ", ".join(f"σ {t} → {v if v is not None else 'none'}" for t, v in m.items())
        for p, m in result.get("nominal_sigma", {}).items()
    )
    iso = "; ".join(
        f"{p}: " + ", ".join(f"σ {t} → {v}" for t, v in m.items())
        for p, m in result.get("isotonic_nominal_sigma", {}).items()
    )
    lines += ["", f"Chosen nominal σ' per target: σ-calibrated {picks}; isotonic {iso}.", ""]
    lines += [
        "Reliability bins whose 95% interval (episode bootstrap, widened to Wilson) contains "
        "their predicted probability (all σ of a variant pooled; populated bins at P > 0):",
        "",
    ]
    for pred, variants in result["pooled"].items():
        cells = []
        for v, s in variants.items():
            inside, total = on_diagonal(s["reliability"])
            cells.append(f"{v} {inside} of {total}")
        lines.append(f"- {pred}: " + "; ".join(cells))
    lines += ["", "95%-ellipse coverage per horizon second (all σ of a variant pooled):", ""]
    lines.append("| predictor | variant | 1 s | 2 s | 3 s | 4 s |")
    lines.append("|---|---|---|---|---|---|")
    for pred, variants in result["pooled"].items():
        for v, s in variants.items():
            lines.append(
                f"| {pred} | {v} | " + " | ".join(f"{c:.3f}" for c in s["coverage95"]) + " |"
            )
    if "core_s" in result:
        proj = ", ".join(f"{v / 60:.1f} min on {c} cores" for c, v in result["projected_s"].items())
        lines += [
            "",
            f"Cost: {result['trials_total']} trials, {result['core_s']:.0f} core-seconds "
            f"({result['trial_s_mean']:.1f} s per trial): about {proj}.",
        ]
    lines += ["", "Fitted variance factors (along-track, cross-track) at 1 s, 2 s and 4 s:", ""]
    for p, s in result["scales"].items():
        a = ", ".join(f"{x:.2f}" for x in s["along_at_1s_2s_4s"])
        c = ", ".join(f"{x:.2f}" for x in s["cross_at_1s_2s_4s"])
        lines.append(f"- {p}: along {a}; cross {c}")
    return "\n".join(lines) + "\n"
