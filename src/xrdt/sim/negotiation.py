"""Passing-side negotiation: a person walking towards the robot decides on which side to pass it,
may switch when the robot seems to pick the same side, and slows or stops when no side is free.

The literature this follows:

* Olivier, Marin, Crétual & Pettré, "Minimal predicted distance: a common metric for collision
  avoidance during pairwise interactions between walkers", Gait & Posture 36 (2012) 399–404:
  walkers adapt only when the minimal predicted distance (MPD) of their current motions is below
  about 1 m, and they solve the interaction well before the crossing. Here: a person negotiates
  only while the MPD between their straight walk and the robot future they perceive is below
  `mpd_threshold` (centre to centre, for bodies of two people; the robot's larger radius is
  added).
* Moussaïd, Helbing, Garnier, Johansson, Combe & Theraulaz, "Experimental study of the behavioural
  mechanisms underlying self-organization in human crowds", Proc. R. Soc. B 276 (2009) 2755–2762:
  people avoiding each other head-on show a side preference (to the right, in their French
  sample), amplified by mutual anticipation. Here: when the robot's side is ambiguous, a person
  picks the right with probability `right_preference`; Xiao, Gao, Jiang, Huang & Yang, "Go left or
  right? Explore the side preference behavior with circle antipode experiments" (arXiv 2019,
  Physica A 2019) measured about 70% right choices, the value used.
* The "reciprocal dance": when both parties guess wrong and both switch, they block each other
  again. Here a person re-evaluates every `reaction_time` and, when the robot seems to head for
  the side they chose, switches with probability `switch_probability`; a robot that also swerves
  produces the dance, and every switch is counted.

Which robot future a person perceives is the XR switch of the paper: without XR the constant-
velocity extrapolation of the robot's current motion; with XR (plan-aware) the plan it
broadcasts. The decision only bends the person's desired direction towards the lateral position
that clears the robot on the chosen side (`clearance`) and scales their desired speed; the crowd
model (social force or ORCA) still does the walking and the collision avoidance.

`reaction_time`, `switch_probability`, `ambiguity`, `clearance`, `slow_factor` and `stop_distance`
are ours: the cited work gives no value for them. None was tuned to a benchmark result.
"""

from __future__ import annotations

import hashlib

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class NegotiationParams(BaseModel):
    model_config = ConfigDict(extra="forbid")

    mpd_threshold: float = Field(
        1.0,
        gt=0,
        description="negotiate only when the minimal predicted distance is below "
        "this, m (Olivier et al. 2012)",
    )
    horizon: float = Field(4.0, gt=0, description="how far ahead a person predicts, s")
    right_preference: float = Field(
        0.7,
        ge=0,
        le=1,
        description="P(pass on the right) when ambiguous (Xiao et al. 2019; Moussaïd et al. 2009)",
    )
    ambiguity: float = Field(
        0.25,
        ge=0,
        description="the robot's perceived lateral offset below which its side is "
        "ambiguous, m (ours: half a shoulder width)",
    )
    clearance: float = Field(
        0.3,
        ge=0,
        description="gap a person aims to keep from the robot when passing, m (ours; "
        "Olivier et al. 2012 report ~0.8 m centre to centre between two walkers at crossing)",
    )
    min_gap: float = Field(
        0.05,
        ge=0,
        description="least gap to the robot and to the wall for a side to count as free, m (ours)",
    )
    wall_gap: float = Field(0.05, ge=0, description="gap kept from walls when shifting, m (ours)")
    reaction_time: float = Field(0.5, gt=0, description="time between re-evaluations, s (ours)")
    switch_probability: float = Field(
        0.5, ge=0, le=1, description="P(switch) when the robot seems to take my side (ours)"
    )
    slow_factor: float = Field(
        0.5, ge=0, le=1, description="desired-speed factor when no side is free (ours)"
    )
    stop_distance: float = Field(
        2.0, ge=0, description="with no side free, stop when the robot is this close, m (ours)"
    )


