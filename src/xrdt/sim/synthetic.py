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
* Camera: a pinhole camera at eye height, pitched down by `camera_pitch`; semantic segmentation
  (floor 0, wall 1, obstacle 2, person 3, door 4, ceiling 5) by ray
  casting every pixel column against the polygons and the people's cylinders; the other people's 17
  COCO keypoints projected from a standing skeleton, hidden when behind a wall, with pixel noise;
  the gaze point projected to pixels (outside the image when the eyes lead the head; invalid during
  blinks, about one every 4 s); headset pose noise.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from xrdt.data.recording import Frame, SessionWriter
from xrdt.data.schema import (
    CameraIntrinsics,
    EyeGaze,
    HeadsetPose,
    Keypoints2D,
    PersonKeypoints,
    SessionMetadata,
)
from xrdt.geometry import World
from xrdt.sim.pedestrians import SocialForceCrowd
from xrdt.sim.scenario import load_scenario

FLOOR, WALL, OBSTACLE, PERSON, DOOR, CEILING = range(6)

# Standing COCO skeleton in metres: (lateral, height) of nose, eyes, ears, shoulders, elbows,
# wrists, hips, knees, ankles (left before right).
_SKELETON = np.array(
    [[0, 1.62], [-0.03, 1.66], [0.03, 1.66], [-0.07, 1.63], [0.07, 1.63], [-0.19, 1.42],
     [0.19, 1.42], [-0.22, 1.12], [0.22, 1.12], [-0.23, 0.85], [0.23, 0.85], [-0.11, 0.95],
     [0.11, 0.95], [-0.11, 0.5], [0.11, 0.5], [-0.11, 0.08], [0.11, 0.08]]
)  # fmt: skip


class SynthConfig(BaseModel):
    """Generator settings (SI units, pixels for the camera)."""

    model_config = ConfigDict(extra="forbid")

    scenarios: list[str] = Field(
        default_factory=lambda: ["corridor", "t_junction", "dense", "group"]
    )
    session_minutes: float = Field(2.0, gt=0)
    hz: float = Field(10.0, gt=0, description="headset stream rate")
    width: int = Field(64, ge=8, description="image width (640 scaled down by 10)")
    height: int = Field(48, ge=8, description="image height (480 scaled down by 10)")
    hfov_deg: float = Field(90.0, gt=10, lt=170)
    eye_height: float = Field(1.65, gt=0)
    camera_pitch_deg: float = Field(10.0, ge=0, lt=60, description="camera pitched down")
    wall_height: float = Field(2.6, gt=0)
    gaze_lead: float = Field(1.0, gt=0, description="gaze leads walking direction by this, s")
    fixation_mean: float = Field(0.3, gt=0, description="mean fixation duration, s")
    distractor_prob: float = Field(0.2, ge=0, le=1)
    head_lag: float = Field(0.25, gt=0, description="head follows gaze with this time constant, s")
    pose_noise: tuple[float, float] = Field((0.005, 0.005), description="position m, angle rad")
    keypoint_noise_px: float = Field(1.0, ge=0)
    gaze_noise_px: float = Field(1.5, ge=0)
    blink_rate: float = Field(0.25, ge=0, description="blinks (gaze dropouts of 0.1-0.3 s) per s")

    @property
    def fx(self) -> float:
        return (self.width / 2) / math.tan(math.radians(self.hfov_deg) / 2)


