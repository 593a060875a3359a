"""`xrdt bench`: jobs, progress, results, figures (the orchestration around sim/bench.py)."""

from __future__ import annotations

import platform
import time
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn
from rich.table import Table

from xrdt.experiments.bench import (
    BENCH_METHODS,
    LABELS,
    METHODS,
    PAPER_METRICS,
    Job,
    run_jobs,
    write_results,
)
from xrdt.experiments.config import EpisodeConfig
from xrdt.experiments.executors import close, make_executor
from xrdt.experiments.predictors import LIVE_PREDICTORS
from xrdt.planning.config import MPPIConfig
from xrdt.robot import ROBOTS
from xrdt.sim.crowds import CROWDS
from xrdt.sim.scenario import load_scenario


def progress_bar(console: Console) -> Progress:
    """The progress bar of trial runs (bench, sweeps, calibration)."""
    return Progress(
        "[progress.description]{task.description}",
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
    )


def check_output_folder(out: Path) -> None:
    """Raise ValueError unless `out` is (or can be made) a writable folder."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".xrdt-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise ValueError(f"--out {out} is not writable: {exc.strerror or exc}") from exc


def run_benchmark(
    *,
    scenario: str,
    peds: list[int],
    trials: int,
    methods: list[str],
    out: Path,
    human_model: str = "social_force",
    workers: int = 0,
    seed: int = 0,
    animations: bool = True,
    console: Console | None = None,
    predictor: str = "kf",
    atlas_run: Path | None = None,
    samples: int = 1024,
    episode: EpisodeConfig | None = None,
    planner: dict[str, Any] | None = None,
    robot: str = "husky",
    executor: str = "local",
    address: str | None = None,
) -> dict[str, Any]:
    """Run every (pedestrian count, trial, method) of `scenario` on `executor` (a name of
    `experiments.executors.EXECUTORS`; `address`: a Ray cluster's) and write results.json,
    table.md and the figures into `out`; returns the summary."""
    console = console or Console()
    check_output_folder(out)  # before any trial runs
    if workers < 0:
        raise ValueError(f"--workers must be 0 (one per core) or a positive count, got {workers}")
    if address and executor != "ray":
        raise ValueError("--address applies to --executor ray only")
    spec = load_scenario(scenario)  # fails early on a bad name or file
    chosen = list(METHODS) if methods in (["all"], ("all",)) else methods
    for m in chosen:
        BENCH_METHODS.check(m)
    for n in peds:
        for k in range(trials):
            spec.sample(seed + k, n)  # the pedestrian count, and every trial's geometry
    CROWDS.check(human_model)
    LIVE_PREDICTORS.get(predictor).check(atlas_run)  # fails early on a bad name or model run
    ROBOTS.check(robot)
    planner = dict(planner or {})
    MPPIConfig.model_validate(planner)  # fails early on bad planner settings
    run_arg = None if atlas_run is None else str(atlas_run)
    jobs = [
        Job(
            m,
            scenario,
            n,
            seed + k,
            human_model,
            keep_trajectory=True,
            predictor=predictor,
            atlas_run=run_arg,
            samples=samples,
            episode=episode or EpisodeConfig(),
            planner=planner,
            robot=robot,
        )
        for n in peds
        for k in range(trials)
        for m in chosen
    ]
    ex = make_executor(executor, workers, address)
    t0 = time.perf_counter()
    with progress_bar(console) as prog:
        task = prog.add_task(
            f"{len(jobs)} trials, {ex.workers} at a time ({ex.name})", total=len(jobs)
        )
        try:
            rows = run_jobs(jobs, ex, lambda i, n: prog.update(task, completed=i))
        finally:
            close(ex)
    wall = time.perf_counter() - t0
    rows.sort(key=lambda r: (r["peds"], METHODS.index(r["method"]), r["seed"]))
    meta = {
        "scenario": scenario,
        "peds": peds,
        "trials": trials,
        "methods": chosen,
        "human_model": human_model,
        "predictor": predictor,
        "atlas_run": run_arg,
        "workers": ex.workers,
        "executor": executor,
        "samples": samples,
        "episode": (episode or EpisodeConfig()).model_dump(),
        "planner": planner,
        "robot": robot,
        "first_seed": seed,
        "wall_time_s": wall,
        "python": platform.python_version(),
        "platform": platform.platform(),
    }
    summary = write_results(out, rows, meta)
    from xrdt.viz.bench import box_plots, overlaid_paths
    from xrdt.viz.episode import animation

    figs = [box_plots(rows, out)]
    world = spec.sample(seed).world
    for n in peds:
        trajs = {
            m: [r["trajectory"] for r in rows if r["method"] == m and r["peds"] == n]
            for m in chosen
        }
        figs.append(overlaid_paths(trajs, world, out, n))
    if animations:
        n = max(peds)
        for m in chosen:
            r = next(r for r in rows if r["method"] == m and r["peds"] == n and r["seed"] == seed)
            figs.append(
                animation(
                    r["trajectory"],
                    spec.sample(seed, n).world,
                    out / f"{m}_{n}ped.gif",
                    f"{LABELS[m]}, {scenario}, {n} ped., seed {seed}: {r['outcome']}",
                )
            )
    suffix = f" ({predictor.replace('atlas', 'ATLAS')})" if predictor.startswith("atlas") else ""
    table = Table(
        title=f"xrdt bench — {scenario}, {trials} trials, {human_model} (robot duration and "
        "speed over successful trials)"
    )
    for head in ("peds", "method", "succ/coll/time", "n ok"):
        table.add_column(head, overflow="fold")
    short = ("robot dur. (s)", "robot v (m/s)", "human dur. (s)", "human v (m/s)", "min dist (m)")
    for lab in short:
        table.add_column(lab, justify="right", overflow="fold")
    for pk, block in summary.items():
        for m, e in block.items():
            table.add_row(
                pk,
                LABELS[m] + (suffix if m.startswith("ha-mppi") else ""),
                f"{e['success_rate']:.2f}/{e['collision_rate']:.2f}/{e['timeout_rate']:.2f}",
                f"{e['successes']}/{e['trials']}",
                *[
                    "–" if e[k]["n"] == 0 else f"{e[k]['mean']:.2f} ± {e[k]['std']:.2f}"
                    for k, _ in PAPER_METRICS
                ],
            )
    console.print(table)
    console.print(f"wall time: {wall:.1f} s for {len(jobs)} trials")
    console.print(f"wrote {out / 'results.json'}, {out / 'table.md'}")
    for f in figs:
        console.print(f"figure: {f}")
    return summary
