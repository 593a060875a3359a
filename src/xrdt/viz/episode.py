"""Episode figures: the top-down snapshot figure and the animation."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.patches import Circle, Ellipse, Polygon
from PIL import Image

from xrdt.geometry import World
from xrdt.sim.episode import EpisodeResult
from xrdt.viz import subplots
from xrdt.viz.world import draw_world


def _cov_ellipse(mean: np.ndarray, cov: np.ndarray, nstd: float, **kw: object) -> Ellipse:
    vals, vecs = np.linalg.eigh(cov)
    vals = np.clip(vals, 0, None)
    angle = np.degrees(np.arctan2(vecs[1, 1], vecs[0, 1]))
    w, h = 2 * nstd * np.sqrt(vals[1]), 2 * nstd * np.sqrt(vals[0])
    return Ellipse(tuple(mean), w, h, angle=angle, **kw)


def plot_episode(result: EpisodeResult, path: str | Path, title: str = "") -> Path:
    """Top-down figure: walls, robot path, sampled rollouts and people's predictions (2σ) at the
    snapshot instants, people's paths. One panel per snapshot. Returns the written path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    snaps = result.snapshots or []
    n = max(1, len(snaps))
    fig, axes = subplots(n, 1, figsize=(11, 2.3 * n + 0.6), squeeze=False)
    colors = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
    world = result.world
    xs = np.concatenate([result.robot[:, 0], result.people[..., 0].ravel(), [result.goal[0]]])
    if world is not None and world.polygons:
        xmin, ymin, xmax, ymax = world.bounds()
    else:
        xmin, xmax = float(xs.min()) - 1, float(xs.max()) + 1
        ymin, ymax = -2.0, 2.0
    for idx in range(n):
        ax = axes[idx, 0]
        snap = snaps[idx] if snaps else None
        if world is not None:
            for poly in world.polygons:
                ax.add_patch(Polygon(poly, closed=True, color="0.35", zorder=1))
        ax.plot(
            result.robot[:, 0],
            result.robot[:, 1],
            "-",
            color="k",
            lw=1.2,
            zorder=3,
            label="robot path",
        )
        for j in range(result.people.shape[1]):
            ax.plot(
                result.people[:, j, 0],
                result.people[:, j, 1],
                "--",
                color=colors[(j + 1) % 10],
                lw=1.0,
                zorder=2,
                label=f"person {j} path",
            )
        ax.plot(*result.goal[:2], marker="*", color="gold", ms=14, mec="k", zorder=5, label="goal")
        if snap is not None:
            for roll in snap.rollouts:
                ax.plot(roll[:, 0], roll[:, 1], "-", color="tab:blue", lw=0.4, alpha=0.35, zorder=2)
            ax.plot(
                snap.trajectory[:, 0],
                snap.trajectory[:, 1],
                "-",
                color="tab:green",
                lw=2.0,
                zorder=4,
                label="nominal plan",
            )
            ax.add_patch(
                Circle(
                    tuple(snap.state[:2]),
                    result.robot_radius,
                    fill=False,
                    color="k",
                    lw=1.5,
                    zorder=5,
                )
            )
            k = np.searchsorted(result.times, snap.time - 1e-9)
            for j in range(snap.pred_mean.shape[0]):
                c = colors[(j + 1) % 10]
                m = snap.pred_mean[j]
                ax.plot(m[:, 0], m[:, 1], ".", color=c, ms=2.5, zorder=4)
                if k < len(result.people):
                    ax.add_patch(
                        Circle(
                            tuple(result.people[k, j]),
                            result.human_radius,
                            color=c,
                            alpha=0.6,
                            zorder=5,
                        )
                    )
                if snap.pred_cov is not None:
                    for t in range(4, m.shape[0], 9):
                        ax.add_patch(
                            _cov_ellipse(
                                m[t],
                                snap.pred_cov[j, t],
                                2.0,
                                fill=False,
                                color=c,
                                lw=0.8,
                                alpha=0.8,
                                zorder=4,
                            )
                        )
            ax.set_title(f"t = {snap.time:.1f} s", fontsize=9, loc="left")
        ax.set_xlim(xmin, xmax)
        ax.set_ylim(ymin - 0.2, ymax + 0.2)
        ax.set_aspect("equal")
        ax.set_ylabel("y [m]")
        if idx == 0:
            ax.legend(loc="upper right", fontsize=6, ncols=3)
    axes[-1, 0].set_xlabel("x [m]")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    return path


def animation(
    tr: dict[str, Any],
    world: World,
    path: Path,
    title: str,
    robot_radius: float = 0.5,
    human_radius: float = 0.3,
    stride: int = 2,
) -> Path:
    """GIF of one trial (every `stride`-th frame at 10 Hz)."""
    t = np.asarray(tr["times"])
    robot = np.asarray(tr["robot"])
    people = np.asarray(tr["people"])
    fig, ax = subplots(figsize=(8, 2.2))
    draw_world(ax, world)
    ax.set_title(title, fontsize=9, loc="left")
    (trail,) = ax.plot([], [], "-", color="k", lw=1)
    body = Circle((0, 0), robot_radius, fill=False, color="k", lw=1.5)
    ax.add_patch(body)
    heads = [
        Circle((0, 0), human_radius, color="tab:orange", alpha=0.7) for _ in range(people.shape[1])
    ]
    for c in heads:
        ax.add_patch(c)
    label = ax.text(0.01, 0.05, "", transform=ax.transAxes, fontsize=8)

    def draw(k: int) -> list[Any]:
        trail.set_data(robot[: k + 1, 0], robot[: k + 1, 1])
        body.center = (robot[k, 0], robot[k, 1])
        for h, c in enumerate(heads):
            c.center = (people[k, h, 0], people[k, h, 1])
        label.set_text(f"t = {t[k]:.1f} s")
        return [trail, body, *heads, label]

    # Blitting (matplotlib's documented recipe): the walls, axes and tick labels are rendered
    # once and only the moving artists per frame. `FuncAnimation.save` redraws the whole figure
    # for every frame, which took ~0.1 s a frame, mostly its text.
    moving = draw(0)
    for a in moving:
        a.set_animated(True)
    fig.set_dpi(70)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    size = canvas.get_width_height()
    frames = []
    for k in range(0, len(t), stride):
        canvas.restore_region(background)
        for a in draw(k):
            ax.draw_artist(a)
        rgba = bytes(canvas.buffer_rgba())
        frames.append(Image.frombuffer("RGBA", size, rgba, "raw", "RGBA", 0, 1))
    frames[0].save(
        path,
        save_all=True,
        append_images=frames[1:],
        duration=int(1000 / max(1, round(10 / stride))),
        loop=0,
    )
    return path
