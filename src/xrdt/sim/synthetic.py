"""Synthetic egocentric sessions in the live-recording schema (`xrdt synth`).

No public dataset pairs walking trajectories with headset gaze, so this generator produces
sessions as a headset would record them. (It lives in `sim/` rather than `data/` because it drives
the social-force walkers, and DESIGN.md's dependency rule puts `data` below `sim`.)

* Floor plans and walkers: a shipped or user scenario (corridors, junctions, rooms, obstacles);
  all its people walk their waypoint routes with the social force model (speed variation and
  mutual avoidance); person 0 wears the headset.
* Eyes and head (Land 2006; Imai et al. 2001): gaze leads the walking direction by `gaze_lead`
  (≈ 1 s): each fixation looks 3 m out along the direction the wearer will walk `gaze_lead`
  later, held for a gamma-distributed fixation time (mean 0.3 s), then a saccade; with
  probability `distractor_prob` a fixation goes to another person or a random wall point instead,
  so gaze is informative but not an oracle. The head turns towards the gaze with a first-order
  lag (`head_lag`, 0.25 s).
* Camera, renderer, keypoints and noise: `sim/sensing.py` (shared with the closed-loop headset
  rig).
* A robot (`robot.share` of the walks, default none): the scenario's robot drives from its start
  to its goal among the walkers, by a policy drawn per walk from `robot.policies`
  (`sim/session_robots.py`: HA-MPPI with the Kalman filter, or a scripted path follower that
  yields and pauses); the walkers react to it as in the bench (a `robot.plan_aware` share of the
  walks with people who see its plan); it is drawn in the segmentation (class `robot`), hides
  people behind it and has no keypoints; its pose and velocity are the session's
  `/robot/odometry`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field, field_validator

from xrdt.data.recording import Frame, SessionWriter
from xrdt.data.schema import (
    CameraIntrinsics,
    EyeGaze,
    HeadsetPose,
    Keypoints2D,
    RobotOdometry,
    SessionMetadata,
)
from xrdt.geometry import World
from xrdt.robot import Unicycle
from xrdt.sim.pedestrians import SocialForceCrowd, SocialForceParams
from xrdt.sim.scenario import load_scenario
from xrdt.sim.sensing import Camera, HeadsetConfig, sense, wall_segments
from xrdt.sim.session_robots import SESSION_ROBOTS


class SessionRobotConfig(BaseModel):
    """The robot of the synthetic sessions (`sim/session_robots.py`)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    share: float = Field(0.0, ge=0, le=1, description="share of the walks with a robot")
    policies: dict[str, float] = Field(
        default_factory=lambda: {"ha-mppi": 0.5, "scripted": 0.5},
        description="policy name -> weight of the draw per walk",
    )
    plan_aware: float = Field(
        0.5, ge=0, le=1, description="share of the robot's walks whose people see its plan"
    )

    @field_validator("policies")
    @classmethod
    def _known(cls, v: dict[str, float]) -> dict[str, float]:
        for name, w in v.items():
            SESSION_ROBOTS.check(name)
            if not (w >= 0 and np.isfinite(w)):
                raise ValueError(f"weight of {name!r} must be finite and >= 0, got {w}")
        if not v or sum(v.values()) <= 0:
            raise ValueError("policies need at least one positive weight")
        return v


class SynthConfig(HeadsetConfig):
    """Generator settings: the headset's (HeadsetConfig) plus the floor plans, session length and
    the robot."""

    scenarios: list[str] = Field(
        default_factory=lambda: ["corridor", "t_junction", "dense", "group"]
    )
    session_minutes: float = Field(2.0, gt=0)
    robot: SessionRobotConfig = Field(default_factory=SessionRobotConfig)
    dwell: tuple[float, float] = Field(
        (0.0, 0.0),
        description="seconds (min, max) the wearer stands at the goal after arriving, drawn "
        "uniformly per walk, looking around; (0, 0) ends each walk on arrival",
    )

    @field_validator("dwell")
    @classmethod
    def _dwell_range(cls, v: tuple[float, float]) -> tuple[float, float]:
        lo, hi = v
        if not (0 <= lo <= hi):
            raise ValueError(f"dwell must be 0 <= min <= max seconds, got {v}")
        return v


@dataclass
class Walk:
    """One simulated walk at cfg.hz in `world`: positions (T, H, 2) m of every person, their radii
    (H,), and the robot's states (T, 3) and commands (T, 2), its radius and policy (None: no
    robot)."""

    world: World
    pos: np.ndarray
    radii: np.ndarray
    robot: np.ndarray | None = None
    commands: np.ndarray | None = None
    robot_radius: float = 0.0
    policy: str = ""


