"""The cost terms `MPPIConfig.costs` can name: one line per term."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from xrdt.geometry import SDFGrid, World
from xrdt.planning.costs.base import CostContext, CostTerm, TermParams
from xrdt.planning.costs.control import ControlCost
from xrdt.planning.costs.goal import GoalCost
from xrdt.planning.costs.lane import KeepRightCost
from xrdt.planning.costs.obstacle import StaticObstacleCost
from xrdt.planning.costs.pedestrian import PedestrianProximityCost
from xrdt.planning.costs.preference import PreferenceCost
from xrdt.registry import Registry

# The terms `MPPIConfig.costs` can name, in their default order; a new term is one module with
# its CostTerm subclass (and its Params) plus one line here (the chance constraint is added by
# the planner, its parameters are `MPPIConfig.risk`).
COST_TERMS: Registry[type[CostTerm]] = Registry("cost term")
COST_TERMS.register("goal", GoalCost, "distance to the goal per step and at the end, terminal yaw")
COST_TERMS.register("control", ControlCost, "effort and smoothness")
COST_TERMS.register("preference", PreferenceCost, "preferred speed and heading to the goal")
COST_TERMS.register("pedestrian", PedestrianProximityCost, "clearance to people's predicted means")
COST_TERMS.register("obstacle", StaticObstacleCost, "clearance to walls and obstacles")
COST_TERMS.register("lane", KeepRightCost, "keep to the right of the free space (corridors)")


def term_params(raw: Mapping[str, Any] | None) -> dict[str, TermParams]:
    """Every registered term's parameters: the defaults, updated by `raw` (term name → its
    parameters, a mapping or a Params instance). Unknown terms are errors naming the choices;
    bad values are errors naming `<term>.<field>`."""
    from pydantic import ValidationError

    raw = dict(raw or {})
    for name in raw:
        COST_TERMS.check(name)
    out: dict[str, TermParams] = {}
    problems: list[str] = []
    for name in COST_TERMS.names():
        Params = COST_TERMS.get(name).Params
        given = raw.get(name, {})
        if isinstance(given, Params):
            out[name] = given
            continue
        try:
            out[name] = Params.model_validate(given)
        except ValidationError as exc:
            for e in exc.errors():
                where = ".".join(str(x) for x in (name, *e["loc"]))
                problems.append(f"{where}: {e['msg']}")
    if problems:
        raise ValueError("; ".join(problems))
    return out


def default_cost_terms(
    params: Mapping[str, Any] | None = None,
    *,
    sdf: SDFGrid | None,
    robot_radius: float,
    safety_radius: float,
    names: Sequence[str] | None = None,
    v_max: float = 1.0,
    dt: float = 0.1,
    accel_max: float | None = 3.0,
    world: World | None = None,
    rest_speed: float | None = None,
) -> list[CostTerm]:
    """The named cost terms (default: all of COST_TERMS, in order) built from their parameters
    (default: each term's defaults); the chance constraint is added per planner."""
    ctx = CostContext(sdf, robot_radius, safety_radius, v_max, dt, accel_max, world, rest_speed)
    p = term_params(params)
    names = COST_TERMS.names() if names is None else names
    terms = [COST_TERMS.get(n).build(p[n], ctx) for n in names]
    return [t for t in terms if t is not None]
