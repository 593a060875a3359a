"""The `xrdt` command line (typer). Argument handling only; the work lives in the package."""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import typer
from rich.console import Console
from rich.table import Table

from xrdt import __version__

# Registries with lazy entries: every command's help lists their choices without importing the
# parts (torch, scipy); each command imports what it needs when it runs.
from xrdt.catalog import (
    BENCH_METHODS,
    CROWDS,
    EXECUTORS,
    LIVE_PREDICTORS,
    PLANNERS,
    PREDICTORS,
    ROBOTS,
)

app = typer.Typer(
    help="xrdt: safe, human-aware robot navigation with an extended-reality digital twin.",
    no_args_is_help=True,
    add_completion=False,
    # Plain help text: rich markup would read "[default: ...]" or "[-0.5, 1]" as a tag and
    # drop it ("Port of the WebSocket and HTTP .").
    rich_markup_mode=None,
)
console = Console()
# What a user can cause (bad arguments, files or data): one red line and exit code 2. Anything
# else is a bug and keeps its traceback.
USER_ERRORS = (ValueError, FileNotFoundError, ImportError, KeyError)


def clean_errors(func: Callable[..., Any]) -> Callable[..., Any]:
    """Decorator of every command: USER_ERRORS become `error: ...` and exit code 2."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except USER_ERRORS as exc:
            msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
            console.print(f"[red]error:[/red] {msg}")
            raise typer.Exit(code=2) from exc

    return wrapper


def _version(value: bool) -> None:
    if value:
        console.print(f"xrdt {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    """xrdt command line."""


@app.command()
@clean_errors
def demo(
    out: Path = typer.Option(Path("out"), help="Output folder for the figure and metrics."),
    method: str = typer.Option("ha-mppi", help=f"Planner: {PLANNERS.describe()}."),
    seed: int = typer.Option(0, help="Random seed of the planner."),
    samples: int = typer.Option(1024, min=2, help="MPPI samples K."),
    device: str = typer.Option("cpu", help="Torch device: cpu or cuda."),
    scenario: str = typer.Option("corridor", help="Shipped scenario name or a scenario file."),
    peds: int = typer.Option(2, min=0, help="Pedestrians."),
    plan_aware: bool = typer.Option(True, help="People see the robot's plan (w/ XR-DT)."),
    human_model: str = typer.Option("social_force", help=f"{CROWDS.describe()}."),
    robot: str = typer.Option("husky", help=f"Robot preset: {ROBOTS.describe()}."),
    predictor: str = typer.Option(
        "kf", help=f"The planner's predictor: {LIVE_PREDICTORS.describe()}."
    ),
    atlas_run: Path | None = typer.Option(
        None,
        help="Trained ATLAS run folder (xrdt train). Default: the shipped model where the "
        "predictor needs one.",
    ),
    animate: bool = typer.Option(True, help="Also write demo.gif."),
    seeds: int = typer.Option(
        10, min=1, help="Seeds to run (median and range are reported; the figure is the first)."
    ),
    workers: int = typer.Option(0, min=0, help="Processes for the seeds (0: one per core)."),
    config: Path | None = typer.Option(
        None,
        help="A demo file (e.g. configs/demo.yaml) with any of these settings, MPPI planner "
        "settings and the episode's physics and noise; it replaces the options above (--out and "
        "--workers still apply). Default: none, the options above.",
    ),
) -> None:
    """Closed-loop corridor run: HA-MPPI passes two people who see its plan (w/ XR-DT), over
    several seeds (one run is an anecdote: the closed loop amplifies floating-point
    differences between CPUs and thread counts)."""
    from xrdt.experiments.config import DemoConfig, load_demo
    from xrdt.experiments.demo import DISTRIBUTION_METRICS, run_demo

    if config is not None:
        cfg = load_demo(config)
    else:
        cfg = DemoConfig(
            method=method,
            seed=seed,
            samples=samples,
            device=device,
            scenario=scenario,
            peds=peds,
            plan_aware=plan_aware,
            human_model=human_model,
            robot=robot,
            predictor=predictor,
            atlas_run=atlas_run,
            animate=animate,
            seeds=seeds,
        )
    method, seed = cfg.method, cfg.seed
    _, summary = run_demo(out, cfg, workers=workers)
    table = Table(title=f"xrdt demo — {method}, seed {seed} (the figure)")
    table.add_column("metric")
    table.add_column("value", justify="right")
    rows = [
        ("outcome", str(summary["outcome"])),
        ("robot duration (s)", f"{summary['robot_duration_s']:.1f}"),
        ("robot speed (m/s)", f"{summary['robot_speed_mps']:.2f}"),
        ("min distance (centres) (m)", f"{summary['min_distance_m']:.2f}"),
        ("min clearance (surfaces) (m)", f"{summary['min_clearance_m']:.2f}"),
        ("turning while waiting (rad)", f"{summary['waiting_turn_rad']:.2f}"),
        ("heading swept in one wait (rad)", f"{summary['waiting_sweep_rad']:.2f}"),
        ("planner step, median (ms)", f"{summary['plan_ms_median']:.2f}"),
    ]
    for k, v in rows:
        table.add_row(k, v)
    console.print(table)
    dist = summary.get("distribution")
    if isinstance(dist, dict):
        labels = {
            "robot_duration_s": "robot duration (s)",
            "robot_speed_mps": "robot speed (m/s)",
            "human_duration_s": "human duration (s)",
            "min_distance_m": "min distance (centres) (m)",
            "min_clearance_m": "min clearance (surfaces) (m)",
            "waiting_turn_rad": "turning while waiting (rad)",
            "waiting_sweep_rad": "heading swept in one wait (rad)",
            "plan_ms_median": "planner step, median (ms)",
        }
        d = Table(title=f"over {len(dist['seeds'])} seeds ({seed}–{seed + len(dist['seeds']) - 1})")
        for col in ("metric", "median", "min", "max"):
            d.add_column(col, justify="left" if col == "metric" else "right")
        d.add_row("outcomes", ", ".join(f"{k} {v}" for k, v in dist["outcomes"].items()), "", "")
        for key in DISTRIBUTION_METRICS:
            m = dist[key]
            d.add_row(labels[key], *(f"{m[q]:.2f}" for q in ("median", "min", "max")))
        console.print(d)
    console.print(f"figure: {summary['figure']}")
    if "animation" in summary:
        console.print(f"animation: {summary['animation']}")
    console.print(f"metrics: {Path(out) / 'demo.json'}")


@app.command(context_settings={"allow_extra_args": True, "ignore_unknown_options": False})
@clean_errors
def bench(
    ctx: typer.Context,
    scenario: str = typer.Option("corridor", help="Shipped scenario name or a scenario file."),
    peds: list[int] = typer.Option([1, 2], help="Pedestrian counts (repeat the option or list)."),
    trials: int = typer.Option(30, min=1, help="Trials per (method, pedestrian count)."),
    methods: list[str] = typer.Option(["all"], help=f"{BENCH_METHODS.describe()}; or all."),
    out: Path = typer.Option(Path("out/bench"), help="Output folder."),
    human_model: str = typer.Option("social_force", help=f"{CROWDS.describe()}."),
    robot: str = typer.Option("husky", help=f"Robot preset: {ROBOTS.describe()}."),
    workers: int = typer.Option(
        0, min=0, help="Trials at a time (0: one per core, or every CPU of a Ray cluster)."
    ),
    executor: str = typer.Option("local", help=f"Where trials run: {EXECUTORS.describe()}."),
    address: str | None = typer.Option(
        None, help="Ray cluster address HOST:PORT for --executor ray (default: a local Ray)."
    ),
    seed: int = typer.Option(0, help="First trial seed."),
    animations: bool = typer.Option(True, help="Write one GIF per method."),
    predictor: str = typer.Option("kf", help=f"HA-MPPI's predictor: {LIVE_PREDICTORS.describe()}."),
    atlas_run: Path | None = typer.Option(
        None,
        help="Trained ATLAS run folder (xrdt train). Default: the shipped model where the "
        "predictor needs one.",
    ),
    config: Path | None = typer.Option(
        None,
        help="An experiment file (e.g. configs/bench_table2.yaml): scenario, peds, trials, "
        "methods, human model, predictor, seed, samples, MPPI planner settings and the "
        "episode's physics and noise; it replaces those options (--out, --workers and "
        "--animations still apply). Default: none, the options.",
    ),
) -> None:
    """Closed-loop benchmark: every method over the same seeded trials; writes results.json,
    table.md, box plots, overlaid paths and one animation per method.

    `--peds 1 2 --methods vanilla ha-mppi` works as well as repeating the options."""
    from xrdt.experiments.benchrun import run_benchmark

    METHODS = BENCH_METHODS.names()

    # Click options take one value each; values after the first (`--peds 1 2`) arrive as extra
    # arguments: integers are pedestrian counts, method names are methods.
    peds, methods = list(peds), list(methods)
    for extra in ctx.args:
        if extra.isdigit():
            peds.append(int(extra))
        elif extra in (*METHODS, "all"):
            methods.append(extra)
        else:
            console.print(f"[red]error:[/red] unexpected argument {extra!r}")
            raise typer.Exit(code=2)
    if len(methods) > 1 and "all" in methods:
        methods = [m for m in methods if m != "all"]
    peds = sorted(set(peds))
    samples, episode, planner = 1024, None, None
    if config is not None:
        from xrdt.experiments.config import load_experiment

        exp = load_experiment(config)
        scenario, peds, trials, methods = (
            exp.scenario,
            sorted(set(exp.peds)),
            exp.trials,
            exp.methods,
        )
        human_model, predictor, atlas_run, seed = (
            exp.human_model,
            exp.predictor,
            exp.atlas_run,
            exp.seed,
        )
        samples, episode, planner, robot = exp.samples, exp.episode, exp.planner, exp.robot

    run_benchmark(
        scenario=scenario,
        peds=peds,
        trials=trials,
        methods=methods,
        out=out,
        human_model=human_model,
        workers=workers,
        seed=seed,
        animations=animations,
        console=console,
        predictor=predictor,
        atlas_run=atlas_run,
        samples=samples,
        episode=episode,
        planner=planner,
        robot=robot,
        executor=executor,
        address=address,
    )


@app.command()
@clean_errors
def sweep(
    file: Path = typer.Argument(
        ..., help="Sweep file (YAML, TOML or JSON), e.g. configs/sweep_example.yaml."
    ),
    out: Path = typer.Option(Path("out/sweep"), help="Output folder (cells/ hold finished cells)."),
    workers: int = typer.Option(
        0, min=0, help="Trials at a time (0: one per core, or every CPU of a Ray cluster)."
    ),
    executor: str = typer.Option("local", help=f"Where trials run: {EXECUTORS.describe()}."),
    address: str | None = typer.Option(
        None, help="Ray cluster address HOST:PORT for --executor ray (default: a local Ray)."
    ),
) -> None:
    """A resumable grid of closed-loop trials (scenario × method × human model × peds × σ × K ×
    predictor); finished cells are skipped on restart. Writes results.json and table.md."""
    from xrdt.experiments.sweeps import load_sweep, sweep_outputs

    cfg = load_sweep(file)
    with _trial_progress() as (ex_progress, make):
        ex = make(executor, workers, address)
        result = sweep_outputs(cfg, out, ex, ex_progress, _cell_log)
    table = Table(title=f"xrdt sweep — {file}")
    for col in (
        "cell",
        "trials",
        "succ/coll/time",
        "robot dur. (s)",
        "human dur. (s)",
        "trial (s)",
    ):
        table.add_column(col, justify="left" if col == "cell" else "right", overflow="fold")
    for c in result["cells"]:
        rd, hd = c["robot_duration_s"], c["human_duration_s"]
        table.add_row(
            c["name"],
            str(c["trials"]),
            f"{c['success_rate']:.2f}/{c['collision_rate']:.2f}/{c['timeout_rate']:.2f}",
            "–" if rd["n"] == 0 else f"{rd['mean']:.2f} ± {rd['ci95']:.2f}",
            f"{hd['mean']:.2f} ± {hd['ci95']:.2f}",
            f"{c['wall_s']['mean']:.2f}",
        )
    console.print(table)
    console.print(
        f"ran {result['ran']} trials in {result['wall_time_s']:.1f} s on {result['workers']} "
        f"workers ({result['executor']}); {result['skipped_cells']} cells were finished already"
    )
    console.print(f"wrote {out / 'results.json'}, {out / 'table.md'}")


def _cell_log(name: str, done: int, total: int) -> None:
    """A plain line per finished cell when the output is not a terminal (CI, a log file)."""
    if not console.is_terminal:
        console.print(f"cell {done}/{total} written: {name}")


def _trial_progress() -> Any:
    """A context giving (progress callback, executor factory) with a rich progress bar; the
    executor it made is closed on exit."""
    import contextlib

    from xrdt.experiments.benchrun import progress_bar
    from xrdt.experiments.executors import close, make_executor

    @contextlib.contextmanager
    def ctx() -> Any:
        made: list[Any] = []
        with progress_bar(console) as prog:
            task = prog.add_task("trials", total=None)

            def update(*args: Any) -> None:
                *label, i, n = args
                desc = f"{label[0]}: trials" if label else "trials"
                prog.update(task, completed=i, total=n, description=desc)

            def make(name: str, workers: int, address: str | None) -> Any:
                ex = make_executor(name, workers, address)
                made.append(ex)
                return ex

            try:
                yield update, make
            finally:
                for ex in made:
                    close(ex)

    return ctx()


@app.command()
@clean_errors
def calibrate(
    out: Path = typer.Option(Path("out/calibrate"), help="Output folder."),
    config: Path | None = typer.Option(
        None,
        help="A calibration file (experiments/calibrate.py CalibrateConfig fields). Default: none, "
        "CalibrateConfig's defaults.",
    ),
    trials: int | None = typer.Option(
        None, min=1, help="Evaluation episodes per row. Default: the config's (CalibrateConfig)."
    ),
    fit_trials: int | None = typer.Option(
        None, min=1, help="Held-out episodes for the fit. Default: the config's (CalibrateConfig)."
    ),
    predictors: list[str] | None = typer.Option(
        None,
        help=f"HA-MPPI's predictors (repeat): {LIVE_PREDICTORS.describe()}. Default: the "
        "config's (CalibrateConfig).",
    ),
    sigmas: list[float] | None = typer.Option(
        None, help="Risk levels σ (repeat). Default: the config's (CalibrateConfig)."
    ),
    atlas_run: Path | None = typer.Option(
        None, help="Trained ATLAS run (predictor atlas). Default: the shipped model."
    ),
    workers: int = typer.Option(
        0, min=0, help="Trials at a time (0: one per core, or every CPU of a Ray cluster)."
    ),
    executor: str = typer.Option("local", help=f"Where trials run: {EXECUTORS.describe()}."),
    address: str | None = typer.Option(
        None,
        help="Ray cluster address for --executor ray. Default: a local Ray started for the run.",
    ),
) -> None:
    """The chance constraint's calibration in closed loop: violation rate among the triples the
    executed plan counted safe, per predictor and σ; reliability diagram; 95%-ellipse coverage;
    a per-axis covariance scaling and a σ calibration fitted on held-out episodes, and measured
    again. Resumable."""
    from xrdt.config_files import load_config
    from xrdt.experiments.calibrate import CalibrateConfig, run_calibration

    cfg = (
        load_config(config, CalibrateConfig, what="calibration config")
        if config
        else CalibrateConfig()
    )
    update: dict[str, Any] = {}
    if trials is not None:
        update["trials"] = trials
    if fit_trials is not None:
        update["fit_trials"] = fit_trials
    if predictors:
        update["predictors"] = [LIVE_PREDICTORS.check(p) for p in predictors]
    if sigmas:
        update["sigmas"] = list(sigmas)
    if atlas_run is not None:
        update["atlas_run"] = str(atlas_run)
    cfg = CalibrateConfig.model_validate({**cfg.model_dump(), **update})
    for name in cfg.predictors:
        LIVE_PREDICTORS.get(name).check(cfg.atlas_run)
    with _trial_progress() as (progress, make):
        ex = make(executor, workers, address)
        result = run_calibration(cfg, out, ex, progress, _cell_log)
    from xrdt.experiments.calibrate import calibration_markdown

    console.print(calibration_markdown(result))
    wt = result["wall_time_s"]
    console.print(
        f"wall time: fit {wt['fit']:.0f} s, raw {wt['raw']:.0f} s, variance-scaled "
        f"{wt['variance-scaled']:.0f} s, σ-calibrated {wt['σ-calibrated']:.0f} s "
        f"({result['trials_run']} trials run now; a trial takes "
        f"{result['trial_s_mean']:.1f} s of one core)"
    )
    for f in result["figures"]:
        console.print(f"figure: {f}")
    console.print(f"wrote {out / 'calibration.json'}, {out / 'calibration.md'}")


@app.command()
@clean_errors
def synth(
    hours: float = typer.Option(0.1, min=0.0, help="Hours of sessions to generate."),
    seed: int = typer.Option(0, help="Seed (sessions use seed, seed+1, ...)."),
    out: Path = typer.Option(Path("out/synth"), help="Output folder of .mcap sessions."),
    session_minutes: float = typer.Option(2.0, min=0.1, help="Length of each session."),
    scenario: list[str] = typer.Option(
        [], help="Floor plans to walk (repeatable; default: corridor, t_junction, dense, group)."
    ),
    robot_share: float = typer.Option(
        0.0, min=0.0, max=1.0, help="Share of the walks with a robot among the walkers."
    ),
    robot_policy: list[str] = typer.Option(
        [],
        help="Robot policy NAME or NAME=WEIGHT (repeatable; default ha-mppi=0.5 scripted=0.5): "
        "ha-mppi, scripted.",
    ),
    workers: int = typer.Option(1, min=1, help="Processes (sessions are independent)."),
    dwell: tuple[float, float] = typer.Option(
        (0.0, 0.0),
        help="Seconds MIN MAX the wearer stands at the goal after arriving, looking around "
        "(drawn per walk; default 0 0: each walk ends on arrival).",
    ),
) -> None:
    """Synthetic egocentric sessions (pose, gaze, segmentation, keypoints; with --robot-share,
    a robot among the walkers and its /robot/odometry) in the MCAP schema."""
    cfg = _synth_config(scenario, robot_share, robot_policy, dwell)
    info = _synthesise(out, hours, seed, session_minutes, cfg, workers)
    console.print(
        f"{info['sessions']} sessions, {info['recorded_s'] / 3600:.2f} h recorded in "
        f"{info['wall_s']:.1f} s: {info['realtime_factor']:.0f}× real time; splits in "
        f"{out / 'splits.json'}"
    )


def _synth_config(
    scenarios: list[str],
    robot_share: float,
    policies: list[str],
    dwell: tuple[float, float] = (0.0, 0.0),
) -> Any:
    from xrdt.sim.synthetic import SessionRobotConfig, SynthConfig

    robot: dict[str, Any] = {"share": robot_share}
    if policies:
        weights: dict[str, float] = {}
        for p in policies:
            name, _, w = p.partition("=")
            try:
                weights[name] = float(w) if w else 1.0
            except ValueError:
                raise ValueError(f"--robot-policy {p!r}: the weight must be a number") from None
        robot["policies"] = weights
    upd: dict[str, Any] = {"robot": SessionRobotConfig(**robot), "dwell": dwell}
    if scenarios:
        upd["scenarios"] = scenarios
    return SynthConfig(**upd)


def _synthesise(
    out: Path,
    hours: float,
    seed: int,
    session_minutes: float,
    config: Any = None,
    workers: int = 1,
) -> dict:
    from rich.progress import Progress

    from xrdt.sim.synthetic import synthesise_sessions

    with Progress(console=console) as prog:
        task = prog.add_task(f"{hours:g} h of {session_minutes:g}-min sessions", total=None)
        return synthesise_sessions(
            out,
            hours,
            seed,
            session_minutes,
            progress=lambda i, n: prog.update(task, completed=i, total=n),
            config=config,
            workers=workers,
        )


@app.command()
@clean_errors
def train(
    data: Path = typer.Option(..., help="Session folder (with splits.json) or ETH/UCY tree."),
    config: Path | None = typer.Option(
        None,
        help="Training config (YAML, TOML or JSON). Default: none, the built-in training settings.",
    ),
    out: Path = typer.Option(Path("out/atlas"), help="Run folder (the model artifact)."),
    resume: bool = typer.Option(
        False, help="Continue from OUT/checkpoint.pt (the config must be the saved one)."
    ),
    overwrite: bool = typer.Option(False, help="Replace a run already in OUT."),
    seed: int | None = typer.Option(
        None, help="Override the config's seed. Default: the config's."
    ),
    epochs: int | None = typer.Option(
        None, min=1, help="Override the config's epochs. Default: the config's."
    ),
    d_model: int | None = typer.Option(
        None,
        min=8,
        help="Override the model's size d (paper: 512; a laptop: 64). Default: the config's.",
    ),
    max_windows: int | None = typer.Option(
        None, min=1, help="Train on at most this many windows (a random subset). Default: all."
    ),
    threads: int | None = typer.Option(
        None, min=1, help="Torch CPU threads. Default: torch's (all cores)."
    ),
) -> None:
    """Train ATLAS; writes the run artifact (weights, config, normalisation, Σ_h(t), logs,
    checksum manifest). An OUT that holds a run needs --resume or --overwrite."""
    import json

    from xrdt.prediction.atlas.config import TrainConfig, load_train_config
    from xrdt.prediction.atlas.data import prepare
    from xrdt.prediction.atlas.train import check_output
    from xrdt.prediction.atlas.train import train as run_train

    cfg = load_train_config(config)
    over: dict[str, Any] = {
        k: v
        for k, v in {
            "seed": seed,
            "epochs": epochs,
            "max_train_windows": max_windows,
            "threads": threads,
        }.items()
        if v is not None
    }
    if d_model is not None:
        over["model"] = {**cfg.model.model_dump(), "d_model": d_model}
    if over:  # validated as a whole: e.g. d must stay a multiple of the heads
        cfg = TrainConfig.model_validate({**cfg.model_dump(), **over})
    check_output(out, cfg, resume=resume, overwrite=overwrite)  # before preparing data
    prepared = prepare(data, cfg, log=console.print)
    console.print(f"windows: {prepared.info['windows_used']}")
    result = run_train(cfg, prepared, out, resume=resume, overwrite=overwrite, console=console)
    _print_errors(f"ATLAS run {out}", {"val": result["val"], "test": result["test"]})
    # best_epoch counts from 0 in the files; the log lines count epochs from 1.
    console.print(f"best epoch {result['best_epoch'] + 1}, {result['train_s']:.0f} s; wrote {out}")
    console.print(json.dumps({k: result["test"][k] for k in ("ade", "fde")}))


def _print_errors(title: str, rows: dict[str, dict], first: str = "split") -> None:
    table = Table(title=title)
    table.add_column(first)
    table.add_column("windows", justify="right")
    table.add_column("ADE (m)", justify="right")
    table.add_column("FDE (m)", justify="right")
    secs = list(next(iter(rows.values()))["per_second"])
    for s in secs:
        table.add_column(f"@{s}", justify="right")
    for name, r in rows.items():
        table.add_row(
            name,
            str(r["windows"]),
            f"{r['ade']:.3f}",
            f"{r['fde']:.3f}",
            *[f"{r['per_second'][s]:.3f}" for s in secs],
        )
    console.print(table)


@app.command()
@clean_errors
def ablation(
    data: Path = typer.Option(Path("out/ablation/sessions"), help="Session folder."),
    out: Path = typer.Option(Path("out/ablation"), help="Output folder."),
    hours: float = typer.Option(3.0, min=0.05, help="Hours to synthesise if DATA is empty."),
    config: Path | None = typer.Option(
        None,
        help="Training config (YAML, TOML or JSON). Default: none, the built-in training settings.",
    ),
    d_model: int = typer.Option(64, min=8, help="Embedding size d for every configuration."),
    epochs: int | None = typer.Option(
        None, min=1, help="Override the config's epochs. Default: the config's."
    ),
    seed: int = typer.Option(0, help="Seed of the synthetic sessions and of training."),
    rows: list[str] = typer.Option(
        [],
        "--row",
        help="Train only these rows (repeatable; default the paper's five): H, H+P, H+P+C, "
        "'H+P+C+G (CXA)', 'ATLAS (TGXA)'; ours: 'ATLAS (TGXA) + R' (the robot's pose as a "
        "fifth stream).",
    ),
    test: list[str] = typer.Option(
        [],
        help="Another test set NAME=FOLDER[:SPLIT] (repeatable; SPLIT test, val, train or all, "
        "default test), scored with the same models, e.g. robots=out/robot_sessions or "
        "room=out/room_sessions:all. Default: none.",
    ),
    threads: int | None = typer.Option(
        None, min=1, help="Torch CPU threads. Default: torch's (all cores)."
    ),
) -> None:
    """Table I analogue: the five ATLAS configurations + CV and Kalman baselines."""
    from xrdt.experiments.ablation import run_ablation
    from xrdt.prediction.atlas.config import load_train_config

    tests: dict[str, tuple[Path, str]] = {}
    for t in test:
        name, eq, rest = t.partition("=")
        if not eq or not name or not rest:
            raise ValueError(f"--test {t!r}: give NAME=FOLDER[:SPLIT]")
        folder, _, split = rest.partition(":")
        if not (Path(folder) / "splits.json").exists():
            raise FileNotFoundError(f"--test {t!r}: {folder}/splits.json not found")
        tests[name] = (Path(folder), split or "test")
    cfg = load_train_config(config)
    model = cfg.model.model_copy(update={"d_model": d_model})
    upd: dict = {"model": model, "seed": seed}
    if epochs is not None:
        upd["epochs"] = epochs
    if threads is not None:
        upd["threads"] = threads
    cfg = cfg.model_copy(update=upd)
    if not (data / "splits.json").exists():
        console.print(f"synthesising {hours:g} h of sessions into {data}")
        _synthesise(data, hours, seed, 2.0)
    payload = run_ablation(data, out, cfg, rows or None, console=console, tests=tests)
    for tname, t in payload["tests"].items():
        table = Table(
            title=f"ATLAS ablation (d = {d_model}), {tname}: the {t['split']} split of "
            f"{t['data']} ({t['windows']} windows)"
        )
        for col in ("model", "ADE / FDE (m)", "ADE gain vs H", "FDE gain vs H"):
            table.add_column(col, justify="right" if col != "model" else "left")
        for name, r in t["rows"].items():
            table.add_row(
                name,
                f"{r['ade']:.3f} / {r['fde']:.3f}",
                f"{100 * r.get('ade_gain_vs_H', float('nan')):+.1f}%",
                f"{100 * r.get('fde_gain_vs_H', float('nan')):+.1f}%",
            )
        console.print(table)
    console.print(f"wrote {out / 'ablation.md'}, {out / 'ablation.json'}, {payload['figure']}")


@app.command()
@clean_errors
def sigma(
    run: Path | None = typer.Option(
        None, help="Trained ATLAS run (xrdt train). Default: the shipped model."
    ),
    predictor: str = typer.Option(
        "atlas", help="atlas (needs --run) or kf: the Kalman filter, for kf-closed-loop."
    ),
    scenario: str = typer.Option("corridor", help="Scenario of the closed-loop trials."),
    peds: list[int] = typer.Option([1, 2], help="People per trial (repeatable)."),
    trials: int = typer.Option(10, min=1, help="Trials per crowd size."),
    seed: int = typer.Option(20_000, help="First trial seed (the bench uses 0..trials-1)."),
    method: str = typer.Option("ha-mppi", help="The planner that drives: ha-mppi or ha-mppi-xr."),
    samples: int = typer.Option(1024, min=2, help="MPPI samples K."),
    workers: int = typer.Option(1, min=1, help="Processes (trials are independent)."),
    dry_run: bool = typer.Option(
        False, help="Measure and print, but do not write the run (nor keep the Kalman filter's)."
    ),
) -> None:
    """Σ_h(t) of an ATLAS run measured in closed loop (HA-MPPI driving with it among simulated
    headset wearers); written to RUN/residuals_closed_loop.json, which the planner then uses
    by default (`--predictor atlas`; `atlas-offline` keeps the validation split's). With
    `--predictor kf`, the Kalman filter's, kept for `xrdt bench --predictor kf-closed-loop`."""
    from rich.progress import Progress

    from xrdt.experiments.closed_loop_sigma import (
        is_kalman_default,
        kalman_closed_loop_sigma,
        measure,
        per_second,
        write,
    )
    from xrdt.prediction.atlas.run import load_run

    if predictor == "atlas":
        if run is None:
            raise ValueError("--predictor atlas needs --run (a trained ATLAS run)")
        loaded = load_run(run)
        offline, offline_frame = loaded.sigma_h, loaded.sigma_frame
        name = str(run)
    elif predictor == "kf":
        if run is not None:
            raise ValueError("--predictor kf takes no --run (the Kalman filter is not trained)")
        from xrdt.sim.walks import kalman_residual_covariance

        offline, offline_frame = kalman_residual_covariance(scenario), "walks without a robot"
        name = "the Kalman filter"
    else:
        raise ValueError(f"--predictor must be atlas or kf, got {predictor!r}")
    with Progress(console=console) as prog:
        task = prog.add_task("closed-loop trials", total=None)
        payload = measure(
            run,
            scenario=scenario,
            peds=peds,
            trials=trials,
            seed=seed,
            method=method,
            samples=samples,
            workers=workers,
            progress=lambda i, n: prog.update(task, completed=i, total=n),
            predictor=predictor,
        )
    import numpy as np

    dt = payload["dt"]
    closed = np.asarray(payload["sigma_h"])
    table = Table(
        title=f"Σ_h(t) of {name}: std along / across (m). Offline: "
        + (
            f"the validation split, {offline_frame} frame"
            if predictor == "atlas"
            else "walks without a robot, walking frame"
        )
        + "; closed loop: walking frame of each prediction (heading: the same residuals in the "
        + ("last pose's heading frame)" if predictor == "atlas" else "filter's velocity frame)")
    )
    for col in ("horizon", "offline", "closed loop", "heading", "windows", "arriving",
                "windows "):  # fmt: skip
        table.add_column(col, justify="right")
    off, cl = per_second(offline, dt), per_second(closed, dt)
    head = per_second(np.asarray(payload["heading"]["sigma_h"]), dt)
    arr = per_second(np.asarray(payload["arrival_sigma_h"]), dt)
    for t, (a, c) in cl.items():
        k = round(float(t[:-1]) / dt) - 1
        table.add_row(
            t,
            "{:.3f} / {:.3f}".format(*off[t]),
            f"{a:.3f} / {c:.3f}",
            "{:.3f} / {:.3f}".format(*head[t]),
            str(payload["windows_per_step"][k]),
            "{:.3f} / {:.3f}".format(*arr[t]),
            str(payload["arrival_windows_per_step"][k]),
        )
    console.print(table)
    o = payload["outcomes"]
    console.print(
        f"{sum(o.values())} trials ({o['goal']} goal, {o['collision']} collision, "
        f"{o['timeout']} timeout) in {payload['wall_s']:.0f} s"
    )
    if dry_run:
        return
    if run is not None:
        console.print(f"wrote {write(run, payload)}")
    elif is_kalman_default(payload, scenario):
        from xrdt.diskcache import cache_dir

        kalman_closed_loop_sigma(scenario, measured=payload)
        where = cache_dir()
        console.print(
            f"kept in {where} for `xrdt bench --predictor kf-closed-loop`"
            if where is not None
            else "not kept (XRDT_CACHE_DIR=off): kf-closed-loop will measure it again"
        )
    else:
        console.print(
            "not kept: kf-closed-loop uses the defaults (--peds 1 --peds 2, --trials 10, "
            "--seed 20000, --method ha-mppi, --samples 1024)"
        )


@app.command()
@clean_errors
def ethucy(
    data: Path | None = typer.Option(None, help="ETH/UCY split tree (default: $XRDT_ETHUCY)."),
    config: Path = typer.Option(
        Path("configs/atlas_ethucy.yaml"), help="Training config of the H+P variant."
    ),
    out: Path = typer.Option(Path("out/ethucy"), help="Output folder (one run per scene)."),
    scenes: list[str] = typer.Option(
        ["eth", "hotel", "univ", "zara1", "zara2"], help="Left-out scenes."
    ),
) -> None:
    """ATLAS H+P on ETH/UCY, leave-one-scene-out, beside constant velocity."""
    from xrdt.experiments.ethucy import run_ethucy
    from xrdt.prediction.atlas.config import load_train_config

    cfg = load_train_config(config)
    payload = run_ethucy(data, out, cfg, tuple(scenes), console=console)
    table = Table(title="ETH/UCY leave-one-scene-out, ADE / FDE (m)")
    for col in ("scene", "windows", "constant velocity", "ATLAS (H+P)"):
        table.add_column(col, justify="right")
    for scene, r in payload["scenes"].items():
        table.add_row(
            scene,
            str(r["windows"]),
            f"{r['cv']['ade']:.2f} / {r['cv']['fde']:.2f}",
            f"{r['atlas_hp']['ade']:.2f} / {r['atlas_hp']['fde']:.2f}",
        )
    a = payload["average"]
    table.add_row(
        "avg",
        "",
        f"{a['cv']['ade']:.2f} / {a['cv']['fde']:.2f}",
        f"{a['atlas_hp']['ade']:.2f} / {a['atlas_hp']['fde']:.2f}",
    )
    console.print(table)
    console.print(f"wrote {out / 'ethucy.md'}, {out / 'ethucy.json'}")


@app.command()
@clean_errors
def features(
    session: Path = typer.Option(..., help="Recorded session (.mcap) with a video topic."),
    out: Path = typer.Option(..., help="Output session with segmentation and keypoints."),
    seg_model: Path = typer.Option(..., help="Local Mask2Former weights folder."),
    pose_model: Path | None = typer.Option(
        None, help="Local ViTPose weights folder. Default: none, keypoints not extracted."
    ),
    video_topic: str = typer.Option("/headset/video", help="Topic of the RGB frames."),
    device: str = typer.Option("cpu", help="Torch device."),
) -> None:
    """Video → ATLAS's P and C streams (Mask2Former + ViTPose, extra `vision`)."""
    from rich.progress import Progress

    from xrdt.prediction.atlas.vision import PoseAdapter, SegmentationAdapter, video_to_streams

    seg = SegmentationAdapter.from_pretrained(seg_model, device)
    pose = PoseAdapter.from_pretrained(pose_model, device) if pose_model else None
    with Progress(console=console) as prog:
        task = prog.add_task("frames", total=None)
        info = video_to_streams(
            session,
            out,
            seg,
            pose,
            video_topic,
            lambda i, n: prog.update(task, completed=i, total=n),
        )
    console.print(f"{info['frames']} frames, {info['people']} person detections → {out}")


@app.command("eval")
@clean_errors
def evaluate(
    dataset: str = typer.Option("ethucy", help="Dataset: ethucy."),
    predictor: list[str] = typer.Option(
        ["cv", "kf"], help=f"Predictors (repeatable): {PREDICTORS.describe()}."
    ),
    data: Path | None = typer.Option(
        None,
        help="ETH/UCY split tree (default: $XRDT_ETHUCY), or with --run the data to evaluate the "
        "run on (default: the data it was trained on).",
    ),
    trajectories: Path | None = typer.Option(
        None,
        help="Your own trajectories: a file or folder of ETH/UCY-style 'frame id x y' text or "
        "CSV with columns t (s) or frame, id, x, y (m). Default: none, DATA.",
    ),
    dt: float | None = typer.Option(
        None,
        help="With --trajectories: seconds per step (text files: per frame step, default 0.4; "
        "CSV with t: inferred, and checked when given).",
    ),
    obs: int = typer.Option(8, help="With --trajectories: observed frames per window."),
    pred: int = typer.Option(12, help="With --trajectories: predicted frames per window."),
    scene_name: str | None = typer.Option(
        None,
        help="With --trajectories: the name of the row (a file) or of the total (a folder). "
        "Default: the file's or folder's name.",
    ),
    out: Path | None = typer.Option(None, help="Also write eval.json here. Default: not written."),
    run: Path | None = typer.Option(
        None,
        help="An ATLAS run: evaluate it on a split of DATA instead. Default: none, the baselines.",
    ),
    split: str = typer.Option(
        "test", help="Split to evaluate a run on: train, val, test, or all (every session)."
    ),
    int8: bool = typer.Option(False, help="Evaluate the run's int8-quantised copy (CPU)."),
) -> None:
    """Prediction accuracy. Without --run: CV/KF on your own trajectories (--trajectories) or per
    ETH/UCY scene (8 observed / 12 predicted frames at 2.5 Hz). With --run: ADE/FDE and the error
    at each second of an ATLAS run."""
    import json
    import warnings

    from xrdt.prediction.evaluation import check_predictors

    def write(payload: dict) -> None:
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
            (out / "eval.json").write_text(json.dumps(payload, indent=2))
            console.print(f"wrote {out / 'eval.json'}")

    if run is not None:
        from xrdt.prediction.atlas.evaluate import evaluate_run

        res = evaluate_run(run, data, split, int8=int8)
        name = f"ATLAS{' (int8)' if int8 else ''}"
        _print_errors(
            f"{run} on the {split} split of {res['data']}: the model and the baselines on the "
            "same windows",
            {name: res, **res["baselines"]},
            first="predictor",
        )
        best = min(res["baselines"].items(), key=lambda kv: kv[1]["ade"])
        if best[1]["ade"] <= res["ade"]:
            console.print(
                f"[yellow]the model is no better than {best[0]} on these windows "
                f"(ADE {res['ade']:.3f} vs {best[1]['ade']:.3f} m)[/yellow]: more data or "
                "epochs, or a model of the paper's size, see README 'ATLAS'"
            )
        write(res)
        return
    predictor = check_predictors(predictor)
    if trajectories is None and dataset != "ethucy":
        raise ValueError(f"unknown dataset {dataset!r}; available: ethucy")

    if trajectories is not None:
        from xrdt.prediction.evaluation import evaluate_trajectories

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = evaluate_trajectories(
                trajectories, predictor, dt=dt, obs=obs, pred=pred, scene_name=scene_name
            )
        for msg in res["warnings"]:
            console.print(f"[yellow]warning:[/yellow] {msg}")
        title = (
            f"{trajectories}: {obs} observed / {pred} predicted frames at {res['dt']:g} s, "
            "ADE / FDE (m)"
        )
        _print_prediction_table(title, res["rows"], predictor)
        write(res)
        return

    from xrdt.prediction.evaluation import evaluate_ethucy

    res = evaluate_ethucy(data, predictor)
    rows = {**res["scenes"], "avg (of scenes)": {"windows": "", **res["average"]}}
    title = "ETH/UCY, leave-one-scene-out test splits, ADE / FDE (m)"
    _print_prediction_table(title, rows, predictor)
    write(res)


def _print_prediction_table(title: str, rows: dict[str, dict], predictors: list[str]) -> None:
    table = Table(title=title)
    table.add_column("scene")
    table.add_column("windows", justify="right")
    for p in predictors:
        table.add_column(p, justify="right")
    for name, row in rows.items():
        cells = [
            f"{row[p]['ade']:.2f} / {row[p]['fde']:.2f}" if p in row else "–" for p in predictors
        ]
        table.add_row(name, str(row["windows"]), *cells)
    console.print(table)


# ---- the digital twin (src/xrdt/twin) -----------------------------------------------------

URL_HELP = "Hub address (ws://HOST:PORT or wss://)."


def _warn_token_on_command_line(ctx: typer.Context) -> None:
    """A token given as --token is visible to every user of the machine (ps): say so."""
    source = ctx.get_parameter_source("token")
    if ctx.params.get("token") and getattr(source, "name", "") == "COMMANDLINE":
        typer.echo(
            "warning: --token on the command line is visible to other users (ps); "
            "set XRDT_TOKEN in the environment instead",
            err=True,
        )


TOKEN_HELP = (
    "Token to authenticate with (xrdt token new); prefer the environment variable XRDT_TOKEN, as a "
    "command line is visible to others in ps. Default: $XRDT_TOKEN, else none."
)
CAFILE_HELP = (
    "Certificate to trust for wss:// (the hub's self-signed hub.crt). Default: the system's "
    "certificate authorities."
)

token_app = typer.Typer(
    help="Tokens for the hub's roles (xrdt serve --tokens FILE).", rich_markup_mode=None
)
app.add_typer(token_app, name="token")


@token_app.command("new")
@clean_errors
def token_new(
    role: str = typer.Option(..., help="viewer, headset, operator, robot or tracker."),
    tokens: Path = typer.Option(..., help="Token file; only the token's hash is stored."),
    name: str | None = typer.Option(None, help="A name for it (default: ROLE-N)."),
    headset_id: str | None = typer.Option(
        None,
        help="Headset tokens: the only id it may use. Default: none, the first id it publishes as.",
    ),
    expires_in: str | None = typer.Option(
        None, help="Expire after 90s, 30m, 12h, 7d, ... Default: never."
    ),
) -> None:
    """Make a token for a role: printed on stdout once, its hash stored in the file."""
    from xrdt.twin.auth import new_token, parse_duration

    exp = parse_duration(expires_in) if expires_in else None
    print(new_token(tokens, role, name, headset_id, exp))


@token_app.command("list")
@clean_errors
def token_list(tokens: Path = typer.Option(..., help="Token file.")) -> None:
    """The tokens of a file: name, role, headset id, expiry (never the tokens themselves)."""
    import time as _time

    from xrdt.twin.auth import read_tokens

    now = _time.time()
    for t in read_tokens(tokens).tokens:
        exp = (
            "never"
            if t.expires is None
            else _time.strftime("%Y-%m-%d %H:%M", _time.gmtime(t.expires))
        )
        state = " (expired)" if t.expires is not None and t.expires <= now else ""
        console.print(
            f"{t.name}\t{t.role}\t{t.headset_id or '-'}\texpires {exp}{state}", highlight=False
        )


@token_app.command("revoke")
@clean_errors
def token_revoke(
    name: str = typer.Argument(..., help="The token's name."),
    tokens: Path = typer.Option(..., help="Token file."),
) -> None:
    """Remove a token; the hub refuses it from the next connection on."""
    from xrdt.twin.auth import revoke_token

    revoke_token(tokens, name)


@app.command()
@clean_errors
def serve(
    port: int | None = typer.Option(
        None, min=0, max=65535, help="Port of the WebSocket and HTTP. Default: the config's, 9090."
    ),
    host: str | None = typer.Option(
        None, help="Address to listen on. Default: the config's, 127.0.0.1."
    ),
    config: Path | None = typer.Option(
        None,
        help="Hub config file (YAML/TOML; twin.HubConfig). Default: none, HubConfig's defaults.",
    ),
    record: Path | None = typer.Option(
        None, help="Record every message to this MCAP file. Default: not recorded."
    ),
    duration: float | None = typer.Option(
        None, min=0.0, help="Stop after this many seconds. Default: run until interrupted."
    ),
    scenario: str | None = typer.Option(
        None, help="World the planner plans in. Default: the config's, corridor."
    ),
    seed: int | None = typer.Option(
        None, help="Planner seed and the scenario trial's. Default: the config's, 0."
    ),
    tokens: Path | None = typer.Option(
        None,
        help="Token file (xrdt token new): every client authenticates with a role. Default: none "
        "(then --insecure-local is needed).",
    ),
    insecure_local: bool = typer.Option(
        False, help="Development: let unauthenticated clients in (loopback only)."
    ),
    tls_cert: Path | None = typer.Option(
        None, help="PEM certificate: serve wss:// and https://. Default: none, ws:// and http://."
    ),
    tls_key: Path | None = typer.Option(None, help="PEM key of --tls-cert. Default: none."),
    tls: str | None = typer.Option(
        None,
        help="'self-signed': make (or reuse) a certificate in --tls-dir for this host. Default: "
        "none.",
    ),
    tls_dir: Path = typer.Option(
        Path("~/.config/xrdt/tls"), help="Where --tls self-signed keeps it."
    ),
    foxglove: bool = typer.Option(
        False, help="Also serve the Foxglove live view (foxglove-sdk) on --foxglove-port."
    ),
    foxglove_port: int = typer.Option(8765, min=0, max=65535, help="Port of the Foxglove view."),
    strategies: Path | None = typer.Option(
        None,
        help="Strategy file (twin/strategies.py) beside the shipped four. Default: the shipped "
        "four only.",
    ),
    strategy: str | None = typer.Option(
        None,
        help="The strategy the planner follows at start. Default: none, the planner as configured.",
    ),
    auto_strategy: bool = typer.Option(
        False, "--auto-strategy", help="After each what-if the best-ranked strategy is followed."
    ),
    whatif_every: float | None = typer.Option(
        None, min=0.1, help="Run a what-if every this many seconds (default: on call only)."
    ),
) -> None:
    """The digital-twin hub: rosbridge v2 over WebSocket, HA-MPPI at 10 Hz, watchdog, recording."""
    import asyncio
    import logging

    from xrdt.twin.config import HubConfig, load_hub_config
    from xrdt.twin.hub import run_hub

    cfg = load_hub_config(config) if config else HubConfig()
    over: dict[str, Any] = {}
    if port is not None:
        over["port"] = port
    if host is not None:
        over["host"] = host
    if scenario is not None:
        over["scenario"] = scenario
    if seed is not None:
        over["seed"] = seed
    if tokens is not None:
        over["tokens"] = str(tokens)
    if insecure_local:
        over["insecure_local"] = True
    if tls is not None:
        if tls != "self-signed":
            raise ValueError(f"--tls {tls!r}: the only value is 'self-signed' (else --tls-cert)")
        if tls_cert or tls_key:
            raise ValueError("give --tls self-signed or --tls-cert/--tls-key, not both")
        from xrdt.twin.tls import self_signed

        tls_cert, tls_key = self_signed(tls_dir.expanduser())
        console.print(f"TLS: self-signed certificate {tls_cert} (trust it on the headset)")
    if tls_cert is not None or tls_key is not None:
        over["tls_cert"], over["tls_key"] = str(tls_cert or ""), str(tls_key or "")
    if foxglove:
        over["foxglove_port"] = foxglove_port
    if strategies is not None:
        over["strategies"] = str(strategies)
    if strategy is not None:
        over["strategy"] = strategy
    if auto_strategy:
        over["auto_strategy"] = True
    if whatif_every is not None:
        over["whatif_every"] = whatif_every
    cfg = HubConfig.model_validate({**cfg.model_dump(), **over})
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    logging.getLogger("websockets").setLevel(logging.WARNING)

    def ready(hub: Any) -> None:
        scheme = "wss" if cfg.tls_cert else "ws"
        gate = hub.foxglove_gate
        fox = ""
        if gate is not None:
            fox = f", Foxglove {gate.url}" + ("/?token=TOKEN" if cfg.tokens else "")
        console.print(
            f"xrdt hub: {scheme}://{cfg.host}:{hub.port} (HTTP /health /status /schemas){fox}, "
            f"{cfg.method} K={cfg.samples} at {cfg.tick_hz:g} Hz, predictor {cfg.predictor}, "
            f"world {cfg.scenario}" + (f", recording {record}" if record else ""),
            highlight=False,
        )

    asyncio.run(run_hub(cfg, record, duration, ready))


@app.command("foxglove-layout")
@clean_errors
def foxglove_layout(
    out: Path = typer.Option(Path("docs/foxglove_layout.json"), help="Where to write it."),
) -> None:
    """Write the Foxglove layout of the twin's view (import it in Foxglove: Layouts → Import)."""
    import json

    from xrdt.twin.foxglove_view import layout

    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(json.loads(layout().to_json()), indent=2) + "\n")
    console.print(f"layout: {out}")


