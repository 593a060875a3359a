"""Every registered part implements its protocol."""

import numpy as np

from xrdt.experiments.bench import BENCH_METHODS
from xrdt.geometry import World
from xrdt.planning.protocol import Planner
from xrdt.prediction import KalmanPredictor, Predictor
from xrdt.prediction.residuals import CalibratedPredictor
from xrdt.sim.crowds import CROWDS, Crowd
from xrdt.sim.pedestrians import Walker
from xrdt.sim.scripted import ScriptedPedestrians


def test_every_bench_method_builds_a_planner():
    world = World.corridor()
    for name in BENCH_METHODS:
        planner = BENCH_METHODS.get(name).planner(world, 0, 32)
        assert isinstance(planner, Planner), name


def test_every_crowd_model_is_a_crowd():
    walkers = [Walker(start=np.array([5.0, 0.5]), waypoints=np.array([[-3.0, 0.5]]))]
    for name in CROWDS:
        crowd = CROWDS.get(name)(walkers, World.corridor())
        assert isinstance(crowd, Crowd), name
        crowd.step(0.1, robot_pos=np.zeros(2), robot_vel=np.zeros(2))
        assert crowd.pos.shape == (1, 2) and crowd.time > 0
    assert isinstance(ScriptedPedestrians(np.zeros((1, 2)), np.zeros((1, 2))), Crowd)


def test_every_crowd_model_can_wear_headsets():
    from xrdt.sim.sensing import EgocentricRig, WalkerState

    walkers = [
        Walker(start=np.array([5.0, 0.5]), waypoints=np.array([[-3.0, 0.5]])),
        Walker(start=np.array([-3.0, -0.5]), waypoints=np.array([[5.0, -0.5]])),
    ]
    for name in CROWDS:
        crowd = CROWDS.get(name)(walkers, World.corridor())
        assert isinstance(crowd, WalkerState), name
        frames = EgocentricRig(World.corridor(), seed=0).observe(crowd)
        assert set(frames) == {0, 1}, name
        assert frames[0].segmentation.shape == (48, 64), name
        assert frames[0].keypoints.shape == (1, 17, 2), name  # the other person is in view


def test_predictors_take_headset_frames():
    kf = KalmanPredictor()
    cal = CalibratedPredictor(KalmanPredictor(), np.tile(np.eye(2) * 0.01, (40, 1, 1)))
    for p in (kf, cal):
        assert isinstance(p, Predictor)
        p.observe(0.0, {1: np.zeros(2)}, ego=None)
        p.observe(0.1, {1: np.array([0.1, 0.0])}, ego={})
        assert p.predict(10, 0.1).mean.shape == (1, 10, 2)
