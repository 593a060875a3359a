"""What each simulated pedestrian's headset records during a closed-loop episode.

The same camera, renderer, keypoint projection and noise as the synthetic sessions ATLAS is
trained on (`sim/synthetic.py`, `sense`), driven causally: a recorded session can let gaze lead
the walking direction by looking at the walker's *actual* future position, a live episode cannot.
Here a fixation looks at where the person intends to be `gaze_lead` later — along the direction to
their current waypoint at their preferred speed, 2 m beyond — or, with `distractor_prob`, at
another person or a wall point; fixations last a gamma-distributed time, the head follows the gaze
with the first-order lag `head_lag`, and blinks drop the gaze. The robot is not drawn in the
camera (the training sessions have no robot either).
"""

from __future__ import annotations

import math

import numpy as np

from xrdt.geometry import World
from xrdt.sim.synthetic import Camera, SynthConfig, _segments, sense
from xrdt.types import EgoObservation


class EgocentricRig:
    """Headset frames for every person of a crowd (SocialForceCrowd-like: pos, vel, radii,
    walkers with waypoints and speed, wp_index)."""

    def __init__(self, world: World, cfg: SynthConfig | None = None, seed: int = 0) -> None:
        self.cfg = cfg or SynthConfig()
        c = self.cfg
        self.cam = Camera(c.width, c.height, c.fx, c.eye_height, math.radians(c.camera_pitch_deg))
        self.segs = _segments(world)
        self.wall_pts = np.array([s.mean(0) for s in self.segs[0]])
        self.rng = np.random.default_rng(seed)
        self.head: np.ndarray | None = None
        self.fixation: np.ndarray | None = None
        self.left: np.ndarray | None = None  # frames left in the current fixation
        self.blink: np.ndarray | None = None

    def _intent(self, crowd: object, i: int) -> np.ndarray:
        """Where person i means to be gaze_lead from now, 2 m beyond along the way."""
        pos = crowd.pos[i]  # type: ignore[attr-defined]
        walker = crowd.walkers[i]  # type: ignore[attr-defined]
        wp = walker.waypoints[min(int(crowd.wp_index[i]), len(walker.waypoints) - 1)]  # type: ignore[attr-defined]
        d = wp - pos
        n = float(np.linalg.norm(d))
        if n < 1e-6:
            v = crowd.vel[i]  # type: ignore[attr-defined]
            nv = float(np.linalg.norm(v))
            e = v / nv if nv > 1e-6 else np.array([1.0, 0.0])
        else:
            e = d / n
        return pos + e * (walker.speed * self.cfg.gaze_lead + 2.0)

    def observe(self, crowd: object) -> dict[int, EgoObservation]:
        """One frame (call at the headset rate, 1/cfg.hz) for every person."""
        c, rng = self.cfg, self.rng
        pos = np.asarray(crowd.pos, dtype=np.float64)  # type: ignore[attr-defined]
        vel = np.asarray(crowd.vel, dtype=np.float64)  # type: ignore[attr-defined]
        radii = np.asarray(crowd.radii, dtype=np.float64)  # type: ignore[attr-defined]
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
                    if n > 1 and rng.random() < 0.5:
                        j = int(rng.choice([k for k in range(n) if k != i]))
                        self.fixation[i] = pos[j]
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
