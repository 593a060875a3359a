"""Reactive pedestrian models: social force with anticipatory (time-to-collision) avoidance.

`SocialForceCrowd` integrates, for H people at once (NumPy, vectorised over people and
neighbours), the acceleration

    a_i = (v0_i e_i − v_i)/τ                                  driving force (Helbing & Molnár 1995)
        + Σ_j A exp((r_ij − d_ij)/B) n_ij                     body repulsion (Helbing et al. 2000)
        + Σ_w A_w exp((r_i − d_iw)/B_w) n_iw                  walls (Helbing et al. 2000)
        + Σ_j F_ttc(x_ij, v_ij)                               anticipation (Karamouzas et al. 2014)
        + contact terms k·g(r − d)·n (per unit mass)          only when bodies overlap

with the time-to-collision power law E(τ) = k τ^(−m) exp(−τ/τ0) and its force
F = −k e^(−τ/τ0)/(‖v‖² τ^m) · (m/τ + 1/τ0) · (v − (‖v‖² x − (x·v) v)/√D),
D = (x·v)² − ‖v‖²(‖x‖² − r²)
(Karamouzas, Skinner & Guy, PRL 113, 238701, 2014; k = 1.5, m = 2, τ0 = 3 s).

The robot is a neighbour every person reacts to (it feels no force from them). How a person
anticipates the robot is the XR-awareness switch of the paper's "w/ XR-DT" condition (ours):

* plan-unaware: the robot's future is its constant-velocity extrapolation;
* plan-aware: the robot's future is the plan it broadcasts (its current optimised trajectory),
  which the person sees in the headset.

In both cases the person finds the time t* of closest approach between their own straight walk and
that robot future within `anticipation_horizon`, and the time-to-collision force uses the robot's
average velocity up to t* — so a plan-aware person reacts to where the robot will go (and commits
to a side early) rather than to where it points now. This is a modelling assumption, not a
measured human behaviour.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from xrdt.geometry import World
from xrdt.sim.detours import DetourParams, Detours
from xrdt.sim.negotiation import NegotiationParams, PassingSides, crowd_seed


class SocialForceParams(BaseModel):
    """Parameters (per unit mass) with their sources."""

    model_config = ConfigDict(extra="forbid")

    tau: float = Field(0.5, gt=0, description="relaxation time, s (Helbing & Molnár 1995)")
    body_strength: float = Field(
        2.1, ge=0, description="body repulsion strength, m/s² (H&M 1995: 2.1)"
    )
    body_range: float = Field(0.3, gt=0, description="body repulsion range, m (H&M 1995: 0.3)")
    wall_strength: float = Field(
        10.0, ge=0, description="wall repulsion strength, m/s² (H&M 1995: 10)"
    )
    wall_range: float = Field(
        0.1,
        gt=0,
        description="wall repulsion range, m (H&M 1995: 0.2; ours 0.1 so that people keep their "
        "lane in a 2.5 m corridor instead of drifting to its centre)",
    )
    contact_k: float = Field(
        1.5e3, ge=0, description="body compression, 1/s² (Helbing et al. 2000: 1.2e5 kg/s² / 80 kg)"
    )
    ttc_k: float = Field(1.5, ge=0, description="power-law scale k, m²/s² (Karamouzas 2014)")
    ttc_m: float = Field(2.0, gt=0, description="power-law exponent m (Karamouzas 2014)")
    ttc_tau0: float = Field(3.0, gt=0, description="interaction time horizon τ0, s (Karamouzas)")
    ttc_max_force: float = Field(5.0, gt=0, description="cap on the TTC acceleration, m/s²")
    view_lambda: float = Field(
        0.35, ge=0, le=1, description="weight of interactions from behind (Helbing et al. 2005)"
    )
    max_speed_factor: float = Field(1.3, gt=1, description="speed cap as a multiple of v0")
    neighbour_range: float = Field(6.0, gt=0, description="ignore people farther than this, m")
    via_reach: float = Field(
        1.0,
        ge=0.3,
        description="a via point (a goal with one after it) counts as passed within this distance "
        "once the straight leg on to the next goal clears every wall by the person's radius, m "
        "(ours: people anticipate turns and cut corners, Hicheur et al. 2007; without it a person "
        "pushed on towards a via point a robot stood on, and both waited)",
    )
    anticipation_horizon: float = Field(4.0, gt=0, description="look-ahead for the robot, s")
    detour: DetourParams | None = Field(
        default_factory=DetourParams,
        description="walking round a still robot that blocks the way (sim/detours.py); "
        "None: pushing on towards the waypoint",
    )


def ttc_force(x: np.ndarray, v: np.ndarray, r: np.ndarray, p: SocialForceParams) -> np.ndarray:
    """Karamouzas power-law avoidance force on i from j. x = x_i − x_j (..., 2), v = v_i − v_j,
    r = r_i + r_j (...); returns (..., 2) acceleration (zero where no collision is predicted)."""
    a = (v * v).sum(-1)
    b = (x * v).sum(-1)  # negative when approaching
    c = (x * x).sum(-1) - r * r
    disc = b * b - a * c
    valid = (a > 1e-9) & (disc > 1e-12) & (b < 0) & (c > 0)
    sq = np.sqrt(np.where(valid, disc, 1.0))
    tau = np.where(valid, (-b - sq) / np.where(valid, a, 1.0), np.inf)
    valid &= (tau > 0) & (tau < 4 * p.ttc_tau0)
    tau = np.where(valid, tau, 1.0)
    a_s = np.where(valid, a, 1.0)
    mag = (
        -p.ttc_k
        * np.exp(-tau / p.ttc_tau0)
        / (a_s * tau**p.ttc_m)
        * (p.ttc_m / tau + 1 / p.ttc_tau0)
    )
    vec = v - (a_s[..., None] * x - b[..., None] * v) / sq[..., None]
    f = mag[..., None] * vec
    f = np.where(valid[..., None], f, 0.0)
    norm = np.linalg.norm(f, axis=-1, keepdims=True)
    return f * np.minimum(1.0, p.ttc_max_force / np.maximum(norm, 1e-12))


def _segments(world: World | None) -> np.ndarray:
    """All polygon edges as (S, 2, 2)."""
    if world is None or not world.polygons:
        return np.zeros((0, 2, 2))
    segs = [np.stack([poly, np.roll(poly, -1, axis=0)], axis=1) for poly in world.polygons]
    return np.concatenate(segs)


def _closest_on_segments(p: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """Closest points (H, S, 2) on segments (S, 2, 2) to points (H, 2)."""
    a, b = segs[:, 0], segs[:, 1]
    ab = b - a
    t = ((p[:, None, :] - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12)
    return a + np.clip(t, 0, 1)[..., None] * ab


@dataclass
class Walker:
    """One person's intent: waypoints (W, 2) m walked in order at `speed` (m/s) from
    `start_time` (s); optionally standing still for `stop_duration` s from `stop_time`."""

    start: np.ndarray
    waypoints: np.ndarray
    speed: float = 1.3
    radius: float = 0.3
    start_time: float = 0.0
    stop_time: float | None = None
    stop_duration: float = 0.0
    plan_aware: bool = False


def robot_velocity_seen(
    pos: np.ndarray,
    vel: np.ndarray,
    aware: np.ndarray,
    robot_pos: np.ndarray,
    robot_vel: np.ndarray,
    robot_plan: np.ndarray | None,
    plan_dt: float,
    horizon: float,
) -> np.ndarray:
    """(H, 2) robot velocity each person uses for anticipation (module docstring): the current
    velocity for plan-unaware people; for plan-aware ones the robot's average velocity along its
    broadcast plan up to the time of closest approach with their own straight walk. robot_pos,
    robot_vel (2,) and robot_plan (M, 2|3) are one robot's, or (H, 2) and (H, M, 2|3) the robot
    each person sees (a batch of worlds, `sim/crowd_batch.py`)."""
    H = len(pos)
    out = np.broadcast_to(np.asarray(robot_vel, dtype=np.float64), (H, 2)).copy()
    if robot_plan is None or not aware.any():
        return out
    plan = np.asarray(robot_plan, dtype=np.float64)
    n = min(plan.shape[-2] - 1, max(1, round(horizon / plan_dt)))
    ts = plan_dt * np.arange(1, n + 1)  # (n,)
    # The robot's positions at ts: one plan for everyone (n, 2), or each person's robot's.
    future = np.broadcast_to(plan[..., 1 : n + 1, :2], (H, n, 2))
    mine = pos[:, None, :] + ts[None, :, None] * vel[:, None, :]  # (H, n, 2)
    k = np.linalg.norm(mine - future, axis=-1).argmin(axis=1)  # closest approach
    here = np.broadcast_to(np.asarray(robot_pos, dtype=np.float64)[..., :2], (H, 2))
    avg = (future[np.arange(H), k] - here) / ts[k][:, None]
    out[aware] = avg[aware]
    return out


@dataclass
class SocialForceCrowd:
    """H people integrated with semi-implicit Euler. Positions and velocities are (H, 2)."""

    walkers: list[Walker]
    world: World | None = None
    params: SocialForceParams = field(default_factory=SocialForceParams)
    # A passing-side decision towards the robot (sim/negotiation.py); None: no decision.
    negotiation: NegotiationParams | None = None
    # (H,) int: the world each person is in, when one crowd steps several worlds at once
    # (sim/crowd_batch.py); people of different worlds never interact. None: one world.
    groups: np.ndarray | None = None

    def __post_init__(self) -> None:
        H = len(self.walkers)
        self.pos = np.array([w.start for w in self.walkers], dtype=np.float64).reshape(H, 2)
        self.vel = np.zeros((H, 2))
        self.radius = np.array([w.radius for w in self.walkers], dtype=np.float64)
        self.v0 = np.array([w.speed for w in self.walkers], dtype=np.float64)
        self.wp_index = np.zeros(H, dtype=int)
        self.done = np.zeros(H, dtype=bool)
        self.segs = _segments(self.world)
        self.time = 0.0
        self.sides = (
            None
            if self.negotiation is None
            else PassingSides(H, self.segs, crowd_seed(self.pos), self.negotiation)
        )
        detour = self.params.detour
        self.detours = None if detour is None else Detours(H, self.world, detour)
        # The walkers' intents as arrays, for the vectorised waypoint logic of every step.
        W = max([len(w.waypoints) for w in self.walkers], default=1)
        self._wp = np.zeros((H, max(W, 1), 2))
        for i, w in enumerate(self.walkers):
            wp = np.asarray(w.waypoints, dtype=np.float64).reshape(-1, 2)
            self._wp[i, : len(wp)] = wp
        self._n_wp = np.array([len(w.waypoints) for w in self.walkers], dtype=int)
        self._start_t = np.array([w.start_time for w in self.walkers], dtype=np.float64)
        stop = [np.inf if w.stop_time is None else w.stop_time for w in self.walkers]
        self._stop_t = np.array(stop, dtype=np.float64)
        self._stop_end = self._stop_t + np.array([w.stop_duration for w in self.walkers])
        self._aware = np.array([w.plan_aware for w in self.walkers], dtype=bool)

    def _neighbours(self) -> np.ndarray:
        """(H, G) indices of each person's possible neighbours: all H people, or, when the
        groups are equal-sized contiguous runs (a crowd batch), the G people of their own."""
        H = self.size
        cached: np.ndarray | None = getattr(self, "_nbr", None)
        if cached is not None and cached.shape[0] == H:
            return cached
        g = self.groups
        nbr = np.broadcast_to(np.arange(H), (H, H))
        if g is not None and H:
            sizes = np.bincount(g)
            G = int(sizes[0])
            runs = np.repeat(np.arange(len(sizes)), G)
            if (sizes == G).all() and np.array_equal(g, runs):
                nbr = (np.arange(H) // G * G)[:, None] + np.arange(G)[None]
        self._nbr = np.ascontiguousarray(nbr)
        return self._nbr

    def stats(self) -> dict[str, float]:
        """The negotiation's counts (side switches, decisions, time stopped) and the number of
        detours round a blocking robot (`detours`, when enabled)."""
        out = {} if self.sides is None else self.sides.stats()
        if self.detours is not None:
            out["detours"] = float(self.detours.count)
        return out

    @property
    def size(self) -> int:
        return len(self.walkers)

    @property
    def radii(self) -> np.ndarray:
        """(H,) body radii, m."""
        return self.radius

    def _desired_direction(self) -> tuple[np.ndarray, np.ndarray]:
        """Unit direction (H, 2) to the current waypoint and the active mask (H,)."""
        H = self.size
        e = np.zeros((H, 2))
        t = self.time
        stopped = (self._stop_t <= t) & (t < self._stop_end)
        active = ~self.done & (t >= self._start_t) & ~stopped
        rows = np.arange(H)
        d = self._wp[rows, self.wp_index] - self.pos
        dist = np.hypot(d[:, 0], d[:, 1])
        last = self.wp_index + 1 >= self._n_wp
        # Reached (0.3 m), or near a via point with the leg after it clear: on to the next.
        # The leg check is per person, for the few near a via point.
        advance = active & (dist < 0.3)
        for i in np.nonzero(active & ~advance & ~last & (dist < self.params.via_reach))[0]:
            nxt = self._wp[i, self.wp_index[i] + 1]
            advance[i] = self._leg_clear(self.pos[i], nxt, self.walkers[i].radius)
        finished = advance & last
        self.done |= finished
        active &= ~finished
        step = advance & ~last
        if step.any():
            self.wp_index[step] += 1
            d[step] = self._wp[step, self.wp_index[step]] - self.pos[step]
            dist[step] = np.hypot(d[step, 0], d[step, 1])
        e[active] = d[active] / np.maximum(dist[active], 1e-9)[:, None]
        return e, active

    def _leg_clear(self, a: np.ndarray, b: np.ndarray, radius: float) -> bool:
        """Whether the straight leg a → b (2,) m keeps more than `radius` m from every wall."""
        if not len(self.segs):
            return True
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / 0.1)) + 1)
        pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
        near = np.linalg.norm(_closest_on_segments(pts, self.segs) - pts[:, None, :], axis=-1)
        return bool(near.min() > radius)

    def intended(
        self,
        dt: float,
        robot_pos: np.ndarray | None,
        robot_vel: np.ndarray | None,
        robot_radius: float,
        robot_plan: np.ndarray | None,
        plan_dt: float,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Where each person wants to go now: unit directions (H, 2), the active mask (H,) and
        desired speeds (H,) m/s — to the current waypoint, bent by the passing-side decision
        when the crowd negotiates (shared with the ORCA crowd, whose intent this is)."""
        e, active = self._desired_direction()
        if self.detours is not None and robot_pos is not None:
            e, skip = self.detours.steer(
                dt,
                self.pos,
                self.radius,
                e,
                active,
                [w.waypoints[k:] for w, k in zip(self.walkers, self.wp_index, strict=True)],
                robot_pos,
                np.zeros(2) if robot_vel is None else robot_vel,
                robot_radius,
            )
            self.wp_index += skip
        if self.sides is None or robot_pos is None:
            return e, active, self.v0
        e, factor = self.sides.adjust(
            self.time,
            dt,
            self.pos,
            e,
            self.v0,
            self.radius,
            active,
            self.aware,
            robot_pos,
            robot_vel,
            robot_radius,
            robot_plan,
            plan_dt,
        )
        return e, active, self.v0 * factor

    @property
    def aware(self) -> np.ndarray:
        return self._aware

    def step(
        self,
        dt: float,
        robot_pos: np.ndarray | None = None,
        robot_vel: np.ndarray | None = None,
        robot_radius: float = 0.5,
        robot_plan: np.ndarray | None = None,
        plan_dt: float = 0.1,
    ) -> None:
        """Advance by dt (s). robot_plan: (M, 2|3) the robot's broadcast plan from now, spaced
        plan_dt, used by plan-aware people. With `groups`, robot_pos and robot_vel may be (H, 2)
        and robot_plan (H, M, 2|3): the robot of each person's world."""
        p = self.params
        H = self.size
        if H == 0:
            self.time += dt
            return
        e, active, v0 = self.intended(dt, robot_pos, robot_vel, robot_radius, robot_plan, plan_dt)
        acc = (v0[:, None] * e * active[:, None] - self.vel) / p.tau
        # People: each with the G others that may be their neighbours (everyone, or their own
        # world's people when one crowd steps several worlds: (H, G) index rows, not (H, H)).
        nbr = self._neighbours()
        x = self.pos[:, None, :] - self.pos[nbr]  # (H, G, 2) x_i − x_j
        d = np.linalg.norm(x, axis=-1)
        d[nbr == np.arange(H)[:, None]] = np.inf  # not one's own neighbour
        n = x / np.maximum(d, 1e-9)[..., None]
        rr = self.radius[:, None] + self.radius[nbr]
        near = d < p.neighbour_range
        if self.groups is not None and nbr.shape[1] == H:  # worlds of unequal size: all pairs
            near &= self.groups[:, None] == self.groups[None, :]
        speed = np.linalg.norm(self.vel, axis=-1, keepdims=True)
        heading = np.where(speed > 1e-6, self.vel / np.maximum(speed, 1e-9), e)
        # Anisotropy: interactions from behind count λ (Helbing et al. 2005).
        cos_phi = -(n * heading[:, None, :]).sum(-1)
        w_view = p.view_lambda + (1 - p.view_lambda) * (1 + cos_phi) / 2
        body = p.body_strength * np.exp((rr - d) / p.body_range) * w_view
        overlap = np.clip(rr - d, 0, None)
        body = body + p.contact_k * overlap
        acc += (np.where(near, body, 0.0)[..., None] * n).sum(1)
        v_rel = self.vel[:, None, :] - self.vel[nbr]
        f_ttc = ttc_force(x, v_rel, rr, p)
        acc += (np.where(near, 1.0, 0.0)[..., None] * f_ttc).sum(1)
        # Robot (people react; it does not react to the forces).
        if robot_pos is not None:
            rv = np.zeros(2) if robot_vel is None else np.asarray(robot_vel, dtype=np.float64)
            rp = np.asarray(robot_pos, dtype=np.float64)[..., :2]  # (2,) or (H, 2) per person
            xr = self.pos - rp
            dr = np.linalg.norm(xr, axis=-1)
            nr = xr / np.maximum(dr, 1e-9)[:, None]
            rsum = self.radius + robot_radius
            cos_r = -(nr * heading).sum(-1)
            w_r = p.view_lambda + (1 - p.view_lambda) * (1 + cos_r) / 2
            br = p.body_strength * np.exp((rsum - dr) / p.body_range) * w_r + p.contact_k * np.clip(
                rsum - dr, 0, None
            )
            acc += br[:, None] * nr
            seen = robot_velocity_seen(
                self.pos,
                self.vel,
                self.aware,
                rp,
                rv,
                robot_plan,
                plan_dt,
                p.anticipation_horizon,
            )
            acc += ttc_force(xr, self.vel - seen, rsum, p)
        # Walls.
        if len(self.segs):
            cp = _closest_on_segments(self.pos, self.segs)  # (H, S, 2)
            xw = self.pos[:, None, :] - cp
            dw = np.linalg.norm(xw, axis=-1)
            nw = xw / np.maximum(dw, 1e-9)[..., None]
            fw = p.wall_strength * np.exp((self.radius[:, None] - dw) / p.wall_range)
            fw = fw + p.contact_k * np.clip(self.radius[:, None] - dw, 0, None)
            acc += (fw[..., None] * nw).sum(1)
        self.vel = self.vel + dt * acc
        vmax = p.max_speed_factor * np.maximum(self.v0, 1e-6)
        sp = np.linalg.norm(self.vel, axis=-1)
        self.vel *= np.minimum(1.0, vmax / np.maximum(sp, 1e-9))[:, None]
        self.vel[self.done] = 0.0
        self.pos = self.pos + dt * self.vel
        self.time += dt
