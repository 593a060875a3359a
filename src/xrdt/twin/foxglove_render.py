"""A static render of a hub recording's Foxglove view (`xrdt foxglove-render`): the
`/xrdt/scene` SceneUpdate nearest a time, drawn from above, beside the `/xrdt/metrics` series the
layout plots. It reads what Foxglove would read from the file (its protobuf schemas, decoded by
`foxglove-schemas-protobuf`), for a look at a recording where Foxglove's app is not at hand."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from xrdt.twin.foxglove_view import METRICS, SCENE


def read_view(path: str | Path) -> tuple[list[tuple[float, Any]], list[dict[str, Any]]]:
    """The recording's scenes [(t, SceneUpdate)] and metrics [dict], in time order."""
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
    from mcap.reader import make_reader

    scenes: list[tuple[float, Any]] = []
    metrics: list[dict[str, Any]] = []
    if not Path(path).is_file():
        raise ValueError(f"recording not found: {path}")
    try:
        with open(path, "rb") as f:
            for schema, channel, msg in make_reader(f).iter_messages(topics=[SCENE, METRICS]):
                if channel.topic == SCENE and schema and schema.name == "foxglove.SceneUpdate":
                    s = SceneUpdate()
                    s.ParseFromString(msg.data)
                    scenes.append((msg.log_time / 1e9, s))
                elif channel.topic == METRICS:
                    metrics.append(json.loads(msg.data))
    except Exception as exc:  # mcap and protobuf raise their own types for damaged files
        if not scenes:
            raise ValueError(f"{path} is not a readable MCAP recording: {exc}") from None
        # a truncated tail (a killed hub): what was read before it is drawn
    if not scenes:
        raise ValueError(f"{path} holds no {SCENE} messages (was it recorded by xrdt serve?)")
    return scenes, metrics


def _rgba(c: Any) -> tuple[float, float, float, float]:
    return (c.r, c.g, c.b, c.a)


def render(path: str | Path, out: str | Path, at: float | None = None) -> Path:
    """Write a PNG of the scene `at` s after the recording's first scene (None: the middle)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    scenes, metrics = read_view(path)
    t0 = scenes[0][0]
    want = t0 + (at if at is not None else 0.5 * (scenes[-1][0] - t0))
    t, scene = min(scenes, key=lambda s: abs(s[0] - want))
    fig = plt.figure(figsize=(13, 5.4), dpi=110)
    ax = fig.add_axes((0.06, 0.5, 0.9, 0.42))
    for ent in scene.entities:
        for ln in ent.lines:
            pts = np.array([[p.x, p.y, p.z] for p in ln.points])
            if not len(pts):
                continue
            if ln.type == 1:  # LINE_LOOP
                pts = np.vstack([pts, pts[:1]])
            if ln.type == 2:  # LINE_LIST: pairs
                for a, b in zip(pts[::2], pts[1::2], strict=False):
                    ax.plot([a[0], b[0]], [a[1], b[1]], color=_rgba(ln.color), lw=0.6)
                continue
            if ent.id == "world" and pts[0, 2] > 0.5:
                continue  # the top edges of the walls: the same outline from above
            ax.plot(pts[:, 0], pts[:, 1], color=_rgba(ln.color), lw=max(0.6, 40 * ln.thickness))
        for cyl in ent.cylinders:
            p = cyl.pose.position
            ax.add_patch(Circle((p.x, p.y), cyl.size.x / 2, color=_rgba(cyl.color), zorder=3))
        for txt in ent.texts:
            p = txt.pose.position
            ax.text(p.x, p.y + 0.6, txt.text, ha="center", fontsize=9, zorder=4)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, map)")
    ax.set_ylabel("y (m, map)")
    ax.set_title(f"/xrdt/scene at t = {t - t0:.1f} s (foxglove.SceneUpdate from {Path(path).name})")
    ax.grid(alpha=0.3)
    if metrics:
        tm = np.array([m["t"] for m in metrics]) - t0
        rows = [("risk_max", "max P(collision)", "#d62728"), ("v", "v (m/s)", "#1f77b4"),
                ("min_distance", "nearest person (m)", "#ff7f0e")]  # fmt: skip
        for i, (key, label, color) in enumerate(rows):
            a = fig.add_axes((0.06 + i * 0.32, 0.1, 0.26, 0.27))
            y = np.array([m[key] for m in metrics], float)
            if key == "min_distance":
                y = np.where(y < 0, np.nan, y)
            a.plot(tm, y, color=color, lw=1.2)
            a.axvline(t - t0, color="k", lw=0.8, ls="--")
            a.set_title(f"{METRICS}.{key}", fontsize=9)
            a.set_ylabel(label, fontsize=8)
            a.tick_params(labelsize=7)
            a.grid(alpha=0.3)
            a.set_xlabel("t (s)", fontsize=8)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out
