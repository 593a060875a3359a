"""`xrdt sim-robot`: the benchmark's unicycle as a network client of the hub.

Odometry out at `rate` Hz (`/robot/odom`, pose in `map`, twist in the body frame), velocity
commands in (`/robot/cmd_vel`). Each new command gets the episode's actuation noise once
(sim/episode.py: std scaled by how hard the robot is driven), and the robot integrates the
noisy command exactly (`Unicycle.step`) over the real time between odometry messages.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
import torch

from xrdt.robot import HUSKY, Unicycle
from xrdt.sim.scenario import load_scenario
from xrdt.twin import messages as m
from xrdt.twin.clients.connection import Connection


def odometry(state: np.ndarray, u: np.ndarray, t: float) -> dict[str, Any]:
    return m.Odometry(
        header=m.Header(stamp=m.Time.of(t), frame_id="map"),
        pose=m.PoseWithCovariance(
            pose=m.Pose(
                position=m.Vector3(x=float(state[0]), y=float(state[1])),
                orientation=m.Quaternion.of_yaw(float(state[2])),
            )
        ),
        twist=m.TwistWithCovariance(
            twist=m.Twist(linear=m.Vector3(x=float(u[0])), angular=m.Vector3(z=float(u[1])))
        ),
    ).model_dump(exclude_none=True)


def run_sim_robot(
    url: str,
    scenario: str = "corridor",
    seed: int = 0,
    start: tuple[float, float, float] | None = None,
    noise: tuple[float, float] = (0.02, 0.05),
    rate: float = 50.0,
    duration: float | None = None,
    wait: float = 0.0,
    token: str | None = None,
    cafile: str | None = None,
) -> None:
    """Run until `duration` s have passed (None: until interrupted) or the hub goes away;
    `wait`: s to keep retrying the connection while the hub starts."""
    state = (
        np.asarray(start, float)
        if start is not None
        else np.asarray(load_scenario(scenario).sample(seed).start, float)
    )
    limits = HUSKY
    rng = np.random.default_rng(seed)
    applied = np.zeros(2)
    lock = threading.Lock()

    def on_cmd(msg: dict[str, Any]) -> None:
        nonlocal applied
        u = np.array([msg["linear"]["x"], msg["angular"]["z"]], dtype=float)
        if not np.isfinite(u).all():
            u = np.zeros(2)
        scale = max(abs(u[0]) / limits.v_max, abs(u[1]) / limits.omega_max)
        with lock:
            applied = u + rng.normal(0.0, 1.0, 2) * np.asarray(noise) * scale

    conn = Connection(url, wait=wait, token=token, cafile=cafile)
    try:
        conn.advertise("/robot/odom", "nav_msgs/msg/Odometry")
        conn.subscribe("/robot/cmd_vel", on_cmd, queue_length=1)
        period = 1.0 / rate
        t0 = last = time.monotonic()
        nxt = t0
        while not conn.closed.is_set() and (duration is None or last - t0 < duration):
            nxt += period
            time.sleep(max(0.0, nxt - time.monotonic()))
            now = time.monotonic()
            with lock:
                u = applied.copy()
            state = Unicycle.step(torch.as_tensor(state), torch.as_tensor(u), now - last).numpy()
            last = now
            conn.publish("/robot/odom", odometry(state, u, time.time()))
            if not np.isfinite(state).all():
                raise RuntimeError("robot state became NaN")
    finally:
        conn.close()
