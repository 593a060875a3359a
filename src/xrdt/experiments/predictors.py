"""The live predictors a closed-loop experiment can give HA-MPPI, by name (`xrdt bench
--predictor`, `xrdt demo --predictor`): one line per predictor.

Each entry builds, for one trial, the predictor the planner consumes and, when the predictor
reads headsets, the sensor function the episode calls every step (`run_episode(sensors=...)`).
The baselines always get the plain Kalman filter with its own covariance, as in the paper.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from xrdt.registry import Registry
from xrdt.sim.scenario import Trial

# (crowd, the robot's body (x, y, radius) or None) -> {person index: EgoObservation}
Sensors = Callable[[Any, Any], dict[int, Any]]


@dataclass(frozen=True)
class LiveSetup:
    """What a live predictor is built from: the scenario's name (or file), the trial, its seed
    and the trained model run (None when the predictor needs none)."""

    scenario: str
    trial: Trial
    seed: int
    run: str | Path | None = None


@dataclass(frozen=True)
class LivePredictor:
    """`build(setup)` -> (predictor, sensors or None); `check(run)` validates the model run
    before any trial starts (raises ValueError)."""

    build: Callable[[LiveSetup], tuple[Any, Sensors | None]]
    check: Callable[[str | Path | None], None] = lambda run: None


def _kf(s: LiveSetup) -> tuple[Any, Sensors | None]:
    from xrdt.prediction import KalmanPredictor
    from xrdt.prediction.residuals import CalibratedPredictor
    from xrdt.sim.walks import kalman_residual_covariance

    return CalibratedPredictor(KalmanPredictor(), kalman_residual_covariance(s.scenario)), None


def _kf_closed_loop(s: LiveSetup) -> tuple[Any, Sensors | None]:
    from xrdt.experiments.closed_loop_sigma import kalman_closed_loop_sigma
    from xrdt.prediction import KalmanPredictor
    from xrdt.prediction.residuals import CalibratedPredictor

    return CalibratedPredictor(KalmanPredictor(), kalman_closed_loop_sigma(s.scenario)), None


def _kf_own(s: LiveSetup) -> tuple[Any, Sensors | None]:
    return baseline_predictor(), None


def _atlas_with(
    sigma: str, backend: str = "torch"
) -> Callable[[LiveSetup], tuple[Any, Sensors | None]]:
    def build(s: LiveSetup) -> tuple[Any, Sensors | None]:
        from xrdt.prediction.atlas.predictor import ATLASPredictor
        from xrdt.sim.sensing import EgocentricRig

        run = atlas_run(s.run)
        predictor = ATLASPredictor.load(run, sigma=sigma, backend=backend)
        return predictor, EgocentricRig(s.trial.world, seed=s.seed).observe

    return build


def _atlas_kf_sigma(s: LiveSetup) -> tuple[Any, Sensors | None]:
    # A diagnostic, not a method: ATLAS's mean with the Kalman filter's Σ_h(t) (walks without a
    # robot), to separate what ATLAS's mean and its (wider, closed-loop) Σ_h(t) each do in the
    # bench.
    from xrdt.prediction.residuals import CalibratedPredictor
    from xrdt.sim.walks import kalman_residual_covariance

    predictor, sensors = _atlas_with("auto")(s)
    return CalibratedPredictor(predictor, kalman_residual_covariance(s.scenario)), sensors


def atlas_run(run: str | Path | None) -> Path:
    """The run an ATLAS predictor loads: `run`, or the pretrained one shipped in the package."""
    if run is not None:
        return Path(run)
    from xrdt.prediction.atlas.pretrained import pretrained_run

    return pretrained_run()


def _check_atlas(run: str | Path | None) -> None:
    from xrdt.prediction.atlas.run import load_run

    load_run(atlas_run(run))  # fails early on an incomplete or damaged run


def _check_atlas_onnx(run: str | Path | None) -> None:
    from xrdt.prediction.atlas.onnxrt import _onnxruntime

    _onnxruntime()  # names the extra when onnxruntime is missing
    _check_atlas(run)


LIVE_PREDICTORS: Registry[LivePredictor] = Registry("predictor")
LIVE_PREDICTORS.register("kf", LivePredictor(_kf), "Kalman mean + Σ_h(t) measured on walks")
LIVE_PREDICTORS.register(
    "kf-closed-loop",
    LivePredictor(_kf_closed_loop),
    "Kalman mean + Σ_h(t) measured in closed loop, as atlas has (`xrdt sigma --predictor kf`; "
    "measured on first use, a minute or two, then kept on disk)",
)
LIVE_PREDICTORS.register("kf-own", LivePredictor(_kf_own), "Kalman mean + its own Σ(t)")
LIVE_PREDICTORS.register(
    "atlas",
    LivePredictor(_atlas_with("auto"), _check_atlas),
    "a trained ATLAS run fed by simulated headsets, with its closed-loop Σ_h(t) when measured",
)
LIVE_PREDICTORS.register(
    "atlas-onnx",
    LivePredictor(_atlas_with("auto", backend="onnx"), _check_atlas_onnx),
    "`atlas` run by ONNX Runtime on the CPU (float32: the same predictions, 2x faster for the "
    "shipped model; extra `onnx`)",
)
LIVE_PREDICTORS.register(
    "atlas-offline",
    LivePredictor(_atlas_with("offline"), _check_atlas),
    "the same with the Σ_h(t) of its validation split",
)
LIVE_PREDICTORS.register(
    "atlas-kf-sigma",
    LivePredictor(_atlas_kf_sigma, _check_atlas),
    "diagnostic: ATLAS's mean with the Kalman filter's Σ_h(t) (kf's), to tell mean from spread",
)


def baseline_predictor() -> Any:
    """The baselines' predictor: the constant-velocity Kalman filter with its own Σ(t)."""
    from xrdt.prediction import KalmanPredictor

    return KalmanPredictor()
