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

import copy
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
from xrdt.types import Plan, PlanBatch, Prediction, as_tensor

# Where a batch's padding people stand (m): far enough that no term sees them.
_FAR = 1.0e5


def importance_weights(costs: torch.Tensor, temperature: float) -> torch.Tensor:
    """w_k = exp(−(J_k − min J)/λ) / Σ_j exp(−(J_j − min J)/λ) for costs (K,), or per row of
    costs (B, K) (B problems).

    Stable for any finite cost range (the minimum gets exp(0) = 1); NaN costs count as +inf and
    get weight 0; if every cost (of a row) is +inf the weights are uniform.
    """
    c = torch.nan_to_num(costs, nan=float("inf"))
    finite = torch.isfinite(c)
    if c.dim() == 1:
        if not bool(finite.any()):
            return torch.full_like(c, 1.0 / c.numel())
        shifted = (c - c[finite].min()) / temperature
        return torch.softmax(-shifted, dim=0)
    lowest = torch.where(finite, c, torch.full_like(c, float("inf"))).amin(-1, keepdim=True)
    shifted = (c - lowest) / temperature
    shifted = torch.where(finite.any(-1, keepdim=True), shifted, torch.zeros_like(shifted))
    return torch.softmax(-shifted, dim=-1)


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
        """seq (..., N, m), history (..., half, m) oldest first -> smoothed (..., N, m)."""
        tail = seq[..., -1:, :].expand(*seq.shape[:-2], self.half, seq.shape[-1])
        padded = torch.cat((history.to(seq), seq, tail), dim=-2)  # (..., N + 2 half, m)
        c = torch.as_tensor(self._coeffs, dtype=seq.dtype, device=seq.device)
        windows = padded.unfold(-2, self.window, 1)  # (..., N, m, window)
        return windows @ c


# How the chance constraint enters the cost (ChanceConstraintCost): the paper's hard penalty,
# DRA-MPPI's soft + hard cost, or not at all (None).
ChanceMode = Literal["hard", "soft+hard"]


def _seeds(seed: int | Sequence[int] | None, batch: int | None) -> list[int | None]:
    """One seed per problem (None: drawn at random)."""
    n = 1 if batch is None else batch

    def check(x: object) -> int:
        if isinstance(x, bool) or not isinstance(x, int | np.integer):
            raise ValueError(f"seed must be an integer, a sequence of them, or None, got {x!r}")
        return int(x)

    if seed is None:
        return [None] * n
    if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
        return [int(seed) + b for b in range(n)]
    if batch is None or not isinstance(seed, Sequence):
        check(seed)
    seq = [check(x) for x in seed]  # type: ignore[union-attr]
    if len(seq) != n:
        raise ValueError(f"seed gives {len(seq)} seeds for a batch of {n} problems")
    return list(seq)


class ClassDefault(enum.Enum):
    """Marker for "use the planner class's default" (a chance mode of None means "none")."""

    TOKEN = "class default"


CLASS_DEFAULT = ClassDefault.TOKEN


