"""The MPPI core (the paper's Algorithm 1, steps 2–4), one implementation for every planner.

Per control step: sample K perturbed control sequences u + δu, δu ~ N(0, Σ_u); project them onto
the robot's limits (the effective perturbation, applied − nominal, is what enters the update);
roll out; sum the cost terms; weight w_k = exp(−(J_k − min J)/λ) / Σ; update u ← u + Σ w_k δu_k;
smooth with a Savitzky–Golay filter padded by the executed controls; apply u_0; shift, appending
u_init. Sample 0 is always the nominal sequence and sample 1 a stop (zero-velocity) sequence;
then come the structured families that i.i.d. noise rarely produces (`MPPIConfig`): constant
arcs and back-offs, turn-then-go sequences, the nominal followed by a hold, the nominal's speeds
along a path bent by a constant curvature, and, while an obstacle hides the goal, guides along the
shortest free path.
"""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
import torch
from scipy.signal import savgol_coeffs

from xrdt.geometry import SDFGrid, World, geodesic_field, planar_norm
from xrdt.planning.config import MPPIConfig
from xrdt.planning.costs import (
    ChanceConstraintCost,
    CostTerm,
    RolloutBatch,
    default_cost_terms,
    total_cost,
)
from xrdt.planning.guide import follow_field
from xrdt.planning.passages import PassageYield
from xrdt.robot import HUSKY, Unicycle
from xrdt.types import Plan, Prediction, as_tensor


def importance_weights(costs: torch.Tensor, temperature: float) -> torch.Tensor:
    """w_k = exp(−(J_k − min J)/λ) / Σ_j exp(−(J_j − min J)/λ) for costs (K,).

    Stable for any finite cost range (the minimum gets exp(0) = 1); NaN costs count as +inf and
    get weight 0; if every cost is +inf the weights are uniform.
    """
    c = torch.nan_to_num(costs, nan=float("inf"))
    finite = torch.isfinite(c)
    if not bool(finite.any()):
        return torch.full_like(c, 1.0 / c.numel())
    shifted = (c - c[finite].min()) / temperature
    return torch.softmax(-shifted, dim=0)


class SavitzkyGolay:
    """Savitzky–Golay smoothing of a control sequence (N, m) with scipy's coefficients.

    The sequence is padded at the front with the last window//2 executed controls and at the end
    by repeating its last element (as the Nav2 MPPI controller does), then filtered once.
    """

    def __init__(self, window: int, order: int) -> None:
        self.window, self.order = window, order
        self.half = window // 2
        self._coeffs = np.asarray(savgol_coeffs(window, order), dtype=np.float64)

    def __call__(self, seq: torch.Tensor, history: torch.Tensor) -> torch.Tensor:
        """seq (N, m), history (half, m) oldest first -> smoothed (N, m)."""
        tail = seq[-1:].expand(self.half, -1)
        padded = torch.cat((history.to(seq), seq, tail), dim=0)  # (N + 2 half, m)
        c = torch.as_tensor(self._coeffs, dtype=seq.dtype, device=seq.device)
        windows = padded.unfold(0, self.window, 1)  # (N, m, window)
        return windows @ c


# How the chance constraint enters the cost (ChanceConstraintCost): the paper's hard penalty,
# DRA-MPPI's soft + hard cost, or not at all (None).
ChanceMode = Literal["hard", "soft+hard"]


class ClassDefault(enum.Enum):
    """Marker for "use the planner class's default" (a chance mode of None means "none")."""

    TOKEN = "class default"


CLASS_DEFAULT = ClassDefault.TOKEN


