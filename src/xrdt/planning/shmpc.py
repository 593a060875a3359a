"""SH-MPC baseline: scenario-based MPC (de Groot et al., IJRR 2025, arXiv 2307.01070).

Per control step:
1. sample S scenarios of every person's position at every stage from their Gaussian prediction,
   with S from the scenario-approach bound S ≥ (2/ε)(ln(1/β) + s̄) (Campi & Garatti) for the
   risk ε = σ, confidence 1 − β and s̄ support scenarios per stage and person;
2. linearise the collision constraints around the previous solution (warm start): for person o at
   stage k with direction n = (p̄_k − μ_ok)/‖·‖, every scenario x_s gives n·(p_k − x_s) ≥ r; the
   half-spaces are parallel, so pruning keeps the most constraining scenario, which is the
   (only) support scenario of that constraint when it is active;
3. linearise each static polygon's signed distance the same way (sdf(p̄) + ∇sdf·(p − p̄) ≥ r_robot);
4. solve the nonlinear program (unicycle dynamics with exact ZOH, velocity and acceleration
   limits, the same goal/effort/smoothness costs as the MPPI planners) with CasADi + IPOPT;
5. if IPOPT finds no feasible solution, brake as hard as the limits allow.

The stages are `stage_stride` planner steps long (default 2 × 0.1 s = 0.2 s, 20 stages over the
same 4 s), and the people's predictions are subsampled to the stages. Reported per step in
`plan.info`: solve time, IPOPT status, scenarios per person and stage, active support scenarios.
"""

from __future__ import annotations

import math
import time
from typing import Any

import casadi as ca
import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field

from xrdt.geometry import World, polygon_sdf
from xrdt.planning.costs.control import ControlParams
from xrdt.planning.costs.goal import GoalParams
from xrdt.robot import HUSKY, Unicycle
from xrdt.types import Plan, Prediction, as_tensor


class SHMPCConfig(BaseModel):
    """SH-MPC settings. `horizon` and `dt` are the planner-facing step grid (as MPPIConfig)."""

    model_config = ConfigDict(extra="forbid")

    horizon: int = Field(40, ge=2, description="planner steps the prediction covers")
    dt: float = Field(0.1, gt=0, description="control period, s")
    stage_stride: int = Field(2, ge=1, description="planner steps per MPC stage")
    risk: float = Field(0.05, gt=0, lt=1, description="ε, per person and stage (= σ)")
    confidence: float = Field(1e-3, gt=0, lt=1, description="β of the scenario bound")
    support: int = Field(2, ge=1, description="s̄, support scenarios per person and stage")
    max_people: int = Field(6, ge=1, description="people considered (nearest first)")
    max_polygons: int = Field(8, ge=1, description="static polygons considered (nearest first)")
    robot_radius: float = Field(0.5, gt=0)
    human_radius: float = Field(0.3, gt=0)
    max_iter: int = Field(100, ge=5, description="IPOPT iteration limit")
    wall_margin: float = Field(
        0.1,
        ge=0,
        description="clearance kept from static obstacles beyond the footprint, m (covers the arc "
        "between stage ends and actuation noise)",
    )
    # The objective is the CasADi transcription of MPPI's goal and control terms, with the same
    # parameters (the chance constraint and clearances are constraints here, not costs).
    goal: GoalParams = Field(default_factory=GoalParams)
    control: ControlParams = Field(default_factory=ControlParams)

    @property
    def stages(self) -> int:
        return self.horizon // self.stage_stride

    @property
    def num_scenarios(self) -> int:
        """S from the scenario bound S ≥ (2/ε)(ln(1/β) + s̄)."""
        return math.ceil(2.0 / self.risk * (math.log(1.0 / self.confidence) + self.support))


def _sinc(a: Any) -> Any:
    """sin(a)/a by its series; |a| = |ω| dt / 2 ≤ 0.15 here, error < 1e-9."""
    a2 = a * a
    return 1 - a2 / 6 + a2 * a2 / 120