class MPPIPlanner:
    """MPPI planner core. Planners (planners.py) are configurations of this class.

    config: MPPIConfig; world: static geometry (walls, obstacles) or None; robot: a Unicycle
    (default: the Husky preset); seed: for the noise; device: "cpu" or "cuda".
    batch: None plans one problem (`step`); B plans B independent problems at once
    (`step_batch`), each with its own state, goal, people, nominal sequence and noise stream
    (seed: an int s gives problem b the seed s + b, or one seed per problem), so that problem b
    of a batch plans as an unbatched planner with its seed does.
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
        seed: int | Sequence[int] | None = None,
        device: str | torch.device = "cpu",
        chance: ChanceMode | ClassDefault | None = CLASS_DEFAULT,
        evaluator: str | None = None,
        batch: int | None = None,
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
        if batch is not None and (
            isinstance(batch, bool) or not isinstance(batch, int | np.integer) or batch < 1
        ):
            raise ValueError(f"batch must be a positive integer or None, got {batch!r}")
        self.batch = None if batch is None else int(batch)
        seeds = _seeds(seed, self.batch)
        self.config = config if config is not None else MPPIConfig()
        cfg = self.config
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
        # One noise stream per problem; `generator` is problem 0's (and the risk evaluators').
        self.generators = []
        for sd in seeds:
            gen = torch.Generator(device=self.device)
            gen.manual_seed(sd if sd is not None else int(torch.seed() % 2**62))
            self.generators.append(gen)
        self.generator = self.generators[0]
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
        # Each problem of a batch waits in front of passages on its own.
        self._passages = (
            [self.passages] + [copy.copy(self.passages) for _ in range(len(seeds) - 1)]
            if self.passages is not None
            else []
        )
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
        # Rows 0 .. structured - 1 are the nominal, the stop and the families; noise follows.
        self.structured_rows = cfg.num_samples - room + len(combos)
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

    def _guides(
        self,
        states: torch.Tensor,
        goals: torch.Tensor,
        last: torch.Tensor,
        skip: np.ndarray | None = None,
    ) -> list[tuple[int, torch.Tensor]]:
        """[(problem, (G, N, 2) controls)] along the shortest free path to each problem's goal
        (`planning/guide.py`), for the problems whose goal an obstacle hides; where it is in
        sight the path is the straight line, which the arcs and the turn-then-go samples
        approximate, and the rows stay ordinary noisy samples. states (B, 3), goals (B, 3),
        last (B, 2) the controls applied last."""
        assert self._guide_speeds is not None and self.world is not None
        cfg = self.config
        here = states.detach().cpu().numpy()
        last_np = last.detach().cpu().numpy()
        goals_np = goals[:, :2].detach().cpu().numpy()
        out: list[tuple[int, torch.Tensor]] = []
        keep = np.ones(len(goals_np), dtype=bool) if skip is None else ~skip
        if keep.all() and (goals_np == goals_np[0]).all():  # one goal (always so unbatched)
            groups = [(goals_np[0], np.arange(len(goals_np)))]
        else:
            groups = [
                (goal, np.nonzero((goals_np == goal).all(1) & keep)[0])
                for goal in np.unique(goals_np[keep], axis=0)
            ]
        for goal, rows in groups:
            field = geodesic_field(
                self.world, goal, self.robot.radius, device=self.device, dtype=self.dtype
            )
            hidden = rows[~field.in_sight_at(here[rows, :2])]
            for b in hidden:
                controls = follow_field(
                    self.robot.limits,
                    here[b],
                    last_np[b],
                    field,
                    self._guide_speeds,
                    cfg.horizon,
                    cfg.dt,
                    delays=self._guide_delays,
                )
                out.append(
                    (int(b), torch.as_tensor(controls, dtype=self.dtype, device=self.device))
                )
        return out

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget the nominal sequences and the executed-control history (robots at rest)."""
        cfg = self.config
        lead = () if self.batch is None else (self.batch,)
        self.U = self._u_init.expand(*lead, cfg.horizon, 2).clone()
        self.last_control = torch.zeros(*lead, 2, dtype=self.dtype, device=self.device)
        half = self._sg.half if self._sg is not None else 0
        self.history = torch.zeros(*lead, half, 2, dtype=self.dtype, device=self.device)
        for ps in self._passages:
            ps.reset()

    def warm_start(self, control: Any) -> None:
        """Start from robots already moving: control (2,), or (B, 2) one per problem, the (v, ω)
        each robot drives now (m/s, rad/s, clamped to the limits) becomes its previous control,
        its smoothing history and its nominal sequence (holding it). A twin's clone starts so
        (twin/whatif.py); from rest (`reset`) a moving robot's plan would first brake."""
        lead = () if self.batch is None else (self.batch,)
        u = torch.as_tensor(np.asarray(control, dtype=np.float64), dtype=self.dtype,
                            device=self.device)  # fmt: skip
        if u.shape not in ((2,), (*lead, 2)):
            raise ValueError(f"control must have shape (2,) or {(*lead, 2)}, got {tuple(u.shape)}")
        lo, hi = self.robot.control_bounds(self.device, self.dtype)
        u = torch.clamp(u.expand(*lead, 2), lo, hi)
        self.last_control = u.clone()
        self.U = u[..., None, :].expand(*lead, self.config.horizon, 2).clone()
        self.history = u[..., None, :].expand_as(self.history).clone()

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
        if g.shape == (2,):
            g = torch.cat((g, torch.tensor([float("nan")], **kw)))
        if prediction is None:
            prediction = Prediction.empty(self.config.horizon)
        if not isinstance(prediction, Prediction):
            raise ValueError(f"prediction must be an xrdt.types.Prediction, got {type(prediction)}")
        mean, cov = prediction.validated(self.config.horizon, **kw)
        return s, g, mean, cov

    def _inputs_batch(
        self, states: Any, goals: Any, predictions: Sequence[Prediction | None] | Prediction | None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor | None, list[int]]:
        """(states (B, 3), goals (B, 3), means (B, H, N, 2), covs or None, people per problem),
        H the most people of any problem; the others are padded with people far away, who
        cost nothing and violate nothing."""
        B = self.batch
        assert B is not None
        kw: dict[str, Any] = {"dtype": self.dtype, "device": self.device}
        s = as_tensor(states, "states", shape=(B, 3), **kw)
        try:
            g = torch.as_tensor(np.asarray(goals, dtype=np.float64), **kw)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"goals must be a numeric array, got {type(goals).__name__}") from exc
        if g.dim() != 2 or g.shape[0] != B or g.shape[1] not in (2, 3):
            raise ValueError(f"goals must have shape ({B}, 2) or ({B}, 3), got {tuple(g.shape)}")
        # A NaN yaw is a goal without one (a batch may mix both kinds); nothing else may be NaN.
        if not bool(torch.isfinite(g[:, :2]).all()) or bool(torch.isinf(g[:, 2:]).any()):
            raise ValueError("goals contain NaN or inf (only a yaw may be NaN: no yaw)")
        if g.shape[1] == 2:
            g = torch.cat((g, torch.full((B, 1), float("nan"), **kw)), dim=1)
        if isinstance(predictions, Prediction):
            return (s, g, *self._stacked_prediction(predictions, B))
        preds = [None] * B if predictions is None else list(predictions)
        if len(preds) != B:
            raise ValueError(
                f"predictions must hold {B} entries (one per problem), got {len(preds)}"
            )
        parts = []
        for b, p in enumerate(preds):
            p = Prediction.empty(self.config.horizon) if p is None else p
            if not isinstance(p, Prediction):
                raise ValueError(
                    f"predictions[{b}] must be an xrdt.types.Prediction, got {type(p)}"
                )
            parts.append(p.validated(self.config.horizon, **kw))
        with_cov = {c is not None for m, c in parts if m.shape[0] > 0}
        if len(with_cov) > 1:
            raise ValueError("predictions of a batch must all have covariances or all have none")
        people = [int(m.shape[0]) for m, _ in parts]
        H, N = max(people), self.config.horizon
        mean = torch.full((B, H, N, 2), _FAR, **kw)
        cov = None
        if with_cov == {True}:
            cov = torch.eye(2, **kw).expand(B, H, N, 2, 2) * 1e-4
            cov = cov.clone()
        for b, (m, c) in enumerate(parts):
            mean[b, : people[b]] = m
            if cov is not None and c is not None:
                cov[b, : people[b]] = c
        return s, g, mean, cov, people

    def _stacked_prediction(
        self, pred: Prediction, B: int
    ) -> tuple[torch.Tensor, torch.Tensor | None, list[int]]:
        """A batch's predictions as one Prediction with mean (B, H, T, 2|3) and cov
        (B, H, T, 2, 2) or None: validated at once (a simulator that steps B worlds has them
        stacked already; B separate checks cost more than the step)."""
        kw: dict[str, Any] = {"dtype": self.dtype, "device": self.device}
        mean = as_tensor(pred.mean, "predictions.mean", **kw)
        if mean.dim() != 4 or mean.shape[0] != B:
            raise ValueError(
                f"a stacked prediction's mean must have shape ({B}, H, T, 2), got "
                f"{tuple(mean.shape)}"
            )
        H, T = int(mean.shape[1]), int(mean.shape[2])
        cov = None
        if pred.cov is not None:
            cov = as_tensor(pred.cov, "predictions.cov", **kw)
            if cov.dim() != 5 or tuple(cov.shape[:2]) != (B, H):
                raise ValueError(
                    f"a stacked prediction's cov must have shape ({B}, {H}, T, 2, 2), got "
                    f"{tuple(cov.shape)}"
                )
            cov = cov.reshape(B * H, *cov.shape[2:])
        flat = Prediction(mean=mean.reshape(B * H, T, mean.shape[-1]), cov=cov)
        m, c = flat.validated(self.config.horizon, **kw)
        N = self.config.horizon
        return (
            m.reshape(B, H, N, 2),
            None if c is None else c.reshape(B, H, N, 2, 2),
            [H] * B,
        )

    # ------------------------------------------------------------------ the step
    def step(
        self,
        state: Any,
        goal: Any,
        prediction: Prediction | None = None,
        *,
        local_goal: bool = False,
        samples: int | None = None,
    ) -> Plan:
        """One control cycle. state (3,) [x, y, yaw]; goal (2,) or (3,); prediction of people
        over at least the planner's horizon; local_goal: the goal is a nearby target in sight
        (a strategy's, twin/strategies.py), measured in straight lines; samples: plan with
        this many of the K samples (the structured ones and fewer noisy ones: a step that must
        fit a time budget, `twin/anytime.py`), between `structured_rows` + 1 and K (None: K).
        Returns the Plan (see xrdt.types.Plan; `info["samples"]` says how many)."""
        if self.batch is not None:
            raise ValueError(f"this planner plans a batch of {self.batch}: call step_batch")
        K = self.config.num_samples
        if samples is not None and (
            isinstance(samples, bool)
            or not isinstance(samples, int | np.integer)
            or not self.structured_rows < samples <= K
        ):
            raise ValueError(
                f"samples must be an integer in [{self.structured_rows + 1}, {K}] (the "
                f"structured samples and at least one noisy one), got {samples!r}"
            )
        t0 = time.perf_counter()
        s, g, mean, cov = self._inputs(state, goal, prediction)
        local = torch.tensor([bool(local_goal)], device=self.device)
        out = self._plan(
            s[None], g[None], mean[None], cov if cov is None else cov[None], None, t0, local,
            samples=None if samples is None else int(samples),
        )  # fmt: skip
        costs, weights, batch, breakdown, fallback = out.pop("_last")
        plan = out["plan"]
        g = out["goals"][0]
        info = self._diagnostics(costs[0], weights[0], plan.trajectory[0], plan.controls[0],
                                 g, mean, cov)  # fmt: skip
        tf = time.perf_counter()
        # 32 of the last iteration's sampled rollouts (a view, no copy) for the live view.
        info["rollouts"] = batch.states[:: max(1, batch.states.shape[0] // 32), :, :2]
        # Per-term costs, importance-weighted over the samples and of the best sample, for
        # tuning weights (the last iteration's batch).
        best = int(torch.argmin(costs[0]))
        info["cost_terms"] = {
            name: {"weighted": float((weights[0] * c).sum()), "best": float(c[best])}
            for name, c in breakdown.terms.items()
        }
        timings = plan.info["timings"]
        all_unsafe = bool(plan.info["all_unsafe"][0])
        all_blocked = bool(plan.info["all_blocked"][0])
        info["all_unsafe"] = all_unsafe
        if bool(plan.info["waiting"][0]):
            info["waiting_at"] = [float(x) for x in g]
        info["all_blocked"] = all_blocked
        if all_blocked:
            info["warning"] = "no sample keeps the wall margin; braking and holding"
        if all_unsafe:
            info["warning"] = (
                "every sample violates the chance constraint; applied the safest samples "
                f"(fewest violations in the first {fallback['window_s']:.1f} s)"
            )
            info["fallback"] = {
                "window_s": fallback["window_s"],
                "near_term_violations": int(fallback["near_term_violations"][0]),
                "candidates": int(fallback["candidates"][0]),
            }
        timings["diagnostics_ms"] = 1e3 * (time.perf_counter() - tf) + timings.pop("_diag_ms")
        timings["total_ms"] = 1e3 * (time.perf_counter() - t0)
        info["timings"] = timings
        info["samples"] = int(plan.info["samples"])
        return Plan(
            control=plan.control[0],
            trajectory=plan.trajectory[0],
            controls=plan.controls[0],
            info=info,
        )

    def step_batch(
        self,
        states: Any,
        goals: Any,
        predictions: Sequence[Prediction | None] | Prediction | None = None,
        local_goals: Any = None,
        sides: Any = None,
        advance: int = 1,
    ) -> PlanBatch:
        """One control cycle of each of the batch's B problems: states (B, 3), goals (B, 2) or
        (B, 3) (a NaN yaw: none), predictions one per problem (None: nobody), or stacked as one
        Prediction with mean (B, H, T, 2) and cov (B, H, T, 2, 2) or None. Costs a few tensor
        operations more than one `step`, not B times as many. Returns a PlanBatch; the
        per-problem diagnostics of `step` (risk, cost terms, rollouts) are not computed.
        local_goals: (B,) bool, the problems whose goal is a local target (see `step`).
        sides: (B,) the side each problem's lane term keeps to, +1 right and −1 left (None:
        the configured `lane.side` for all), so strategies that differ only in it share a call.
        advance: how many of the plan's controls the robots execute before the next call (a
        simulation that replans every few steps): the nominal sequences are shifted by that
        many and the last of them becomes the previous control, so the next plan starts where
        the robots are (1: a call every `dt`)."""
        if self.batch is None:
            raise ValueError("this planner plans one problem: call step, or build it with batch=B")
        t0 = time.perf_counter()
        s, g, mean, cov, people = self._inputs_batch(states, goals, predictions)
        local = torch.zeros(self.batch, dtype=torch.bool, device=self.device)
        if local_goals is not None:
            local = torch.as_tensor(np.asarray(local_goals, dtype=bool), device=self.device)
            if local.shape != (self.batch,):
                raise ValueError(
                    f"local_goals must have shape ({self.batch},), got {tuple(local.shape)}"
                )
        side = None
        if sides is not None:
            side = torch.as_tensor(np.asarray(sides, dtype=np.float64), device=self.device)
            if side.shape != (self.batch,) or not bool((side.abs() == 1).all()):
                raise ValueError(
                    f"sides must be ({self.batch},) values of +1 (right) or -1 (left), got "
                    f"{np.asarray(sides).tolist()}"
                )
            side = side.to(self.dtype)
        if not isinstance(advance, int) or not 1 <= advance <= self.config.horizon:
            raise ValueError(
                f"advance must be a number of steps in [1, {self.config.horizon}], got {advance!r}"
            )
        out = self._plan(s, g, mean, cov, people, t0, local, side, advance)
        plan = out["plan"]
        plan.info["timings"].pop("_diag_ms")
        plan.info["timings"]["total_ms"] = 1e3 * (time.perf_counter() - t0)
        return plan

    def _state(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(U (B, N, 2), last control (B, 2), history (B, half, 2)) of every problem."""
        if self.batch is None:
            return self.U[None], self.last_control[None], self.history[None]
        return self.U, self.last_control, self.history

    def _set_state(self, U: torch.Tensor, last: torch.Tensor, history: torch.Tensor) -> None:
        if self.batch is None:
            self.U, self.last_control, self.history = U[0], last[0], history[0]
        else:
            self.U, self.last_control, self.history = U, last, history

    def _plan(
        self,
        s: torch.Tensor,
        g: torch.Tensor,
        mean: torch.Tensor,
        cov: torch.Tensor | None,
        people: list[int] | None,
        t0: float,
        local: torch.Tensor,
        sides: torch.Tensor | None = None,
        advance: int = 1,
        samples: int | None = None,
    ) -> dict[str, Any]:
        """The step of B problems: s (B, 3), g (B, 3) (NaN yaw: none), mean (B, H, N, 2), cov
        (B, H, N, 2, 2) or None, people per problem (None: B = 1, all H), sides (B,) ±1 or
        None, advance the steps executed before the next call (`step_batch`) and samples the
        rows to plan with (None: all K)."""
        cfg = self.config
        B = s.shape[0]
        U, last, history = self._state()
        waiting = torch.zeros(B, dtype=torch.bool, device=self.device)
        if self._passages:
            s_np, g_np, m_np = s.cpu().numpy(), g.cpu().numpy(), mean.detach().cpu().numpy()
            g = g.clone()
            for b, ps in enumerate(self._passages):
                h = mean.shape[1] if people is None else people[b]
                pose = ps.goal(s_np[b], g_np[b, :2], m_np[b, :h])
                if pose is not None:  # someone comes through the passage ahead: wait in front
                    g[b] = torch.as_tensor(pose, dtype=self.dtype, device=self.device)
                    waiting[b] = True
        has_yaw = ~torch.isnan(g[:, 2])
        t_in = time.perf_counter()
        K, N = samples or cfg.num_samples, cfg.horizon
        timings: dict[str, float] = {"inputs_ms": 1e3 * (t_in - t0)}
        all_unsafe = torch.zeros(B, dtype=torch.bool, device=self.device)
        all_blocked = torch.zeros(B, dtype=torch.bool, device=self.device)
        fallback: dict[str, Any] = {}
        prev = last[0] if B == 1 else last.repeat_interleave(K, dim=0)  # (2,) or (B K, 2)
        start = s[0] if B == 1 else s.repeat_interleave(K, dim=0)  # (3,) or (B K, 3)
        steer_ok = ~waiting
        every_steers = not self._passages or bool(steer_ok.all())
        prepared: dict[Any, Any] = {}
        flags = (False, False, False)
        if B == 1:  # the host decisions of the step, once: its scoring then needs none
            flags = (bool(has_yaw[0]), bool(waiting[0]), bool(local[0]))
            prepared = self._prepare(start, U, prev, g, mean, cov, flags, sides)
        for _ in range(cfg.iterations):
            ta = time.perf_counter()
            draws = [
                torch.randn(K, N, 2, dtype=self.dtype, device=self.device, generator=gen)
                for gen in self.generators[:B]
            ]
            noise = draws[0] if B == 1 else torch.stack(draws)
            if B == 1:  # the same op on the unbatched shapes: broadcasting (1, 1, N, 2) is slower
                perturbed = torch.addcmul(U[0], draws[0], self._noise_std)[None]
            else:
                perturbed = torch.addcmul(U[:, None], noise, self._noise_std)  # (B, K, N, 2)
            perturbed[:, 0] = U  # the nominal sequence itself
            perturbed[:, 1] = 0.0  # stop: brake as hard as the limits allow
            row = 2
            if self._arcs is not None:
                perturbed[:, row : row + self._arcs.shape[0]] = self._arcs[:, None, :]
                row += self._arcs.shape[0]
            if self._turns is not None:
                perturbed[:, row : row + self._turns.shape[0]] = self._turns
                row += self._turns.shape[0]
            if self._hold_mask is not None:  # the nominal for k steps, then stop and hold
                n_hold = self._hold_mask.shape[0]
                perturbed[:, row : row + n_hold] = U[:, None] * self._hold_mask
                row += n_hold
            # The nominal's speeds along a bent path; not on the way to a waiting pose, where the
            # pose fixes the path's end and bent creeping added up to 2.2 rad of turning.
            if self._steer is not None:
                n_steer = self._steer.shape[0]
                rows = perturbed[:, row : row + n_steer]
                if every_steers:
                    rows[:] = U[:, None]
                    rows[..., 1] += self._steer[None, :, None] * U[:, None, :, 0]
                elif bool(steer_ok.any()):
                    bent = U[:, None].repeat(1, n_steer, 1, 1)
                    bent[..., 1] += self._steer[None, :, None] * U[:, None, :, 0]
                    rows[steer_ok] = bent[steer_ok]
                row += n_steer
            if self._guide_speeds is not None and not bool(local.all()):
                # A local target is in sight: no guides towards it.
                for b, guides in self._guides(s, g, last, skip=local.cpu().numpy()):
                    perturbed[b, row : row + guides.shape[0]] = guides
            applied = self.robot.clamp_controls(
                perturbed.reshape(B * K, N, 2), cfg.dt, previous=prev
            )
            tb = time.perf_counter()
            if B == 1:
                # One problem: its scoring reads the step's prepared decisions, no host sync
                # (one graph under torch.compile; docs/decisions/planner-compile.md).
                batch = self._one(
                    self.robot.rollout(start, applied, cfg.dt), applied, prev, g[0], mean[0],
                    None if cov is None else cov[0], flags, sides, prepared,
                )  # fmt: skip
                breakdown = total_cost(self.terms, batch)
            else:
                batch = self._batch(
                    start, applied, prev, g, mean, cov, has_yaw, waiting, people, local, sides
                )
                breakdown = total_cost(self.terms, batch)
            costs = breakdown.total.reshape(B, K)
            tc = time.perf_counter()
            feasible = None if breakdown.infeasible is None else ~breakdown.infeasible.reshape(B, K)
            app = applied.reshape(B, K, N, 2)
            if B == 1:  # one host decision, as fewer and smaller operations
                blocked_1 = feasible is not None and not bool(feasible.any())
                blocked = torch.tensor([blocked_1], device=self.device)
                if feasible is not None and not blocked_1:
                    costs = torch.where(feasible, costs, torch.full_like(costs, float("inf")))
                weights = importance_weights(costs[0], cfg.temperature)[None]
                new_U = torch.einsum("k,knm->nm", weights[0], applied)[None]
                if blocked_1:
                    new_U = torch.zeros_like(new_U)
            else:
                blocked = (
                    torch.zeros_like(all_blocked) if feasible is None else ~feasible.any(1)
                )  # (B,)
                if feasible is not None:
                    costs = torch.where(
                        feasible | blocked[:, None], costs, torch.full_like(costs, float("inf"))
                    )
                weights = importance_weights(costs, cfg.temperature)  # (B, K)
                new_U = torch.einsum("bk,bknm->bnm", weights, app)
                # No sample keeps the wall margin: brake and hold rather than squeeze through.
                new_U = torch.where(blocked[:, None, None], torch.zeros_like(new_U), new_U)
            if self.chance is not None and breakdown.risk is not None:
                per_step = self.chance.violations(breakdown.risk).reshape(B, K, N)
                unsafe = per_step.sum(-1) > 0
                if feasible is not None:
                    unsafe = unsafe | ~feasible
                every = unsafe.all(1) & ~blocked
                if bool(every.any()):
                    stage = breakdown.chance_stage
                    safest, fallback = self._safest(
                        per_step,
                        costs,
                        app,
                        None if stage is None else stage.reshape(B, K, N),
                        feasible,
                    )
                    new_U = torch.where(every[:, None, None], safest, new_U)
                    all_unsafe = all_unsafe | every
            all_blocked = all_blocked | blocked
            U = new_U
            td = time.perf_counter()
            timings["sample_rollout_ms"] = timings.get("sample_rollout_ms", 0.0) + 1e3 * (tb - ta)
            timings["cost_ms"] = timings.get("cost_ms", 0.0) + 1e3 * (tc - tb)
            timings["update_ms"] = timings.get("update_ms", 0.0) + 1e3 * (td - tc)
        te = time.perf_counter()
        if self._sg is not None:
            U = self._sg(U, history)
        U = self.robot.clamp_controls(U, cfg.dt, previous=last)
        trajectory = self.robot.rollout(s, U, cfg.dt)  # (B, N+1, 3)
        controls = U.clone()
        control = controls[:, 0].clone()
        tf = time.perf_counter()
        timings["smooth_ms"] = 1e3 * (tf - te)
        # Receding-horizon shift, by the steps executed before the next call. One step appends
        # u_init, as the live planner does every step; a longer shift repeats the plan's last
        # control before it, since the a − 1 planner updates that would have reworked the
        # appended steps do not happen.
        a = advance
        tail = [U[:, -1:].expand(B, a - 1, 2)] if a > 1 else []
        U = torch.cat((U[:, a:], *tail, self._u_init.expand(B, 1, 2)), dim=1)
        if history.shape[1] > 0:
            half = history.shape[1]
            history = torch.cat((history, controls[:, :a]), dim=1)[:, -half:]
        self._set_state(U, controls[:, a - 1].clone(), history)
        timings["_diag_ms"] = 1e3 * (time.perf_counter() - tf)
        info = {
            "all_unsafe": all_unsafe,
            "all_blocked": all_blocked,
            "waiting": waiting,
            "timings": timings,
            "samples": K,
        }
        return {
            "plan": PlanBatch(control=control, trajectory=trajectory, controls=controls, info=info),
            "goals": g,
            "_last": (costs, weights, batch, breakdown, fallback),
        }

    def _one(
        self,
        states: torch.Tensor,
        controls: torch.Tensor,
        previous: torch.Tensor,
        goal: torch.Tensor,
        mean: torch.Tensor,
        cov: torch.Tensor | None,
        flags: tuple[bool, bool, bool],
        sides: torch.Tensor | None,
        prepared: dict[Any, Any],
    ) -> RolloutBatch:
        """One problem's batch: goal (3,), mean (H, N, 2), cov (H, N, 2, 2) or None, flags
        (goal has a yaw, waiting, local goal)."""
        return RolloutBatch(
            states, controls, previous, goal, mean, cov, self.config.dt,
            has_goal_yaw=flags[0], waiting=flags[1], local_goal=flags[2], lane_side=sides,
            prepared=prepared,
        )  # fmt: skip

    def _prepare(
        self,
        start: torch.Tensor,
        U: torch.Tensor,
        prev: torch.Tensor,
        g: torch.Tensor,
        mean: torch.Tensor,
        cov: torch.Tensor | None,
        flags: tuple[bool, bool, bool],
        sides: torch.Tensor | None,
    ) -> dict[Any, Any]:
        """What the step's terms decide on the host from its inputs alone (one problem): the
        goal's geodesic field, whether every Σ is isotropic, and each term's `prepare` on the
        nominal sequence's rollout (`RolloutBatch.prepared`)."""
        from xrdt.planning.risk.base import _is_isotropic

        out: dict[Any, Any] = {}
        if self.world is not None and self.world.polygons and not flags[2]:
            out[("geodesic", float(self.robot.radius))] = geodesic_field(
                self.world, g[0, :2].detach().cpu().numpy(), self.robot.radius,
                device=self.device, dtype=self.dtype,
            )  # fmt: skip
        if cov is not None and self.chance is not None and mean.shape[1] > 0:
            out["isotropic"] = True if bool(_is_isotropic(cov).all()) else None
        nominal = U.reshape(1, *U.shape[-2:])
        probe = self._one(
            self.robot.rollout(start, nominal, self.config.dt), nominal, prev, g[0], mean[0],
            None if cov is None else cov[0], flags, sides, dict(out),
        )  # fmt: skip
        for term in self.terms:
            out.update(term.prepare(probe))
        return out

    def _batch(
        self,
        start: torch.Tensor,
        controls: torch.Tensor,
        previous: torch.Tensor,
        goal: torch.Tensor,
        mean: torch.Tensor,
        cov: torch.Tensor | None,
        has_yaw: torch.Tensor,
        waiting: torch.Tensor,
        people: list[int] | None,
        local: torch.Tensor,
        sides: torch.Tensor | None = None,
    ) -> RolloutBatch:
        """The rollouts of controls (B K, N, 2) from start (B K, 3) of B > 1 problems as the
        cost terms see them (`RolloutBatch.problems`); one problem's batch is `_one`'s."""
        states = self.robot.rollout(start, controls, self.config.dt)
        B = goal.shape[0]
        return RolloutBatch(
            states,
            controls,
            previous,
            goal,
            mean,
            cov,
            self.config.dt,
            has_goal_yaw=has_yaw,
            waiting=waiting,
            problems=B,
            people=None if people is None else tuple(people),
            local_goal=local,
            lane_side=sides,
        )

    def _safest(
        self,
        per_step: torch.Tensor,
        costs: torch.Tensor,
        applied: torch.Tensor,
        chance_stage: torch.Tensor | None,
        feasible: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, dict[str, Any]]:
        """Update used when every sample violates the chance constraint somewhere, for each of
        B problems: per_step (B, K, N) violations, costs (B, K), applied (B, K, N, 2).

        The safest samples are those with the fewest violations within the first
        `risk.fallback_horizon` seconds; they are averaged with MPPI weights from their costs
        without the chance penalties beyond that window. Ranking by violations over the whole
        horizon instead makes the robot flee from a person it could wait for at the side of a
        corridor (every plan meets them eventually; fleeing postpones it) — ours, see README.
        """
        cfg = self.config
        assert self.chance is not None
        W = max(1, min(cfg.horizon, round(cfg.risk.fallback_horizon / cfg.dt)))
        near = per_step[..., :W].sum(-1)
        if feasible is not None:  # never a sample that breaks a hard constraint
            near = torch.where(feasible, near, torch.full_like(near, torch.iinfo(near.dtype).max))
        best = near.amin(-1, keepdim=True)
        relaxed = costs
        if chance_stage is not None and W < cfg.horizon:
            relaxed = costs - chance_stage[..., W:].sum(-1)
        relaxed = torch.where(near == best, relaxed, torch.full_like(relaxed, float("inf")))
        w = importance_weights(relaxed, cfg.temperature)
        info = {
            "window_s": W * cfg.dt,
            "near_term_violations": best[:, 0],
            "candidates": (near == best).sum(-1),
        }
        return torch.einsum("bk,bknm->bnm", w, applied), info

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
