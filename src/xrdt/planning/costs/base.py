"""What every cost term shares: the rollout batch it scores, the term interface, what it is built
from, and the sum over terms with its per-term breakdown."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar, TypeVar

import torch
from pydantic import BaseModel, ConfigDict

from xrdt.geometry import SDFGrid, World, geodesic_field
from xrdt.planning.risk import RiskResult

_T = TypeVar("_T")


def _once(fn: Callable[[Any], _T]) -> property:
    """A property computed on first use and kept in the instance: `functools.cached_property`
    without its lock (Python 3.11 takes one per first access), which torch.compile cannot trace
    and broke the scoring graph at every shared quantity."""
    key = f"_once_{fn.__name__}"

    def get(self: Any) -> _T:
        d = self.__dict__
        if key not in d:
            d[key] = fn(self)
        return d[key]

    get.__doc__ = fn.__doc__
    return property(get)


@dataclass
class RolloutBatch:
    """What cost terms see: K rollouts of one problem, or of each of B problems.

    states:   (K, T+1, 3) states; index 0 is the state before the first control.
    controls: (K, T, 2) applied controls (after limits).
    previous: (2,) or (K, 2) control applied just before controls[:, 0].
    goal:     (3,) goal [x, y, yaw]; yaw is NaN when the goal has none.
    ped_mean: (H, T, 2) predicted positions at the T steps, ped_cov: (H, T, 2, 2) or None.
    waiting:  the goal is a waiting pose in front of a passage (planning/passages.py), not the
              robot's own goal.

    A batch of B problems (`problems` = B, planned at once by `MPPIPlanner.step_batch`) holds
    their rollouts one after the other, B·K rows problem-major: states (B K, T+1, 3), controls
    (B K, T, 2), previous (B K, 2); and per problem goal (B, 3), ped_mean (B, H, T, 2) and
    ped_cov (B, H, T, 2, 2) with H the most people of any problem (the others padded with
    people far away, `people` the real counts), has_goal_yaw and waiting (B,) bool tensors.
    Terms that set `CostTerm.batched` score such a batch at once (the `*_b` views below give
    every quantity with its leading B); the others see each problem's own batch (`problem`).
    """

    states: torch.Tensor
    controls: torch.Tensor
    previous: torch.Tensor
    goal: torch.Tensor
    ped_mean: torch.Tensor
    ped_cov: torch.Tensor | None
    dt: float
    has_goal_yaw: bool | torch.Tensor = False
    waiting: bool | torch.Tensor = False
    problems: int = 1
    people: tuple[int, ...] | None = None
    # The goal is a local target in sight (a strategy's waiting pose or the place behind a
    # person, twin/strategies.py): terms measure straight lines to it rather than building a
    # shortest-path field for every such target. (B,) bool for a batch.
    local_goal: bool | torch.Tensor = False
    # (B,) the side each problem keeps to, +1 right, −1 left (`MPPIPlanner.step_batch`'s
    # sides); None: the lane term's configured side.
    lane_side: torch.Tensor | None = None
    # What the planner worked out on the host once per step from the inputs alone (not the
    # rollouts), so that scoring the rollouts needs no host sync (`MPPIPlanner.step`, one
    # graph under torch.compile): ("geodesic", clearance) → the goal's GeodesicField, "isotropic"
    # → every Σ is s²I, and each term's own (`CostTerm.prepare`). Empty: terms work it out.
    prepared: dict[Any, Any] = field(default_factory=dict)

    @_once
    def positions(self) -> torch.Tensor:
        """(K, T, 2) positions after each control, contiguous: on CPU, elementwise operations on
        the strided view of the states ran ~10× slower (0.79 vs 0.07 ms for a (4096, 40, 2)
        product, torch 2.13.0+cpu), and every term and grid lookup reads them."""
        return self.states[:, 1:, :2].contiguous()

    # ---------------------------------------------------------------- batched views
    @property
    def samples(self) -> int:
        """K, rollouts per problem."""
        return self.states.shape[0] // self.problems

    def split(self, x: torch.Tensor) -> torch.Tensor:
        """(B K, ...) -> (B, K, ...) (a view)."""
        return x.reshape(self.problems, self.samples, *x.shape[1:])

    def merge(self, x: torch.Tensor) -> torch.Tensor:
        """(B, K, ...) -> (B K, ...)."""
        return x.reshape(self.problems * self.samples, *x.shape[2:])

    @property
    def goal_b(self) -> torch.Tensor:
        """(B, 3) goals."""
        return self.goal if self.problems > 1 else self.goal[None]

    @property
    def ped_mean_b(self) -> torch.Tensor:
        """(B, H, T, 2) predicted means."""
        return self.ped_mean if self.problems > 1 else self.ped_mean[None]

    @property
    def ped_cov_b(self) -> torch.Tensor | None:
        """(B, H, T, 2, 2) predicted covariances, or None."""
        if self.ped_cov is None:
            return None
        return self.ped_cov if self.problems > 1 else self.ped_cov[None]

    @property
    def waiting_b(self) -> torch.Tensor:
        """(B,) bool: the problem's goal is a waiting pose."""
        return (
            torch.as_tensor(self.waiting, device=self.states.device)
            .reshape(-1)
            .expand(self.problems)
        )

    @property
    def start_b(self) -> torch.Tensor:
        """(B, 3) each problem's state before the first control."""
        return self.states[:: self.samples, 0]

    def per_sample(self, x: torch.Tensor) -> torch.Tensor:
        """(B, ...) per problem -> (B K, ...) per rollout (repeated)."""
        return x.repeat_interleave(self.samples, dim=0) if self.problems > 1 else x

    def goal_groups(self) -> list[tuple[torch.Tensor | None, torch.Tensor | None]]:
        """[(goal xy (2,) or None, rows or None)]: the problems that share a goal, as the rows
        of the (B K, ...) rollouts that belong to them (None: every row). Terms that build a
        field per goal (the geodesic distance) evaluate it once per group; a goal of None
        stands for the local goals (`local_goal`), measured in straight lines."""
        local = self.local_goal
        if self.problems == 1:
            return [(None if bool(local) else self.goal[:2], None)]
        xy = self.goal[:, :2]
        flags = torch.as_tensor(local, device=xy.device).reshape(-1).expand(self.problems)
        if not bool(flags.any()) and bool((xy == xy[:1]).all()):
            return [(xy[0], None)]
        if bool(flags.all()):
            return [(None, None)]
        out: list[tuple[torch.Tensor | None, torch.Tensor | None]] = []
        rows_of = self.per_sample(torch.arange(self.problems, device=xy.device))
        if bool(flags.any()):
            out.append((None, flags[rows_of].nonzero(as_tuple=True)[0]))
        far = (~flags).nonzero(as_tuple=True)[0]
        uniq, inverse = torch.unique(xy[far], dim=0, return_inverse=True)
        label = torch.full((self.problems,), -1, dtype=torch.long, device=xy.device)
        label[far] = inverse
        rows = label[rows_of]
        out += [(uniq[i], (rows == i).nonzero(as_tuple=True)[0]) for i in range(uniq.shape[0])]
        return out

    def problem(self, b: int) -> RolloutBatch:
        """Problem b's own batch (K rollouts, its people only), as an unbatched term sees it."""
        if self.problems == 1:
            return self
        K = self.samples
        rows = slice(b * K, (b + 1) * K)
        h = self.ped_mean.shape[1] if self.people is None else self.people[b]
        prev = self.previous[rows] if self.previous.dim() > 1 else self.previous
        yaw = self.has_goal_yaw
        wait = self.waiting
        return RolloutBatch(
            self.states[rows],
            self.controls[rows],
            prev,
            self.goal[b],
            self.ped_mean[b, :h],
            None if self.ped_cov is None else self.ped_cov[b, :h],
            self.dt,
            has_goal_yaw=bool(yaw[b]) if isinstance(yaw, torch.Tensor) else yaw,
            waiting=bool(wait[b]) if isinstance(wait, torch.Tensor) else wait,
            local_goal=bool(self.local_goal[b])
            if isinstance(self.local_goal, torch.Tensor)
            else self.local_goal,
            lane_side=None if self.lane_side is None else self.lane_side[b : b + 1],
        )

    def geodesic(self, world: Any, goal: torch.Tensor, clearance: float) -> Any:
        """The `GeodesicField` of `goal` (2,) in `world` for a disc of `clearance`: the one the
        planner prepared for this problem's goal, else built (or taken from the cache)."""
        if self.problems == 1:
            hit = self.prepared.get(("geodesic", float(clearance)))
            if hit is not None:
                return hit
        return geodesic_field(world, goal.detach().cpu().numpy(), clearance,
                              device=self.states.device, dtype=self.states.dtype)  # fmt: skip

    def along_free_space(self, world: Any, clearance: float) -> tuple[torch.Tensor, torch.Tensor]:
        """(distance (K, T) m, unit direction (2, K, T): x and y components, each contiguous)
        from each position to its goal along the free space of `world` for a disc of
        `clearance` (the goal's `GeodesicField`, one lookup per goal group), straight lines
        towards local goals; computed once per batch for the terms that need them (the goal
        distance, the bearing to the goal)."""
        key = (id(world), float(clearance))
        memo = self.__dict__.setdefault("_free_space", {})
        if key in memo:
            return memo[key]
        pos = self.positions
        dist: torch.Tensor | None = None
        unit: torch.Tensor | None = None
        groups = self.goal_groups()

        def straight() -> tuple[torch.Tensor, torch.Tensor]:
            d = self.goal_distance
            u = self.to_goal / d.clamp_min(1e-6)[..., None]
            return d, torch.stack((u[..., 0].contiguous(), u[..., 1].contiguous()))

        if len(groups) == 2 and groups[0][0] is None and groups[1][0] is not None:
            # Local goals and one other goal (a what-if's strategies): both on every row, then
            # chosen per row, cheaper than gathering and scattering the two sets of rows.
            d_geo, u_geo = self.geodesic(world, groups[1][0], clearance).lookup(pos)
            d_line, u_line = straight()
            local = torch.zeros(pos.shape[0], dtype=torch.bool, device=pos.device)
            local[groups[0][1]] = True
            local = local[:, None]
            memo[key] = (torch.where(local, d_line, d_geo), torch.where(local, u_line, u_geo))
            return memo[key]
        for goal, rows in groups:
            if goal is None:  # local goals: straight lines
                d, u = straight()
                if rows is not None:
                    d, u = d[rows], u[:, rows]
            else:
                d, u = self.geodesic(world, goal, clearance).lookup(
                    pos if rows is None else pos[rows]
                )
            if rows is None:
                dist, unit = d, u
                break
            if dist is None or unit is None:
                dist = pos.new_empty(pos.shape[:-1])
                unit = pos.new_empty(2, *pos.shape[:-1])
            dist[rows], unit[:, rows] = d, u
        assert dist is not None and unit is not None
        memo[key] = (dist, unit)
        return dist, unit

    # Quantities several terms need are computed once per batch.
    @_once
    def to_goal(self) -> torch.Tensor:
        """(K, T, 2) vector from each position to the goal."""
        if self.problems == 1:
            return self.goal[:2] - self.positions
        return self.merge(self.goal[:, None, None, :2] - self.split(self.positions))

    @_once
    def goal_distance(self) -> torch.Tensor:
        """(K, T) distance to the goal, m."""
        v = self.to_goal
        vx, vy = v[..., 0].contiguous(), v[..., 1].contiguous()  # contiguous: see `positions`
        return torch.sqrt(vx * vx + vy * vy)

    @_once
    def heading(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(cos, sin) of the yaw at every state, each (K, T+1): several terms need them."""
        yaw = self.states[..., 2].contiguous()
        return torch.cos(yaw), torch.sin(yaw)

    @_once
    def speed_turn(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(v, ω) (K, T) of the controls, each contiguous (see `positions`)."""
        return self.controls[..., 0].contiguous(), self.controls[..., 1].contiguous()

    @_once
    def ped_distance(self) -> torch.Tensor:
        """(K, T, H) centre distance to each person's predicted mean, m."""
        if self.problems > 1:
            pos = self.split(self.positions)  # (B, K, T, 2)
            m = self.ped_mean.transpose(1, 2)  # (B, T, H, 2)
            # (B, K, T, H) laid out K, H, T in memory (T innermost, as the means' transposed
            # view leads the result to): the elementwise work on it runs along T, not along H
            # of size 1-3, which was slower in both the pedestrian and the chance terms.
            dx = pos[..., 0:1] - m[:, None, :, :, 0]
            dy = pos[..., 1:2] - m[:, None, :, :, 1]
            return self.merge(torch.sqrt(dx * dx + dy * dy))
        pos = self.positions
        # Contiguous (1, T, H): a transposed view would make every (K, T, H) result, and each
        # op that mixes them with (K, T, ...) tensors, strided.
        mx = self.ped_mean[..., 0].transpose(0, 1).contiguous()[None]
        my = self.ped_mean[..., 1].transpose(0, 1).contiguous()[None]
        dx = pos[..., 0:1] - mx
        dy = pos[..., 1:2] - my
        return torch.sqrt(dx * dx + dy * dy)


@dataclass
class TermCost:
    """What one term costs a batch: stage (K, T) and terminal (K,) parts (None: none), for the
    chance constraint the risk evaluation behind its stage cost, and for a hard constraint the
    (K,) samples that break it."""

    stage: torch.Tensor | None
    terminal: torch.Tensor | None
    risk: RiskResult | None = None
    infeasible: torch.Tensor | None = None


class TermParams(BaseModel):
    """Base of a term's parameters: strict (unknown keys, NaN and inf are errors) and validated
    on assignment."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True)


class CostTerm:
    """A weighted cost term, registered by `name`, in the style of Nav2's MPPI critics: the
    term declares its parameters (`Params`, a `TermParams` model that `MPPIConfig.cost_params`
    holds under the term's name) and is built from them and the planner's context. Subclasses
    implement `stage` and/or `terminal`; `evaluate` returns both (and anything else a term
    measures)."""

    name: str = "term"
    Params: ClassVar[type[TermParams]] = TermParams
    # Whether `evaluate` scores a batch of B problems at once (`RolloutBatch.problems`); a term
    # that does not is given each problem's own batch in turn, which is correct but costs its
    # operations B times.
    batched: ClassVar[bool] = False

    @classmethod
    def build(cls, params: Any, ctx: CostContext) -> CostTerm | None:
        """The term for these parameters in this context (None: nothing to score, e.g. no
        static world for the obstacle term)."""
        return cls(params, ctx)  # type: ignore[call-arg]

    def prepare(self, batch: RolloutBatch) -> dict[Any, Any]:
        """What the term decides from the inputs alone (the start, the goal, the people), on
        the host, before the rollouts are scored: entries for `RolloutBatch.prepared`, which
        `evaluate` then reads instead of deciding (so that scoring needs no host sync). batch:
        any batch of the step's inputs (the planner passes the nominal rollout alone)."""
        return {}

    def stage(self, batch: RolloutBatch) -> torch.Tensor | None:
        return None

    def terminal(self, batch: RolloutBatch) -> torch.Tensor | None:
        return None

    def evaluate(self, batch: RolloutBatch) -> TermCost:
        return TermCost(self.stage(batch), self.terminal(batch))


@dataclass(frozen=True)
class CostContext:
    """What a cost term is built from besides its parameters: the static world's SDF (None: no
    obstacles), the robot's radius and the robot + human collision radius (m), the robot's top
    speed (m/s), the planner's step (s), the robot's acceleration limit (m/s², None: none), the
    static world itself (None: none) and the speed at or below which the robot is at rest for
    the terms about people (m/s; None: they count every step; `risk.passive_safety`)."""

    sdf: SDFGrid | None
    robot_radius: float
    safety_radius: float
    v_max: float = 1.0
    dt: float = 0.1
    accel_max: float | None = 3.0
    world: World | None = None
    rest_speed: float | None = None


@dataclass
class CostBreakdown:
    """Costs of a batch: total (K,), per term name (K,) (stage summed over steps + terminal),
    the chance constraint's risk evaluation and stage cost (K, T) when it ran, and the (K,)
    samples that break a hard constraint (None: no term has one)."""

    total: torch.Tensor
    terms: dict[str, torch.Tensor]
    risk: RiskResult | None = None
    chance_stage: torch.Tensor | None = None
    infeasible: torch.Tensor | None = None


def total_cost(terms: list[CostTerm], batch: RolloutBatch) -> CostBreakdown:
    """Every term's cost of the batch and their sum."""
    K = batch.states.shape[0]
    total = torch.zeros(K, dtype=batch.states.dtype, device=batch.states.device)
    per: dict[str, torch.Tensor] = {}
    out = CostBreakdown(total, per)
    for term in terms:
        c = (
            term.evaluate(batch)
            if batch.problems == 1 or term.batched
            else _per_problem(term, batch)
        )
        part: torch.Tensor | None = None
        if c.stage is not None:
            part = c.stage.sum(-1)
        if c.terminal is not None:
            part = c.terminal if part is None else part + c.terminal
        if part is not None:
            per[term.name] = per[term.name] + part if term.name in per else part
            total = total + part
        if c.risk is not None:
            out.risk, out.chance_stage = c.risk, c.stage
        if c.infeasible is not None:
            out.infeasible = (
                c.infeasible if out.infeasible is None else out.infeasible | c.infeasible
            )
    out.total = total
    return out


def _per_problem(term: CostTerm, batch: RolloutBatch) -> TermCost:
    """An unbatched term's cost of a batch of problems: each problem's own batch in turn, the
    parts concatenated problem-major (a part one problem has and another lacks counts 0)."""
    parts = [term.evaluate(batch.problem(b)) for b in range(batch.problems)]
    K, T = batch.samples, batch.controls.shape[1]
    like = batch.states

    def cat(items: list[torch.Tensor | None], shape: tuple[int, ...], dtype: Any) -> Any:
        if all(x is None for x in items):
            return None
        zero = torch.zeros(shape, dtype=dtype, device=like.device)
        return torch.cat([x.to(dtype) if x is not None else zero for x in items])

    stage = cat([p.stage for p in parts], (K, T), like.dtype)
    terminal = cat([p.terminal for p in parts], (K,), like.dtype)
    infeasible = cat([p.infeasible for p in parts], (K,), torch.bool)
    if any(p.risk is not None for p in parts):
        raise ValueError(
            f"cost term {term.name!r} returns a risk evaluation but is not batched: set "
            "`batched = True` and score a batch of problems at once"
        )
    return TermCost(stage, terminal, None, infeasible)
