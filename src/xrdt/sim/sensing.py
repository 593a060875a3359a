"""Simulated headsets: a pinhole camera, a ray-cast semantic renderer, keypoint projection with
occlusion and noise (`sense`), and the causal headset rig that gives every person of a live crowd
a headset frame per step (`EgocentricRig`).

The same sensing serves the recorded synthetic sessions ATLAS is trained on (`sim/synthetic.py`)
and closed-loop episodes (`xrdt bench --predictor atlas`). It is generic over the walkers: the
rig needs only the `WalkerState` a crowd exposes, so the social force model, ORCA or a user's
crowd can wear headsets.

* Camera: a pinhole camera at eye height, pitched down by `camera_pitch`; semantic segmentation
  (`xrdt.data.segmentation`: floor 0, wall 1, obstacle 2, person 3, door 4, ceiling 5, robot 6) by
  ray casting every pixel column against the polygons, the people's cylinders and the robot's
  (`ROBOT_HEIGHT` tall); the other people's 17 COCO keypoints projected from a standing skeleton,
  hidden when behind a wall or the robot, with pixel noise (the robot has none: keypoint streams
  skip it); the gaze point projected to pixels (outside the image when the eyes lead the head;
  invalid during blinks); pose noise.
* The rig, driven causally: a recorded session can let gaze lead the walking direction by looking
  at the walker's *actual* future position, a live episode cannot. Here a fixation looks at where
  the person intends to be `gaze_lead` later — along the direction to their current waypoint at
  their preferred speed, 2 m beyond — or, with `distractor_prob`, at another person or a wall
  point; fixations last a gamma-distributed time, the head follows the gaze with the first-order
  lag `head_lag`, and blinks drop the gaze. The robot, when given, is drawn in every camera and
  is one of the things a distracted glance may fall on.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from xrdt.data.schema import PersonKeypoints
from xrdt.data.segmentation import CEILING, DOOR, FLOOR, OBSTACLE, PERSON, ROBOT, WALL
from xrdt.geometry import World
from xrdt.sim.crowds import Bodies
from xrdt.types import EgoObservation

ROBOT_HEIGHT = 1.0  # m: a mobile base with a mast or a torso (a TIAGo is 1.1-1.5 m)

# Standing COCO skeleton in metres: (lateral, height) of nose, eyes, ears, shoulders, elbows,
# wrists, hips, knees, ankles (left before right).
_SKELETON = np.array(
    [[0, 1.62], [-0.03, 1.66], [0.03, 1.66], [-0.07, 1.63], [0.07, 1.63], [-0.19, 1.42],
     [0.19, 1.42], [-0.22, 1.12], [0.22, 1.12], [-0.23, 0.85], [0.23, 0.85], [-0.11, 0.95],
     [0.11, 0.95], [-0.11, 0.5], [0.11, 0.5], [-0.11, 0.08], [0.11, 0.08]]
)  # fmt: skip


class HeadsetConfig(BaseModel):
    """A simulated headset: stream rate, camera, gaze and head behaviour, sensor noise (SI units,
    pixels for the camera)."""

    model_config = ConfigDict(extra="forbid")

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


class Route(Protocol):
    """A walker's plan: waypoints (W, 2) m and preferred speed m/s (`sim.pedestrians.Walker`)."""

    @property
    def waypoints(self) -> np.ndarray: ...

    @property
    def speed(self) -> float: ...


@runtime_checkable
class WalkerState(Bodies, Protocol):
    """What the headset rig reads of a crowd each frame: the bodies (pos, vel, radii), each
    walker's route and the index of the waypoint it heads for (n,). SocialForceCrowd and
    OrcaCrowd implement it."""

    @property
    def walkers(self) -> Sequence[Route]: ...

    @property
    def wp_index(self) -> np.ndarray: ...


@dataclass
class Camera:
    width: int
    height: int
    fx: float
    eye_height: float
    pitch: float  # rad, positive looks down

    @classmethod
    def of(cls, cfg: HeadsetConfig) -> Camera:
        return cls(
            cfg.width, cfg.height, cfg.fx, cfg.eye_height, math.radians(cfg.camera_pitch_deg)
        )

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


