"""A second, different human model: ORCA (van den Berg et al. 2011) through `pyrvo`.

Same interface and the same intents (waypoints, speeds, stops) as `SocialForceCrowd`, so results
can be checked across human models. The robot is an ORCA agent whose position is set from the
simulation each step and whose velocity is what each person anticipates: its current velocity
(plan-unaware) or its average velocity along the broadcast plan (plan-aware; see
`robot_velocity_seen`). Since pyrvo gives one velocity per agent, the robot agent carries the
velocity seen by the majority (all people share one awareness setting in a trial). ORCA agents are
reciprocal: each person takes half of the avoidance with every other agent, the robot included,
which is not steered by ORCA; over the next steps they take the rest, since the robot did not take
its half, and so end up touching a robot that holds (distance = the sum of the radii, a contact).
The robot's agent is therefore grown by `robot_clearance`, as CrowdNav's ORCA humans grow
their radius by a safety space (Chen et al. 2019).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyrvo
from pydantic import BaseModel, ConfigDict, Field

from xrdt.geometry import World
from xrdt.sim.negotiation import NegotiationParams
from xrdt.sim.pedestrians import SocialForceCrowd, Walker, robot_velocity_seen


class OrcaParams(BaseModel):
    """RVO2's agent parameters (defaults as in its examples, time horizon 2 s)."""

    model_config = ConfigDict(extra="forbid")

    neighbor_dist: float = Field(5.0, gt=0)
    max_neighbors: int = Field(10, ge=1)
    time_horizon: float = Field(2.0, gt=0)
    time_horizon_obst: float = Field(1.0, gt=0)
    max_speed_factor: float = Field(1.3, gt=1)
    anticipation_horizon: float = Field(4.0, gt=0)
    robot_clearance: float = Field(
        0.1,
        ge=0,
        description="room people keep from the robot beyond touching, m: added to the robot "
        "agent's radius (ours; at 0 people who overtake a robot that holds end up touching it)",
    )


def _ccw(poly: np.ndarray) -> np.ndarray:
    x, y = poly[:, 0], poly[:, 1]
    area = 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    return poly if area > 0 else poly[::-1]


@dataclass
class OrcaCrowd:
    walkers: list[Walker]
    world: World | None = None
    params: OrcaParams | None = None
    negotiation: NegotiationParams | None = None  # passing-side decision (sim/negotiation.py)

    def __post_init__(self) -> None:
        self.params = self.params or OrcaParams()
        # Waypoint / stop bookkeeping and the passing-side decision are shared with the social
        # force crowd (its world only tells the decision where the walls are).
        self._intent = SocialForceCrowd(self.walkers, self.world, negotiation=self.negotiation)
        self.sim = pyrvo.RVOSimulator()
        self.sim.set_time_step(0.02)
        p = self.params
        self.ids = []
        for w in self.walkers:
            self.ids.append(
                self.sim.add_agent(
                    (float(w.start[0]), float(w.start[1])),
                    p.neighbor_dist,
                    p.max_neighbors,
                    p.time_horizon,
                    p.time_horizon_obst,
                    float(w.radius),
                    float(p.max_speed_factor * w.speed),
                    (0.0, 0.0),
                )
            )
        self.robot_id = self.sim.add_agent(
            (1e4, 1e4),
            p.neighbor_dist,
            p.max_neighbors,
            p.time_horizon,
            p.time_horizon_obst,
            0.5,
            2.0,
            (0.0, 0.0),
        )
        if self.world is not None:
            for poly in self.world.polygons:
                self.sim.add_obstacle([(float(a), float(b)) for a, b in _ccw(np.asarray(poly))])
            self.sim.process_obstacles()

    @property
    def pos(self) -> np.ndarray:
        out = np.array([[(v := self.sim.get_agent_position(i)).x, v.y] for i in self.ids])
        return out.reshape(-1, 2)

    @property
    def vel(self) -> np.ndarray:
        out = np.array([[(v := self.sim.get_agent_velocity(i)).x, v.y] for i in self.ids])
        return out.reshape(-1, 2)

    def stats(self) -> dict[str, float]:
        """The negotiation's counts (side switches, decisions, time stopped); {} without one."""
        return self._intent.stats()

    @property
    def radii(self) -> np.ndarray:
        return np.array([w.radius for w in self.walkers], dtype=np.float64)

    @property
    def time(self) -> float:
        """The crowd's clock (s), kept by the intent model."""
        return self._intent.time

    @time.setter
    def time(self, value: float) -> None:
        self._intent.time = value

    @property
    def wp_index(self) -> np.ndarray:
        """(H,) index of each person's current waypoint (kept by the intent model)."""
        return self._intent.wp_index

    def step(
        self,
        dt: float,
        robot_pos: np.ndarray | None = None,
        robot_vel: np.ndarray | None = None,
        robot_radius: float = 0.5,
        robot_plan: np.ndarray | None = None,
        plan_dt: float = 0.1,
    ) -> None:
        self.sim.set_time_step(float(dt))
        params = self.params or OrcaParams()  # set in __post_init__
        intent = self._intent
        intent.pos, intent.vel = self.pos, self.vel
        e, active, v0 = intent.intended(dt, robot_pos, robot_vel, robot_radius, robot_plan, plan_dt)
        for j, i in enumerate(self.ids):
            v = e[j] * v0[j] if active[j] else np.zeros(2)
            self.sim.set_agent_pref_velocity(i, (float(v[0]), float(v[1])))
        if robot_pos is not None:
            rv = np.zeros(2) if robot_vel is None else np.asarray(robot_vel, dtype=np.float64)
            aware = intent.aware
            seen = robot_velocity_seen(
                intent.pos,
                intent.vel,
                aware,
                robot_pos,
                rv,
                robot_plan,
                plan_dt,
                params.anticipation_horizon,
            )
            v_r = seen[aware].mean(0) if aware.sum() * 2 > len(aware) else rv
            self.sim.set_agent_position(self.robot_id, (float(robot_pos[0]), float(robot_pos[1])))
            self.sim.set_agent_radius(self.robot_id, float(robot_radius + params.robot_clearance))
            self.sim.set_agent_velocity(self.robot_id, (float(v_r[0]), float(v_r[1])))
            self.sim.set_agent_pref_velocity(self.robot_id, (float(v_r[0]), float(v_r[1])))
        self.sim.do_step()
        if robot_pos is not None:
            # The robot is moved by the simulation, not by ORCA.
            self.sim.set_agent_position(self.robot_id, (float(robot_pos[0]), float(robot_pos[1])))
        intent.time += dt
        for j, i in enumerate(self.ids):
            if intent.done[j]:
                self.sim.set_agent_velocity(i, (0.0, 0.0))