@dataclass
class Camera:
    width: int
    height: int
    fx: float
    eye_height: float
    pitch: float  # rad, positive looks down

    @property
    def cx(self) -> float:
        return (self.width - 1) / 2

    @property
    def cy(self) -> float:
        return (self.height - 1) / 2

    def project(
        self, rel: np.ndarray, z: np.ndarray, yaw: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World offsets rel (n, 2) from the eye and heights z (n,) -> u, v (pixels), depth (m)."""
        c, s = math.cos(yaw), math.sin(yaw)
        fwd = rel[:, 0] * c + rel[:, 1] * s
        left = -rel[:, 0] * s + rel[:, 1] * c
        up = z - self.eye_height
        cp, sp = math.cos(self.pitch), math.sin(self.pitch)
        depth = fwd * cp - up * sp
        upc = fwd * sp + up * cp
        safe = np.maximum(depth, 1e-6)
        return self.cx - self.fx * left / safe, self.cy - self.fx * upc / safe, depth


def _segments(world: World) -> tuple[np.ndarray, np.ndarray]:
    """Polygon edges (S, 2, 2) and their class: polygons whose extent is under 2 m both ways are
    obstacles (boxes, pillars), longer ones walls."""
    segs, cls = [], []
    for poly in world.polygons:
        extent = poly.max(0) - poly.min(0)
        e = np.stack([poly, np.roll(poly, -1, axis=0)], 1)
        segs.append(e)
        cls += [OBSTACLE if extent.max() < 2.0 else WALL] * len(e)
    for door in world.doors:  # drawn on the wall surface, so it wins ties by a hair
        segs.append(door[None])
        cls.append(DOOR)
    return np.concatenate(segs), np.array(cls)


def render(
    cam: Camera,
    world_segs: tuple[np.ndarray, np.ndarray],
    eye: np.ndarray,
    yaw: float,
    people: np.ndarray,
    radii: np.ndarray,
    wall_height: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Segmentation (H, W) uint8 and the static-scene depth along each column (W,), by casting one
    horizontal ray per pixel column; rows are resolved from the elevation of each pixel."""
    W, H = cam.width, cam.height
    u = np.arange(W)
    ang = yaw + np.arctan((cam.cx - u) / cam.fx)  # column azimuths (u grows to the right)
    d = np.stack([np.cos(ang), np.sin(ang)], 1)  # (W, 2)
    segs, cls = world_segs
    a, b = segs[:, 0], segs[:, 1]
    e = b - a  # (S, 2)
    ao = a - eye  # (S, 2)
    den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]  # (W, S)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ao[None, :, 0] * e[None, :, 1] - ao[None, :, 1] * e[None, :, 0]) / den
        sgm = (ao[None, :, 0] * d[:, None, 1] - ao[None, :, 1] * d[:, None, 0]) / den
    hit = (np.abs(den) > 1e-12) & (t > 1e-6) & (sgm >= 0) & (sgm <= 1)
    t = np.where(hit, t - 1e-4 * (cls == DOOR)[None, :], np.inf)
    k = t.argmin(1)
    static_d = t[u, k]
    static_cls = np.where(np.isfinite(static_d), cls[k], CEILING)
    obj_d, obj_cls, obj_h = static_d.copy(), static_cls.copy(), np.full(W, wall_height)
    for p, r in zip(people, radii, strict=True):  # people as vertical cylinders
        oc = eye - p
        bq = d @ oc
        cq = float(oc @ oc) - r * r
        disc = bq * bq - cq
        tt = -bq - np.sqrt(np.maximum(disc, 0))
        m = (disc > 0) & (tt > 1e-3) & (tt < obj_d)
        obj_d[m], obj_cls[m], obj_h[m] = tt[m], PERSON, 1.75
    v = np.arange(H)
    elev = np.arctan((cam.cy - v) / cam.fx) - cam.pitch  # (H,) angle above horizontal
    tan_e = np.tan(elev)[:, None]
    with np.errstate(divide="ignore"):
        floor_d = np.where(tan_e < 0, cam.eye_height / -tan_e, np.inf)  # (H, 1)
    z_at_obj = cam.eye_height + obj_d[None, :] * tan_e  # height where the ray meets the object
    seg = np.full((H, W), CEILING, dtype=np.uint8)
    on_obj = np.isfinite(obj_d)[None, :] & (z_at_obj <= obj_h[None, :]) & (z_at_obj >= 0)
    seg[on_obj] = np.broadcast_to(obj_cls[None, :], (H, W))[on_obj]
    floor = floor_d < np.where(on_obj, obj_d[None, :], np.inf)
    seg[floor & (np.broadcast_to(floor_d, (H, W)) < 60)] = FLOOR
    # Behind a person the wall continues above their head.
    above = (~on_obj) & (obj_cls[None, :] == PERSON) & np.isfinite(static_d)[None, :]
    z_wall = cam.eye_height + static_d[None, :] * tan_e
    wall_vis = above & (z_wall <= wall_height) & (z_wall >= 0)
    seg[wall_vis] = np.broadcast_to(static_cls[None, :], (H, W))[wall_vis]
    return seg, static_d