@app.command("foxglove-render")
@clean_errors
def foxglove_render(
    file: Path = typer.Argument(..., help="A hub recording (xrdt serve --record)."),
    out: Path = typer.Option(Path("out/foxglove_scene.png"), help="PNG to write."),
    at: float | None = typer.Option(
        None, help="Seconds after the first scene. Default: the recording's middle."
    ),
) -> None:
    """A static render of a recording's Foxglove view (scene from above, metric plots)."""
    from xrdt.twin.foxglove_render import render

    console.print(f"render: {render(file, out, at)}")


@app.command()
@clean_errors
def whatif(
    record: Path = typer.Option(..., "--record", help="A hub recording (xrdt serve --record)."),
    at: float = typer.Option(..., "--at", help="Seconds after the recording's first tick."),
    strategies: Path | None = typer.Option(
        None, help="Strategy file (default: the hub's, else the shipped four)."
    ),
    duration: float | None = typer.Option(
        None, help="Simulated seconds. Default: the recorded hub's what-if setting."
    ),
    rollouts: int | None = typer.Option(
        None, min=2, help="Rollouts per strategy. Default: the recorded hub's what-if setting."
    ),
    threads: int | None = typer.Option(
        None, min=1, help="Torch threads. Default: all (the hub uses one, beside its tick)."
    ),
    out: Path | None = typer.Option(
        None, help="Write the result as JSON here. Default: not written."
    ),
) -> None:
    """The what-if service offline: every strategy simulated from a recorded twin, ranked."""
    import json

    from rich.table import Table

    from xrdt.robot import ROBOTS, Unicycle
    from xrdt.twin.strategies import load_strategies
    from xrdt.twin.whatif import run_whatif
    from xrdt.twin.whatif_record import view_from_recording

    view, cfg = view_from_recording(record, at)
    chosen = load_strategies(str(strategies) if strategies else cfg.strategies)
    wcfg = cfg.whatif.model_copy(
        update={k: v for k, v in (("duration", duration), ("rollouts", rollouts)) if v is not None}
        | {"threads": threads}  # None: torch's default, every core (nothing else runs here)
    )
    res = run_whatif(view, chosen, wcfg, cfg.mppi_config(), cfg.method,
                     Unicycle(ROBOTS.get(cfg.robot)), cfg.device)  # fmt: skip
    title = (
        f"what-if at t = {at:g} s of {record.name}: {len(chosen)} strategies × "
        f"{wcfg.rollouts} rollouts of {wcfg.duration:g} s, {res.wall_ms / 1e3:.2f} s"
    )
    table = Table(title=title)
    for col in ("rank", "strategy", "goal (s), 95% CI", "reached", "min dist (m)",
                "contact", "people delay (s)", "score"):  # fmt: skip
        table.add_column(col, justify="right")
    for o in res.outcomes:
        t = o.time_to_goal
        table.add_row(str(o.rank), o.strategy.name, f"{t.mean:.2f} [{t.lo:.2f}, {t.hi:.2f}]",
                      f"{o.reached:.0%}", f"{o.min_distance.mean:.2f}",
                      f"{o.contact.mean:.2f} [{o.contact.lo:.2f}, {o.contact.hi:.2f}]",
                      f"{o.people_delay.mean:.2f}", f"{o.score:.2f}")  # fmt: skip
    console.print(table)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(res.as_dict(), indent=2))
        console.print(f"wrote {out}")


