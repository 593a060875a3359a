import numpy as np
import pytest

from xrdt.prediction import KalmanPredictor
from xrdt.prediction.residuals import CalibratedPredictor, measure_residual_covariance
from xrdt.sim.walks import simulated_walks


def test_residual_covariance_on_simulated_walks_is_pd_and_grows():
    walks = simulated_walks("corridor", trials=4, seed=123)
    cov, n = measure_residual_covariance(walks, KalmanPredictor, horizon=40, dt=0.1)
    assert n > 20 and cov.shape == (40, 2, 2)
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    along = cov[:, 0, 0]
    assert along[-1] > 4 * along[4]  # uncertainty grows with the horizon


def test_calibrated_predictor_rotates_into_the_walking_direction():
    cov = np.tile(np.diag([0.4, 0.01]), (40, 1, 1))  # long along-track, thin cross-track
    p = CalibratedPredictor(KalmanPredictor(), cov)
    for i in range(20):
        p.observe(0.1 * i, {3: np.array([1.0, 0.1 * 1.2 * i])})  # walking along +y
    pred = p.predict(40, 0.1)
    c = np.asarray(pred.cov)[0, 10]
    assert c[1, 1] == pytest.approx(0.4, rel=1e-3) and c[0, 0] == pytest.approx(0.01, rel=1e-2)
    with pytest.raises(ValueError, match="measured for 40 steps"):
        p.predict(50, 0.1)
    with pytest.raises(ValueError, match="cov_walking_frame"):
        CalibratedPredictor(KalmanPredictor(), np.zeros((40, 2)))


def test_walks_end_where_people_arrive_not_where_the_simulation_does():
    # In `corridor` both goals lie 5 cm apart: the first person stops on theirs and the second
    # jiggles in front of them until max_time. Walks measure walking, so they end before 1 m.
    from xrdt.sim.scenario import load_scenario

    spec = load_scenario("corridor")
    goals = [np.asarray(p.goals[-1]) for p in spec.pedestrians]
    cut = simulated_walks("corridor", trials=2, seed=123)
    whole = simulated_walks("corridor", trials=2, seed=123, arrival=0.0)
    assert len(cut) == len(whole) == 4
    for walk, goal in zip(cut, goals * 2, strict=True):
        assert np.linalg.norm(walk - goal, axis=1).min() >= 1.0
    # Kept to the end, the second person's walk holds ~25 s within 1 m of their goal.
    near = [
        int((np.linalg.norm(w - g, axis=1) < 1.0).sum())
        for w, g in zip(whole, goals * 2, strict=True)
    ]
    assert max(near) > 150
    assert max(len(w) for w in cut) < 250 < max(len(w) for w in whole)  # 20 m at ~1.2 m/s; 45 s
    with pytest.raises(ValueError, match="arrival must be a distance"):
        simulated_walks("corridor", trials=1, seed=0, arrival=-1.0)
