"""Human motion prediction: the predictor protocol, constant-velocity extrapolation and the
constant-velocity Kalman filter."""

from xrdt.prediction.base import Predictor
from xrdt.prediction.constant_velocity import ConstantVelocityPredictor
from xrdt.prediction.kalman import ConstantVelocityKF, KalmanConfig, KalmanPredictor

__all__ = [
    "ConstantVelocityKF",
    "ConstantVelocityPredictor",
    "KalmanConfig",
    "KalmanPredictor",
    "Predictor",
]
