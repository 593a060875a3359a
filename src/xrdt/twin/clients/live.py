"""`xrdt live`: one episode per seed with the hub, the sim robot and the sim headsets as
separate processes on loopback, measured from the twin's own state, beside the same seeds run
in process (`xrdt bench`'s closed loop).

Per seed: the hub starts (recording to DIR/seed<k>/session.mcap), then the robot at the trial's
start and the headsets of the trial's people; once every person streams, the people walk the
episode's 2 s of tracking history, then this process (an operator client) sends the trial's goal
on `/xrdt/goal` and follows `/xrdt/state` until the robot is within 0.3 m of it, touches a
person, or the trial's time runs out. The metrics (`sim.metrics.episode_metrics`) are computed
from the ticks' states: the robot's odometry and the people's headset poses as the twin saw them,
at 10 Hz (the in-process loop checks contacts at 50 Hz on the true positions).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from rich.console import Console
from rich.table import Table

from xrdt.geometry import shortest_free_path
from xrdt.sim.metrics import Trajectories, episode_metrics
from xrdt.sim.scenario import load_scenario
from xrdt.twin import messages as m
from xrdt.twin.clients.connection import Connection

METRICS = (
    ("outcome", "outcome", "{}"),
    ("robot_duration_s", "robot dur. (s)", "{:.2f}"),
    ("robot_speed_mps", "robot v (m/s)", "{:.2f}"),
    ("human_duration_s", "human dur. (s)", "{:.2f}"),
    ("human_speed_mps", "human v (m/s)", "{:.2f}"),
    ("min_distance_m", "min dist (m)", "{:.2f}"),
    ("path_ratio", "path ratio", "{:.2f}"),
)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def xrdt_command(*args: str) -> list[str]:
    return [sys.executable, "-m", "xrdt", *args]


def wait_health(port: int, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    """Until the hub on `port` says `ready: true` on /health (it has planned once)."""
    t0 = time.monotonic()
    seen = False
    while time.monotonic() - t0 < timeout:
        if proc.poll() is not None:
            raise RuntimeError(f"the hub exited with code {proc.returncode} before it was ready")
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/health", timeout=1) as r:
                seen = True
                if r.status == 200 and json.loads(r.read()).get("ready"):
                    return
        except OSError:
            pass
        time.sleep(0.1)
    what = "was not ready" if seen else "did not answer"
    raise RuntimeError(f"the hub on port {port} {what} within {timeout:.0f} s")


class TwinProcesses:
    """Hub, sim robot and sim headsets as child processes on loopback, logs in `out`:

        with TwinProcesses(out, hub_config, robot_args, headset_args) as tw:
            tw.url, tw.port, tw.procs["hub"]

    `hub_config` is written to out/hub.yaml (its port set to a free one); `record`: the hub's
    MCAP file; `client_nice`: the robot's and headsets' niceness (benchmarks: clients that stand
    for other machines). On exit the headsets and robot get SIGTERM and the hub SIGINT (it
    closes its recording), each killed if it has not exited within 20 s."""

    def __init__(
        self,
        out: Path,
        hub_config: dict[str, Any],
        robot: list[str] | None,
        headsets: list[str] | None,
        record: Path | None = None,
        client_nice: int = 0,
    ) -> None:
        self.out = out
        self.client_nice = client_nice
        self.port = int(hub_config.get("port") or free_port())
        self.url = f"ws://127.0.0.1:{self.port}"
        # Every process on loopback: unauthenticated clients, unless the config has tokens.
        self.config = {
            "insecure_local": "tokens" not in hub_config,
            **hub_config,
            "port": self.port,
        }
        self.robot, self.headsets, self.record = robot, headsets, record
        self.procs: dict[str, subprocess.Popen] = {}
        self._logs: dict[str, Any] = {}

    def start(self, name: str, *args: str) -> None:
        """Start `xrdt ARGS...` as process `name` (its output in out/NAME.log)."""
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        log = self._logs[name] = open(self.out / f"{name}.log", "w")  # noqa: SIM115
        nice = self.client_nice if name != "hub" else 0
        self.procs[name] = subprocess.Popen(
            xrdt_command(*args),
            stdout=log,
            stderr=subprocess.STDOUT,
            env=env,
            preexec_fn=(lambda: os.nice(nice)) if nice else None,
        )

    def __enter__(self) -> TwinProcesses:
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / "hub.yaml").write_text(yaml.safe_dump(self.config))
        rec = ("--record", str(self.record)) if self.record else ()
        try:
            self.start("hub", "serve", "--config", str(self.out / "hub.yaml"), *rec)
            # The clients start beside the hub (their imports overlap its start-up) and retry
            # connecting until it listens.
            wait = ("--wait", "120")
            if self.robot is not None:
                self.start("robot", "sim-robot", "--url", self.url, *wait, *self.robot)
            if self.headsets is not None:
                self.start("headsets", "sim-headset", "--url", self.url, *wait, *self.headsets)
            wait_health(self.port, self.procs["hub"])
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def check(self) -> None:
        """RuntimeError when a process has exited."""
        for name, p in self.procs.items():
            if p.poll() is not None:
                raise RuntimeError(f"{name} exited with code {p.returncode}; see {name}.log")

    def __exit__(self, *exc: object) -> None:
        # The clients first (every one started, by any name), the hub last.
        for name in [*(n for n in self.procs if n != "hub"), "hub"]:
            proc = self.procs.get(name)
            if proc is not None and proc.poll() is None:
                proc.send_signal(signal.SIGINT if name == "hub" else signal.SIGTERM)
        for p in self.procs.values():
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
        for f in self._logs.values():
            f.close()


def hub_status(port: int) -> dict[str, Any]:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/status", timeout=2) as r:
        return dict(json.loads(r.read()))


def live_episode(
    scenario: str,
    peds: int,
    seed: int,
    plan_aware: bool,
    out: Path,
    port: int = 0,
    history: float = 2.0,
    console: Console | None = None,
    strategy: str | None = None,
    whatif: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """One networked episode; its metrics row (as `xrdt bench` rows, plus the hub's counts).

    strategy: the hub's planner follows it (twin/strategies.py); whatif: the what-if settings
    (`WhatIfConfig` fields) of a what-if asked for as the goal goes out, whose prediction for
    the strategy the row holds beside the executed time to the goal (from the what-if's
    snapshot, hub clock)."""
    out.mkdir(parents=True, exist_ok=True)
    spec = load_scenario(scenario)
    trial = spec.sample(seed, peds, plan_aware=plan_aware)
    # Every tick with all K samples (no anytime tick): the row is compared with the in-process
    # episode, which plans so, and the comparison is about the transport.
    hub_cfg: dict[str, Any] = {"scenario": scenario, "seed": seed, "peds": peds,
                               "method": "ha-mppi", "port": port, "anytime": False}  # fmt: skip
    if strategy is not None:
        hub_cfg["strategy"] = strategy
    if whatif is not None:
        hub_cfg["whatif"] = whatif
    t_wall = time.perf_counter()
    robot_args = ["--scenario", scenario, "--seed", str(seed)]
    head_args = [*robot_args, "--people", str(peds), *(["--plan-aware"] if plan_aware else [])]
    # The people start walking once their process has connected; the hub tracks them from their
    # first message, and the goal goes out `history` s after every stream has arrived.
    with TwinProcesses(out, hub_cfg, robot_args, head_args, out / "session.mcap") as tw:
        states: list[dict[str, Any]] = []
        op = Connection(tw.url)
        op.subscribe("/xrdt/state", states.append, queue_length=1000)
        op.advertise("/xrdt/goal", "geometry_msgs/msg/PoseStamped")
        t_ready = time.monotonic()
        while not states or len(states[-1]["people"]) < peds or states[-1]["robot"] is None:
            if time.monotonic() - t_ready > 60:
                raise RuntimeError("the robot and headsets did not reach the hub within 60 s")
            tw.check()
            time.sleep(0.05)
        time.sleep(history)  # the people walk while the twin tracks them, as in the bench
        goal = np.asarray(trial.goal, float)
        q = m.Quaternion.of_yaw(float(goal[2])) if len(goal) > 2 else m.Quaternion()
        t0 = time.time()
        op.publish(
            "/xrdt/goal",
            m.PoseStamped(
                header=m.Header(stamp=m.Time.of(t0)),
                pose=m.Pose(position=m.Vector3(x=float(goal[0]), y=float(goal[1])), orientation=q),
            ).model_dump(exclude_none=True),
        )
        results: list[dict[str, Any]] = []
        if whatif is not None:
            op.subscribe("/xrdt/whatif", results.append)
            op.call("/xrdt/whatif", {})
        r_robot, r_human = 0.5, float(max(w.radius for w in trial.walkers)) if peds else 0.3
        outcome, k = "timeout", 0
        while outcome == "timeout" and time.time() - t0 < spec.max_time:
            time.sleep(0.02)
            for st in states[k:]:
                k += 1
                if m.stamp_of(st) >= t0 and st["robot"] is not None:
                    outcome = _decided(st, goal, r_robot + r_human)
                    if outcome != "timeout":
                        break
        if whatif is not None:  # its answer may come after the episode's end
            t_wait = time.monotonic()
            while not results and time.monotonic() - t_wait < 120:
                tw.check()
                time.sleep(0.05)
        status = hub_status(tw.port)
        op.close()
    row = _row(states, t0, trial, goal, outcome, r_robot, r_human, seed, scenario, peds,
               plan_aware, status, time.perf_counter() - t_wall, out)  # fmt: skip
    if strategy is not None:
        row["strategy"] = strategy
    if whatif is not None:
        row.update(_prediction(results, states, goal, strategy or "", r_robot + r_human, t0))
    return row


def _prediction(
    results: list[dict[str, Any]],
    states: list[dict[str, Any]],
    goal: np.ndarray,
    strategy: str,
    contact: float,
    t0: float,
) -> dict[str, Any]:
    """The what-if's prediction for the strategy and the executed time to the goal from the
    what-if's snapshot (NaN when the robot did not reach it)."""
    if not results:
        return {"whatif": "no answer"}
    res = m.WhatIfResult.model_validate(results[-1])
    t_w = res.header.stamp.to_sec()
    reached = next((m.stamp_of(st) for st in states if m.stamp_of(st) >= t0
                    and st["robot"] is not None and _decided(st, goal, contact) == "goal"),
                   float("nan"))  # fmt: skip
    pick = next((s for s in res.strategies if s.name == strategy), res.strategies[0])
    return {
        "whatif_wall_ms": res.wall_ms,
        "whatif_lag_s": t_w - t0,
        "predicted_ttg_s": pick.time_to_goal.mean,
        "predicted_ttg_ci": [pick.time_to_goal.lo, pick.time_to_goal.hi],
        "predicted_ttg_spread": list(pick.spread),
        "predicted_reached": pick.reached,
        "executed_ttg_s": reached - t_w,
        "ranking": [s.name for s in res.strategies],
    }


def _decided(st: dict[str, Any], goal: np.ndarray, contact: float) -> str:
    """What one twin state says of the episode: "collision" (a person's centre within
    `contact` m of the robot's), "goal" (the robot within 0.3 m of it) or "timeout" (neither)."""
    xy = np.array([st["robot"]["x"], st["robot"]["y"]])
    d = [np.hypot(p["x"] - xy[0], p["y"] - xy[1]) for p in st["people"]]
    if d and min(d) < contact:
        return "collision"
    return "goal" if np.linalg.norm(xy - goal[:2]) < 0.3 else "timeout"


def _row(
    states: list[dict[str, Any]],
    t0: float,
    trial: Any,
    goal: np.ndarray,
    outcome: str,
    r_robot: float,
    r_human: float,
    seed: int,
    scenario: str,
    peds: int,
    plan_aware: bool,
    status: dict[str, Any],
    wall: float,
    out: Path,
) -> dict[str, Any]:
    sel = [st for st in states if m.stamp_of(st) >= t0 and st["robot"] is not None]
    # Until the episode's end (the first state that decided it).
    end = next(
        (i + 1 for i, st in enumerate(sel) if _decided(st, goal, r_robot + r_human) != "timeout"),
        len(sel),
    )
    sel = sel[:end]
    times = np.array([m.stamp_of(st) - t0 for st in sel])
    robot = np.array([[st["robot"]["x"], st["robot"]["y"], st["robot"]["yaw"]] for st in sel])
    people = np.full((len(sel), peds, 2), np.nan)
    for i, st in enumerate(sel):
        for p in st["people"]:
            j = int(p["source"].split("/")[1]) if p["source"].startswith("headset/") else -1
            if 0 <= j < peds:
                people[i, j] = (p["x"], p["y"])
    # A person not yet seen in a state (never, once streaming) keeps their last position.
    for j in range(peds):
        for i in range(1, len(sel)):
            if np.isnan(people[i, j]).any():
                people[i, j] = people[i - 1, j]
    goals = np.array([w.waypoints[-1] for w in trial.walkers]).reshape(-1, 2)
    tr = Trajectories(times, robot, people, r_robot, r_human, goal, outcome, goals)
    try:
        shortest = shortest_free_path(trial.world, robot[0], robot[-1], r_robot)
    except ValueError:
        shortest = None
    row: dict[str, Any] = {
        "method": "ha-mppi-xr" if plan_aware else "ha-mppi",
        "scenario": scenario,
        "peds": peds,
        "seed": seed,
        "transport": "network",
        **episode_metrics(tr, shortest_path=shortest),
        "ticks": status["ticks"],
        "deadline_misses": status["deadline_misses"],
        "holds": status["holds"],
        "tick_ms_p99": status["tick_ms"]["p99"],
        "wall_s": wall,
        "recording": str(out / "session.mcap"),
    }
    (out / "trajectory.json").write_text(
        json.dumps({"times": times.tolist(), "robot": robot.tolist(), "people": people.tolist()})
    )
    return row


def _fmt(v: Any, f: str) -> str:
    try:
        return f.format(v)
    except (ValueError, TypeError):
        return str(v)


def run_live(
    scenario: str,
    peds: int,
    seeds: list[int],
    method: str,
    out: Path,
    compare: bool,
    port: int,
    console: Console,
) -> list[dict[str, Any]]:
    """`xrdt live`: the networked episodes (and the in-process ones of the same seeds)."""
    if method not in ("ha-mppi", "ha-mppi-xr"):
        raise ValueError(f"--method must be ha-mppi or ha-mppi-xr, got {method!r}")
    load_scenario(scenario).sample(seeds[0], peds)  # fails early on a bad name or count
    rows = []
    for seed in seeds:
        console.print(f"seed {seed}: hub + sim robot + {peds} sim headsets on loopback …")
        row = live_episode(scenario, peds, seed, method == "ha-mppi-xr", out / f"seed{seed}", port)
        rows.append(row)
        console.print(
            f"  {row['outcome']} in {row['robot_duration_s']:.2f} s, {row['ticks']} ticks, "
            f"{row['deadline_misses']} deadline misses; recording {row['recording']}"
        )
    if compare:
        from xrdt.experiments.bench import Job, run_job

        for seed in seeds:
            r = run_job(Job(method, scenario, peds, seed))
            r["transport"] = "in process"
            rows.append(r)
    table = Table(title=f"xrdt live — {scenario}, {peds} people, {method}")
    for head in ("seed", "transport", *[h for _, h, _ in METRICS]):
        table.add_column(head, justify="right")
    for r in sorted(rows, key=lambda r: (r["seed"], r["transport"] != "network")):
        table.add_row(str(r["seed"]), r["transport"], *[_fmt(r[k], f) for k, _, f in METRICS])
    for tr in ("network", "in process"):
        sel = [r for r in rows if r["transport"] == tr]
        if len(sel) > 1:
            cells = [
                "all",
                f"{tr} mean ± sd",
                f"{sum(r['outcome'] == 'goal' for r in sel)}/{len(sel)} goal",
            ]
            for k, _, _ in METRICS[1:]:
                v = np.array([float(r[k]) for r in sel], float)
                v = v[np.isfinite(v)]
                cells.append(f"{v.mean():.2f} ± {v.std(ddof=1):.2f}" if len(v) > 1 else "–")
            table.add_row(*cells)
    console.print(table)
    out.mkdir(parents=True, exist_ok=True)
    clean = [{k: v for k, v in r.items() if k != "trajectory"} for r in rows]
    (out / "results.json").write_text(json.dumps(clean, indent=1, default=float))
    console.print(f"wrote {out / 'results.json'}")
    return rows