@app.command()
@clean_errors
def replay(
    file: Path = typer.Argument(..., help="A hub recording (xrdt serve --record)."),
    out: Path | None = typer.Option(
        None, help="Write the comparison as JSON here. Default: not written."
    ),
    export_sessions: Path | None = typer.Option(
        None,
        help="Also write each headset as a session (data pipeline schema) in this folder. Default: "
        "not written.",
    ),
) -> None:
    """Run a recording's inputs through the same tick code; compare plans and commands."""
    import json

    from xrdt.twin.replay import replay_recording

    if export_sessions is not None:
        from xrdt.twin.record import export_sessions as export

        for f in export(file, export_sessions):
            console.print(f"session: {f}")
    rep = replay_recording(file)
    console.print(rep.summary(), highlight=False)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(rep.as_dict(), indent=2))
    if not rep.exact:
        raise typer.Exit(code=1)


@app.command("sim-robot")
@clean_errors
def sim_robot(
    ctx: typer.Context,
    url: str = typer.Option("ws://127.0.0.1:9090", help=URL_HELP),
    scenario: str = typer.Option("corridor", help="Start where this scenario's robot starts."),
    seed: int = typer.Option(0, help="Scenario trial and noise seed."),
    start: tuple[float, float, float] | None = typer.Option(
        None, help="Start pose x y yaw (m, m, rad) instead. Default: the scenario's start."
    ),
    noise: tuple[float, float] = typer.Option((0.02, 0.05), help="Actuation std (m/s, rad/s)."),
    rate: float = typer.Option(50.0, min=1.0, help="Odometry rate, Hz."),
    duration: float | None = typer.Option(
        None, min=0.0, help="Stop after this many seconds. Default: run until interrupted."
    ),
    wait: float = typer.Option(
        30.0, min=0.0, help="Retry connecting for this many seconds (a hub still starting)."
    ),
    token: str | None = typer.Option(None, envvar="XRDT_TOKEN", help=TOKEN_HELP),
    cafile: Path | None = typer.Option(None, help=CAFILE_HELP),
) -> None:
    """A simulated robot (unicycle with actuation noise) connected to the hub."""
    _warn_token_on_command_line(ctx)
    from xrdt.twin.clients.sim_robot import run_sim_robot

    run_sim_robot(
        url, scenario, seed, start, noise, rate, duration, wait, token,
        str(cafile) if cafile else None,
    )  # fmt: skip