def _walk(name: str, cfg: SynthConfig, rng: np.random.Generator) -> Walk:
    """One walk of scenario `name`, simulated at 50 Hz until the wearer (person 0) arrives and
    has stood for a drawn `cfg.dwell` (the others walk on, the robot drives on)."""
    rc = cfg.robot
    with_robot = rc.share > 0 and rng.random() < rc.share
    aware = with_robot and rng.random() < rc.plan_aware
    trial = load_scenario(name).sample(int(rng.integers(1 << 31)), plan_aware=aware)
    # Turns exactly at the via points, as the sessions were first generated: the gaze lead is
    # configured and measured against these turns (corner cutting would blur them).
    crowd = SocialForceCrowd(trial.walkers, trial.world, params=SocialForceParams(via_reach=0.3))
    robot, policy = None, ""
    if with_robot:
        names = list(rc.policies)
        w = np.array([rc.policies[n] for n in names], float)
        policy = names[int(rng.choice(len(names), p=w / w.sum()))]
        robot = SESSION_ROBOTS.get(policy)(trial.world, trial.start, trial.goal, rng, name)
    dt = 1.0 / cfg.hz
    sub = max(1, round(dt / 0.02))
    frames, states, commands = [], [], []
    # Drawn only when asked for, so that sessions without a dwell stay as they were generated.
    dwell = rng.uniform(*cfg.dwell) if cfg.dwell[1] > 0 else 0.0
    end = round((trial.spec.max_time + dwell) * cfg.hz)
    for k in range(end):
        frames.append(crowd.pos.copy())
        if robot is None:
            for _ in range(sub):
                crowd.step(dt / sub)
        else:
            u, plan = robot.act(k * dt, crowd)
            states.append(robot.state.copy())
            commands.append(u)
            u_t = torch.as_tensor(u, dtype=torch.float64)
            for _ in range(sub):
                yaw = float(robot.state[2])
                crowd.step(
                    dt / sub,
                    robot_pos=robot.state[:2].copy(),
                    robot_vel=u[0] * np.array([math.cos(yaw), math.sin(yaw)]),
                    robot_radius=robot.radius,
                    robot_plan=plan,
                    plan_dt=robot.plan_dt,
                )
                robot.state = Unicycle.step(
                    torch.as_tensor(robot.state, dtype=torch.float64), u_t, dt / sub
                ).numpy()
        if crowd.done[0]:
            end = min(end, k + round(dwell * cfg.hz))
            if k >= end:
                break
    if robot is None:
        return Walk(trial.world, np.stack(frames), crowd.radius)
    return Walk(
        trial.world,
        np.stack(frames),
        crowd.radius,
        np.array(states),
        np.array(commands),
        robot.radius,
        policy,
    )


