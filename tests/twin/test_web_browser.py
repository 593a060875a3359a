"""The web client in real headless Chromium (Debian's package), driven by playwright-core, with
IWER (Meta's WebXR emulation runtime, Quest 3) so that an immersive-ar session starts without a
headset: the desktop view draws the plan; after a real click the session runs, the head pose
reaches the hub at 10 ± 1 Hz; a controller-ray goal reaches the planner and the plan turns to it;
the two-point calibration moves the map; both screenshots show the plan (pixels checked)."""

from __future__ import annotations

import contextlib
import json
import math
import re
import shutil
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image
from twin_helpers import OdomFeeder, goal_msg, roslibpy, wait_for

from xrdt.twin import auth
from xrdt.twin.config import HubConfig
from xrdt.twin.hub import WEB, HubThread

ROOT = Path(__file__).resolve().parents[2]
DRIVER = ROOT / "web" / "tests" / "ar_session.mjs"
CHROMIUM = Path("/usr/bin/chromium")
PLAN_BLUE = np.array([31, 120, 181])  # tick.ROBOT_BLUE
GOAL = (-1.0, -0.5)  # the controller's goal (map), behind the robot at (2, 0)


def _needs() -> None:
    missing = [what for what, ok in [
        (f"{CHROMIUM} (Debian's chromium)", CHROMIUM.exists()),
        ("node", shutil.which("node") is not None),
        ("web/node_modules (npm ci)", (ROOT / "web" / "node_modules" / "playwright-core").exists()),
        (f"the built client in {WEB} (vite build)", (WEB / "index.html").exists()),
    ] if not ok]  # fmt: skip
    if missing:
        pytest.fail(f"missing {', '.join(missing)}: run `make web browser` (part of `make test`)")


def _plan_drawn(
    png: Path, px: list[list[float]], plan: list[list[float]], radius: float
) -> tuple[float, float]:
    """(share of the plan's projected points with plan-blue within 3 px, the image's pixel std),
    over the points outside the robot's see-through footprint (whose blend they are under)."""
    a = np.asarray(Image.open(png).convert("RGB")).astype(int)
    h, w, _ = a.shape
    hits = total = 0
    for (x, y, depth), p in zip(px, plan, strict=True):
        if math.dist(p, plan[0]) < radius + 0.1:
            continue
        if not (0 <= x < w and 0 <= y < h and -1 < depth < 1):
            continue  # off screen or behind the camera
        total += 1
        x0, y0 = int(x), int(y)
        patch = a[max(0, y0 - 3) : y0 + 4, max(0, x0 - 3) : x0 + 4]
        hits += bool((np.abs(patch - PLAN_BLUE).max(-1) < 40).any())
    return (hits / total if total else 0.0), float(a.std())


@contextlib.contextmanager
def _twin(tmp_path: Path, roles: tuple[str, ...], **cfg: Any) -> Iterator[tuple[Any, dict, Any]]:
    """A hub with tokens, a robot at (2, 0) publishing odometry, an operator's goal (12, 0) and
    a tracker connected: (the hub thread, the tokens by role, the /people/tracked topic)."""
    tokens = tmp_path / "tokens.json"
    tok = {r: auth.new_token(tokens, r) for r in ("robot", "operator", "tracker")}
    if "headset" in roles:
        tok["headset"] = auth.new_token(tokens, "headset", "web1", headset_id="web1")
    with HubThread(HubConfig(port=0, tick_process=False, tokens=str(tokens), peds=0, **cfg)) as h:
        ros = roslibpy.Ros(host=f"ws://127.0.0.1:{h.port}/?token={tok['robot']}")
        ros.run(timeout=20)
        feeder = OdomFeeder(ros, 2.0, 0.0).start()
        op = roslibpy.Ros(host=f"ws://127.0.0.1:{h.port}/?token={tok['operator']}")
        op.run(timeout=20)
        roslibpy.Topic(op, "/xrdt/goal", "geometry_msgs/msg/PoseStamped").publish(
            roslibpy.Message(goal_msg(12.0, 0.0))
        )
        wait_for(lambda: h.call(lambda: h.hub.state.goal) is not None, 5, "the operator's goal")
        tr = roslibpy.Ros(host=f"ws://127.0.0.1:{h.port}/?token={tok['tracker']}")
        tr.run(timeout=20)
        tracked = roslibpy.Topic(tr, "/people/tracked", "xrdt_msgs/msg/TrackedPersonArray")
        tracked.advertise()
        try:
            yield h, tok, tracked
        finally:
            feeder.stop()
            for client in (ros, op, tr):
                client.close()