@app.command("sim-headset")
@clean_errors
def sim_headset(
    ctx: typer.Context,
    url: str = typer.Option("ws://127.0.0.1:9090", help=URL_HELP),
    scenario: str = typer.Option("corridor", help="Scenario whose people walk."),
    seed: int = typer.Option(0, help="Scenario trial seed."),
    people: int | None = typer.Option(
        None, "--people", min=0, help="Simulate this many people. Default: the scenario's."
    ),
    person: int | None = typer.Option(
        None, help="Stream only this person (index). Default: every person."
    ),
    plan_aware: bool = typer.Option(False, help="People see the robot's plan (w/ XR-DT)."),
    human_model: str = typer.Option("social_force", help=f"One of {CROWDS.choices()}."),
    duration: float | None = typer.Option(
        None, min=0.0, help="Stop after this many seconds. Default: run until interrupted."
    ),
    wait: float = typer.Option(
        30.0, min=0.0, help="Retry connecting for this many seconds (a hub still starting)."
    ),
    token: str | None = typer.Option(None, envvar="XRDT_TOKEN", help=TOKEN_HELP),
    cafile: Path | None = typer.Option(None, help=CAFILE_HELP),
    tracker: bool = typer.Option(
        False, help="Every person on /people/tracked, no headsets (a fixed tracker)."
    ),
    others: str = typer.Option(
        "tracked", help="With --person: the others on /people/tracked ('tracked') or not ('none')."
    ),
) -> None:
    """Simulated headset wearers streaming pose, gaze, keypoints, segmentation, camera info."""
    _warn_token_on_command_line(ctx)
    from xrdt.twin.clients.sim_headset import run_sim_headsets

    run_sim_headsets(
        url, scenario, seed, people, person, plan_aware, human_model, duration,
        console=console, wait=wait, token=token, cafile=str(cafile) if cafile else None,
        tracker=tracker, others=others,
    )  # fmt: skip