def wall_segments(world: World) -> tuple[np.ndarray, np.ndarray]:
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
    robot: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Segmentation (H, W) uint8, the static scene's depth along each column (W,) and where each
    column's ray enters and leaves the robot's cylinder (2, W) (inf where it misses it), by
    casting one horizontal ray per pixel column; rows are resolved from the elevation of each
    pixel. robot: (x, y, radius) m or None."""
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
    v = np.arange(H)
    elev = np.arctan((cam.cy - v) / cam.fx) - cam.pitch  # (H,) angle above horizontal
    tan_e = np.tan(elev)[:, None]
    with np.errstate(divide="ignore"):
        floor_d = np.where(tan_e < 0, cam.eye_height / -tan_e, np.inf)  # (H, 1)
    # The static scene: walls up to wall_height, the floor in front of them, ceiling above.
    seg = np.full((H, W), CEILING, dtype=np.uint8)
    z_wall = cam.eye_height + static_d[None, :] * tan_e  # height where the ray meets the wall
    wall = np.isfinite(static_d)[None, :] & (z_wall <= wall_height) & (z_wall >= 0)
    seg[wall] = np.broadcast_to(static_cls[None, :], (H, W))[wall]
    floor = (floor_d < np.where(wall, static_d[None, :], np.inf)) & (floor_d < 60)
    seg[floor] = FLOOR
    # Bodies as vertical cylinders, painted far to near: a nearer one covers a farther one
    # where both are, and a person stands out above a robot in front of them.
    bodies = [(p, r, PERSON, 1.75) for p, r in zip(people, radii, strict=True)]
    if robot is not None:
        bodies.append((np.asarray(robot[:2], float), float(robot[2]), ROBOT, ROBOT_HEIGHT))
    bodies.sort(key=lambda b: -float(np.linalg.norm(b[0] - eye)))
    robot_d = np.full((2, W), np.inf)
    for p, r, c, height in bodies:
        oc = eye - p
        bq = d @ oc
        cq = float(oc @ oc) - r * r
        disc = bq * bq - cq
        tt = -bq - np.sqrt(np.maximum(disc, 0))
        hit = (disc > 0) & (tt > 1e-3) & (tt < static_d)
        z = cam.eye_height + tt[None, :] * tan_e  # (H, W): height where the ray meets it
        on = hit[None, :] & (z <= height) & (z >= 0)
        seg[on] = c
        if c == ROBOT:
            robot_d[0, hit] = tt[hit]
            robot_d[1, hit] = (-bq + np.sqrt(np.maximum(disc, 0)))[hit]
    return seg, static_d, robot_d


def sense(
    cam: Camera,
    segs: tuple[np.ndarray, np.ndarray],
    eye: np.ndarray,
    yaw: float,
    fixation: np.ndarray,
    others: np.ndarray,
    others_motion: np.ndarray,
    radii: np.ndarray,
    cfg: HeadsetConfig,
    rng: np.random.Generator,
    gaze_valid: bool = True,
    robot: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, list[PersonKeypoints]]:
    """One headset frame: gaze (u, v, valid) in pixels, segmentation (H, W) and the keypoints of
    the people in view. eye (2,) and yaw: the wearer's head; fixation (2,) the gazed floor point;
    others (n, 2) people, others_motion (n, 2) their displacement (for their facing); radii (n,);
    robot (x, y, radius) m or None (drawn, occludes, has no keypoints)."""
    # Gaze point: the fixation target projected to pixels (it may lie outside the image when the
    # eyes lead the head); invalid during blinks / tracking dropouts.
    rel = (fixation - eye)[None]
    gu, gv, gdep = cam.project(rel, np.array([0.9]), yaw)
    valid = bool(gdep[0] > 0.05) and gaze_valid
    gaze = np.array(
        [gu[0] + rng.normal(0, cfg.gaze_noise_px), gv[0] + rng.normal(0, cfg.gaze_noise_px), valid]
    )
    seg, static_d, robot_d = render(cam, segs, eye, yaw, others, radii, cfg.wall_height, robot)
    people = []
    for j in range(len(others)):
        vel = others_motion[j]
        hdg = math.atan2(vel[1], vel[0]) if np.linalg.norm(vel) > 1e-6 else 0.0
        side = np.array([-math.sin(hdg), math.cos(hdg)])
        pts = others[j] + _SKELETON[:, :1] * side
        u, v, dep = cam.project(pts - eye, _SKELETON[:, 1], yaw)
        col = np.clip(np.round(u).astype(int), 0, cfg.width - 1)
        dist = np.linalg.norm(pts - eye, axis=1)
        # The robot hides a joint beyond it when the ray to the joint is below the robot's top
        # where it enters or leaves the cylinder (the ray is straight, so one of the two is its
        # lowest point inside it).
        near, far = robot_d[:, col]
        slope = (_SKELETON[:, 1] - cam.eye_height) / np.maximum(dist, 1e-6)
        low = cam.eye_height + slope * np.where(slope < 0, np.minimum(far, dist), near)
        behind_robot = (near < dist) & (low < ROBOT_HEIGHT)
        vis = (
            (dep > 0.2)
            & (u >= 0)
            & (u < cfg.width)
            & (v >= 0)
            & (v < cfg.height)
            & (dist < static_d[col])
            & ~behind_robot
        )
        if vis.sum() < 3:
            continue
        noise = rng.normal(0, cfg.keypoint_noise_px, (17, 2))
        kp = [(float(a + n0), float(b + n1)) for a, b, (n0, n1) in zip(u, v, noise, strict=True)]
        sc = [float(np.clip(0.9 + rng.normal(0, 0.05), 0, 1)) if ok else 0.0 for ok in vis]
        people.append(PersonKeypoints(track_id=j + 1, keypoints=kp, scores=sc))
    return gaze, seg, people


class EgocentricRig:
    """Headset frames for every person of a crowd (any `WalkerState`)."""

    def __init__(self, world: World, cfg: HeadsetConfig | None = None, seed: int = 0) -> None:
        self.cfg = cfg or HeadsetConfig()
        c = self.cfg
        self.cam = Camera.of(c)
        self.segs = wall_segments(world)
        self.wall_pts = np.array([s.mean(0) for s in self.segs[0]])
        self.rng = np.random.default_rng(seed)
        self.head: np.ndarray | None = None
        self.fixation: np.ndarray | None = None
        self.left: np.ndarray | None = None  # frames left in the current fixation
        self.blink: np.ndarray | None = None

    def _intent(self, crowd: WalkerState, i: int) -> np.ndarray:
        """Where person i means to be gaze_lead from now, 2 m beyond along the way."""
        pos = crowd.pos[i]
        walker = crowd.walkers[i]
        wp = walker.waypoints[min(int(crowd.wp_index[i]), len(walker.waypoints) - 1)]
        d = wp - pos
        n = float(np.linalg.norm(d))
        if n < 1e-6:
            v = crowd.vel[i]
            nv = float(np.linalg.norm(v))
            e = v / nv if nv > 1e-6 else np.array([1.0, 0.0])
        else:
            e = d / n
        return pos + e * (walker.speed * self.cfg.gaze_lead + 2.0)

    def observe(
        self, crowd: WalkerState, robot: np.ndarray | None = None
    ) -> dict[int, EgoObservation]:
        """One frame (call at the headset rate, 1/cfg.hz) for every person; robot (x, y, radius)
        m, when given, is drawn in every camera and may catch a distracted glance."""
        c, rng = self.cfg, self.rng
        robot = None if robot is None else np.asarray(robot, dtype=np.float64)
        pos = np.asarray(crowd.pos, dtype=np.float64)
        vel = np.asarray(crowd.vel, dtype=np.float64)
        radii = np.asarray(crowd.radii, dtype=np.float64)
        n = len(pos)
        if self.head is None or len(self.head) != n:
            self.fixation = np.array([self._intent(crowd, i) for i in range(n)]).reshape(n, 2)
            d = self.fixation - pos
            self.head = np.arctan2(d[:, 1], d[:, 0])
            self.left = np.zeros(n, int)
            self.blink = np.zeros(n, int)
        assert self.fixation is not None and self.left is not None and self.blink is not None
        dt = 1.0 / c.hz
        alpha = dt / (c.head_lag + dt)
        out: dict[int, EgoObservation] = {}
        for i in range(n):
            if self.left[i] <= 0:
                self.left[i] = max(1, round(rng.gamma(4.0, c.fixation_mean / 4.0) * c.hz))
                if rng.random() < c.distractor_prob:
                    seen = [pos[k] for k in range(n) if k != i]
                    if robot is not None:
                        seen.append(robot[:2])
                    if seen and rng.random() < 0.5:
                        self.fixation[i] = seen[int(rng.integers(len(seen)))]
                    else:
                        self.fixation[i] = self.wall_pts[rng.integers(len(self.wall_pts))]
                else:
                    self.fixation[i] = self._intent(crowd, i)
            self.left[i] -= 1
            g = self.fixation[i] - pos[i]
            err = math.atan2(g[1], g[0]) - self.head[i]
            self.head[i] += alpha * math.atan2(math.sin(err), math.cos(err))
            yaw = math.atan2(math.sin(self.head[i]), math.cos(self.head[i]))
            if self.blink[i] <= 0 and rng.random() < c.blink_rate / c.hz:
                self.blink[i] = round(rng.uniform(0.1, 0.3) * c.hz)
            others = np.delete(pos, i, axis=0)
            gaze, seg, people = sense(
                self.cam,
                self.segs,
                pos[i],
                yaw,
                self.fixation[i],
                others,
                np.delete(vel, i, axis=0) * dt,
                np.delete(radii, i),
                c,
                rng,
                gaze_valid=self.blink[i] <= 0,
                robot=robot,
            )
            self.blink[i] -= 1
            pn, an = c.pose_noise
            kp = np.array([p.keypoints for p in people]).reshape(-1, 17, 2)
            out[i] = EgoObservation(
                pose=np.array(
                    [
                        pos[i, 0] + rng.normal(0, pn),
                        pos[i, 1] + rng.normal(0, pn),
                        yaw + rng.normal(0, an),
                    ]
                ),
                gaze=gaze[:2] if gaze[2] else None,
                keypoints=kp,
                segmentation=seg,
            )
        return out
