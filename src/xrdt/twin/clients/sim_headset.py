"""`xrdt sim-headset`: the simulator's walkers as headset wearers connected to the hub.

The scenario trial's people walk in real time (social force or ORCA, 50 Hz) and react to the
robot they observe on `/robot/odom`; plan-aware people (`--plan-aware`, "w/ XR-DT") also read
the robot's broadcast plan on `/xrdt/plan`. Every 0.1 s each wearer streams what its headset
sees (`sim/sensing.py`'s rig, as in the synthetic sessions): head pose, gaze, the keypoints of the
people in view, the segmentation map and the camera's intrinsics. With `--person I` only person
I wears a headset; the others are published on `/people/tracked`, as a fixed tracker would see
them (without a token: a headset token publishes its own headset only, so with tokens run one
process per person, `--person I`, each with its own token).
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import numpy as np
from rich.console import Console

from xrdt.sim.crowds import CROWDS
from xrdt.sim.scenario import load_scenario
from xrdt.sim.sensing import Camera, EgocentricRig, WalkerState
from xrdt.twin import messages as m
from xrdt.twin.clients.connection import Connection
from xrdt.types import EgoObservation

STREAMS = {
    "pose": "geometry_msgs/msg/PoseStamped",
    "gaze": "xrdt_msgs/msg/EyeGaze",
    "keypoints": "xrdt_msgs/msg/Keypoints2D",
    "segmentation": "sensor_msgs/msg/Image",
    "camera_info": "sensor_msgs/msg/CameraInfo",
}


def gaze_direction(cam: Camera, yaw: float, u: float, v: float) -> tuple[float, float, float]:
    """Unit ray (map frame) through pixel (u, v) of a camera at heading yaw, pitched down."""
    c, s = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(cam.pitch), math.sin(cam.pitch)
    depth = np.array([c * cp, s * cp, -sp])
    up = np.array([c * sp, s * sp, cp])
    left = np.array([-s, c, 0.0])
    d = depth + left * (cam.cx - u) / cam.fx + up * (cam.cy - v) / cam.fx
    d /= np.linalg.norm(d)
    return float(d[0]), float(d[1]), float(d[2])


def headset_messages(
    obs: EgoObservation, cam: Camera, t: float, hid: str
) -> dict[str, dict[str, Any]]:
    """One frame of one headset as the five stream messages."""
    head = m.Header(stamp=m.Time.of(t), frame_id="map")
    x, y, yaw = (float(v) for v in obs.pose)
    pose = m.PoseStamped(
        header=head,
        pose=m.Pose(
            position=m.Vector3(x=x, y=y, z=cam.eye_height),
            orientation=m.Quaternion.of_yaw(yaw),
        ),
    )
    if obs.gaze is not None:
        u, v = float(obs.gaze[0]), float(obs.gaze[1])
        dx, dy, dz = gaze_direction(cam, yaw, u, v)
        gaze = m.EyeGaze(
            header=head,
            origin=m.Vector3(x=x, y=y, z=cam.eye_height),
            direction=m.Vector3(x=dx, y=dy, z=dz),
            valid=True,
            u=u,
            v=v,
        )
    else:
        gaze = m.EyeGaze(header=head, valid=False)
    kp = obs.keypoints if obs.keypoints is not None else np.zeros((0, 17, 2))
    keypoints = m.Keypoints2D(
        header=head,
        people=[
            m.PersonKeypoints(
                id=j + 1, keypoints=[m.Keypoint(x=float(p[0]), y=float(p[1])) for p in person]
            )
            for j, person in enumerate(kp)
        ],
    )
    cam_head = m.Header(stamp=m.Time.of(t), frame_id=f"headset_{hid}_camera")
    info = m.CameraInfo(
        header=cam_head,
        height=cam.height,
        width=cam.width,
        k=[cam.fx, 0.0, cam.cx, 0.0, cam.fx, cam.cy, 0.0, 0.0, 1.0],
    )
    out = {
        "pose": pose.model_dump(exclude_none=True),
        "gaze": gaze.model_dump(exclude_none=True),
        "keypoints": keypoints.model_dump(exclude_none=True),
        "camera_info": info.model_dump(exclude_none=True),
    }
    if obs.segmentation is not None:
        out["segmentation"] = m.Image.of(obs.segmentation, t).model_dump(exclude_none=True)
    return out


def _refusals(conn: Connection, wait: float) -> list[str]:
    """The hub's refusals within `wait` s of advertising (it answers at once; an empty list:
    none), so that a headset whose streams are refused stops rather than stream half a twin."""
    t_end = time.monotonic() + wait
    while time.monotonic() < t_end and not conn.errors and not conn.closed.is_set():
        time.sleep(0.02)
    out = [e for e in conn.errors if "refused" in e or "auth" in e]
    if conn.closed.is_set() and not out:
        out = ["the hub closed the connection"]
    return out


def run_sim_headsets(
    url: str,
    scenario: str = "corridor",
    seed: int = 0,
    people: int | None = None,
    person: int | None = None,
    plan_aware: bool = False,
    human_model: str = "social_force",
    duration: float | None = None,
    sim_hz: float = 50.0,
    console: Console | None = None,
    wait: float = 0.0,
    token: str | None = None,
    cafile: str | None = None,
    tracker: bool = False,
    others: str = "tracked",
) -> None:
    """Walk the trial's people in real time until `duration` s (None: until interrupted) or the
    hub goes away; they start when connected (`wait`: s to keep retrying while the hub
    starts). tracker: every person on `/people/tracked`, no headsets (a fixed tracker);
    others: with `person`, the people without a headset on `/people/tracked` ("tracked") or
    not at all ("none": their own processes stream them)."""
    if others not in ("tracked", "none"):
        raise ValueError(f"--others {others!r}: one of tracked, none")
    if tracker and person is not None:
        raise ValueError("--tracker streams every person as tracked: leave out --person")
    trial = load_scenario(scenario).sample(seed, people, plan_aware=plan_aware)
    n = len(trial.walkers)
    if person is not None and not 0 <= person < n:
        raise ValueError(f"--person {person}: the trial has people 0..{n - 1}")
    crowd = CROWDS.get(human_model)(trial.walkers, trial.world)
    if not isinstance(crowd, WalkerState):
        raise ValueError(f"human model {human_model!r} does not expose routes for headsets")
    rig = EgocentricRig(trial.world, seed=seed)
    cam = rig.cam
    wearers = [] if tracker else ([person] if person is not None else list(range(n)))
    if token and len(wearers) > 1:
        # A token publishes as one headset (auth.may_publish): the others would be refused
        # and the twin would see half the people.
        raise ValueError(
            f"a token publishes one headset, and the trial has {n} people: run one "
            "`xrdt sim-headset --person I` per person, each with its own headset token "
            f"(I = 0..{n - 1}), or --people 1"
        )
    lock = threading.Lock()
    robot: dict[str, Any] = {"pos": None, "vel": np.zeros(2), "plan": None, "plan_t": 0.0}

    def on_odom(msg: dict[str, Any]) -> None:
        p, tw = msg["pose"]["pose"], msg["twist"]["twist"]
        yaw = m.Quaternion.model_validate(p["orientation"]).yaw()
        v = float(tw["linear"]["x"])
        with lock:
            robot["pos"] = np.array([p["position"]["x"], p["position"]["y"]], float)
            robot["vel"] = v * np.array([math.cos(yaw), math.sin(yaw)])

    def on_plan(msg: dict[str, Any]) -> None:
        poses = msg["poses"]
        if not poses:
            return
        xy = np.array([[q["pose"]["position"]["x"], q["pose"]["position"]["y"]] for q in poses])
        stamp = msg["header"]["stamp"]
        with lock:
            robot["plan"] = xy
            robot["plan_t"] = stamp["sec"] + stamp["nanosec"] * 1e-9

    conn = Connection(url, wait=wait, token=token, cafile=cafile)
    try:
        conn.subscribe("/robot/odom", on_odom, queue_length=1)
        if plan_aware:
            conn.subscribe("/xrdt/plan", on_plan, queue_length=1)
        for i in wearers:
            for kind, tname in STREAMS.items():
                conn.advertise(f"/headset/{i}/{kind}", tname)
        # The others as a tracker sees them; with a token (a headset's, which may not publish
        # /people/tracked) they are left to their own processes.
        tracked = (
            [] if (token and not tracker) or others == "none" else
            [i for i in range(n) if i not in wearers]
        )  # fmt: skip
        if tracked:
            conn.advertise("/people/tracked", "xrdt_msgs/msg/TrackedPersonArray")
        refused = _refusals(conn, 1.0)
        if refused:
            raise ValueError(f"the hub refused this headset's streams: {refused[0]}")
        if console is not None:
            what = "plan-aware" if plan_aware else "plan-unaware"
            console.print(
                f"sim-headset: {n} {what} people of {scenario} seed {seed}; headsets "
                f"{wearers}, tracked {tracked}; {url}",
                highlight=False,
            )
        h = 1.0 / sim_hz
        per_frame = max(1, round(sim_hz / rig.cfg.hz))
        t0 = time.monotonic()
        nxt = t0
        k = 0
        plan_dt = 0.1
        while not conn.closed.is_set() and (duration is None or time.monotonic() - t0 < duration):
            with lock:
                pos, vel, plan, plan_t = robot["pos"], robot["vel"], robot["plan"], robot["plan_t"]
            if plan is not None:  # the plan from now on
                skip = max(0, round((time.time() - plan_t) / plan_dt))
                plan = plan[skip:] if skip < len(plan) - 1 else None
            crowd.step(
                h, robot_pos=pos, robot_vel=vel, robot_radius=0.5, robot_plan=plan, plan_dt=plan_dt
            )
            k += 1
            if k % per_frame == 0:
                t = time.time()
                body = None if pos is None else np.array([pos[0], pos[1], 0.5])
                frames = rig.observe(crowd, body)  # the robot in their cameras
                for i in wearers:
                    for kind, msg in headset_messages(frames[i], cam, t, str(i)).items():
                        conn.publish(f"/headset/{i}/{kind}", msg)
                if tracked:
                    arr = m.TrackedPersonArray(
                        header=m.Header(stamp=m.Time.of(t)),
                        people=[
                            m.TrackedPerson(
                                id=j,
                                position=m.Vector3(
                                    x=float(crowd.pos[j, 0]), y=float(crowd.pos[j, 1])
                                ),
                                velocity=m.Vector3(
                                    x=float(crowd.vel[j, 0]), y=float(crowd.vel[j, 1])
                                ),
                            )
                            for j in tracked
                        ],
                    )
                    conn.publish("/people/tracked", arr.model_dump(exclude_none=True))
            nxt += h
            time.sleep(max(0.0, nxt - time.monotonic()))
    finally:
        conn.close()
