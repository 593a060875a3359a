"""`docs/protocol.md`, generated from the code (`python -m xrdt.twin.protocol_doc > FILE`; a test
checks the file in the repository is up to date): every topic and service, an example message,
and every message type's JSON schema, as `/schemas` serves them."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from xrdt.twin import messages as m
from xrdt.twin.protocol import SERVICES, TOPICS

INTRO = """# The xrdt live twin protocol

The hub (`xrdt serve`, default `ws://127.0.0.1:9090`) speaks the
[rosbridge v2 protocol](https://github.com/RobotWebTools/rosbridge_suite/blob/ros2/ROSBRIDGE_PROTOCOL.md)
over WebSocket, so roslibpy, roslibjs and ROS# clients connect unchanged. HTTP on the same port:
`/health` (open; `ready: false` while the planner is still being built, the robot held until
it has planned once; clients that connect meanwhile are served), and, with a token as the
WebSocket needs one, `/status` (clients, message rates
over the last 5 s per connected client, tick timings, watchdog, lost people), `/world` (the
planner's obstacles), `/schemas` (the JSON schemas below) and `/` (the web client). Every pose is in the `map` frame (x along the corridor, y to the left, z up; SI units).
This file is generated from the code: `python -m xrdt.twin.protocol_doc > docs/protocol.md`.

## Operations

| op | what the hub does |
|---|---|
| `advertise` / `unadvertise` | declares a topic a client publishes; the type must match the table below |
| `publish` | validates `msg` against the topic's type (unknown fields, wrong types and NaN are errors), feeds the twin, forwards to subscribers, records |
| `subscribe` / `unsubscribe` | `throttle_rate` (ms between messages), `queue_length` (0: the hub's default of 100), `fragment_size` (bytes), `compression` `none`, `png` or `cbor` |
| `call_service` | `/xrdt/estop`, `/xrdt/whatif`, `/xrdt/clear_lost` and rosapi's read-only `/rosapi/topics`, `/rosapi/topic_type`, `/rosapi/services`, `/rosapi/nodes` (so `roslibpy.Ros.get_topics()` and roslibjs's `getTopics` work); answered with `service_response` |
| `fragment` | reassembled (bounded by the message size limit) and handled as one message |
| `png` | decoded and handled as the message it carries |
| `auth` | `{"op": "auth", "token": "..."}`, the first message (or `?token=` in the URL): binds the connection to the token's role, once: a second `auth` on a connection that has one, right or wrong, is refused and closes the connection (1008) |
| `set_level` | `error`, `warning`, `info` or `none`: which `status` ops the connection gets (none until it asks: roslibpy has no handler for them, and rosbridge_suite sends none by default) |

## Access: tokens and roles

Every client authenticates with a token bound to a role (`xrdt token new --role ROLE --tokens
FILE` prints a token and stores only its SHA-256; `xrdt serve --tokens FILE`). Everyone may
subscribe; beyond that:

| role | may publish / call |
|---|---|
| `viewer` | nothing |
| `headset` | its own `/headset/<id>/*` (the token's `--headset-id`, else the first id it publishes as); `/xrdt/goal` and `/xrdt/strategy` if the config sets `headset_goals`; calls `/xrdt/whatif` |
| `operator` | `/xrdt/goal`, `/xrdt/strategy`, `/xrdt/estop`, `/xrdt/whatif`, `/xrdt/clear_lost`, topics outside this contract |
| `robot` | `/robot/odom`, `/map`, `/scan` |
| `tracker` | `/people/tracked` |

An op outside the role is not applied, is counted in `/status` (`auth.refused` by role,
`clients[].refused`) and gets a `status` error naming why; a refused service call also gets a
failed `service_response`. An unknown or expired token (in an `auth` op or the URL), no auth
within 10 s, or a token that expires while connected closes the connection (code 1008).
`--insecure-local` lets unauthenticated loopback clients in with every right, for development
only. With tokens, HTTP `/status`, `/world`, `/schemas` and `/` need one as well (`?token=` or
`Authorization: Bearer`); the web client's scripts under `/assets/` hold no twin data and are
served to anyone. `--tls-cert/--tls-key` or `--tls self-signed` serve `wss://` and `https://`.
The Foxglove view (`--foxglove`) follows the same rules: with tokens a client connects to
`ws://HOST:8765/?token=...` (the Foxglove app's "Foxglove WebSocket" URL) and gets the view's
channels only with a valid token; with TLS it serves `wss://`.

A message the hub refuses gets `{"op": "status", "level": "error", "msg": "...", "id": ...}` on
that connection only (once the client asked with `set_level`), naming the problem (`publish
/robot/odom: nav_msgs/msg/Odometry field pose.pose.position.x: Input should be a valid
number`). What the hub forwards is the validated message written anew, never the client's
bytes. Limits (hub config): frames up to 4 MiB; 1000 messages/s per client (burst 2000), 2000
per role and 4000 for all clients together; 256 connections (more get HTTP 503); 256 people in
the twin and 64 per client (a message that would pass either is refused whole); coordinates
within ±10⁶ m, unit quaternions (norm within 1 %), stamps within ROS's 32-bit seconds; goals
within the world's bounds. A subscriber that reads too slowly loses its own oldest queued
messages. ROS 1 clients may send stamps as `{secs, nsecs}` and types as `pkg/Type`.

The twin's world follows the robot's sensing (`twin/environment.py`): the newest `/map` grid
(cells >= 65 occupied) and `/scan` returns accumulated on a 0.1 m grid (3 hits make an
obstacle) become obstacle polygons that join the scenario's world in the planner's
signed-distance field at the next tick (kept within the scenario world's bounds).

VR-DT and MR-DT (`twin/whatif.py`, `twin/strategies.py`, `twin/decision.py`): a call to
`/xrdt/whatif` (args `duration`, `rollouts`; 0 keeps the hub's `whatif` settings) clones the
twin (the robot, each person's predicted distribution, the world with its sensed obstacles) and
simulates every strategy (`pass_right`, `pass_left`, `yield`, `follow`, and those of the
`strategies` file) with reactive simulated people; the answer, also published on
`/xrdt/whatif`, ranks them with the time to the goal, the closest distance, the probability of
coming within the collision distance and the delay caused to people, each with a 95 %
confidence interval. A name on `/xrdt/strategy` (an unknown one is refused, naming the known
ones), or the best-ranked strategy when the config sets `auto_strategy`, becomes the planner's
configuration from the next tick; `/xrdt/decision` then says which, why (the person, where and
when the robot meets them, the risk against σ, the expected delay) and the alternatives' scores,
and `/xrdt/overlays` shows it in place (the chosen path highlighted, the others faded, a label
at the crossing).

The hub's tick (10 Hz) samples every stream at the tick time (per-client clock offsets
estimated from sender vs receive stamps), predicts every person (headset wearers from their
`pose`, others from `/people/tracked`), plans, and publishes `/robot/cmd_vel`, `/xrdt/plan`,
`/xrdt/predictions`, `/xrdt/overlays` and `/xrdt/state`. The watchdog publishes zero velocity
when odometry is older than 300 ms, a tick misses its deadline or fails, the client that set
the goal disconnects, or the estop holds; `/xrdt/state.watchdog` says why.

A person whose newest observation is older than 500 ms is *lost*, not forgotten: the twin keeps
the region they could be in (grown at 1.5 m/s through free space from where they were last
seen, carved by the robot's `/scan` beams, which observe cells empty), the planner keeps the
robot away from its nearest point as if they walked straight at it, and while the region is
within 1 m of the robot's footprint the robot creeps (0.2 m/s; `/xrdt/state.watchdog.state`
`slow`, with the reason and `speed_limit`). `/xrdt/state.lost` lists them (where and when last
seen, the region's outline); `/xrdt/overlays` and the Foxglove scene draw the region. A lost
person leaves the twin when seen again, when their region has been observed empty, or when an
operator calls `/xrdt/clear_lost` (args `ids`, empty for all; logged and recorded) — never on a
timer.

## A headset in 20 lines (stock roslibpy)

```python
{example}
```

## Topics and services

| topic / service | type | published by |
|---|---|---|
{table}
"""


def _examples() -> dict[str, Any]:
    from xrdt.sim.sensing import Camera
    from xrdt.twin.clients.sim_headset import headset_messages
    from xrdt.twin.clients.sim_robot import odometry
    from xrdt.twin.state import Snapshot
    from xrdt.twin.tick import (
        TickOutput,
        overlays_msg,
        plan_msg,
        predictions_msg,
        state_msg,
        twist,
    )
    from xrdt.types import EgoObservation

    t = 1765929600.25
    cam = Camera(width=4, height=3, fx=2.0, eye_height=1.65, pitch=0.17)
    obs = EgoObservation(
        pose=np.array([3.0, 0.5, np.pi]),
        gaze=np.array([1.4, 1.2]),
        keypoints=np.zeros((0, 17, 2)),
        segmentation=np.array([[1, 1, 1, 1], [3, 0, 0, 1], [0, 0, 0, 0]], np.uint8),
    )
    head = headset_messages(obs, cam, t, "quest1")
    plan = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.2, 0.01, 0.05]])
    mean = np.array([[[2.9, 0.5], [2.8, 0.5]]])
    cov = np.array([[np.diag([0.01, 0.004]), np.diag([0.02, 0.006])]])
    out = TickOutput(12, t, np.array([1.0, 0.05]), plan, [0], mean, cov, [0.0], "planning", 18.2)
    snap = Snapshot(12, t, np.array([0.0, 0.0, 0.0, 0.9, 0.0]), 0.012, {0: mean[0, 0]},
                    {0: 0.04}, {0: "headset/quest1"}, {0: t - 0.04}, {}, np.array([16.0, 0.0]),
                    False, False)  # fmt: skip
    tracked = m.TrackedPersonArray(
        header=m.Header(stamp=m.Time.of(t)),
        people=[m.TrackedPerson(id=4, position=m.Vector3(x=6.0, y=-0.4),
                                velocity=m.Vector3(x=-1.1))],
    )  # fmt: skip
    goal = m.PoseStamped(
        header=m.Header(stamp=m.Time.of(t)), pose=m.Pose(position=m.Vector3(x=16.0))
    )
    ex = {
        "/robot/odom": odometry(np.array([0.0, 0.0, 0.0]), np.array([0.9, 0.0]), t),
        "/robot/cmd_vel": twist(np.array([1.0, 0.05])),
        "/headset/<id>/pose": head["pose"],
        "/headset/<id>/gaze": head["gaze"],
        "/headset/<id>/keypoints": m.Keypoints2D(
            header=m.Header(stamp=m.Time.of(t)),
            people=[m.PersonKeypoints(id=1, keypoints=[m.Keypoint(x=2.0, y=1.0, score=0.9)] * 17)],
        ).model_dump(exclude_none=True),
        "/headset/<id>/segmentation": head["segmentation"],
        "/headset/<id>/camera_info": head["camera_info"],
        "/people/tracked": tracked.model_dump(exclude_none=True),
        "/map": m.OccupancyGrid(
            header=m.Header(stamp=m.Time.of(t)),
            info=m.MapMetaData(
                resolution=0.5, width=4, height=2, origin=m.Pose(position=m.Vector3(x=4.0, y=-1.0))
            ),
            data=[0, 0, 100, 100, 0, -1, 100, 100],
        ).model_dump(exclude_none=True),
        "/scan": m.LaserScan(
            header=m.Header(stamp=m.Time.of(t), frame_id="base_link"),
            angle_min=-0.1,
            angle_max=0.1,
            angle_increment=0.05,
            range_min=0.1,
            range_max=20.0,
            ranges=[4.2, 4.1, 4.1, None, 4.3],
        ).model_dump(exclude_none=True),
        "/xrdt/goal": goal.model_dump(exclude_none=True),
        "/xrdt/plan": plan_msg(out, 0.1),
        "/xrdt/predictions": predictions_msg(out, 0.1),
        "/xrdt/overlays": overlays_msg(out, snap, 0.5, False),
        "/xrdt/state": state_msg(out, snap, out.planned, [], 18.2, 0),
        "/xrdt/strategy": m.StrategyChoice(name="yield").model_dump(),
        **_whatif_examples(t),
    }
    return {k: json.loads(json.dumps(v, default=float)) for k, v in ex.items()}


def example_whatif(t: float) -> Any:
    """A `twin.whatif.WhatIfResult` of the twin at t with two strategies (made up, not
    simulated): the doc's example, and a fixture for tests."""
    from xrdt.twin.strategies import DEFAULT_STRATEGIES
    from xrdt.twin.whatif import Interval, StrategyOutcome, WhatIfConfig, WhatIfResult

    def outcome(i: int, ttg: float, contact: float) -> StrategyOutcome:
        return StrategyOutcome(
            strategy=DEFAULT_STRATEGIES[i], time_to_goal=Interval(ttg, ttg - 0.8, ttg + 0.8),
            reached=1.0, spread=(ttg - 2.0, ttg + 2.5), min_distance=Interval(1.1, 1.0, 1.2),
            contact=Interval(contact, 0.0, contact + 0.2), people_delay=Interval(0.4, 0.2, 0.6),
            score=ttg + 30 * contact + 0.4, rank=1 + (i > 0), person=0,
            crossing=(3.2, 4.1, -0.6), path=np.array([[0.0, 0.0], [0.5, -0.2], [1.0, -0.5]]),
        )  # fmt: skip

    return WhatIfResult(t, WhatIfConfig(rollouts=16),
                        [outcome(0, 18.4, 0.0), outcome(2, 21.0, 0.0)], 812.0, 0.05)  # fmt: skip


def _whatif_examples(t: float) -> dict[str, Any]:
    """The example what-if's answer, published 0.8 s after its snapshot, and the decision."""
    from xrdt.twin.decision import decision_msg, whatif_msg

    res = example_whatif(t)
    return {
        "/xrdt/whatif": whatif_msg(res, t + 0.8),
        "/xrdt/decision": decision_msg(res, "yield", False, t + 0.9),
    }


def _pretty(v: Any, indent: int = 0) -> str:
    """JSON with objects one key a line and lists of numbers on one line."""
    pad = "  " * indent
    if isinstance(v, dict) and v:
        items = [f'{pad}  "{k}": {_pretty(x, indent + 1)}' for k, x in v.items()]
        return "{\n" + ",\n".join(items) + f"\n{pad}}}"
    if isinstance(v, list) and v and any(isinstance(x, dict | list) for x in v):
        items = [f"{pad}  {_pretty(x, indent + 1)}" for x in v]
        return "[\n" + ",\n".join(items) + f"\n{pad}]"
    return json.dumps(v)


def render() -> str:
    example = Path(__file__).parents[3] / "examples" / "roslibpy_headset.py"
    code = example.read_text().split('"""', 2)[2].strip() if example.exists() else ""
    rows = [f"| `{p}` | `{t}` | {who} |" for p, t, who in TOPICS]
    from xrdt.twin.auth import SERVICE_ROLES

    rows += [
        f"| `{s}` (service) | `{t}` | called by "
        f"{', '.join(sorted(r for r in SERVICE_ROLES[s] if r != 'local'))} |"
        for s, t in SERVICES.items()
    ]
    out = [INTRO.replace("{example}", code).replace("{table}", "\n".join(rows))]
    ex = _examples()
    for p, t, _ in TOPICS:
        out.append(f"### `{p}` — `{t}`\n\n```json\n{_pretty(ex[p])}\n```\n")
    call = {"op": "call_service", "service": "/xrdt/estop", "args": {"data": True}, "id": "e:1"}
    answer = {
        "op": "service_response",
        "service": "/xrdt/estop",
        "id": "e:1",
        "values": {"success": True, "message": "holding"},
        "result": True,
    }
    out.append(
        f"### `/xrdt/estop` — `std_srvs/srv/SetBool`\n\n```json\n{_pretty(call)}\n```\n\n"
        f"answered by\n\n```json\n{_pretty(answer)}\n```\n"
    )
    clear = {"op": "call_service", "service": "/xrdt/clear_lost", "args": {"ids": [2]}, "id": "c:1"}
    cleared = {
        "op": "service_response",
        "service": "/xrdt/clear_lost",
        "id": "c:1",
        "values": {"success": True, "message": "cleared 1 lost: [2]", "cleared": [2]},
        "result": True,
    }
    out.append(
        f"### `/xrdt/clear_lost` — `xrdt_msgs/srv/ClearLost`\n\n```json\n{_pretty(clear)}\n```\n\n"
        f"answered by\n\n```json\n{_pretty(cleared)}\n```\n\n(an id that is not lost: `result: "
        "false`, naming the lost ones, and nothing cleared)\n"
    )
    topics = {"op": "call_service", "service": "/rosapi/topics", "id": "r:1"}
    listing = {
        "op": "service_response",
        "service": "/rosapi/topics",
        "id": "r:1",
        "values": {"topics": ["/robot/cmd_vel", "/xrdt/state"],
                   "types": ["geometry_msgs/msg/Twist", "xrdt_msgs/msg/TwinState"]},
        "result": True,
    }  # fmt: skip
    out.append(
        f"### `/rosapi/topics` — `rosapi_msgs/srv/Topics`\n\n```json\n{_pretty(topics)}\n```\n\n"
        f"answered by (shortened)\n\n```json\n{_pretty(listing)}\n```\n\n`/rosapi/topic_type` "
        '(args `topic`) answers `{"type": ...}`, `/rosapi/services` `{"services": [...]}`, '
        '`/rosapi/nodes` `{"nodes": ["/xrdt_hub"]}`, as rosbridge_suite\'s rosapi does.\n'
    )
    ask = {"op": "call_service", "service": "/xrdt/whatif", "args": {"rollouts": 16}, "id": "w:1"}
    out.append(
        f"### `/xrdt/whatif` — `xrdt_msgs/srv/WhatIf`\n\n```json\n{_pretty(ask)}\n```\n\n"
        "answered by a `service_response` whose `values` are the `xrdt_msgs/msg/WhatIfResult` "
        "above (or `result: false` and why: no odometry or goal yet, a what-if already "
        "running).\n"
    )
    out.append("## JSON schemas (as served at `/schemas`)\n")
    for name, schema in m.json_schemas().items():
        out.append(
            f"<details><summary><code>{name}</code></summary>\n\n```json\n"
            f"{json.dumps(schema, indent=1)}\n```\n\n</details>\n"
        )
    return "\n".join(out)


if __name__ == "__main__":
    print(render(), end="")