class MPPIPlanner:
    """MPPI planner core. Planners (planners.py) are configurations of this class.

    config: MPPIConfig; world: static geometry (walls, obstacles) or None; robot: a Unicycle
    (default: the Husky preset); seed: for the noise; device: "cpu" or "cuda".
    chance: the chance-constraint mode — None (no constraint), "hard" (HA-MPPI) or "soft+hard"
    (DRA-MPPI); evaluator: risk evaluator name for it (default: config.risk.evaluator). Both
    default to the class's `default_chance` / `default_evaluator`, which is all that
    distinguishes the planners in planners.py.
    """

    method = "mppi"
    default_chance: ChanceMode | None = None
    default_evaluator: str | None = None

    def __init__(
        self,
        config: MPPIConfig | None = None,
        *,
        world: World | None = None,
        robot: Unicycle | None = None,
        seed: int | None = None,
        device: str | torch.device = "cpu",
        chance: ChanceMode | ClassDefault | None = CLASS_DEFAULT,
        evaluator: str | None = None,
    ) -> None:
        chance = self.default_chance if isinstance(chance, ClassDefault) else chance
        if chance not in (None, "hard", "soft+hard"):
            raise ValueError(f"chance must be 'hard', 'soft+hard' or None, got {chance!r}")
        evaluator = evaluator if evaluator is not None else self.default_evaluator
        if config is not None and not isinstance(config, MPPIConfig):
            raise ValueError(f"config must be an MPPIConfig, got {type(config).__name__}")
        if world is not None and not isinstance(world, World):
            raise ValueError(
                f"world must be an xrdt.geometry.World or None, got {type(world).__name__}"
            )
        if robot is not None and not isinstance(robot, Unicycle):
            raise ValueError(
                f"robot must be an xrdt.robot.Unicycle or None, got {type(robot).__name__}"
            )
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer)):
            raise ValueError(f"seed must be an integer or None, got {seed!r}")
        self.config = config if config is not None else MPPIConfig()
        cfg = self.config
        self._goal_has_yaw = False
        self._waiting = False
        try:
            self.device = torch.device(device)
        except (RuntimeError, TypeError) as exc:
            raise ValueError(f"device must be 'cpu', 'cuda' or 'cuda:N', got {device!r}") from exc
        if self.device.type not in ("cpu", "cuda"):
            raise ValueError(f"device must be 'cpu', 'cuda' or 'cuda:N', got {device!r}")
        if self.device.type == "cuda" and not torch.cuda.is_available():
            raise ValueError("device='cuda' was requested but no CUDA GPU is available")
        self.dtype = torch.float64 if cfg.dtype == "float64" else torch.float32
        self.robot = robot if robot is not None else Unicycle(HUSKY)
        if robot is None and cfg.robot_radius != HUSKY.radius:
            self.robot = Unicycle(HUSKY.model_copy(update={"radius": cfg.robot_radius}))
        self.world = world
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(int(seed) if seed is not None else int(torch.seed() % 2**62))
        self.sdf = (
            SDFGrid(world, cfg.sdf_resolution, device=self.device, dtype=self.dtype)
            if world is not None and world.polygons
            else None
        )
        self.terms: list[CostTerm] = default_cost_terms(
            cfg.cost_params,
            sdf=self.sdf,
            robot_radius=self.robot.radius,
            safety_radius=self.robot.radius + cfg.human_radius,
            names=cfg.costs,
            v_max=self.robot.limits.v_max,
            dt=cfg.dt,
            accel_max=self.robot.limits.accel_max,
            world=world,
            rest_speed=cfg.risk.rest_speed if cfg.risk.passive_safety else None,
        )
        self.chance: ChanceConstraintCost | None = None
        if chance is not None:
            from xrdt.planning.risk import make_risk_evaluator

            ev = make_risk_evaluator(
                evaluator or cfg.risk.evaluator,
                mc_samples=cfg.risk.mc_samples,
                density_samples=cfg.risk.density_samples,
                generator=self.generator,
            )
            self.chance = ChanceConstraintCost(
                ev,
                self.robot.radius + cfg.human_radius,
                cfg.risk.sigma,
                mode=chance,
                penalty=cfg.risk.penalty,
                soft_weight=cfg.risk.soft_weight,
                hard_weight=cfg.risk.hard_weight,
                steps=None
                if cfg.risk.constraint_horizon is None
                else max(1, round(cfg.risk.constraint_horizon / cfg.dt)),
                rest_speed=cfg.risk.rest_speed if cfg.risk.passive_safety else None,
                retreat=cfg.risk.passive_retreat,
            )
            self.terms.append(self.chance)
            ev.prepare(cfg.risk.sigma, self.device, self.dtype)
        passages = (
            PassageYield(cfg.passages, world, self.robot.radius, cfg.human_radius, cfg.dt)
            if world is not None and world.polygons and cfg.passages.enabled
            else None
        )
        # None where the world has no passage: no host copy of the inputs per step then.
        self.passages = passages if passages is not None and passages.passages else None
        self._noise_std = torch.tensor(cfg.noise_std, dtype=self.dtype, device=self.device)
        self._u_init = torch.tensor(cfg.u_init, dtype=self.dtype, device=self.device)
        self._sg = SavitzkyGolay(cfg.sg_window, cfg.sg_order) if cfg.sg_window > 1 else None
        self._arcs = self._arc_controls(min(cfg.arc_samples, cfg.num_samples - 2))
        room = cfg.num_samples - 2 - (0 if self._arcs is None else self._arcs.shape[0])
        self._turns = self._turn_controls(min(cfg.turn_samples, room))
        room -= 0 if self._turns is None else self._turns.shape[0]
        n_hold = max(0, min(cfg.hold_samples, room))
        # Hold after k = N/(n+1), 2N/(n+1), ... steps of the nominal sequence: (n, N, 1) masks.
        holds = torch.tensor([round(cfg.horizon * (j + 1) / (n_hold + 1)) for j in range(n_hold)])
        steps = torch.arange(cfg.horizon)
        self._hold_mask = (
            (steps[None, :, None] < holds[:, None, None]).to(self.dtype).to(self.device)
            if n_hold
            else None
        )
        room -= n_hold
        # Yaw-rate offsets ±c per unit of speed: (S,) with the signs, as many as fit.
        offsets = [x for c in cfg.steer_offsets for x in (c, -c)][: max(0, room)]
        self._steer = (
            torch.tensor(offsets, dtype=self.dtype, device=self.device) / self.robot.limits.v_max
            if offsets
            else None
        )
        room -= len(offsets)
        # Speeds v_max, v_max/2, ... × the delays: one guide per (speed, delay), fastest first.
        combos = [
            (self.robot.limits.v_max * 0.5**i, round(d / cfg.dt))
            for d in (0.0, *cfg.guide_delays)
            for i in range(cfg.guide_samples)
        ][: max(0, room) if self.sdf is not None else 0]
        self._guide_speeds = np.array([c[0] for c in combos]) if combos else None
        self._guide_delays = np.array([c[1] for c in combos]) if combos else None
        self.reset()

    def _arc_controls(self, count: int) -> torch.Tensor | None:
        """(count, 2) constant controls: two forward speeds × evenly spaced yaw rates, the rates
        capped so that an arc turns at most π over the horizon (`max_arc_turn`), and, for a robot
        that can reverse, two straight back-offs in their place at the ends.

        Full-rate arcs (1.5 rad/s for 4 s) are closed loops: when every sample is unsafe they
        are often the least unsafe ones, and the robot circled while waiting for people."""
        if count <= 0:
            return None
        lim = self.robot.limits
        cfg = self.config
        w_max = min(lim.omega_max, cfg.max_arc_turn / (cfg.horizon * cfg.dt))
        backs = [(lim.v_min, 0.0), (0.5 * lim.v_min, 0.0)] if lim.v_min < 0 and count >= 4 else []
        forward = count - len(backs)
        n_w = max(1, (forward + 1) // 2)
        omegas = torch.linspace(-w_max, w_max, n_w, dtype=self.dtype)
        arcs = [(v, float(w)) for v in (lim.v_max, 0.5 * lim.v_max) for w in omegas][:forward]
        return torch.tensor(arcs + backs, dtype=self.dtype, device=self.device)

    def _turn_controls(self, count: int) -> torch.Tensor | None:
        """(count, N, 2) turn-then-go sequences: turn on the spot at ±ω_max until the heading has
        changed by ±π/4, ±π/2, ±3π/4, ±π (as many as `count`, smallest first), then drive straight
        at v_max (every robot here is a unicycle, which can turn in place)."""
        lim = self.robot.limits
        cfg = self.config
        if count <= 0 or lim.omega_max <= 0:
            return None
        n_angles = (count + 1) // 2
        angles = [math.pi * (j + 1) / n_angles for j in range(n_angles)]
        out = torch.zeros(count, cfg.horizon, 2, dtype=self.dtype, device=self.device)
        for row in range(count):
            angle = angles[row // 2] * (1 if row % 2 == 0 else -1)
            n = min(cfg.horizon, round(abs(angle) / (lim.omega_max * cfg.dt)))
            out[row, :n, 1] = math.copysign(lim.omega_max, angle)
            out[row, n:, 0] = lim.v_max
        return out

    def _guides(self, state: torch.Tensor, goal: torch.Tensor) -> torch.Tensor | None:
        """(G, N, 2) controls along the shortest free path to the goal (`planning/guide.py`), or
        None where the goal is in sight: the path is then the straight line, which the arcs and
        the turn-then-go samples approximate, and the rows stay ordinary noisy samples."""
        assert self._guide_speeds is not None and self.world is not None
        field = geodesic_field(
            self.world,
            goal[:2].detach().cpu().numpy(),
            self.robot.radius,
            device=self.device,
            dtype=self.dtype,
        )
        here = state.detach().cpu().numpy()
        if bool(field.in_sight_at(here[None, :2])[0]):
            return None
        cfg = self.config
        controls = follow_field(
            self.robot.limits,
            here,
            self.last_control.detach().cpu().numpy(),
            field,
            self._guide_speeds,
            cfg.horizon,
            cfg.dt,
            delays=self._guide_delays,
        )
        return torch.as_tensor(controls, dtype=self.dtype, device=self.device)

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget the nominal sequence and the executed-control history (robot at rest)."""
        cfg = self.config
        self.U = self._u_init.expand(cfg.horizon, 2).clone()
        self.last_control = torch.zeros(2, dtype=self.dtype, device=self.device)
        half = self._sg.half if self._sg is not None else 0
        self.history = torch.zeros(half, 2, dtype=self.dtype, device=self.device)
        if self.passages is not None:
            self.passages.reset()

    @property
    def safety_radius(self) -> float:
        return self.robot.radius + self.config.human_radius

    # ------------------------------------------------------------------ inputs
    def _inputs(
        self, state: Any, goal: Any, prediction: Prediction | None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor | None]:
        kw: dict[str, Any] = {"dtype": self.dtype, "device": self.device}
        s = as_tensor(state, "state", shape=(3,), **kw)
        g = as_tensor(goal, "goal", **kw)
        if g.shape not in ((2,), (3,)):
            raise ValueError(f"goal must have shape (2,) or (3,), got {tuple(g.shape)}")
        self._goal_has_yaw = g.shape == (3,)
        if g.shape == (2,):
            g = torch.cat((g, torch.tensor([float("nan")], **kw)))
        if prediction is None:
            prediction = Prediction.empty(self.config.horizon)
        if not isinstance(prediction, Prediction):
            raise ValueError(f"prediction must be an xrdt.types.Prediction, got {type(prediction)}")
        mean, cov = prediction.validated(self.config.horizon, **kw)
        return s, g, mean, cov

    def _batch(
        self,
        state: torch.Tensor,
        controls: torch.Tensor,
        goal: torch.Tensor,
        mean: torch.Tensor,
        cov: torch.Tensor | None,
    ) -> RolloutBatch:
        states = self.robot.rollout(state, controls, self.config.dt)
        return RolloutBatch(
            states,
            controls,
            self.last_control,
            goal,
            mean,
            cov,
            self.config.dt,
            has_goal_yaw=self._goal_has_yaw,
            waiting=self._waiting,
        )

    # ------------------------------------------------------------------ the step
    def step(self, state: Any, goal: Any, prediction: Prediction | None = None) -> Plan:
        """One control cycle. state (3,) [x, y, yaw]; goal (2,) or (3,); prediction of people
        over at least the planner's horizon. Returns the Plan (see xrdt.types.Plan)."""
        t0 = time.perf_counter()
        cfg = self.config
        s, g, mean, cov = self._inputs(state, goal, prediction)
        waiting = None
        self._waiting = False
        if self.passages is not None:
            waiting = self.passages.goal(
                s.cpu().numpy(), g[:2].cpu().numpy(), mean.detach().cpu().numpy()
            )
            if waiting is not None:  # someone comes through the passage ahead: wait in front
                g = torch.as_tensor(waiting, dtype=self.dtype, device=self.device)
                self._goal_has_yaw = self._waiting = True
        t_in = time.perf_counter()
        K, N = cfg.num_samples, cfg.horizon
        timings: dict[str, float] = {"inputs_ms": 1e3 * (t_in - t0)}
        all_unsafe = all_blocked = False
        fallback: dict[str, Any] = {}
        for _ in range(cfg.iterations):
            ta = time.perf_counter()
            noise = torch.randn(
                K, N, 2, dtype=self.dtype, device=self.device, generator=self.generator
            )
            perturbed = torch.addcmul(self.U, noise, self._noise_std)
            perturbed[0] = self.U  # the nominal sequence itself
            perturbed[1] = 0.0  # stop: brake as hard as the limits allow
            row = 2
            if self._arcs is not None:
                perturbed[row : row + self._arcs.shape[0]] = self._arcs[:, None, :]
                row += self._arcs.shape[0]
            if self._turns is not None:
                perturbed[row : row + self._turns.shape[0]] = self._turns
                row += self._turns.shape[0]
            if self._hold_mask is not None:  # the nominal for k steps, then stop and hold
                perturbed[row : row + self._hold_mask.shape[0]] = self.U[None] * self._hold_mask
                row += self._hold_mask.shape[0]
            # The nominal's speeds along a bent path; not on the way to a waiting pose, where the
            # pose fixes the path's end and bent creeping added up to 2.2 rad of turning.
            if self._steer is not None and not self._waiting:
                n_steer = self._steer.shape[0]
                bent = perturbed[row : row + n_steer]
                bent[:] = self.U
                bent[..., 1] += self._steer[:, None] * self.U[None, :, 0]
                row += n_steer
            if self._guide_speeds is not None:
                guides = self._guides(s, g)
                if guides is not None:
                    perturbed[row : row + guides.shape[0]] = guides
            applied = self.robot.clamp_controls(perturbed, cfg.dt, previous=self.last_control)
            batch = self._batch(s, applied, g, mean, cov)
            tb = time.perf_counter()
            breakdown = total_cost(self.terms, batch)
            costs = breakdown.total
            tc = time.perf_counter()
            feasible = None if breakdown.infeasible is None else ~breakdown.infeasible
            blocked = feasible is not None and not bool(feasible.any())  # one device sync
            if feasible is not None and not blocked:
                costs = torch.where(feasible, costs, torch.full_like(costs, float("inf")))
            weights = importance_weights(costs, cfg.temperature)
            new_U = torch.einsum("k,knm->nm", weights, applied)
            if blocked:
                # No sample keeps the wall margin: brake and hold rather than squeeze through.
                new_U = torch.zeros_like(new_U)
            elif self.chance is not None and breakdown.risk is not None:
                per_step = self.chance.violations(breakdown.risk)  # (K, N)
                unsafe = per_step.sum(-1) > 0
                if bool((unsafe if feasible is None else unsafe[feasible]).all()):
                    all_unsafe = True
                    new_U, fallback = self._safest(
                        per_step, costs, applied, breakdown.chance_stage, feasible
                    )
            all_blocked = all_blocked or blocked
            self.U = new_U
            td = time.perf_counter()
            timings["sample_rollout_ms"] = timings.get("sample_rollout_ms", 0.0) + 1e3 * (tb - ta)
            timings["cost_ms"] = timings.get("cost_ms", 0.0) + 1e3 * (tc - tb)
            timings["update_ms"] = timings.get("update_ms", 0.0) + 1e3 * (td - tc)
        te = time.perf_counter()
        if self._sg is not None:
            self.U = self._sg(self.U, self.history)
        self.U = self.robot.clamp_controls(self.U[None], cfg.dt, previous=self.last_control)[0]
        trajectory = self.robot.rollout(s, self.U[None], cfg.dt)[0]
        controls = self.U.clone()
        control = controls[0].clone()
        tf = time.perf_counter()
        info = self._diagnostics(costs, weights, trajectory, controls, g, mean, cov)
        # 32 of the last iteration's sampled rollouts (a view, no copy) for the live view.
        info["rollouts"] = batch.states[:: max(1, batch.states.shape[0] // 32), :, :2]
        # Per-term costs, importance-weighted over the samples and of the best sample, for
        # tuning weights (the last iteration's batch).
        best = int(torch.argmin(costs))
        info["cost_terms"] = {
            name: {"weighted": float((weights * c).sum()), "best": float(c[best])}
            for name, c in breakdown.terms.items()
        }
        timings["smooth_ms"] = 1e3 * (tf - te)
        timings["diagnostics_ms"] = 1e3 * (time.perf_counter() - tf)
        info["all_unsafe"] = all_unsafe
        if waiting is not None:
            info["waiting_at"] = [float(x) for x in waiting]
        info["all_blocked"] = all_blocked
        if all_blocked:
            info["warning"] = "no sample keeps the wall margin; braking and holding"
        if all_unsafe:
            info["warning"] = (
                "every sample violates the chance constraint; applied the safest samples "
                f"(fewest violations in the first {fallback['window_s']:.1f} s)"
            )
            info["fallback"] = fallback
        # Receding-horizon shift.
        self.U = torch.cat((self.U[1:], self._u_init[None]), dim=0)
        if self.history.shape[0] > 0:
            self.history = torch.cat((self.history[1:], control[None]), dim=0)
        self.last_control = control
        timings["total_ms"] = 1e3 * (time.perf_counter() - t0)
        info["timings"] = timings
        return Plan(control=control, trajectory=trajectory, controls=controls, info=info)

    def _safest(
        self,
        per_step: torch.Tensor,
        costs: torch.Tensor,
        applied: torch.Tensor,
        chance_stage: torch.Tensor | None,
        feasible: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, dict[str, Any]]:
        """Update used when every sample violates the chance constraint somewhere.

        The safest samples are those with the fewest violations within the first
        `risk.fallback_horizon` seconds; they are averaged with MPPI weights from their costs
        without the chance penalties beyond that window. Ranking by violations over the whole
        horizon instead makes the robot flee from a person it could wait for at the side of a
        corridor (every plan meets them eventually; fleeing postpones it) — ours, see README.
        """
        cfg = self.config
        assert self.chance is not None
        W = max(1, min(cfg.horizon, round(cfg.risk.fallback_horizon / cfg.dt)))
        near = per_step[:, :W].sum(-1)
        if feasible is not None:  # never a sample that breaks a hard constraint
            near = torch.where(feasible, near, torch.full_like(near, torch.iinfo(near.dtype).max))
        best = near.min()
        relaxed = costs
        if chance_stage is not None and W < cfg.horizon:
            relaxed = costs - chance_stage[:, W:].sum(-1)
        relaxed = torch.where(near == best, relaxed, torch.full_like(relaxed, float("inf")))
        w = importance_weights(relaxed, cfg.temperature)
        info = {
            "window_s": W * cfg.dt,
            "near_term_violations": int(best),
            "candidates": int((near == best).sum()),
        }
        return torch.einsum("k,knm->nm", w, applied), info

    def _diagnostics(
        self,
        costs: torch.Tensor,
        weights: torch.Tensor,
        trajectory: torch.Tensor,
        controls: torch.Tensor,
        goal: torch.Tensor,
        mean: torch.Tensor,
        cov: torch.Tensor | None,
    ) -> dict[str, Any]:
        finite = costs[torch.isfinite(costs)]
        info: dict[str, Any] = {
            "method": self.method,
            "min_cost": float(finite.min()) if finite.numel() else float("inf"),
            "effective_samples": float(1.0 / (weights * weights).sum()),
            "num_samples": int(costs.numel()),
        }
        if mean.shape[0] > 0:
            pos = trajectory[None, 1:, :2]
            d = planar_norm(pos[:, :, None, :] - mean.permute(1, 0, 2)[None])
            info["min_distance_to_mean"] = [float(x) for x in d[0].amin(0)]
            if self.chance is not None:
                res = self.chance.evaluator.evaluate(
                    pos, mean, cov, self.safety_radius, self.chance.sigma
                )
                if res.probability is not None:
                    info["risk"] = [float(x) for x in res.probability[0].amax(0)]
                info["nominal_violations"] = int(self.chance.violations(res).sum())
        return info

    # ------------------------------------------------------------------ helpers
    def sample_rollouts(
        self, state: Any, count: int = 64, *, goal: Sequence[float] | None = None
    ) -> torch.Tensor:
        """Rollouts (count, N+1, 3) of perturbed copies of the current nominal sequence, for
        plotting; does not change the planner (uses a separate random stream)."""
        s = as_tensor(state, "state", shape=(3,), dtype=self.dtype, device=self.device)
        gen = torch.Generator(device=self.device)
        gen.manual_seed(1234)
        noise = torch.randn(
            count, self.config.horizon, 2, dtype=self.dtype, device=self.device, generator=gen
        )
        u = self.robot.clamp_controls(
            self.U + noise * self._noise_std, self.config.dt, previous=self.last_control
        )
        return self.robot.rollout(s, u, self.config.dt)