def _walk(trial, cfg: SynthConfig, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Positions (T, H, 2) of every person at cfg.hz, simulated at 50 Hz until all arrive."""
    crowd = SocialForceCrowd(trial.walkers, trial.world)
    dt = 1.0 / cfg.hz
    sub = max(1, round(dt / 0.02))
    frames = []
    for _ in range(round(trial.spec.max_time * cfg.hz)):
        frames.append(crowd.pos.copy())
        for _ in range(sub):
            crowd.step(dt / sub)
        if crowd.done[0]:
            break
    return np.stack(frames), crowd.radius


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
    k = 0
    while k < T:
        n = max(1, round(rng.gamma(4.0, cfg.fixation_mean / 4.0) * cfg.hz))
        if rng.random() < cfg.distractor_prob:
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


def sense(
    cam: Camera,
    segs: tuple[np.ndarray, np.ndarray],
    eye: np.ndarray,
    yaw: float,
    fixation: np.ndarray,
    others: np.ndarray,
    others_motion: np.ndarray,
    radii: np.ndarray,
    cfg: SynthConfig,
    rng: np.random.Generator,
    gaze_valid: bool = True,
) -> tuple[np.ndarray, np.ndarray, list[PersonKeypoints]]:
    """One headset frame: gaze (u, v, valid) in pixels, segmentation (H, W) and the keypoints of
    the people in view. eye (2,) and yaw: the wearer's head; fixation (2,) the gazed floor point;
    others (n, 2) people, others_motion (n, 2) their displacement (for their facing); radii (n,)."""
    # Gaze point: the fixation target projected to pixels (it may lie outside the image when the
    # eyes lead the head); invalid during blinks / tracking dropouts.
    rel = (fixation - eye)[None]
    gu, gv, gdep = cam.project(rel, np.array([0.9]), yaw)
    valid = bool(gdep[0] > 0.05) and gaze_valid
    gaze = np.array(
        [gu[0] + rng.normal(0, cfg.gaze_noise_px), gv[0] + rng.normal(0, cfg.gaze_noise_px), valid]
    )
    seg, static_d = render(cam, segs, eye, yaw, others, radii, cfg.wall_height)
    people = []
    for j in range(len(others)):
        vel = others_motion[j]
        hdg = math.atan2(vel[1], vel[0]) if np.linalg.norm(vel) > 1e-6 else 0.0
        side = np.array([-math.sin(hdg), math.cos(hdg)])
        pts = others[j] + _SKELETON[:, :1] * side
        u, v, dep = cam.project(pts - eye, _SKELETON[:, 1], yaw)
        col = np.clip(np.round(u).astype(int), 0, cfg.width - 1)
        dist = np.linalg.norm(pts - eye, axis=1)
        vis = (
            (dep > 0.2)
            & (u >= 0)
            & (u < cfg.width)
            & (v >= 0)
            & (v < cfg.height)
            & (dist < static_d[col])
        )
        if vis.sum() < 3:
            continue
        noise = rng.normal(0, cfg.keypoint_noise_px, (17, 2))
        kp = [(float(a + n0), float(b + n1)) for a, b, (n0, n1) in zip(u, v, noise, strict=True)]
        sc = [float(np.clip(0.9 + rng.normal(0, 0.05), 0, 1)) if ok else 0.0 for ok in vis]
        people.append(PersonKeypoints(track_id=j + 1, keypoints=kp, scores=sc))
    return gaze, seg, people


def generate_session(
    path: str | Path, session_id: str, cfg: SynthConfig, seed: int
) -> dict[str, float]:
    """Write one session (several walks) to `path`; returns its duration and counts."""
    rng = np.random.default_rng(seed)
    cam = Camera(cfg.width, cfg.height, cfg.fx, cfg.eye_height, math.radians(cfg.camera_pitch_deg))
    dt = 1.0 / cfg.hz
    t0 = 0.0
    frames_written = 0
    meta = SessionMetadata(
        session_id=session_id, description="synthetic egocentric session", synthetic=True
    )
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
            spec = load_scenario(name)
            trial = spec.sample(int(rng.integers(1 << 31)))
            pos, radii = _walk(trial, cfg, rng)
            me, others = pos[:, 0], pos[:, 1:]
            segs = _segments(trial.world)
            wall_pts = np.concatenate([s.mean(0)[None] for s in segs[0]])
            targets, _ = _fixations(me, others, wall_pts, cfg, rng)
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


def synthesise_sessions(
    out: str | Path,
    hours: float,
    seed: int = 0,
    session_minutes: float = 2.0,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, float]:
    """`xrdt synth`: sessions synth_<seed + i>.mcap totalling `hours`, a session-level split
    manifest (splits.json) and synth.json (count, recorded seconds, wall time, real-time
    factor). progress(i, n) is called after each session."""
    import json
    import time

    from xrdt.data.splits import split_sessions, write_manifest

    out = Path(out)
    cfg = SynthConfig(session_minutes=session_minutes)
    n = max(1, round(hours * 60 / session_minutes))
    out.mkdir(parents=True, exist_ok=True)
    t0, total = time.perf_counter(), 0.0
    ids = [f"synth_{seed + i:05d}" for i in range(n)]
    for i, sid in enumerate(ids):
        total += generate_session(out / f"{sid}.mcap", sid, cfg, seed + i)["duration_s"]
        if progress is not None:
            progress(i + 1, n)
    wall = time.perf_counter() - t0
    write_manifest(out / "splits.json", split_sessions(ids, seed=seed), seed)
    info = {"sessions": n, "recorded_s": total, "wall_s": wall, "realtime_factor": total / wall}
    (out / "synth.json").write_text(json.dumps(info, indent=2))
    return info