def test_the_web_client_in_chromium_with_an_emulated_quest(tmp_path):
    _needs()
    cfg = {"headset_goals": True}
    with _twin(tmp_path, ("headset",), **cfg) as (h, tok, tracked):
        # Someone further down the corridor, walking towards the robot (a tracker's person).
        t_start = time.time()

        def person() -> None:
            t = time.time()
            x = 11.0 - 0.4 * (t - t_start)
            tracked.publish(roslibpy.Message({
                "header": {"stamp": {"sec": int(t), "nanosec": int((t % 1) * 1e9)}},
                "people": [{"id": 1, "position": {"x": x, "y": 0.7, "z": 0.0},
                            "velocity": {"x": -0.4, "y": 0.0, "z": 0.0}}],
            }))  # fmt: skip

        counts: list[tuple[float, int]] = []

        def sample() -> None:
            counts.append((time.time(), h.call(lambda: h.hub.topic_counts.get(
                "/headset/web1/pose", 0))))  # fmt: skip

        url = (f"http://127.0.0.1:{h.port}/?token={tok['headset']}&headset=web1"
               f"&emulate=quest3&cal=5,1,5,3")  # fmt: skip
        proc = subprocess.Popen(
            ["node", str(DRIVER), url, str(tmp_path), str(GOAL[0]), str(GOAL[1])],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
        )  # fmt: skip
        t_end = time.monotonic() + 150
        while proc.poll() is None and time.monotonic() < t_end:
            sample()
            person()
            time.sleep(0.1)
        if proc.poll() is None:
            proc.kill()
        out, err = proc.communicate(timeout=10)
        state_goal = h.call(lambda: h.hub.state.goal)
        radius = h.call(lambda: h.hub.radius)
        people = h.call(lambda: h.hub.state.snapshot(time.time(), commit=False).people)
    res = json.loads(out.strip().splitlines()[-1]) if out.strip() else {"failure": err[-3000:]}
    assert "failure" not in res, (res.get("failure"), res.get("console", [])[-15:], err[-1500:])
    assert not res["pageErrors"], res["pageErrors"]
    # Head poses at the hub, over the 3 s the driver measured (the hub's own counts).
    t0, t1 = res["arPoseWindow"]
    inside = [(t, n) for t, n in counts if t0 <= t <= t1]
    rate = (inside[-1][1] - inside[0][1]) / (inside[-1][0] - inside[0][0])
    print(f"\nhead pose at the hub: {rate:.2f} Hz (page: {res['pageRateHz']:.2f} Hz)")
    assert 9.0 <= rate <= 11.0, rate
    # The controller's goal reached the planner, and the plan turned to it.
    print(f"controller goal sent {res['goalSent']}, hub goal {state_goal}")
    assert state_goal is not None and math.dist(state_goal[:2], res["goalSent"]) < 1e-6
    assert math.dist(res["goalSent"], GOAL) < 0.05, res["goalSent"]
    end = res["arPlan"][-1]
    print(f"plan end before {res['desktopPlan'][-1]}, after {end}; "
          f"{res['overlaysBetween']} overlay messages in between")  # fmt: skip
    # Before: ahead, towards the operator's goal (12, 0); after: back towards the new one.
    assert res["desktopPlan"][-1][0] > 3.5 and end[0] < 1.5, (res["desktopPlan"][-1], end)
    # The calibration: map (5, 1) and (5, 3) marked at floor (0, 0, 0) and (2, 0, 0).
    cal = res["calibration"]
    assert cal is not None and abs(cal["theta"] + math.pi / 2) < 1e-6, cal
    assert "xrdt.calibration.web1" in res["stored"]
    hx, hy, hz = res["headCalibrated"]
    assert math.dist((hx, hy), (5.0, 1.0)) < 1e-3 and abs(hz - 1.6) < 0.05, res["headCalibrated"]
    assert any(math.dist(p[:2], (5.0, 1.0)) < 0.3 for p in people.values()), people
    assert res["desktopPeople"] >= 1  # the tracked person's predicted path and 2σ ellipse
    # The pictures show the twin and the plan.
    shots = {"desktop": res["desktopPlan"], "ar": res["arShotPlan"]}
    for name, plan in shots.items():
        share, std = _plan_drawn(tmp_path / f"{name}.png", res[f"{name}PlanPx"], plan, radius)
        print(f"{name}.png: plan drawn at {share:.0%} of its projected points, pixel std {std:.1f}")
        assert std > 10 and share >= 0.8, (name, share, std)


WHATIF_DRIVER = ROOT / "web" / "tests" / "whatif_panel.mjs"


