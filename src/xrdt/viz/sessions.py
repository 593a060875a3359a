"""Figures of recorded or synthetic sessions."""

from __future__ import annotations

from itertools import pairwise
from pathlib import Path

import numpy as np

from xrdt.viz import subplots


def synth_figure(session_path: Path, path: Path, frame: int | None = None) -> Path:
    """One egocentric frame (segmentation, keypoints, gaze point) and the session's top-down
    path with gaze rays."""
    from matplotlib.colors import ListedColormap

    from xrdt.data.recording import read_session

    s = read_session(session_path)
    poses = s.messages["/headset/pose"]
    gazes = s.messages["/headset/gaze"]
    kps = s.messages["/headset/keypoints"]
    if frame is None:  # the frame with the most visible keypoints
        counts = [sum(int((np.asarray(q.scores) > 0).sum()) for q in m.people) for m in kps]
        frame = int(np.argmax(counts))
    seg = s.frames["/headset/segmentation"][frame].data
    intr = s.messages["/headset/intrinsics"][0]
    fig, (a, b) = subplots(1, 2, figsize=(12, 4), gridspec_kw={"width_ratios": [1, 1.6]})
    cmap = ListedColormap(["#9c8f7a", "#5a5a5a", "#8b4513", "#e07b39", "#2e8b57", "#cfe3f2"])
    a.imshow(seg, cmap=cmap, vmin=-0.5, vmax=5.5, interpolation="nearest")
    for person in kps[frame].people:
        uv = np.asarray(person.keypoints)
        ok = np.asarray(person.scores) > 0
        a.plot(uv[ok, 0], uv[ok, 1], "o", ms=3, color="yellow", mec="k", mew=0.4)
    g = gazes[frame]
    if g.valid and 0 <= g.u < seg.shape[1] and 0 <= g.v < seg.shape[0]:
        a.plot(g.u, g.v, "+", ms=14, mew=2.5, color="red")
    a.set_title(
        f"egocentric frame {frame}: floor / wall / obstacle / person / ceiling, "
        "keypoints (yellow), gaze (red +)",
        fontsize=7,
    )
    a.axis("off")
    xy = np.array([[p.x, p.y] for p in poses])
    t = np.array([p.stamp for p in poses])
    cuts = np.concatenate([[0], np.nonzero(np.diff(t) > 0.5)[0] + 1, [len(xy)]])
    walks = [(int(a), int(b)) for a, b in pairwise(cuts)]

    def turning(w: tuple[int, int]) -> float:
        st = np.diff(xy[w[0] : w[1]], axis=0)
        h = np.unwrap(np.arctan2(st[:, 1], st[:, 0])) if len(st) > 1 else np.zeros(1)
        return float(np.abs(h[-1] - h[0]))

    begin, end = max(walks, key=turning)  # the walk that turns most shows the gaze lead best
    head = np.array([p.yaw for p in poses])
    gyaw = head + np.arctan((intr.cx - np.array([q.u for q in gazes])) / intr.fx)
    b.plot(xy[begin:end, 0], xy[begin:end, 1], "-", color="k", lw=1.5, label="wearer's path")
    for k in range(begin, end, 5):
        if gazes[k].valid:
            b.plot(
                [xy[k, 0], xy[k, 0] + 1.5 * np.cos(gyaw[k])],
                [xy[k, 1], xy[k, 1] + 1.5 * np.sin(gyaw[k])],
                "-",
                color="red",
                lw=0.6,
                alpha=0.7,
            )
    b.plot([], [], "-", color="red", lw=0.6, label="gaze rays (every 0.5 s)")
    b.set_aspect("equal")
    b.legend(fontsize=7, loc="upper right")
    b.set_title("the session's most turning walk, top-down, with gaze rays", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path
