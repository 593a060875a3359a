"""Episode metrics: the paper's five plus standard social-navigation measures.

Distances: centre distance d = ‖p_robot − p_person‖; clearance c = d − r_robot − r_person (the
surface gap; negative means contact).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Personal-space bands (HuNavSim): intimate < 0.45 m, personal < 1.2 m, social < 3.6 m (clearance).
INTRUSION_BANDS = (0.45, 1.2, 3.6)


@dataclass
class Trajectories:
    """times (T,), robot (T, 3), people (T, H, 2), radii, robot goal (2,), people's goals (H, 2)."""

    times: np.ndarray
    robot: np.ndarray
    people: np.ndarray
    robot_radius: float
    human_radius: float
    goal: np.ndarray
    outcome: str
    people_goals: np.ndarray | None = None


def path_length(xy: np.ndarray) -> float:
    """Σ ‖x_{k+1} − x_k‖ of a (T, 2) path, m."""
    return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()) if len(xy) > 1 else 0.0


def path_irregularity(xy: np.ndarray, goal: np.ndarray) -> float:
    """Mean |heading − bearing to goal| in rad (Guzzi et al. 2013): 0 for a straight approach."""
    if len(xy) < 2:
        return 0.0
    step = np.diff(xy, axis=0)
    moving = np.linalg.norm(step, axis=1) > 1e-6
    if not moving.any():
        return 0.0
    heading = np.arctan2(step[:, 1], step[:, 0])
    to_goal = goal[None, :2] - xy[:-1]
    bearing = np.arctan2(to_goal[:, 1], to_goal[:, 0])
    diff = np.angle(np.exp(1j * (heading - bearing)))
    return float(np.abs(diff[moving]).mean())


def jerk(xy: np.ndarray, dt: float) -> float:
    """Mean ‖third difference‖ / dt³ of a (T, 2) path, m/s³."""
    if len(xy) < 4:
        return 0.0
    d3 = np.diff(xy, n=3, axis=0) / dt**3
    return float(np.linalg.norm(d3, axis=1).mean())


def time_to_collision(p: np.ndarray, v: np.ndarray, r: float) -> float:
    """Smallest t ≥ 0 with ‖p + v t‖ = r for relative position p (2,) and velocity v (2,) of two
    discs with radius sum r; 0 if they overlap, inf if they never meet."""
    c = float(p @ p) - r * r
    if c <= 0:
        return 0.0
    a = float(v @ v)
    b = float(p @ v)
    disc = b * b - a * c
    if a < 1e-12 or b >= 0 or disc < 0:
        return float("inf")
    return float((-b - np.sqrt(disc)) / a)


def spl(success: bool, shortest: float, taken: float) -> float:
    """Success weighted by path length (Anderson et al. 2018): S · ℓ / max(ℓ, p)."""
    if not success:
        return 0.0
    return float(shortest / max(shortest, taken, 1e-9))


def _waiting_mask(robot: np.ndarray, dt: float, radius: float, after: float) -> np.ndarray:
    """(T−1,) bool: the robot waits during step k (see `waiting_turn`)."""
    xy = robot[:, :2]
    lag = max(1, round(after / dt))
    d = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=-1)  # (T, T)
    k = np.arange(len(robot))
    apart = np.abs(k[:, None] - k[None, :]) >= lag  # |t_j - t_k| >= after
    return ((d < radius) & apart).any(axis=1)[:-1]


def waiting_turn(
    robot: np.ndarray, dt: float, radius: float = 1.0, after: float = 3.0
) -> tuple[float, float]:
    """Cumulative |heading change| (rad) while the robot waits, and the time it waits (s).

    robot (T, 3) states every dt. The robot waits at step k when it is within `radius` m of where
    it is at least `after` s earlier or later: it holds, loiters or circles there instead of
    moving on (a robot driving on faster than radius / after = 0.33 m/s never waits). A robot
    that holds still or backs off turns little while waiting; one that circles turns about 2π
    per loop. Heading jitter (left–right–left) adds up here too: `waiting_sweep` does not."""
    if len(robot) < 2:
        return 0.0, 0.0
    waiting = _waiting_mask(robot, dt, radius, after)
    turn = np.abs(np.angle(np.exp(1j * np.diff(robot[:, 2]))))
    return float(turn[waiting].sum()), float(waiting.sum() * dt)


def waiting_sweep(robot: np.ndarray, dt: float, radius: float = 1.0, after: float = 3.0) -> float:
    """The widest heading range (rad) the robot sweeps within one stretch of waiting (gaps in the
    waiting shorter than `after` bridged): the peak to peak of its unwrapped heading there. A loop
    sweeps 2π, turning to face a side and back its angle, and jitter almost nothing (it cancels,
    unlike in `waiting_turn`)."""
    if len(robot) < 2:
        return 0.0
    waiting = _waiting_mask(robot, dt, radius, after)
    dpsi = np.angle(np.exp(1j * np.diff(robot[:, 2])))
    # Stretches of waiting, with gaps shorter than `after` bridged: the middle of a wide loop can
    # be more than `radius` from where the robot was `after` s before and after.
    idx = np.nonzero(waiting)[0]
    if idx.size == 0:
        return 0.0
    breaks = np.nonzero(np.diff(idx) > max(1, round(after / dt)))[0]
    starts = np.concatenate(([idx[0]], idx[breaks + 1]))
    ends = np.concatenate((idx[breaks], [idx[-1]])) + 1
    best = 0.0
    for k, j in zip(starts, ends, strict=True):
        heading = np.concatenate(([0.0], np.cumsum(dpsi[k:j])))
        best = max(best, float(heading.max() - heading.min()))
    return best


