import numpy as np
import pytest

from xrdt.prediction import KalmanConfig, KalmanPredictor, Predictor


def _track(kf: KalmanPredictor, v=(-1.2, 0.1), noise=0.0, seed=0):
    rng = np.random.default_rng(seed)
    for i in range(30):
        t = 0.1 * i
        p = np.array([5.0, 0.5]) + t * np.array(v) + rng.normal(0, noise, 2)
        kf.observe(t, {7: p})


def test_tracks_constant_velocity_and_predicts_ahead():
    kf = KalmanPredictor()
    assert isinstance(kf, Predictor)
    _track(kf)
    pred = kf.predict(40, 0.1)
    assert pred.mean.shape == (1, 40, 2) and pred.cov.shape == (1, 40, 2, 2)
    t_end = 2.9 + 4.0
    np.testing.assert_allclose(pred.mean[0, -1], [5.0 - 1.2 * t_end, 0.5 + 0.1 * t_end], atol=0.02)


def test_covariance_isotropic_and_growing():
    kf = KalmanPredictor(KalmanConfig(accel_psd=0.05))
    _track(kf, noise=0.05)
    cov = kf.predict(40, 0.1).cov[0]
    assert np.allclose(cov[:, 0, 1], 0) and np.allclose(cov[:, 0, 0], cov[:, 1, 1])
    assert np.all(np.diff(cov[:, 0, 0]) > 0)


def test_bad_observations_are_clear_errors():
    kf = KalmanPredictor()
    with pytest.raises(ValueError, match="track 1"):
        kf.observe(0.0, {1: np.array([np.nan, 0.0])})
    kf.observe(1.0, {1: np.array([0.0, 0.0])})
    with pytest.raises(ValueError, match="older"):
        kf.observe(0.5, {1: np.array([0.0, 0.0])})


def test_stale_tracks_are_dropped_and_empty_prediction():
    kf = KalmanPredictor(KalmanConfig(max_age=0.5))
    assert kf.predict(10, 0.1).mean.shape == (0, 10, 2)
    kf.observe(0.0, {1: np.zeros(2)})
    kf.observe(1.0, {2: np.ones(2)})
    assert kf.track_ids() == [2]
