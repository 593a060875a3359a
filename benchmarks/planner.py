"""Planner step benchmark: one control step, N = 40, dt = 0.1 s, two oncoming people.

Times, in one process and interleaved round-robin, a full `step()` of VanillaMPPI, HA-MPPI with
each risk evaluator, DRA-MPPI, and two anchors: pytorch_mppi 0.9.1's `MPPI.command()` on the same
dynamics and (vanilla) cost terms, and one fused MPPI step of the same size under torch.compile
(`fused_probe.py`: rollout, goal/effort/people costs, the exact isotropic chance test, softmax
update, noise draw included), for K in {256, 1024, 4096}: median and p90 over >= 50 steps after
warm-up, and HA-MPPI's ratio to each anchor. Also measures each evaluator's decision agreement
with a 10⁶-sample Monte Carlo on the rollouts.

    python benchmarks/planner.py --out out/bench          # or: make bench
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

from fused_probe import probe_for  # benchmarks/fused_probe.py
from machine import cpu_name  # benchmarks/machine.py, next to this script
from xrdt.experiments.encounters import Encounter, oncoming_encounter
from xrdt.planning import DRAMPPI, HAMPPI, MPPIConfig, MPPIPlanner, VanillaMPPI
from xrdt.planning.costs import RolloutBatch
from xrdt.planning.risk import make_risk_evaluator, monte_carlo_reference
from xrdt.robot import Unicycle

console = Console()
# HA-MPPI's default step against the anchors measured in the same run: at most 3x one fused
# step of the same size, and at most a quarter of pytorch_mppi's lean command().
TARGET_VS_PROBE = 3.0
TARGET_VS_PYTORCH_MPPI = 0.25


def make_ours(kind: str, K: int, enc: Encounter, seed: int) -> MPPIPlanner:
    cfg = MPPIConfig(num_samples=K)
    if kind == "vanilla":
        return VanillaMPPI(cfg, world=enc.world, seed=seed)
    if kind == "dra-mppi":
        return DRAMPPI(cfg, world=enc.world, seed=seed)
    evaluator = kind.split(":")[1]
    cfg = cfg.model_copy(update={"risk": cfg.risk.model_copy(update={"evaluator": evaluator})})
    return HAMPPI(cfg, world=enc.world, seed=seed)


class PytorchMPPIAdapter:
    """pytorch_mppi's MPPI on our unicycle and our vanilla cost terms.

    The state is augmented with the last two applied controls (x, y, yaw, u_t, u_{t-1}) so that
    the smoothness term and the acceleration limit see them; velocity limits are pytorch_mppi's
    u_min/u_max, the acceleration limit is applied inside the dynamics.
    """

    def __init__(self, K: int, enc: Encounter, seed: int) -> None:
        from pytorch_mppi import MPPI

        torch.manual_seed(seed)
        self.ref = VanillaMPPI(MPPIConfig(num_samples=K), world=enc.world, seed=seed)
        cfg = self.ref.config
        self.dt = cfg.dt
        self.robot = self.ref.robot
        lim = self.robot.limits
        self.step_lim = torch.tensor([lim.accel_max * cfg.dt, lim.alpha_max * cfg.dt])
        self.goal = torch.tensor([*enc.goal[:2], float("nan")], dtype=torch.float32)
        mean, cov = enc.prediction.validated(cfg.horizon, dtype=torch.float32, device="cpu")
        self.mean, self.cov = mean, cov
        self.terms = [t for t in self.ref.terms if type(t).__name__ != "ChanceConstraintCost"]
        lo, hi = self.robot.control_bounds()
        std = torch.tensor(cfg.noise_std)
        self.mppi = MPPI(
            self._dynamics,
            self._running_cost,
            7,
            torch.diag(std**2),
            num_samples=K,
            horizon=cfg.horizon,
            lambda_=cfg.temperature,
            u_min=lo,
            u_max=hi,
            terminal_state_cost=self._terminal,
            step_dependent_dynamics=True,
        )
        self.state = torch.tensor([*enc.state, 0.0, 0.0, 0.0, 0.0], dtype=torch.float32)

    def _dynamics(self, s: torch.Tensor, u: torch.Tensor, t: int) -> torch.Tensor:
        prev = s[:, 3:5]
        u = torch.minimum(torch.maximum(u, prev - self.step_lim), prev + self.step_lim)
        nxt = Unicycle.step(s[:, :3], u, self.dt)
        return torch.cat((nxt, u, prev), dim=1)

    def _batch(self, s: torch.Tensor, u: torch.Tensor, t: int) -> RolloutBatch:
        states = torch.stack((s[:, :3], s[:, :3]), dim=1)  # index 0 unused by stage costs
        return RolloutBatch(
            states,
            s[:, None, 3:5],  # the applied control (after the rate limit) lives in the state
            s[:, 5:7],
            self.goal,
            self.mean[:, t : t + 1],
            None if self.cov is None else self.cov[:, t : t + 1],
            self.dt,
        )

    def _running_cost(self, s: torch.Tensor, u: torch.Tensor, t: int) -> torch.Tensor:
        b = self._batch(s, u, t)
        total = torch.zeros(s.shape[0])
        for term in self.terms:
            c = term.stage(b)
            if c is not None:
                total = total + c[:, 0]
        return total

    def _terminal(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        end = states[0, :, -1, :3]
        b = RolloutBatch(
            end[:, None].expand(-1, 2, -1),
            actions[0, :, -1:],
            torch.zeros(2),
            self.goal,
            self.mean[:, -1:],
            None,
            self.dt,
        )
        total = torch.zeros(end.shape[0])
        for term in self.terms:
            c = term.terminal(b)
            if c is not None:
                total = total + c
        return total

    def step(self) -> torch.Tensor:
        return self.mppi.command(self.state)


def agreement(enc: Encounter, K: int, seed: int, triples: int) -> dict[str, float]:
    """Share of (rollout, step, person) decisions that match a 10⁶-sample Monte Carlo."""
    planner = HAMPPI(MPPIConfig(num_samples=K), world=enc.world, seed=seed)
    for _ in range(3):
        planner.step(enc.state, enc.goal, enc.prediction)
    roll = planner.sample_rollouts(enc.state, K)[:, 1:, :2].to(torch.float64)
    mean = torch.as_tensor(enc.prediction.mean, dtype=torch.float64)
    cov = torch.as_tensor(enc.prediction.cov, dtype=torch.float64)
    Kr, N, H = roll.shape[0], roll.shape[1], mean.shape[0]
    rng = np.random.default_rng(seed)
    idx = rng.choice(Kr * N * H, triples, replace=False)
    k, n, h = np.unravel_index(idx, (Kr, N, H))
    ref = monte_carlo_reference(roll[k, n] - mean[h, n], cov[h, n], 0.8).numpy() > 0.05
    out = {}
    for name in ("analytic", "mc", "density"):
        ev = make_risk_evaluator(name, generator=torch.Generator().manual_seed(seed))
        res = ev.evaluate(roll, mean, cov, 0.8, 0.05)
        out[name] = float((res.violation[k, n, h].numpy() == ref).mean())
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("out/bench"))
    ap.add_argument("--samples", type=int, nargs="+", default=[256, 1024, 4096])
    ap.add_argument("--steps", type=int, default=50, help="measured steps per method (>= 50)")
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--threads", type=int, default=torch.get_num_threads())
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--agreement-triples", type=int, default=400)
    ap.add_argument(
        "--methods",
        nargs="+",
        default=[
            "vanilla", "ha:analytic", "ha:mc", "ha:density", "dra-mppi", "pytorch_mppi",
            "fused-probe",
        ],
    )  # fmt: skip
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    enc = oncoming_encounter(2)
    rows = []
    compile_s: dict[int, float] = {}
    ref = HAMPPI(MPPIConfig(), world=enc.world)
    for K in args.samples:
        runners: dict[str, Callable[[], object]] = {}
        for m in args.methods:
            if m == "pytorch_mppi":
                ad = PytorchMPPIAdapter(K, enc, args.seed)
                runners[m] = ad.step
            elif m == "fused-probe":
                with console.status(f"K = {K}: compiling the fused probe"):
                    probe = probe_for(K, 40, enc.prediction, ref.safety_radius,
                                      ref.config.risk.sigma)  # fmt: skip
                compile_s[K] = probe.compile_s
                runners[m] = probe.step
            else:
                p = make_ours(m, K, enc, args.seed)
                runners[m] = lambda p=p: p.step(enc.state, enc.goal, enc.prediction)
        for _ in range(args.warmup):
            for f in runners.values():
                f()
        times: dict[str, list[float]] = {m: [] for m in runners}
        with console.status(f"K = {K}: timing {len(runners)} methods × {args.steps} steps"):
            for _ in range(args.steps):
                for m, f in runners.items():  # interleaved: one step of each method per round
                    t0 = time.perf_counter()
                    f()
                    times[m].append(1e3 * (time.perf_counter() - t0))
        for m, ts in times.items():
            a = np.asarray(ts)
            rows.append(
                {
                    "method": m,
                    "K": K,
                    "median_ms": float(np.median(a)),
                    "p90_ms": float(np.percentile(a, 90)),
                    "min_ms": float(a.min()),
                    "steps": len(a),
                }
            )
    with console.status("decision agreement with a 10⁶-sample Monte Carlo"):
        agree = agreement(enc, 1024, args.seed, args.agreement_triples)
    base = {r["K"]: r["median_ms"] for r in rows if r["method"] == "pytorch_mppi"}
    fused = {r["K"]: r["median_ms"] for r in rows if r["method"] == "fused-probe"}
    for r in rows:
        r["speedup_vs_pytorch_mppi"] = base[r["K"]] / r["median_ms"] if r["K"] in base else None
        r["ratio_to_pytorch_mppi"] = r["median_ms"] / base[r["K"]] if r["K"] in base else None
        r["ratio_to_fused_probe"] = r["median_ms"] / fused[r["K"]] if r["K"] in fused else None
    machine = {
        "cpu": cpu_name(),
        "cores": os.cpu_count(),
        "torch_threads": args.threads,
        "torch": torch.__version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
    }
    head = next((r for r in rows if r["method"] == "ha:analytic" and r["K"] == 1024), None)
    verdict = None
    if head is not None:
        vs_probe, vs_pt = head["ratio_to_fused_probe"], head["ratio_to_pytorch_mppi"]
        verdict = {
            "ha_mppi_default_K1024_median_ms": head["median_ms"],
            "ratio_to_fused_probe": vs_probe,
            "target_ratio_to_fused_probe": TARGET_VS_PROBE,
            "ratio_to_pytorch_mppi": vs_pt,
            "target_ratio_to_pytorch_mppi": TARGET_VS_PYTORCH_MPPI,
            "meets_probe_target": vs_probe is not None and vs_probe <= TARGET_VS_PROBE,
            "meets_pytorch_mppi_target": vs_pt is not None and vs_pt <= TARGET_VS_PYTORCH_MPPI,
            "fused_probe_compile_s": compile_s.get(1024),
        }
    table = Table(
        title=f"planner step, N = 40, 2 people — {machine['cpu']}, {args.threads} threads"
    )
    for col in ("method", "K", "median ms", "p90 ms", "÷ pytorch_mppi", "÷ fused probe",
                "agree vs 1e6 MC"):  # fmt: skip
        table.add_column(col, justify="right")
    for r in rows:
        ev = r["method"].split(":")[1] if r["method"].startswith("ha:") else None
        ev = "density" if r["method"] == "dra-mppi" else ev
        rp, rf = r["ratio_to_pytorch_mppi"], r["ratio_to_fused_probe"]
        table.add_row(
            r["method"],
            str(r["K"]),
            f"{r['median_ms']:.2f}",
            f"{r['p90_ms']:.2f}",
            "" if rp is None else f"{rp:.2f}",
            "" if rf is None else f"{rf:.2f}",
            "" if ev is None else f"{100 * agree[ev]:.1f}%",
        )
    console.print(table)
    if verdict and verdict["ratio_to_fused_probe"] and verdict["ratio_to_pytorch_mppi"]:
        met = {True: "met", False: "NOT met"}
        console.print(
            f"HA-MPPI (analytic, K=1024): {verdict['ha_mppi_default_K1024_median_ms']:.2f} ms = "
            f"{verdict['ratio_to_fused_probe']:.2f}× the fused probe (target <= "
            f"{TARGET_VS_PROBE:g}×: {met[verdict['meets_probe_target']]}), "
            f"{verdict['ratio_to_pytorch_mppi']:.2f}× pytorch_mppi (target <= "
            f"{TARGET_VS_PYTORCH_MPPI:g}×: {met[verdict['meets_pytorch_mppi_target']]})"
        )
    args.out.mkdir(parents=True, exist_ok=True)
    result = {
        "benchmark": "planner_step",
        "scenario": "oncoming_encounter(2): corridor, two people 3-5 m ahead, KF predictions",
        "horizon": 40,
        "dt": 0.1,
        "machine": machine,
        "rows": rows,
        "decision_agreement_K1024": agree,
        "verdict": verdict,
    }
    (args.out / "planner.json").write_text(json.dumps(result, indent=2))
    (args.out / "planner.md").write_text(markdown_table(rows, agree, machine))
    console.print(f"wrote {args.out / 'planner.json'} and {args.out / 'planner.md'}")


def markdown_table(rows: list[dict], agree: dict[str, float], machine: dict) -> str:
    """The results as a Markdown table (what the README shows)."""
    lines = [
        f"{machine['cpu']}, {machine['cores']} cores, torch {machine['torch']} "
        f"with {machine['torch_threads']} threads; median / p90 of one step in ms.",
        "",
        "| method | K | median ms | p90 ms | ÷ pytorch_mppi | ÷ fused probe | decisions = 10⁶ MC "
        "(K = 1024) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    names = {
        "vanilla": "VanillaMPPI",
        "ha:analytic": "HAMPPI, AnalyticRisk (default)",
        "ha:mc": "HAMPPI, MonteCarloRisk (N_mc = 1000)",
        "ha:density": "HAMPPI, DensityMCRisk (N_mc = 20 000)",
        "dra-mppi": "DRAMPPI (DensityMCRisk, joint, soft + hard)",
        "pytorch_mppi": "pytorch_mppi 0.9.1 `command()` (vanilla costs)",
        "fused-probe": "one fused step, torch.compile (`fused_probe.py`)",
    }
    for r in rows:
        m = r["method"]
        ev = m.split(":")[1] if m.startswith("ha:") else ("density" if m == "dra-mppi" else None)
        rp, rf = r["ratio_to_pytorch_mppi"], r["ratio_to_fused_probe"]
        lines.append(
            f"| {names.get(m, m)} | {r['K']} | {r['median_ms']:.2f} | {r['p90_ms']:.2f} | "
            f"{'' if rp is None else f'{rp:.2f}'} | {'' if rf is None else f'{rf:.2f}'} | "
            f"{'' if ev is None else f'{100 * agree[ev]:.1f}%'} |"
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
