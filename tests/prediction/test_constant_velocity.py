import numpy as np
import pytest

from xrdt.prediction import ConstantVelocityPredictor, Predictor
from xrdt.prediction.evaluation import PREDICTORS, predict_windows


def test_extrapolates_the_last_displacements():
    p = ConstantVelocityPredictor()
    assert isinstance(p, Predictor)
    for k in range(4):
        p.observe(0.4 * k, {7: np.array([1.0 * k, 0.5 * k**2])})
    pred = p.predict(3, 0.4)
    np.testing.assert_allclose(pred.mean[0], [[3.0 + j, 4.5 + 2.5 * j] for j in (1, 2, 3)])
    assert pred.cov is None and p.track_ids() == [7]
    # Over the last three displacements: (4.5 - 0) / 3 = 1.5 per 0.4 s.
    p3 = ConstantVelocityPredictor(window=3)
    for k in range(4):
        p3.observe(0.4 * k, {7: np.array([1.0 * k, 0.5 * k**2])})
    np.testing.assert_allclose(p3.predict(1, 0.4).mean[0, 0], [4.0, 6.0])
    # A finer prediction step scales the velocity; a track seen once stands still.
    np.testing.assert_allclose(p.predict(2, 0.2).mean[0, 1], [4.0, 7.0])
    p.observe(1.6, {9: np.array([2.0, 2.0])})
    np.testing.assert_allclose(p.predict(2, 0.1).mean[1], [[2.0, 2.0], [2.0, 2.0]])
    with pytest.raises(ValueError, match="track 3"):
        p.observe(2.0, {3: np.array([np.nan, 0.0])})
    with pytest.raises(ValueError, match="window"):
        ConstantVelocityPredictor(window=0)


def test_every_offline_predictor_runs_through_the_live_interface():
    rng = np.random.default_rng(0)
    obs = np.cumsum(rng.normal(0, 0.1, (5, 8, 2)), axis=1)
    for name in PREDICTORS:
        out = predict_windows(PREDICTORS.get(name), obs, 12, 0.4)
        assert out.shape == (5, 12, 2), name
        # Windows stay in order: each prediction starts near its own last observation.
        assert np.linalg.norm(out[:, 0] - obs[:, -1], axis=-1).max() < 1.0, name
