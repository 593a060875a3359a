"""Does the chance constraint deliver what it promises? Its calibration measured in closed loop.

For every planner step, person and horizon step k of the executed plan, the planner's own risk
evaluator gives the predicted collision probability P = P(‖x_person(t+k·dt) − p_plan(k)‖ < r) under
the prediction it planned against (r: robot radius + human radius). After the episode the person's
true position says whether that event happened. A triple with P ≤ σ is one the plan *counted as
safe*; the constraint is honest when the rate of events among those is ≤ σ, and calibrated when
the events among triples predicted at P happen at rate P (the reliability diagram).

Triples whose time lies after the episode's end (goal reached, collision) are not counted. Triples
of one episode are strongly correlated, so confidence intervals resample episodes (cluster
bootstrap), never triples.

The same records give the 95%-ellipse coverage per horizon second and each horizon step's
normalised squared residual along and across the person's predicted walking direction; their means
are the maximum-likelihood variance factors that `prediction.residuals.ScaledCovariance` applies
(`fit_scales`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

# Predicted-probability bins of the reliability diagram (log-spaced: almost all triples are far).
EDGES = (0.0, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 0.03, 0.1, 0.3, 1.0 + 1e-9)
SIGMAS = (0.01, 0.05, 0.1, 0.2)
# Fine log-spaced bins (and P = 0 in the first) from which the isotonic recalibration is fitted.
FINE_EDGES = (0.0, *(float(x) for x in np.geomspace(1e-9, 1.0, 46)[:-1]), 1.0 + 1e-9)
CHI2_95 = 5.991464547107979  # chi²(2) 95% quantile: the 95% ellipse
NEAR_M = 3.0  # residual direction is measured for people closer than this to the plan, m


def _frame(mean: np.ndarray, current: np.ndarray) -> np.ndarray:
    from xrdt.prediction.residuals import _frame as frame

    return frame(mean, current)


def episode_calibration(result: Any, planner: Any) -> dict[str, Any]:
    """Calibration counts of one episode run with `record_plans=True` (sim/episode.py).

    Returns JSON-ready sums: reliability bins (n, Σ predicted P, events), counted-safe triples and
    their events at each σ of SIGMAS (and at the planner's own σ), the model's expected events
    among the triples counted safe at the planner's σ, 95%-ellipse coverage per horizon second,
    and per horizon step the sums of normalised squared residuals along / across track."""
    from xrdt.planning.risk import AnalyticRisk

    chance = getattr(planner, "chance", None)
    evaluator = chance.evaluator if chance is not None else AnalyticRisk()
    sigma = float(chance.sigma) if chance is not None else float(planner.config.risk.sigma)
    radius = float(getattr(planner, "safety_radius", planner.robot.radius + 0.3))
    dt = float(planner.config.dt)
    N = int(planner.config.horizon)
    seconds = int(np.ceil(N * dt - 1e-9))
    nb = len(EDGES) - 1
    bins_n, bins_p, bins_e = np.zeros(nb), np.zeros(nb), np.zeros(nb)
    nf = len(FINE_EDGES) - 1
    fine_n, fine_p, fine_e = np.zeros(nf), np.zeros(nf), np.zeros(nf)
    safe_n = {s: 0 for s in (*SIGMAS, sigma)}
    safe_e = {s: 0 for s in (*SIGMAS, sigma)}
    expected_safe = 0.0
    cov_n, cov_in = np.zeros(seconds), np.zeros(seconds)
    res_n, res_a, res_c = np.zeros(N), np.zeros(N), np.zeros(N)
    away_n, away_sum = np.zeros(seconds), np.zeros(seconds)
    people = np.asarray(result.people, dtype=np.float64)  # (T, H, 2) at the planner's rate
    T = len(people)
    for rec in result.plans:
        if rec.cov is None or len(rec.track_ids) == 0:
            continue
        steps = min(N, T - 1 - rec.step)  # horizon steps that happened before the end
        if steps <= 0:
            continue
        H = len(rec.track_ids)
        mean = rec.mean[:, :steps]
        cov = rec.cov[:, :steps]
        pos = rec.positions[:steps]
        with torch.no_grad():
            p = evaluator.probability(
                torch.as_tensor(pos[None], dtype=torch.float64),
                torch.as_tensor(mean, dtype=torch.float64),
                torch.as_tensor(cov, dtype=torch.float64),
                radius,
            )[0].numpy()  # (steps, H)
        truth = people[rec.step + 1 : rec.step + 1 + steps][:, rec.track_ids]  # (steps, H, 2)
        event = np.linalg.norm(truth - pos[:, None, :], axis=-1) < radius  # (steps, H)
        idx = np.clip(np.searchsorted(EDGES, p, side="right") - 1, 0, nb - 1)
        np.add.at(bins_n, idx, 1)
        np.add.at(bins_p, idx, p)
        np.add.at(bins_e, idx, event)
        fi = np.clip(np.searchsorted(FINE_EDGES, p, side="right") - 1, 0, nf - 1)
        np.add.at(fine_n, fi, 1)
        np.add.at(fine_p, fi, p)
        np.add.at(fine_e, fi, event)
        for s in safe_n:
            ok = p <= s
            safe_n[s] += int(ok.sum())
            safe_e[s] += int((ok & event).sum())
        expected_safe += float(p[p <= sigma].sum())
        # Residuals in each person's walking frame (the frame ScaledCovariance scales in).
        resid = truth - mean.transpose(1, 0, 2)  # (steps, H, 2)
        sec = np.minimum((np.arange(steps) * dt + 1e-9).astype(int), seconds - 1)
        for h in range(H):
            R = _frame(rec.mean[h], rec.mean[h, 0])
            c = cov[h]  # (steps, 2, 2)
            e = resid[:, h]
            inv = np.linalg.inv(c + 1e-12 * np.eye(2))
            m2 = np.einsum("ti,tij,tj->t", e, inv, e)
            np.add.at(cov_n, sec, 1)
            np.add.at(cov_in, sec, m2 <= CHI2_95)
            ew = e @ R  # (steps, 2): along, cross
            cw = np.einsum("ji,tjk,kl->til", R, c, R)  # Rᵀ Σ R
            res_n[:steps] += 1
            res_a[:steps] += ew[:, 0] ** 2 / np.maximum(cw[:, 0, 0], 1e-12)
            res_c[:steps] += ew[:, 1] ** 2 / np.maximum(cw[:, 1, 1], 1e-12)
            gap = mean[h] - pos  # (steps, 2): from the planned robot position to the prediction
            d = np.linalg.norm(gap, axis=-1)
            near = d < NEAR_M
            if near.any():
                u = gap[near] / np.maximum(d[near], 1e-9)[:, None]
                np.add.at(away_n, sec[near], 1)
                np.add.at(away_sum, sec[near], np.einsum("ti,ti->t", e[near], u))
    return {
        "sigma": sigma,
        "radius": radius,
        "dt": dt,
        "bins": {
            "edges": list(EDGES),
            "n": bins_n.tolist(),
            "p_sum": bins_p.tolist(),
            "events": bins_e.tolist(),
        },
        "fine": {"n": fine_n.tolist(), "p_sum": fine_p.tolist(), "events": fine_e.tolist()},
        "safe": {f"{s:g}": {"n": safe_n[s], "events": safe_e[s]} for s in safe_n},
        "expected_safe_events": expected_safe,
        "coverage": {"n": cov_n.tolist(), "inside": cov_in.tolist()},
        "residuals": {"n": res_n.tolist(), "along": res_a.tolist(), "cross": res_c.tolist()},
        "away": {"n": away_n.tolist(), "sum": away_sum.tolist()},
    }


def fit_scales(records: list[dict[str, Any]], lo: float = 0.05, hi: float = 20.0) -> np.ndarray:
    """(N, 2) along/cross variance factors: the mean normalised squared residual per horizon step
    over `records` (the Gaussian maximum-likelihood scale of Σ), clipped to [lo, hi]; steps
    without data get the factor of the nearest step with data."""
    n = np.sum([r["residuals"]["n"] for r in records], axis=0)
    a = np.sum([r["residuals"]["along"] for r in records], axis=0)
    c = np.sum([r["residuals"]["cross"] for r in records], axis=0)
    if not (n > 0).any():
        raise ValueError("no residuals to fit: the records hold no predicted person")
    with np.errstate(invalid="ignore", divide="ignore"):
        sc = np.stack((a / n, c / n), axis=1)
    have = np.nonzero(n > 0)[0]
    for k in np.nonzero(n == 0)[0]:
        sc[k] = sc[have[np.argmin(np.abs(have - k))]]
    return np.clip(sc, lo, hi)


def fit_recalibration(records: list[dict[str, Any]]) -> dict[str, list[float]]:
    """Isotonic recalibration of the predicted collision probability (Zadrozny & Elkan, KDD
    2002): the non-decreasing map g from the model's P to the observed event frequency, fitted
    by weighted isotonic regression (scipy) on the fine bins of `records` (held-out episodes).
    Returns the knots {"p": bin mean P, "g": g there, "n": triples per bin}; g is linear between
    knots and constant beyond them (`recalibrate`)."""
    from scipy.optimize import isotonic_regression

    if not records or any("fine" not in r for r in records):
        raise ValueError(
            "no fine reliability bins in the records (made before the isotonic recalibration): "
            "run the fit episodes again"
        )
    n = np.sum([r["fine"]["n"] for r in records], axis=0)
    ps = np.sum([r["fine"]["p_sum"] for r in records], axis=0)
    e = np.sum([r["fine"]["events"] for r in records], axis=0)
    keep = n > 0
    if not keep.any():
        raise ValueError("no triples to fit the recalibration on")
    x, y, w = ps[keep] / n[keep], e[keep] / n[keep], n[keep]
    g = isotonic_regression(y, weights=w, increasing=True).x
    return {"p": x.tolist(), "g": [float(v) for v in g], "n": w.tolist()}


def recalibrate(p: np.ndarray, fit: dict[str, list[float]]) -> np.ndarray:
    """g(P) for predicted probabilities p (any shape) under a `fit_recalibration` fit."""
    return np.interp(np.asarray(p, dtype=float), fit["p"], fit["g"])


def recalibrated_nominal(fit: dict[str, list[float]], target: float, top: float = 0.95) -> float:
    """The nominal σ' for a target σ: the largest model P whose recalibrated probability is ≤ σ
    (g is non-decreasing, so g(P) ≤ σ ⟺ P ≤ σ'), interpolated between knots. Where g never
    exceeds σ in the data it is the largest P observed: beyond the data nothing is known and the
    map is not extrapolated. Capped at `top`; at least the smallest knot."""
    x, g = np.asarray(fit["p"]), np.asarray(fit["g"])
    above = np.nonzero(g > target)[0]
    if above.size == 0:
        nominal = float(x[-1])
    elif above[0] == 0:
        nominal = float(x[0])
    else:
        i = int(above[0])
        t = (target - g[i - 1]) / max(g[i] - g[i - 1], 1e-300)
        nominal = float(x[i - 1] + t * (x[i] - x[i - 1]))
    return float(min(max(nominal, 1e-6), top))


def recalibrated_reliability(
    records: list[dict[str, Any]], fit: dict[str, list[float]]
) -> dict[str, list[float]]:
    """The reliability diagram of g(P) over `records`: each fine bin's triples at g(its mean P),
    re-binned on EDGES (the same layout as `summarise_calibration`'s "reliability")."""
    n = np.sum([r["fine"]["n"] for r in records], axis=0)
    ps = np.sum([r["fine"]["p_sum"] for r in records], axis=0)
    e = np.sum([r["fine"]["events"] for r in records], axis=0)
    keep = n > 0
    cal = recalibrate(ps[keep] / n[keep], fit)
    nb = len(EDGES) - 1
    idx = np.clip(np.searchsorted(EDGES, cal, side="right") - 1, 0, nb - 1)
    bn, bp, be = np.zeros(nb), np.zeros(nb), np.zeros(nb)
    np.add.at(bn, idx, n[keep])
    np.add.at(bp, idx, cal * n[keep])
    np.add.at(be, idx, e[keep])
    onehot = np.zeros((int(keep.sum()), nb))
    onehot[np.arange(len(idx)), idx] = 1.0
    per_n = np.array([np.asarray(r["fine"]["n"])[keep] for r in records]) @ onehot
    per_e = np.array([np.asarray(r["fine"]["events"])[keep] for r in records]) @ onehot
    with np.errstate(invalid="ignore", divide="ignore"):
        return {
            "edges": list(EDGES),
            "n": bn.tolist(),
            "predicted": (bp / bn).tolist(),
            "observed": (be / bn).tolist(),
            "events": be.tolist(),
            "ci95": _bootstrap_bins(per_n, per_e),
        }


def wilson_interval(k: float, n: float, z: float = 1.96) -> tuple[float, float]:
    if n <= 0:
        return float("nan"), float("nan")
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(c - h, 0.0), c + h


def bin_interval(rel: dict[str, Any], b: int) -> tuple[float, float]:
    """95% interval of reliability bin b's observed frequency: the union of the Wilson interval
    (triples as independent) and, where `rel` has one, the episode bootstrap ("ci95"), which
    is wider where events cluster in episodes but [0, 0] in a bin without events."""
    lo, hi = wilson_interval(float(rel["events"][b]), float(rel["n"][b]))
    if "ci95" in rel and np.all(np.isfinite(rel["ci95"][b])):
        lo, hi = min(lo, rel["ci95"][b][0]), max(hi, rel["ci95"][b][1])
    return lo, hi


def on_diagonal(rel: dict[str, Any]) -> tuple[int, int]:
    """(bins whose `bin_interval` contains their mean predicted probability, populated bins
    with a predicted probability > 0)."""
    inside = total = 0
    for b, (n, x) in enumerate(zip(rel["n"], rel["predicted"], strict=True)):
        if n > 0 and np.isfinite(x) and x > 0:
            total += 1
            lo, hi = bin_interval(rel, b)
            inside += int(lo <= x <= hi)
    return inside, total


def _bootstrap_bins(
    n: np.ndarray, e: np.ndarray, draws: int = 2000, seed: int = 0
) -> list[list[float]]:
    """Per reliability bin, the 95% percentile interval of its observed frequency Σe/Σn
    resampling episodes; n, e: (episodes, bins). Triples of one episode are correlated (one
    close encounter makes several events), so per-triple intervals are too narrow. A bin
    without events gets [0, 0]: the bootstrap cannot bound it from above."""
    if n.ndim != 2 or len(n) == 0:
        return [[float("nan"), float("nan")] for _ in range(n.shape[-1] if n.ndim else 0)]
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(n), size=(draws, len(n)))
    tot, ev = n[idx].sum(1), e[idx].sum(1)  # (draws, bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        rates = np.where(tot > 0, ev / np.maximum(tot, 1), np.nan)
    out = []
    for b in range(n.shape[1]):
        col = rates[:, b][np.isfinite(rates[:, b])]
        lo, hi = np.percentile(col, [2.5, 97.5]) if col.size else (np.nan, np.nan)
        out.append([float(lo), float(hi)])
    return out


def _bootstrap_rate(
    n: np.ndarray, e: np.ndarray, draws: int = 2000, seed: int = 0
) -> tuple[float, float]:
    """95% percentile interval of Σe/Σn resampling episodes (rows of n, e)."""
    if len(n) == 0 or n.sum() == 0:
        return float("nan"), float("nan")
    ((lo, hi),) = _bootstrap_bins(n[:, None], e[:, None], draws, seed)
    return lo, hi


def summarise_calibration(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Pooled calibration of a set of episodes (one condition): the counted-safe violation rate at
    each episode's planner σ with its episode-bootstrap CI ("sigma": their σ, None when mixed),
    the reliability bins, coverage per horizon second, mean residual towards/away from the robot
    per second, and the variance factors."""
    if not records:
        raise ValueError("no calibration records")
    # Each episode counts at its own planner's σ: a pool may mix σ (a recalibration's targets
    # pick different nominal σ', and an episode records only the standard σ and its own).
    sigmas = {r["sigma"] for r in records}
    sigma = records[0]["sigma"] if len(sigmas) == 1 else None
    n = np.array([r["safe"][f"{r['sigma']:g}"]["n"] for r in records], dtype=float)
    e = np.array([r["safe"][f"{r['sigma']:g}"]["events"] for r in records], dtype=float)
    lo, hi = _bootstrap_rate(n, e)
    bins_n = np.sum([r["bins"]["n"] for r in records], axis=0)
    bins_p = np.sum([r["bins"]["p_sum"] for r in records], axis=0)
    bins_e = np.sum([r["bins"]["events"] for r in records], axis=0)
    cov_n = np.sum([r["coverage"]["n"] for r in records], axis=0)
    cov_in = np.sum([r["coverage"]["inside"] for r in records], axis=0)
    away_n = np.sum([r["away"]["n"] for r in records], axis=0)
    away_s = np.sum([r["away"]["sum"] for r in records], axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return {
            "sigma": sigma,
            "episodes": len(records),
            "safe_triples": int(n.sum()),
            "safe_events": int(e.sum()),
            "violation_rate": float(e.sum() / n.sum()) if n.sum() else float("nan"),
            "violation_ci95": [lo, hi],
            "expected_safe_events": float(sum(r["expected_safe_events"] for r in records)),
            "reliability": {
                "edges": records[0]["bins"]["edges"],
                "n": bins_n.tolist(),
                "predicted": (bins_p / bins_n).tolist(),
                "observed": (bins_e / bins_n).tolist(),
                "events": bins_e.tolist(),
                "ci95": _bootstrap_bins(
                    np.array([r["bins"]["n"] for r in records], dtype=float),
                    np.array([r["bins"]["events"] for r in records], dtype=float),
                ),
            },
            "coverage95": (cov_in / cov_n).tolist(),
            "away_m": (away_s / away_n).tolist(),
            "scales": fit_scales(records).tolist(),
        }