@app.command("robot-bridge")
@clean_errors
def robot_bridge(
    ctx: typer.Context,
    rosbridge: str = typer.Option(..., help="The robot's rosbridge server, ws://HOST:9090."),
    hub: str = typer.Option("ws://127.0.0.1:9090", help="The twin hub (ws:// or wss://)."),
    token: str | None = typer.Option(None, envvar="XRDT_TOKEN", help=TOKEN_HELP),
    cafile: Path | None = typer.Option(None, help=CAFILE_HELP),
    config: Path | None = typer.Option(
        None, help="Bridge config file (twin.bridges.ros2). Default: none, BridgeConfig's defaults."
    ),
    odom_topic: str | None = typer.Option(
        None, help="The robot's odometry topic. Default: /odometry/filtered."
    ),
    odom_type: str | None = typer.Option(None, help="Its type. Default: nav_msgs/msg/Odometry."),
    cmd_topic: str | None = typer.Option(
        None, help="The robot's velocity command topic. Default: /cmd_vel."
    ),
    cmd_type: str | None = typer.Option(
        None,
        help="Its type: geometry_msgs/msg/Twist or geometry_msgs/msg/TwistStamped. Default: "
        "geometry_msgs/msg/Twist.",
    ),
    frames: str | None = typer.Option(
        None, help="map←odom: 'static' or 'tf' (/tf). Default: static."
    ),
    map_from_odom: tuple[float, float, float] | None = typer.Option(
        None, help="Static map←odom: x y yaw (m, m, rad). Default: 0 0 0."
    ),
    cmd_timeout: float | None = typer.Option(
        None, help="Stop the robot after this long without a command, s. Default: 0.5."
    ),
    duration: float | None = typer.Option(
        None, min=0.0, help="Stop after this many seconds. Default: run until interrupted."
    ),
) -> None:
    """Join a ROS 2 robot (through its rosbridge server) to the hub: odometry in, commands out."""
    _warn_token_on_command_line(ctx)
    import logging

    from xrdt.config_files import read_mapping
    from xrdt.twin.bridges.ros2 import BridgeConfig, run_bridge

    base: dict[str, Any] = {"rosbridge": rosbridge}
    if config is not None:
        base = {**read_mapping(config, "bridge config"), **base}
    given = {
        "hub": hub, "token": token, "cafile": str(cafile) if cafile else None,
        "odom_topic": odom_topic, "odom_type": odom_type, "cmd_topic": cmd_topic,
        "cmd_type": cmd_type, "frames": frames, "map_from_odom": map_from_odom,
        "cmd_timeout": cmd_timeout,
    }  # fmt: skip
    cfg = BridgeConfig.model_validate({**base, **{k: v for k, v in given.items() if v is not None}})
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    console.print(
        f"robot bridge: {cfg.rosbridge} {cfg.odom_topic} ({cfg.odom_type}) -> hub {cfg.hub} "
        f"/robot/odom; /robot/cmd_vel -> {cfg.cmd_topic} ({cfg.cmd_type}); map<-odom {cfg.frames}",
        highlight=False,
    )
    stats = run_bridge(cfg, duration)
    console.print("bridge: " + ", ".join(f"{k} {v}" for k, v in stats.items()), highlight=False)


@app.command()
@clean_errors
def live(
    scenario: str = typer.Option("corridor", help="Scenario."),
    peds: int = typer.Option(2, min=0, help="People (each a simulated headset)."),
    seeds: list[int] = typer.Option([0], "--seed", help="Trial seed (repeat for several)."),
    method: str = typer.Option("ha-mppi", help="ha-mppi (people plan-unaware) or ha-mppi-xr."),
    out: Path = typer.Option(Path("out/live"), help="Output folder."),
    compare: bool = typer.Option(True, help="Also run the same seeds in process (xrdt bench)."),
    port: int = typer.Option(0, min=0, help="Hub port (0: a free one)."),
) -> None:
    """Hub + sim robot + sim headsets as separate processes on loopback; one episode per seed."""
    from xrdt.twin.clients.live import run_live

    run_live(scenario, peds, seeds, method, out, compare, port, console)


if __name__ == "__main__":
    app()
