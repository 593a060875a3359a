"""`xrdt sim-robot`: the benchmark's unicycle as a network client of the hub.

Odometry out at `rate` Hz (`/robot/odom`, pose in `map`, twist in the body frame), velocity
commands in (`/robot/cmd_vel`). Each new command gets the episode's actuation noise once
(sim/episode.py: std scaled by how hard the robot is driven), and the robot integrates the
noisy command exactly (`Unicycle.step`) over the real time between odometry messages.

Like a real base's controller watchdog, it stops on its own when no command arrived for
`cmd_timeout` s (the hub gone, or its planning stopped): the same bound as the ROS 2 bridge's.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import numpy as np
import torch

from xrdt.robot import HUSKY, Unicycle
from xrdt.sim.scenario import load_scenario
from xrdt.twin import messages as m
from xrdt.twin.clients.connection import Connection

CMD_TIMEOUT = 0.5  # s: as the ROS 2 bridge's (twin/bridges/ros2.py)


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
    cmd_timeout: float = CMD_TIMEOUT,
) -> None:
    """Run until `duration` s have passed (None: until interrupted) or the hub goes away;
    `wait`: s to keep retrying the connection while the hub starts; a command older than
    `cmd_timeout` s is replaced by zero."""
    if not cmd_timeout > 0:
        raise ValueError(f"cmd_timeout must be positive, got {cmd_timeout}")
    state = (
        np.asarray(start, float)
        if start is not None
        else np.asarray(load_scenario(scenario).sample(seed).start, float)
    )
    limits = HUSKY
    rng = np.random.default_rng(seed)
    applied = np.zeros(2)
    last_cmd = -math.inf  # monotonic time of the newest command
    lock = threading.Lock()

    def on_cmd(msg: dict[str, Any]) -> None:
        nonlocal applied, last_cmd
        u = np.array([msg["linear"]["x"], msg["angular"]["z"]], dtype=float)
        if not np.isfinite(u).all():
            u = np.zeros(2)
        scale = max(abs(u[0]) / limits.v_max, abs(u[1]) / limits.omega_max)
        with lock:
            applied = u + rng.normal(0.0, 1.0, 2) * np.asarray(noise) * scale
            last_cmd = time.monotonic()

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
                if now - last_cmd > cmd_timeout:  # no command: stop, as a base's watchdog does
                    applied = np.zeros(2)
                u = applied.copy()
            state = Unicycle.step(torch.as_tensor(state), torch.as_tensor(u), now - last).numpy()
            last = now
            conn.publish("/robot/odom", odometry(state, u, time.time()))
            if not np.isfinite(state).all():
                raise RuntimeError("robot state became NaN")
    finally:
        conn.close()
