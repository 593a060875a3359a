"""Planner-step parity: fixed-seed controls of every planner configuration
(tests/fixtures/planner_parity.json), so that a refactor can show it changes no behaviour. First
recorded before the restructuring of issue 11; re-recorded for issue 12's deliberate changes
(the reverse-capable Husky, stop-and-hold samples, walls as a hard constraint, the geodesic goal
distance), again for the waiting costs (reversing and spinning, the lane, passive safety), and
for the turn-then-go samples; and for the steering samples (`MPPIConfig.steer_offsets`).

    python tests/planning/parity.py   # rewrite the record (only when behaviour should change)
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

RECORD = Path(__file__).resolve().parents[1] / "fixtures" / "planner_parity.json"
CASES = ("vanilla", "ha-mppi:analytic", "ha-mppi:mc", "ha-mppi:density", "dra-mppi", "sh-mpc")


def plan_case(name: str) -> dict[str, list[float]]:
    """Three consecutive steps on the two-person oncoming encounter (anisotropic Σ for the
    HA-MPPI cases, the Kalman filter's isotropic one otherwise); controls and nominal ends."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return _steps(name)
    finally:
        torch.set_num_threads(threads)


def _steps(name: str) -> dict[str, list[float]]:
    from xrdt.experiments.encounters import oncoming_encounter
    from xrdt.planning import DRAMPPI, HAMPPI, MPPIConfig, VanillaMPPI
    from xrdt.planning.shmpc import SHMPC
    from xrdt.types import Prediction

    enc = oncoming_encounter(horizon=20)
    cfg = MPPIConfig(num_samples=128, horizon=20)
    mean, cov = enc.prediction.validated(20, dtype=torch.float64, device="cpu")
    pred = enc.prediction
    if name.startswith("ha-mppi"):
        t = torch.arange(1, 21, dtype=torch.float64) * 0.1
        c = torch.zeros_like(cov)
        c[..., 0, 0] = (0.1 + 0.3 * t) ** 2
        c[..., 1, 1] = (0.05 + 0.08 * t) ** 2
        pred = Prediction(mean=mean.numpy(), cov=c.numpy())
        ev = name.split(":")[1]
        risk = cfg.risk.model_copy(update={"evaluator": ev, "density_samples": 2000})
        planner = HAMPPI(cfg.model_copy(update={"risk": risk}), world=enc.world, seed=3)
    elif name == "vanilla":
        planner = VanillaMPPI(cfg, world=enc.world, seed=3)
    elif name == "dra-mppi":
        risk = cfg.risk.model_copy(update={"density_samples": 2000})
        planner = DRAMPPI(cfg.model_copy(update={"risk": risk}), world=enc.world, seed=3)
    else:
        planner = SHMPC(world=enc.world, seed=3)
        pred = oncoming_encounter(horizon=40).prediction  # its 20 stages of 0.2 s
    controls, ends = [], []
    state = np.asarray(enc.state, dtype=float)
    for _ in range(3):
        plan = planner.step(state, enc.goal, pred)
        controls.append([float(v) for v in plan.control])
        ends.append([float(v) for v in plan.trajectory[-1]])
        state = np.asarray(plan.trajectory[1], dtype=float)
    return {"controls": controls, "ends": ends}


if __name__ == "__main__":
    RECORD.parent.mkdir(parents=True, exist_ok=True)
    RECORD.write_text(json.dumps({c: plan_case(c) for c in CASES}, indent=1) + "\n")
    print(f"wrote {RECORD}")
