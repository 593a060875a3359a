"""AnalyticRisk against an exact reference, in float32 and float64, by kind of covariance.

For each class of Σ (isotropic, anisotropic up to 10:1 in std, very anisotropic 10–1000:1,
near-singular 1e3–1e5:1, i.e. variance ratios down to 1e-10, and d = 0), draws random offsets
within 2.5 m, evaluates `AnalyticRisk` (probabilities and decisions P_coll > σ = 0.05, r = 0.8 m)
and compares with `disc_probability_reference` (scipy's adaptive quadrature, float64), and on a
subset with a 10⁶-sample Monte Carlo. Also the two cases from issue 10.

    python benchmarks/risk_agreement.py --out out/bench_risk
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

from machine import cpu_name  # benchmarks/machine.py, next to this script
from xrdt.planning.risk import AnalyticRisk, disc_probability_reference, monte_carlo_reference

R, SIGMA = 0.8, 0.05
console = Console()


def _rot(t: float) -> np.ndarray:
    return np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])


def cases(kind: str, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    major = rng.uniform(0.02, 1.5, n)
    lo, hi = {
        "isotropic": (0, 0),
        "anisotropic ≤ 10:1": (0, 1),
        "very anisotropic 10–1e3:1": (1, 3),
        "near-singular 1e3–1e5:1": (3, 5),
        "d = 0, any ratio ≤ 1e5:1": (0, 5),
    }[kind]
    minor = major / 10 ** rng.uniform(lo, hi, n)
    ang = rng.uniform(0, np.pi, n)
    covs = np.stack(
        [
            _rot(t) @ np.diag([M * M, m * m]) @ _rot(t).T
            for t, M, m in zip(ang, major, minor, strict=True)
        ]
    )
    d = np.zeros(n) if kind.startswith("d = 0") else rng.uniform(0, 2.5, n)
    ph = rng.uniform(0, 2 * np.pi, n)
    return np.stack([d * np.cos(ph), d * np.sin(ph)], -1), covs


def evaluate(
    rel: np.ndarray, covs: np.ndarray, dtype: torch.dtype
) -> tuple[np.ndarray, np.ndarray]:
    pos = torch.tensor(rel[None], dtype=dtype)
    mean = torch.zeros(1, len(rel), 2, dtype=dtype)
    res = AnalyticRisk().evaluate(pos, mean, torch.tensor(covs[None], dtype=dtype), R, SIGMA)
    return res.probability[0, :, 0].double().numpy(), res.violation[0, :, 0].numpy()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("out/bench_risk"))
    ap.add_argument("--n", type=int, default=2000, help="cases per class")
    ap.add_argument("--mc", type=int, default=100, help="cases per class also checked by MC")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    kinds = (
        "isotropic",
        "anisotropic ≤ 10:1",
        "very anisotropic 10–1e3:1",
        "near-singular 1e3–1e5:1",
        "d = 0, any ratio ≤ 1e5:1",
    )
    rows = []
    for kind in kinds:
        rel, covs = cases(kind, args.n, rng)
        ref = disc_probability_reference(rel, covs, R)
        mc = monte_carlo_reference(
            torch.tensor(rel[: args.mc]), torch.tensor(covs[: args.mc]), R
        ).numpy()
        clear = np.abs(ref - SIGMA) > 1e-4
        for dtype in (torch.float32, torch.float64):
            p, v = evaluate(rel, covs, dtype)
            rows.append(
                {
                    "covariance": kind,
                    "dtype": str(dtype).replace("torch.", ""),
                    "cases": len(rel),
                    "max_abs_error": float(np.abs(p - ref).max()),
                    "mean_abs_error": float(np.abs(p - ref).mean()),
                    "decisions_agree": float((v[clear] == (ref[clear] > SIGMA)).mean()),
                    "max_abs_error_vs_mc_1e6": float(np.abs(p[: args.mc] - mc).max()),
                }
            )
    S1 = _rot(0.7) @ np.diag([0.05, 5e-12]) @ _rot(0.7).T
    named = [
        ("Σ = R(0.7)·diag(0.05, 5e-12)·Rᵀ, rel (0.2, 0.1)", np.array([[0.2, 0.1]]), S1[None]),
        ("Σ = diag(0.5, 0.01), d = 0", np.zeros((1, 2)), np.diag([0.5, 0.01])[None]),
    ]
    specific = []
    for name, rel, cov in named:
        ref = float(disc_probability_reference(rel, cov, R)[0])
        mc = float(monte_carlo_reference(torch.tensor(rel), torch.tensor(cov), R)[0])
        p32 = float(evaluate(rel, cov, torch.float32)[0][0])
        p64 = float(evaluate(rel, cov, torch.float64)[0][0])
        specific.append(
            {"case": name, "reference": ref, "mc_1e6": mc, "float32": p32, "float64": p64}
        )

    t = Table(title=f"AnalyticRisk vs exact reference (r = {R} m, σ = {SIGMA}) — {cpu_name()}")
    for c in (
        "covariance",
        "dtype",
        "cases",
        "max |ΔP|",
        "mean |ΔP|",
        "decisions agree",
        "max |ΔP| vs MC",
    ):
        t.add_column(c, justify="left" if c in ("covariance", "dtype") else "right")
    for r in rows:
        t.add_row(
            r["covariance"],
            r["dtype"],
            str(r["cases"]),
            f"{r['max_abs_error']:.1e}",
            f"{r['mean_abs_error']:.1e}",
            f"{100 * r['decisions_agree']:.2f}%",
            f"{r['max_abs_error_vs_mc_1e6']:.1e}",
        )
    console.print(t)
    s = Table(title="The cases of issue 10")
    for c in ("case", "reference", "MC 1e6", "float32", "float64"):
        s.add_column(c, justify="left" if c == "case" else "right")
    for r in specific:
        s.add_row(
            r["case"], *(f"{r[k]:.4f}" for k in ("reference", "mc_1e6", "float32", "float64"))
        )
    console.print(s)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "risk_agreement.json").write_text(
        json.dumps({"cpu": cpu_name(), "rows": rows, "cases": specific}, indent=2)
    )
    console.print(f"wrote {args.out / 'risk_agreement.json'}")


if __name__ == "__main__":
    main()