def human_durations(tr: Trajectories, tol: float = 0.3) -> np.ndarray:
    """(H,) time each person needs to reach their final goal, s (nan if they do not)."""
    H = tr.people.shape[1]
    out = np.full(H, np.nan)
    if tr.people_goals is None:
        return out
    for h in range(H):
        d = np.linalg.norm(tr.people[:, h] - tr.people_goals[h], axis=1)
        hit = np.nonzero(d < tol)[0]
        if hit.size:
            out[h] = tr.times[hit[0]] - tr.times[0]
    return out


def episode_metrics(tr: Trajectories, shortest_path: float | None = None) -> dict[str, float | str]:
    """All metrics of one episode (see the module docstring for the distance definitions).

    robot_duration_s: time to the goal (or the episode's end); robot_speed_mps: path length /
    duration; human_duration_s / human_speed_mps: means over people of their time to their goal
    (nan if none arrives) and of their mean speed while moving; min_distance_m (centres) and
    min_clearance_m (surfaces); collision/success/timeout (exclusive); path length and
    irregularity; jerk; minimum time to collision; shares of time with the nearest person's
    clearance inside each intrusion band; SPL. With `shortest_path` (the shortest collision-free
    path, m; `geometry.shortest_free_path`) also path_ratio = path length / shortest path, and SPL
    uses it (otherwise the straight-line distance). waiting_turn_rad / waiting_s: the turning
    while waiting and the waiting time (`waiting_turn`); waiting_sweep_rad: the widest heading
    range swept in one wait (`waiting_sweep`; a loop is 2π).
    """
    dt = float(np.median(np.diff(tr.times))) if len(tr.times) > 1 else 0.1
    xy = tr.robot[:, :2]
    duration = float(tr.times[-1] - tr.times[0])
    length = path_length(xy)
    out: dict[str, float | str] = {
        "outcome": tr.outcome,
        "success": float(tr.outcome == "goal"),
        "collision": float(tr.outcome == "collision"),
        "timeout": float(tr.outcome == "timeout"),
        "robot_duration_s": duration,
        "robot_speed_mps": length / max(duration, 1e-9),
        "path_length_m": length,
        "path_irregularity_rad": path_irregularity(xy, tr.goal),
        "jerk_mps3": jerk(xy, dt),
    }
    out["waiting_turn_rad"], out["waiting_s"] = waiting_turn(tr.robot, dt)
    out["waiting_sweep_rad"] = waiting_sweep(tr.robot, dt)
    shortest = (
        shortest_path if shortest_path is not None else float(np.linalg.norm(tr.goal[:2] - xy[0]))
    )
    out["spl"] = spl(tr.outcome == "goal", shortest, length)
    out["shortest_path_m"] = shortest
    out["path_ratio"] = length / max(shortest, 1e-9)
    H = tr.people.shape[1]
    if H == 0:
        out.update(
            min_distance_m=float("inf"),
            min_clearance_m=float("inf"),
            min_ttc_s=float("inf"),
            human_duration_s=float("nan"),
            human_speed_mps=float("nan"),
        )
        for band in INTRUSION_BANDS:
            out[f"intrusion_{band}_share"] = 0.0
        return out
    d = np.linalg.norm(tr.people - xy[:, None, :], axis=-1)  # (T, H)
    clearance = d - tr.robot_radius - tr.human_radius
    out["min_distance_m"] = float(d.min())
    out["min_clearance_m"] = float(clearance.min())
    nearest = clearance.min(axis=1)
    for band in INTRUSION_BANDS:
        out[f"intrusion_{band}_share"] = float((nearest < band).mean())
    v_robot = np.gradient(xy, dt, axis=0)
    v_people = np.gradient(tr.people, dt, axis=0)
    ttc = min(
        time_to_collision(
            xy[k] - tr.people[k, h], v_robot[k] - v_people[k, h], tr.robot_radius + tr.human_radius
        )
        for k in range(len(xy))
        for h in range(H)
    )
    out["min_ttc_s"] = ttc
    hd = human_durations(tr)
    out["human_duration_s"] = float(np.nanmean(hd)) if np.isfinite(hd).any() else float("nan")
    speeds = np.linalg.norm(v_people, axis=-1)  # (T, H)
    moving = speeds > 0.1
    per = [float(speeds[moving[:, h], h].mean()) for h in range(H) if moving[:, h].any()]
    out["human_speed_mps"] = float(np.mean(per)) if per else float("nan")
    return out