class SHMPC:
    """Scenario-based MPC with the planners' `step(state, goal, prediction) -> Plan` API."""

    method = "sh-mpc"

    def __init__(
        self,
        config: SHMPCConfig | None = None,
        *,
        world: World | None = None,
        robot: Unicycle | None = None,
        seed: int | None = None,
        device: str = "cpu",
    ) -> None:
        self.config = config if config is not None else SHMPCConfig()
        cfg = self.config
        if cfg.horizon % cfg.stage_stride:
            raise ValueError(
                f"horizon ({cfg.horizon}) must be a multiple of stage_stride ({cfg.stage_stride})"
            )
        self.robot = robot if robot is not None else Unicycle(HUSKY)
        self.world = world
        self.rng = np.random.default_rng(seed)
        self._build()
        self.reset()

    # ------------------------------------------------------------------ NLP
    def _build(self) -> None:
        cfg = self.config
        lim = self.robot.limits
        K, H, P = cfg.stages, cfg.max_people, cfg.max_polygons
        h = cfg.dt * cfg.stage_stride
        wg, wc = cfg.goal, cfg.control
        X = ca.SX.sym("X", 3, K + 1)
        U = ca.SX.sym("U", 2, K)
        x0 = ca.SX.sym("x0", 3)
        u_prev = ca.SX.sym("u_prev", 2)
        goal = ca.SX.sym("goal", 2)
        a_ped = ca.SX.sym("a_ped", 2, K * H)
        b_ped = ca.SX.sym("b_ped", K * H)
        a_st = ca.SX.sym("a_st", 2, K * P)
        b_st = ca.SX.sym("b_st", K * P)
        g, lbg, ubg = [X[:, 0] - x0], [0.0] * 3, [0.0] * 3
        cost: Any = 0  # a CasADi expression once terms are added
        step_scale = cfg.stage_stride  # MPPI's stage costs are per 0.1 s step
        for k in range(K):
            v, om = U[0, k], U[1, k]
            half = om * h / 2
            th = X[2, k]
            nxt = ca.vertcat(
                X[0, k] + v * h * _sinc(half) * ca.cos(th + half),
                X[1, k] + v * h * _sinc(half) * ca.sin(th + half),
                th + om * h,
            )
            g.append(X[:, k + 1] - nxt)
            lbg += [0.0] * 3
            ubg += [0.0] * 3
            du = U[:, k] - (u_prev if k == 0 else U[:, k - 1])
            g.append(du)
            da = (lim.accel_max or 1e6) * h
            dw = (lim.alpha_max or 1e6) * h
            lbg += [-da, -dw]
            ubg += [da, dw]
            p = X[:2, k + 1]
            for o in range(H):
                j = k * H + o
                g.append(ca.dot(a_ped[:, j], p) - b_ped[j])
                lbg.append(0.0)
                ubg.append(ca.inf)
            for q in range(P):
                j = k * P + q
                g.append(ca.dot(a_st[:, j], p) - b_st[j])
                lbg.append(0.0)
                ubg.append(ca.inf)
            dist = ca.sqrt(ca.sumsqr(p - goal) + 1e-4)
            cost += step_scale * (
                wg.weight * dist
                + wc.effort_v * v**2
                + wc.effort_omega * om**2
                + wc.smoothness * ca.sumsqr(du) / step_scale
            )
        cost += wg.terminal_weight * ca.sqrt(ca.sumsqr(X[:2, K] - goal) + 1e-4)
        z = ca.vertcat(ca.reshape(X, -1, 1), ca.reshape(U, -1, 1))
        par = ca.vertcat(
            x0, u_prev, goal, ca.reshape(a_ped, -1, 1), b_ped, ca.reshape(a_st, -1, 1), b_st
        )
        nlp: dict[str, Any] = {"x": z, "p": par, "f": cost, "g": ca.vertcat(*g)}
        opts: dict[str, Any] = {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": 0,
            "ipopt.max_iter": cfg.max_iter,
            "ipopt.tol": 1e-4,
            "ipopt.acceptable_tol": 1e-3,
            "ipopt.warm_start_init_point": "yes",
        }
        self.solver = ca.nlpsol("shmpc", "ipopt", nlp, opts)
        self.lbg, self.ubg = np.array(lbg), np.array(ubg)
        nz = 3 * (K + 1) + 2 * K
        lbx, ubx = np.full(nz, -np.inf), np.full(nz, np.inf)
        ub = 3 * (K + 1)
        lbx[ub::2], ubx[ub::2] = lim.v_min, lim.v_max
        lbx[ub + 1 :: 2], ubx[ub + 1 :: 2] = -lim.omega_max, lim.omega_max
        self.lbx, self.ubx = lbx, ubx

    def reset(self) -> None:
        K = self.config.stages
        self.X: np.ndarray | None = None  # (3, K+1) previous solution
        self.U = np.zeros((2, K))
        self.last_control = np.zeros(2)

    # ------------------------------------------------------------------ step
    def _warm(self, s: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Linearisation trajectory (3, K+1) and controls (2, K): the previous solution shifted by
        one control period, or, without one, standing still at the current state (measured: a
        drive-to-goal guess made IPOPT report infeasibility far more often in the corridor)."""
        cfg = self.config
        K = cfg.stages
        h = cfg.dt * cfg.stage_stride
        if self.X is None:
            return np.tile(s[:, None], (1, K + 1)), np.zeros((2, K))
        Uw = np.concatenate([self.U[:, 1:], self.U[:, -1:]], axis=1)
        xs = Unicycle.rollout(
            torch.as_tensor(s, dtype=torch.float64), torch.as_tensor(Uw.T[None]), h
        )[0].numpy()
        return xs.T, Uw

    def step(self, state: Any, goal: Any, prediction: Prediction | None = None) -> Plan:
        t0 = time.perf_counter()
        cfg = self.config
        K, H, P, stride = cfg.stages, cfg.max_people, cfg.max_polygons, cfg.stage_stride
        s = as_tensor(state, "state", shape=(3,), dtype=torch.float64).numpy()
        g = as_tensor(goal, "goal", dtype=torch.float64).numpy()
        if g.shape not in ((2,), (3,)):
            raise ValueError(f"goal must have shape (2,) or (3,), got {g.shape}")
        pred = prediction if prediction is not None else Prediction.empty(cfg.horizon)
        mean_t, cov_t = pred.validated(cfg.horizon, dtype=torch.float64, device="cpu")
        mean = mean_t.numpy()[:, stride - 1 :: stride]  # (Hp, K, 2) at the stage ends
        cov = None if cov_t is None else cov_t.numpy()[:, stride - 1 :: stride]
        Xw, Uw = self._warm(s, g)
        pbar = Xw[:2, 1:].T  # (K, 2) linearisation points
        r = cfg.robot_radius + cfg.human_radius
        a_ped = np.zeros((K, H, 2))
        b_ped = np.full((K, H), -1.0)  # 0·p ≥ −1: inactive
        S = cfg.num_scenarios
        people: Any = (
            np.argsort(np.linalg.norm(mean[:, 0] - s[:2], axis=1))[:H] if len(mean) else []
        )
        for slot, o in enumerate(people):
            L = (
                np.zeros((K, 2, 2))
                if cov is None
                else np.linalg.cholesky(cov[o] + 1e-9 * np.eye(2))
            )
            scen = mean[o][:, None, :] + np.einsum(
                "kij,ksj->ksi", L, self.rng.standard_normal((K, S, 2))
            )
            d = pbar - mean[o]
            n = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-6)
            worst = np.einsum("ki,ksi->ks", n, scen).max(axis=1)  # pruning: the binding scenario
            a_ped[:, slot] = n
            b_ped[:, slot] = r + worst
        a_st = np.zeros((K, P, 2))
        b_st = np.full((K, P), -1.0)
        if self.world is not None and self.world.polygons:
            pts = torch.as_tensor(pbar)
            vals = np.stack(
                [polygon_sdf(pts, torch.as_tensor(poly)).numpy() for poly in self.world.polygons], 1
            )  # (K, npoly)
            eps = 1e-4
            grad_list: list[np.ndarray] = []
            for poly in self.world.polygons:
                pt = torch.as_tensor(poly)
                gx = (
                    polygon_sdf(pts + torch.tensor([eps, 0.0]), pt)
                    - polygon_sdf(pts - torch.tensor([eps, 0.0]), pt)
                ) / (2 * eps)
                gy = (
                    polygon_sdf(pts + torch.tensor([0.0, eps]), pt)
                    - polygon_sdf(pts - torch.tensor([0.0, eps]), pt)
                ) / (2 * eps)
                grad_list.append(torch.stack([gx, gy], -1).numpy())
            grads = np.stack(grad_list, 1)  # (K, npoly, 2)
            order = np.argsort(vals.min(0))[:P]
            for slot, q in enumerate(order):
                a_st[:, slot] = grads[:, q]
                b_st[:, slot] = (
                    cfg.robot_radius
                    + cfg.wall_margin
                    + np.einsum("ki,ki->k", grads[:, q], pbar)
                    - vals[:, q]
                )
        par = np.concatenate(
            [
                s,
                self.last_control,
                g[:2],
                a_ped.reshape(-1, 2).T.reshape(-1, order="F"),
                b_ped.reshape(-1),
                a_st.reshape(-1, 2).T.reshape(-1, order="F"),
                b_st.reshape(-1),
            ]
        )
        z0 = np.concatenate(
            [
                Xw.reshape(-1, order="F"),
                Uw.reshape(-1, order="F"),
            ]
        )
        ts = time.perf_counter()
        sol = self.solver(x0=z0, p=par, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
        solve_ms = 1e3 * (time.perf_counter() - ts)
        stats = self.solver.stats()
        status = str(stats.get("return_status", ""))
        gv = np.asarray(sol["g"]).ravel()
        violation = float(
            np.max(
                np.concatenate([self.lbg - gv, gv - self.ubg, [0.0]])[
                    np.isfinite(np.concatenate([self.lbg - gv, gv - self.ubg, [0.0]]))
                ]
            )
        )
        # An iterate that satisfies every constraint is usable even if IPOPT stopped early.
        ok = bool(stats.get("success", False)) or (
            status in ("Solved_To_Acceptable_Level", "Maximum_Iterations_Exceeded")
            and violation < 1e-4
        )
        z = np.asarray(sol["x"]).ravel()
        nx = 3 * (K + 1)
        X = z[:nx].reshape(3, K + 1, order="F")
        U = z[nx:].reshape(2, K, order="F")
        support = 0
        if ok:
            per_stage = 3 + 2 + H + P
            ped_rows = np.concatenate([3 + k * per_stage + 5 + np.arange(H) for k in range(K)])
            active = np.abs(gv[ped_rows]) < 1e-3
            support = int((active & (b_ped.reshape(-1) > -1.0 + 1e-9)).sum())
            self.X, self.U = X, U
            control = U[:, 0].copy()
        else:
            # Infeasible: brake as hard as the limits allow, keep turning rate decaying too.
            lim = self.robot.limits
            step = np.array([lim.accel_max or 1e6, lim.alpha_max or 1e6]) * cfg.dt
            control = np.clip(np.zeros(2), self.last_control - step, self.last_control + step)
            control[0] = max(control[0], lim.v_min)
            self.X = None
            self.U = np.tile(control[:, None], (1, K))
            h = cfg.dt * stride
            X = (
                Unicycle.rollout(torch.as_tensor(s), torch.as_tensor(self.U.T[None]), h)[0]
                .numpy()
                .T
            )
            U = self.U
        self.last_control = control
        # Planner-step resolution for the Plan (controls repeated within a stage).
        controls = np.repeat(U.T, stride, axis=0)
        traj = Unicycle.rollout(torch.as_tensor(s), torch.as_tensor(controls[None]), cfg.dt)[0]
        info = {
            "method": self.method,
            "solve_ms": solve_ms,
            "status": status,
            "feasible": ok,
            "constraint_violation": violation,
            "scenarios": S,
            "support_scenarios": support,
            "timings": {"total_ms": 1e3 * (time.perf_counter() - t0), "solve_ms": solve_ms},
        }
        return Plan(
            control=torch.as_tensor(control, dtype=torch.float32),
            trajectory=traj.to(torch.float32),
            controls=torch.as_tensor(controls, dtype=torch.float32),
            info=info,
        )

    def sample_rollouts(self, state: Any, count: int = 0, **_: Any) -> torch.Tensor:
        """No sampled rollouts (an optimiser): the current plan as a single 'rollout'."""
        s = as_tensor(state, "state", shape=(3,), dtype=torch.float64)
        controls = np.repeat(self.U.T, self.config.stage_stride, axis=0)
        return Unicycle.rollout(s, torch.as_tensor(controls[None]), self.config.dt)
