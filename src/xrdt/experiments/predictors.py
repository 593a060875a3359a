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

from xrdt.catalog import LIVE_PREDICTORS as _LIVE_PREDICTORS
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


# The live predictors; `xrdt.catalog.LIVE_PREDICTORS` names them (and says what each is).
KF = LivePredictor(_kf)
KF_CLOSED_LOOP = LivePredictor(_kf_closed_loop)
KF_OWN = LivePredictor(_kf_own)
ATLAS = LivePredictor(_atlas_with("auto"), _check_atlas)
ATLAS_ONNX = LivePredictor(_atlas_with("auto", backend="onnx"), _check_atlas_onnx)
ATLAS_OFFLINE = LivePredictor(_atlas_with("offline"), _check_atlas)
ATLAS_KF_SIGMA = LivePredictor(_atlas_kf_sigma, _check_atlas)
LIVE_PREDICTORS = _LIVE_PREDICTORS


def baseline_predictor() -> Any:
    """The baselines' predictor: the constant-velocity Kalman filter with its own Σ(t)."""
    from xrdt.prediction import KalmanPredictor

    return KalmanPredictor()