def _fixations(
    pos: np.ndarray,
    others: np.ndarray,
    world_pts: np.ndarray,
    cfg: SynthConfig,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Gaze target points (T, 2) and a flag (T,) for fixations on distractors."""
    T = len(pos)
    lead = round(cfg.gaze_lead * cfg.hz)
    targets = np.zeros((T, 2))
    distract = np.zeros(T, bool)
    step = np.diff(pos, axis=0, prepend=pos[:1])
    # Standing still (a dwell at the goal): no walking direction to lead, so the wearer looks
    # around: at the people, the robot and the walls, or on along the way they came.
    standing = np.linalg.norm(step, axis=1) == 0.0
    standing[0] = False
    k = 0
    last_dir = np.array([1.0, 0.0])
    while k < T:
        n = max(1, round(rng.gamma(4.0, cfg.fixation_mean / 4.0) * cfg.hz))
        if k > 0 and not standing[k]:
            last_dir = step[k] / np.linalg.norm(step[k])
        if standing[min(k + lead, T - 1)]:
            u = rng.random()
            if u < 1 / 3 and others.shape[1]:
                tgt = others[k, rng.integers(others.shape[1])]
            elif u < 2 / 3:
                tgt = world_pts[rng.integers(len(world_pts))]
            else:
                tgt = pos[k] + 3.0 * last_dir
            distract[k : k + n] = True
        elif rng.random() < cfg.distractor_prob:
            if others.shape[1] and rng.random() < 0.5:
                tgt = others[min(k, T - 1), rng.integers(others.shape[1])]
            else:
                tgt = world_pts[rng.integers(len(world_pts))]
            distract[k : k + n] = True
        else:
            ahead = pos[min(k + lead, T - 1)]
            heading = (
                pos[min(k + lead, T - 1)] - pos[min(k + lead - 1, T - 1)] if T > 1 else np.zeros(2)
            )
            norm = max(float(np.linalg.norm(heading)), 1e-6)
            tgt = ahead + 2.0 * heading / norm  # a point just beyond
        targets[k : k + n] = tgt
        k += n
    return targets, distract


def generate_session(
    path: str | Path, session_id: str, cfg: SynthConfig, seed: int
) -> dict[str, float]:
    """Write one session (several walks) to `path`; returns its duration and counts."""
    rng = np.random.default_rng(seed)
    cam = Camera.of(cfg)
    dt = 1.0 / cfg.hz
    t0 = 0.0
    frames_written = 0
    what = "synthetic egocentric session"
    if cfg.robot.share > 0:
        what += f" (a robot in {cfg.robot.share:.0%} of the walks)"
    meta = SessionMetadata(session_id=session_id, description=what, synthetic=True)
    with SessionWriter(path, meta) as w:
        w.write(
            "/headset/intrinsics",
            CameraIntrinsics(
                stamp=0.0,
                receive_stamp=0.0,
                width=cfg.width,
                height=cfg.height,
                fx=cfg.fx,
                fy=cfg.fx,
                cx=cam.cx,
                cy=cam.cy,
            ),
        )
        while t0 < cfg.session_minutes * 60:
            name = cfg.scenarios[rng.integers(len(cfg.scenarios))]
            walk = _walk(name, cfg, rng)
            pos, radii = walk.pos, walk.radii
            me, others = pos[:, 0], pos[:, 1:]
            segs = wall_segments(walk.world)
            wall_pts = np.concatenate([s.mean(0)[None] for s in segs[0]])
            seen = (
                others
                if walk.robot is None
                else np.concatenate([others, walk.robot[:, None, :2]], 1)
            )
            targets, _ = _fixations(me, seen, wall_pts, cfg, rng)
            gaze_yaw = np.arctan2(targets[:, 1] - me[:, 1], targets[:, 0] - me[:, 0])
            head = np.empty(len(me))
            head[0] = gaze_yaw[0]
            alpha = dt / (cfg.head_lag + dt)
            for k in range(1, len(me)):
                err = math.atan2(
                    math.sin(gaze_yaw[k] - head[k - 1]), math.cos(gaze_yaw[k] - head[k - 1])
                )
                head[k] = head[k - 1] + alpha * err
            blink_left = 0
            for k in range(len(me)):
                t = t0 + k * dt
                jitter = rng.normal(0, 0.003)
                pn, an = cfg.pose_noise
                yaw = float(math.atan2(math.sin(head[k]), math.cos(head[k])))
                if blink_left <= 0 and rng.random() < cfg.blink_rate / cfg.hz:
                    blink_left = round(rng.uniform(0.1, 0.3) * cfg.hz)
                w.write(
                    "/headset/pose",
                    HeadsetPose(
                        stamp=t,
                        receive_stamp=t + 0.02 + abs(jitter),
                        x=float(me[k, 0] + rng.normal(0, pn)),
                        y=float(me[k, 1] + rng.normal(0, pn)),
                        z=cfg.eye_height,
                        yaw=yaw + rng.normal(0, an),
                        pitch=-math.radians(cfg.camera_pitch_deg),
                        roll=0.0,
                    ),
                )
                body = None
                if walk.robot is not None and walk.commands is not None:
                    r = walk.robot[k]
                    body = np.array([r[0], r[1], walk.robot_radius])
                    w.write(
                        "/robot/odometry",
                        RobotOdometry(
                            stamp=t,
                            receive_stamp=t + 0.01,
                            x=float(r[0]),
                            y=float(r[1]),
                            yaw=float(r[2]),
                            v=float(walk.commands[k, 0]),
                            omega=float(walk.commands[k, 1]),
                        ),
                    )
                gaze, seg, people = sense(
                    cam,
                    segs,
                    me[k],
                    yaw,
                    targets[k],
                    others[k],
                    others[min(k + 1, len(me) - 1)] - others[max(k - 1, 0)],
                    radii[1:],
                    cfg,
                    rng,
                    gaze_valid=blink_left <= 0,
                    robot=body,
                )
                blink_left -= 1
                w.write(
                    "/headset/gaze",
                    EyeGaze(
                        stamp=t,
                        receive_stamp=t + 0.02,
                        u=float(gaze[0]),
                        v=float(gaze[1]),
                        valid=bool(gaze[2]),
                    ),
                )
                w.write_frame("/headset/segmentation", Frame(t, t + 0.03, seg))
                w.write(
                    "/headset/keypoints",
                    Keypoints2D(stamp=t, receive_stamp=t + 0.03, people=people),
                )
                frames_written += 1
            t0 += len(me) * dt + 1.0  # a one-second gap between walks
    return {"duration_s": frames_written * dt, "frames": frames_written}


def gaze_lead_estimate(session_path: str | Path, max_lag: float = 3.0) -> float:
    """Lag (s) at which gaze direction best matches the later walking direction: the lag that
    maximises the mean cosine between the world-frame gaze yaw at t and the heading at t + lag
    (valid gaze, moving wearer, within one continuous walk)."""
    from xrdt.data.recording import read_session

    s = read_session(session_path)
    poses = s.messages["/headset/pose"]
    gazes = s.messages["/headset/gaze"]
    intr = s.messages["/headset/intrinsics"][0]
    t = np.array([p.stamp for p in poses])
    xy = np.array([[p.x, p.y] for p in poses])
    head = np.array([p.yaw for p in poses])
    gyaw = head + np.arctan((intr.cx - np.array([g.u for g in gazes])) / intr.fx)
    gvalid = np.array([g.valid for g in gazes])
    dt = float(np.median(np.diff(t)))
    step = np.gradient(xy, axis=0)  # central differences, aligned with the samples
    heading = np.arctan2(step[:, 1], step[:, 0])
    moving = np.linalg.norm(step, axis=1) > 0.025
    walk = np.cumsum(np.concatenate([[0], np.diff(t) > 1.5 * dt]))  # walk id per sample
    best, best_lag = -np.inf, 0.0
    n_all = len(heading)
    for lag in range(round(max_lag / dt) + 1):
        n = n_all - lag
        if n <= 10:
            break
        ok = gvalid[:n] & moving[lag : lag + n] & (walk[:n] == walk[lag : lag + n])
        if ok.sum() < 10:
            continue
        score = float(np.cos(gyaw[:n][ok] - heading[lag : lag + n][ok]).mean())
        if score > best:
            best, best_lag = score, lag * dt
    return best_lag


def _one_session(job: tuple[Path, str, SynthConfig, int]) -> float:
    import torch

    torch.set_num_threads(1)  # one per worker process: the workers share the cores
    path, sid, cfg, seed = job
    return generate_session(path, sid, cfg, seed)["duration_s"]


def synthesise_sessions(
    out: str | Path,
    hours: float,
    seed: int = 0,
    session_minutes: float = 2.0,
    progress: Callable[[int, int], None] | None = None,
    config: SynthConfig | None = None,
    workers: int = 1,
) -> dict[str, float]:
    """`xrdt synth`: sessions synth_<seed + i>.mcap totalling `hours`, a session-level split
    manifest (splits.json) and synth.json (count, recorded seconds, wall time, real-time
    factor, the generator's settings). `config` (default SynthConfig()) sets the floor plans and
    the robot; `session_minutes` overrides its session length. Session i depends on seed + i
    alone, so `workers` processes write the same files as one. progress(i, n) is called after
    each session."""
    import json
    import time
    from concurrent.futures import ProcessPoolExecutor

    from xrdt.data.splits import split_sessions, write_manifest

    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    out = Path(out)
    cfg = (config or SynthConfig()).model_copy(update={"session_minutes": session_minutes})
    for name in cfg.scenarios:
        load_scenario(name)  # an unknown floor plan fails before any session is written
    n = max(1, round(hours * 60 / session_minutes))
    out.mkdir(parents=True, exist_ok=True)
    t0, total = time.perf_counter(), 0.0
    ids = [f"synth_{seed + i:05d}" for i in range(n)]
    jobs = [(out / f"{sid}.mcap", sid, cfg, seed + i) for i, sid in enumerate(ids)]
    if workers == 1:
        for i, job in enumerate(jobs):
            total += _one_session(job)
            if progress is not None:
                progress(i + 1, n)
    else:
        with ProcessPoolExecutor(workers) as pool:
            for i, dur in enumerate(pool.map(_one_session, jobs)):
                total += dur
                if progress is not None:
                    progress(i + 1, n)
    wall = time.perf_counter() - t0
    write_manifest(out / "splits.json", split_sessions(ids, seed=seed), seed)
    info = {"sessions": n, "recorded_s": total, "wall_s": wall, "realtime_factor": total / wall}
    (out / "synth.json").write_text(
        json.dumps({**info, "seed": seed, "config": cfg.model_dump(mode="json")}, indent=2)
    )
    return info
