"""The registries the command line lists, with lazy entries: each names its part's module and
attribute, imported when the part is first used, so that `xrdt --help` lists every choice
without importing torch (`registry.Registry.register_lazy`).

Adding a planner, robot preset, crowd model, predictor, benchmark method or executor: its module
(or object in a module) plus one line here. The modules that define the parts re-export their
registry (`xrdt.planning.PLANNERS` is `catalog.PLANNERS`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from xrdt.registry import Registry

if TYPE_CHECKING:
    from xrdt.experiments.bench import Method
    from xrdt.experiments.executors import Executor
    from xrdt.experiments.predictors import LivePredictor
    from xrdt.geometry import World
    from xrdt.planning.mppi import MPPIPlanner
    from xrdt.prediction.base import Predictor
    from xrdt.robot import UnicycleLimits
    from xrdt.sim.crowds import Crowd
    from xrdt.sim.pedestrians import Walker

PLANNERS: Registry[type[MPPIPlanner]] = Registry("planner")
PLANNERS.register_lazy(
    "vanilla", "xrdt.planning.planners:VanillaMPPI", "MPPI with mean predictions"
)
PLANNERS.register_lazy(
    "ha-mppi", "xrdt.planning.planners:HAMPPI", "the paper's chance-constrained MPPI"
)
PLANNERS.register_lazy(
    "dra-mppi", "xrdt.planning.planners:DRAMPPI", "DRA-MPPI's joint risk by spatial Monte Carlo"
)

#: Robot presets by name (`robot:` in experiment files).
ROBOTS: Registry[UnicycleLimits] = Registry("robot")
ROBOTS.register_lazy("husky", "xrdt.robot:HUSKY", "Clearpath Husky, v in [-0.5, 1] m/s (default)")
ROBOTS.register_lazy(
    "husky-forward", "xrdt.robot:HUSKY_FORWARD", "the paper's Husky, v in [0, 1] m/s"
)

#: Crowd models: factories (walkers, world) -> Crowd.
CROWDS: Registry[Callable[[Sequence[Walker], World], Crowd]] = Registry("human model")
CROWDS.register_lazy(
    "social_force", "xrdt.sim.crowds:social_force", "social force + time-to-collision, reactive"
)
CROWDS.register_lazy("orca", "xrdt.sim.crowds:orca", "ORCA through pyrvo")
CROWDS.register_lazy(
    "social_force_negotiating",
    "xrdt.sim.crowds:social_force_negotiating",
    "social force + a passing-side decision towards the robot (sim/negotiation.py)",
)
CROWDS.register_lazy(
    "orca_negotiating", "xrdt.sim.crowds:orca_negotiating", "ORCA + the same passing-side decision"
)

#: Offline predictors by name (`xrdt eval --predictor`): factories of `Predictor`s.
PREDICTORS: Registry[Callable[[], Predictor]] = Registry("predictor")
PREDICTORS.register_lazy(
    "cv",
    "xrdt.prediction.constant_velocity:ConstantVelocityPredictor",
    "constant velocity (last displacement)",
)
PREDICTORS.register_lazy(
    "kf", "xrdt.prediction.kalman:KalmanPredictor", "constant-velocity Kalman filter"
)

#: The planner's predictors in closed loop (`xrdt bench/demo --predictor`).
LIVE_PREDICTORS: Registry[LivePredictor] = Registry("predictor")
_LIVE = "xrdt.experiments.predictors"
LIVE_PREDICTORS.register_lazy("kf", f"{_LIVE}:KF", "Kalman mean + Σ_h(t) measured on walks")
LIVE_PREDICTORS.register_lazy(
    "kf-closed-loop",
    f"{_LIVE}:KF_CLOSED_LOOP",
    "Kalman mean + Σ_h(t) measured in closed loop, as atlas has (`xrdt sigma --predictor kf`; "
    "measured on first use, a minute or two, then kept on disk)",
)
LIVE_PREDICTORS.register_lazy("kf-own", f"{_LIVE}:KF_OWN", "Kalman mean + its own Σ(t)")
LIVE_PREDICTORS.register_lazy(
    "atlas",
    f"{_LIVE}:ATLAS",
    "a trained ATLAS run fed by simulated headsets, with its closed-loop Σ_h(t) when measured",
)
LIVE_PREDICTORS.register_lazy(
    "atlas-onnx",
    f"{_LIVE}:ATLAS_ONNX",
    "`atlas` run by ONNX Runtime on the CPU (float32: the same predictions, 2x faster for the "
    "shipped model; extra `onnx`)",
)
LIVE_PREDICTORS.register_lazy(
    "atlas-offline", f"{_LIVE}:ATLAS_OFFLINE", "the same with the Σ_h(t) of its validation split"
)
LIVE_PREDICTORS.register_lazy(
    "atlas-kf-sigma",
    f"{_LIVE}:ATLAS_KF_SIGMA",
    "diagnostic: ATLAS's mean with the Kalman filter's Σ_h(t) (kf's), to tell mean from spread",
)

#: The benchmark's methods (`xrdt bench --methods`).
BENCH_METHODS: Registry[Method] = Registry("method")
_BENCH = "xrdt.experiments.bench"
BENCH_METHODS.register_lazy("sh-mpc", f"{_BENCH}:SH_MPC", "scenario MPC, CasADi + IPOPT")
BENCH_METHODS.register_lazy("vanilla", f"{_BENCH}:VANILLA", "mean predictions")
BENCH_METHODS.register_lazy("dra-mppi", f"{_BENCH}:DRA_MPPI", "K = 400, 4000 Monte Carlo points")
BENCH_METHODS.register_lazy("ha-mppi", f"{_BENCH}:HA_MPPI", "people do not see the plan")
BENCH_METHODS.register_lazy("ha-mppi-xr", f"{_BENCH}:HA_MPPI_XR", "people see the plan")

#: Where trials run (`--executor`).
EXECUTORS: Registry[Callable[..., Executor]] = Registry("executor")
EXECUTORS.register_lazy(
    "local", "xrdt.experiments.executors:LocalExecutor", "a process pool on this machine"
)
EXECUTORS.register_lazy(
    "ray",
    "xrdt.experiments.executors:RayExecutor",
    "Ray tasks on --address, or a Ray on loopback for the run",
)