def test_the_whatif_panel_and_the_decision_in_chromium(tmp_path):
    """The panel's button asks /xrdt/whatif, the ranked strategies fill its table, a click
    chooses one: the hub's planner follows it, the decision and its reasons show in the panel and
    in place (the crossing label, the chosen path); in an emulated immersive-ar session the grip
    chooses the next one."""
    _needs()
    # A headset token, as the wearer would have: with headset_goals it may ask and choose.
    whatif = {"rollouts": 3, "duration": 4.0}
    with _twin(tmp_path, ("headset",), whatif=whatif, headset_goals=True) as (h, tok, tracked):
        t_start = time.time()
        url = f"http://127.0.0.1:{h.port}/?token={tok['headset']}&headset=web1&emulate=quest3"
        proc = subprocess.Popen(["node", str(WHATIF_DRIVER), url, str(tmp_path), "yield"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                cwd=ROOT)  # fmt: skip
        chosen: list[str | None] = []
        t_end = time.monotonic() + 150
        while proc.poll() is None and time.monotonic() < t_end:
            t = time.time()
            x = 10.0 - 0.8 * (t - t_start)  # walking towards the robot
            tracked.publish(roslibpy.Message({"people": [
                {"id": 1, "position": {"x": x, "y": 0.6, "z": 0.0}}]}))  # fmt: skip
            chosen.append(h.call(lambda: h.hub.engine.strategy and h.hub.engine.strategy.name))
            time.sleep(0.1)
        if proc.poll() is None:
            proc.kill()
        out, err = proc.communicate(timeout=10)
    res = json.loads(out.strip().splitlines()[-1]) if out.strip() else {"failure": err[-3000:]}
    assert "failure" not in res, (res.get("failure"), res.get("console", [])[-15:], err[-1500:])
    assert not res["pageErrors"], res["pageErrors"]
    print(f"\npanel: {res['info']}")
    for row in res["rows"]:
        print("  " + "  ".join(row))
    print(f"decision: {res['decision']}")
    print(f"after the grip: {res['squeezed']}")
    assert [r[1] for r in res["rows"]] == res["ranked"] and len(res["rows"]) == 4
    assert [int(r[0]) for r in res["rows"]] == [1, 2, 3, 4]
    # A choice made more than 1 s after the what-if's snapshot (a busy machine: the answer
    # alone can take that long) is shown with the what-if's age, not as current.
    assert re.match(r"chosen: (stale \(a what-if of \d+\.\d s ago\): )?yield \(rank",
                    res["decision"]), res["decision"]  # fmt: skip
    assert "σ = 0.05" in res["decision"]
    assert res["chosenRow"] == "yield"
    assert "yield" in chosen  # the hub's planner followed the choice
    assert {"decision/crossing", "whatif/yield", "whatif/pass_left"} <= set(res["overlayIds"])
    # The grip chose the next-ranked strategy after yield.
    ranked = res["ranked"]
    assert res["squeezed"] == ranked[(ranked.index("yield") + 1) % len(ranked)]
    # The picture: non-blank, with the label's white text where the crossing projects.
    a = np.asarray(Image.open(tmp_path / "whatif.png").convert("RGB")).astype(int)
    x, y, _ = res["labelPx"]
    patch = a[max(0, int(y) - 12) : int(y) + 12, max(0, int(x) - 60) : int(x) + 60]
    assert a.std() > 10 and (patch.min(-1) > 200).any(), "no label text at the crossing"


LOST_DRIVER = ROOT / "web" / "tests" / "lost_region.mjs"
LOST_MAGENTA = np.array([0.85, 0.1, 0.75]) * 255


def test_the_web_client_draws_a_lost_persons_region(tmp_path):
    """A tracker's person who stops being reported: the page (a viewer) draws where they could
    be, in the lost colour."""
    _needs()
    with _twin(tmp_path, ()) as (h, _, tracked):
        viewer = auth.new_token(tmp_path / "tokens.json", "viewer", "page")
        for _ in range(10):  # seen for a second, ahead of the robot, then never again
            t = time.time()
            tracked.publish(roslibpy.Message({
                "header": {"stamp": {"sec": int(t), "nanosec": int((t % 1) * 1e9)}},
                "people": [{"id": 5, "position": {"x": 9.0, "y": 0.3, "z": 0.0}}],
            }))  # fmt: skip
            time.sleep(0.1)
        wait_for(lambda: h.call(lambda: bool(h.hub.state.regions)), 5, "the person to be lost")
        url = f"http://127.0.0.1:{h.port}/?token={viewer}"
        done = subprocess.run(["node", str(LOST_DRIVER), url, str(tmp_path)], capture_output=True,
                              text=True, timeout=120, cwd=ROOT)  # fmt: skip
    res = json.loads(done.stdout.strip().splitlines()[-1]) if done.stdout.strip() else {}
    assert res and "failure" not in res, (
        res.get("failure"),
        res.get("console"),
        done.stderr[-1500:],
    )
    assert any(i.startswith("lost/") for i in res["overlayIds"]), res["overlayIds"]
    print(f"\nroslibjs getTopics(): {res['topics']}")
    assert "/xrdt/state" in res["topics"]["topics"], res["topics"]
    a = np.asarray(Image.open(tmp_path / "lost.png").convert("RGB"), dtype=float)
    magenta = (np.abs(a - LOST_MAGENTA).max(-1) < 60).sum()
    print(f"\nlost region drawn: {magenta} magenta pixels in lost.png; ids {res['overlayIds']}")
    assert magenta > 100