def _ray_to_walls(p: np.ndarray, u: np.ndarray, segs: np.ndarray) -> float:
    """Distance from p along unit u to the first wall segment (inf when none)."""
    if not len(segs):
        return float("inf")
    a, b = segs[:, 0], segs[:, 1]
    ab = b - a
    den = u[0] * ab[:, 1] - u[1] * ab[:, 0]
    ap = a - p
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ap[:, 0] * ab[:, 1] - ap[:, 1] * ab[:, 0]) / den
        s = (ap[:, 0] * u[1] - ap[:, 1] * u[0]) / den
    hit = (np.abs(den) > 1e-12) & (t >= 0) & (s >= 0) & (s <= 1)
    return float(t[hit].min()) if hit.any() else float("inf")


class PassingSides:
    """The side decision of H people. `adjust` bends their desired directions and scales their
    desired speeds; `stats` counts side switches and the time spent stopped.

    side: +1 passing with the robot on my left (I keep right), −1 on my right, 0 undecided.
    """

    def __init__(
        self, size: int, segs: np.ndarray, seed: int, params: NegotiationParams | None = None
    ) -> None:
        self.p = params or NegotiationParams()
        self.segs = segs
        self.rng = np.random.default_rng(seed)
        self.side = np.zeros(size, dtype=int)
        self.next_eval = np.zeros(size)
        self.switches = np.zeros(size, dtype=int)
        self.decisions = np.zeros(size, dtype=int)
        self.stopped_s = np.zeros(size)

    def _robot_future(
        self,
        aware: bool,
        ts: np.ndarray,
        robot_pos: np.ndarray,
        robot_vel: np.ndarray,
        robot_plan: np.ndarray | None,
        plan_dt: float,
    ) -> np.ndarray:
        """(n, 2) where the person expects the robot at times ts."""
        if aware and robot_plan is not None and len(robot_plan) > 1:
            plan = np.asarray(robot_plan, dtype=np.float64)[:, :2]
            k = np.minimum(np.round(ts / plan_dt).astype(int), len(plan) - 1)
            beyond = ts - k * plan_dt  # past the plan's end: its last velocity
            v_end = (plan[-1] - plan[-2]) / plan_dt
            return plan[k] + np.clip(beyond, 0, None)[:, None] * v_end
        return robot_pos[None] + ts[:, None] * robot_vel[None]

    def adjust(
        self,
        time: float,
        dt: float,
        pos: np.ndarray,
        e: np.ndarray,
        v0: np.ndarray,
        radii: np.ndarray,
        active: np.ndarray,
        aware: np.ndarray,
        robot_pos: np.ndarray | None,
        robot_vel: np.ndarray | None,
        robot_radius: float,
        robot_plan: np.ndarray | None,
        plan_dt: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Desired directions (H, 2) and desired-speed factors (H,) after the side decision."""
        H = len(pos)
        e_out, factor = e.copy(), np.ones(H)
        if robot_pos is None or H == 0:
            return e_out, factor
        p = self.p
        # One robot, or each person's own (H, 2), (H, M, 2|3) when one crowd steps several worlds.
        rps = np.broadcast_to(np.asarray(robot_pos, dtype=np.float64)[..., :2], (H, 2))
        rv_all = np.zeros(2) if robot_vel is None else np.asarray(robot_vel, dtype=np.float64)
        rvs = np.broadcast_to(rv_all[..., :2], (H, 2))
        plans = None if robot_plan is None else np.asarray(robot_plan, dtype=np.float64)
        per_plan = plans is not None and plans.ndim == 3
        ts = np.arange(0.0, p.horizon + 1e-9, 0.1)
        for i in range(H):
            rp, rv = rps[i], rvs[i]
            robot_plan = plans[i] if per_plan else plans  # type: ignore[index]
            if not active[i]:
                self.side[i] = 0
                continue
            ahead = float(np.dot(rp - pos[i], e[i]))
            if ahead <= 0:  # the robot is behind: the encounter is over
                self.side[i] = 0
                continue
            robot = self._robot_future(bool(aware[i]), ts, rp, rv, robot_plan, plan_dt)
            mine = pos[i][None] + ts[:, None] * (v0[i] * e[i])[None]
            gap = np.linalg.norm(robot - mine, axis=1)
            k = int(gap.argmin())
            threshold = p.mpd_threshold + (robot_radius - radii[i])
            if gap[k] >= threshold and self.side[i] == 0:
                continue  # no conflict perceived
            n_right = np.array([e[i][1], -e[i][0]])
            y_r = float(np.dot(robot[k] - pos[i], n_right))  # robot's lateral offset, + right
            need = radii[i] + robot_radius + p.clearance
            if time >= self.next_eval[i] - 1e-9:
                self.next_eval[i] = time + p.reaction_time
                if self.side[i] == 0:
                    self.decisions[i] += 1
                    if y_r > p.ambiguity:
                        self.side[i] = -1  # robot on my right: I keep left
                    elif y_r < -p.ambiguity:
                        self.side[i] = +1
                    else:
                        self.side[i] = 1 if self.rng.random() < p.right_preference else -1
                else:
                    # The robot seems to take the side I chose: maybe switch (the dance).
                    conflict = (self.side[i] > 0 and y_r > p.ambiguity) or (
                        self.side[i] < 0 and y_r < -p.ambiguity
                    )
                    if conflict and self.rng.random() < p.switch_probability:
                        self.side[i] = -self.side[i]
                        self.switches[i] += 1
            # A side is free when the person's body fits between the robot (where it will be)
            # and the wall on that side; the person then aims for the lateral position that
            # keeps `clearance` from the robot, as far as the wall allows. With the chosen side
            # blocked, the other one; with neither free, slow down, and stop close to the robot.
            chosen = self.side[i]
            if not self._free(robot[k], n_right, chosen, radii[i], robot_radius):
                if self._free(robot[k], n_right, -chosen, radii[i], robot_radius):
                    self.side[i] = chosen = -chosen
                    self.switches[i] += 1
                else:
                    chosen = 0
            if chosen == 0:
                close = float(np.linalg.norm(rp - pos[i])) < p.stop_distance + need
                factor[i] = 0.0 if close else p.slow_factor
                if close:
                    self.stopped_s[i] += dt
                shift = 0.0
            else:
                want = max(0.0, y_r + need) if chosen > 0 else min(0.0, y_r - need)
                room = _ray_to_walls(pos[i], chosen * n_right, self.segs) - radii[i] - p.wall_gap
                shift = float(np.sign(want) * min(abs(want), max(room, 0.0)))
            reach = max(1.0, v0[i] * ts[k])
            d = reach * e[i] + shift * n_right
            e_out[i] = d / max(float(np.linalg.norm(d)), 1e-9)
        return e_out, factor

    def _free(
        self, robot: np.ndarray, n_right: np.ndarray, side: int, radius: float, robot_radius: float
    ) -> bool:
        """Whether a body of `radius` fits between the robot at `robot` and the wall on `side`
        (+1: along n_right, the person's right), with `min_gap` on each side."""
        if side == 0:
            return False
        width = _ray_to_walls(robot, side * n_right, self.segs) - robot_radius
        return width >= 2 * radius + 2 * self.p.min_gap

    def stats(self) -> dict[str, float]:
        """Side switches, side decisions and time stopped, summed over people."""
        return {
            "side_switches": float(self.switches.sum()),
            "side_decisions": float(self.decisions.sum()),
            "stopped_s": float(self.stopped_s.sum()),
        }


def crowd_seed(starts: np.ndarray) -> int:
    """A per-trial seed for the people's choices, from their (randomised) start positions: the
    crowd factories get no seed, and the starts differ between trials."""
    a = np.ascontiguousarray(np.asarray(starts, dtype=np.float64))
    return int(hashlib.sha256(a.tobytes()).hexdigest()[:8], 16)
