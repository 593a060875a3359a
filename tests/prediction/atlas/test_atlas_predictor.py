"""ATLASPredictor, the planner's predictor: parity with the pipeline, errors, closed loop."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from atlas_helpers import batch, tiny

from xrdt.data.segmentation import ROBOT
from xrdt.prediction.atlas.model import (
    ATLAS,
)


def test_predictor_reproduces_the_model_on_a_recorded_window(trained, sessions):
    """Feeding a session's frames one by one gives the prediction of the training pipeline."""
    from xrdt.data.recording import read_session
    from xrdt.data.splits import read_manifest
    from xrdt.data.sync import synchronise
    from xrdt.data.windows import make_windows
    from xrdt.prediction.atlas.data import WindowTensors, scene_codes
    from xrdt.prediction.atlas.evaluate import predict
    from xrdt.prediction.atlas.predictor import ATLASPredictor, EgoObservation
    from xrdt.prediction.atlas.run import load_run

    run = load_run(trained[0])
    sid = read_manifest(sessions / "splits.json")["test"][0]
    s = read_session(sessions / f"{sid}.mcap")
    ss = synchronise(s)
    w = make_windows(ss, 20, 40, 10, 8)
    frames = np.stack([f.data for f in s.frames[ss.frame_topic]])
    wt = WindowTensors.from_windows(w, run.normaliser, scene_codes(run.autoencoder, frames), 32)
    ref = predict(run.model, wt, run.normaliser)  # (W, 40, 3) in the last pose's frame
    kp_msgs = s.messages[ss.keypoint_topic]
    pred = ATLASPredictor(run)
    pred8 = ATLASPredictor(run, int8=True)
    pred_h = ATLASPredictor(dataclasses.replace(run, sigma_frame="heading"))
    j = len(w) // 2
    a = int(w.start[j]) - 1
    for g in range(a, a + 21):
        kp = np.zeros((0, 17, 2))
        if ss.keypoint_index[g] >= 0:
            people = kp_msgs[ss.keypoint_index[g]].people[:8]
            kp = np.array([p.keypoints for p in people]).reshape(-1, 17, 2)
        fi = ss.frame_index[g]
        ego = EgoObservation(
            pose=ss.pose[g, [0, 1, 3]],
            gaze=ss.gaze[g] if ss.gaze_valid[g] else None,
            keypoints=kp,
            segmentation=frames[fi] if fi >= 0 else None,
        )
        pred.observe(float(ss.t[g]), {}, ego={7: ego})
        pred8.observe(float(ss.t[g]), {}, ego={7: ego})
        pred_h.observe(float(ss.t[g]), {}, ego={7: ego})
    out = pred.predict(40, 0.1)
    x, y, th = ss.pose[a + 20, [0, 1, 3]]
    c, sn = np.cos(th), np.sin(th)
    world = np.stack(
        [x + c * ref[j, :, 0] - sn * ref[j, :, 1], y + sn * ref[j, :, 0] + c * ref[j, :, 1]], -1
    )
    np.testing.assert_allclose(np.asarray(out.mean)[0], world, atol=1e-4)
    # Σ_h(t) was measured in each window's walking frame: it turns with the predicted path
    # (R from the mean, which matches the pipeline to 1e-4 m)
    assert run.sigma_frame == "walking" and pred.sigma_frame == "walking"
    d = world[-1] - (x, y)
    cw, sw = d / np.linalg.norm(d)
    R = np.array([[cw, -sw], [sw, cw]])
    np.testing.assert_allclose(np.asarray(out.cov)[0], R @ run.sigma_h @ R.T, atol=1e-6)
    # a run measured in the heading frame (written before the walking frame) turns with the head
    Rh = np.array([[c, -sn], [sn, c]])
    heading_cov = np.asarray(pred_h.predict(40, 0.1).cov)[0]
    np.testing.assert_allclose(heading_cov, Rh @ run.sigma_h @ Rh.T, atol=1e-9)
    # int8 inference: the same prediction to within a few centimetres
    dev = np.linalg.norm(np.asarray(pred8.predict(40, 0.1).mean)[0] - world, axis=-1)
    assert dev.max() < 0.05, dev.max()
    with pytest.raises(ValueError, match="CPU only"):
        ATLASPredictor(run, device="cuda", int8=True)


def test_predictor_from_positions_only_and_its_errors(trained):
    from xrdt.prediction.atlas.predictor import ATLASPredictor

    pred = ATLASPredictor.load(trained[0])
    for k in range(3):  # warm-up: constant velocity
        pred.observe(0.1 * k, {1: np.array([0.0, 0.12 * k])})
    p = pred.predict(40, 0.1)
    np.testing.assert_allclose(np.asarray(p.mean)[0, -1], [0.0, 0.24 + 0.12 * 40], atol=1e-9)
    for k in range(3, 30):
        pred.observe(0.1 * k, {1: np.array([0.0, 0.12 * k])})
    p = pred.predict(20, 0.1)
    assert np.asarray(p.mean).shape == (1, 20, 2) and np.isfinite(np.asarray(p.mean)).all()
    assert (np.linalg.eigvalsh(np.asarray(p.cov)) > 0).all()
    with pytest.raises(ValueError, match="dt"):
        pred.predict(40, 0.2)
    with pytest.raises(ValueError, match="horizon"):
        pred.predict(41, 0.1)
    with pytest.raises(ValueError, match="finite"):
        pred.observe(3.0, {1: np.array([np.nan, 0.0])})
    with pytest.raises(ValueError, match="older"):
        pred.observe(0.5, {1: np.array([0.0, 0.0])})
    from xrdt.prediction.atlas.predictor import EgoObservation

    with pytest.raises(ValueError, match=r"\(M, 17, 2\)"):
        pred.observe(3.0, {}, ego={1: EgoObservation(np.zeros(3), keypoints=np.zeros((2, 5, 2)))})
    with pytest.raises(ValueError, match=r"finite \(3,\)"):
        pred.observe(3.0, {}, ego={1: EgoObservation(np.array([0.0, np.inf, 0.0]))})
    pred.observe(10.0, {2: np.array([1.0, 1.0])})  # track 1 is dropped after max_age
    assert pred.track_ids() == [2]


def test_a_run_with_the_robot_stream_reads_the_robot_pose_of_each_frame(trained):
    """use_robot: the predictor turns each frame's EgoObservation.robot into R relative to the
    last observed pose, as the training windows do; a frame without it is "no robot"; a run
    without the stream ignores it; a bad pose is refused."""
    from xrdt.data.features import robot_features
    from xrdt.data.windows import Normaliser
    from xrdt.prediction.atlas.predictor import ATLASPredictor, EgoObservation
    from xrdt.prediction.atlas.run import load_run

    run = load_run(trained[0])
    cfg = run.config.model_copy(
        update={"model": run.config.model.model_copy(update={"use_robot": True})}
    )
    torch.manual_seed(0)
    m = ATLAS(cfg.model).eval()
    m.load_state_dict(run.model.state_dict(), strict=False)  # the streams it shares
    torch.nn.init.normal_(m.head[-1].weight, std=0.2)
    norm = Normaliser(
        {**run.normaliser.mean, "R": np.array([3.0, 0.0, 0.0, 0.0])},
        {**run.normaliser.std, "R": np.array([2.0, 1.0, 0.7, 0.7])},
    )
    robot_run = dataclasses.replace(run, config=cfg, model=m, normaliser=norm)
    with pytest.raises(ValueError, match="no R"):
        ATLASPredictor(dataclasses.replace(robot_run, normaliser=run.normaliser))

    def walk(pred, robot_at):
        for k in range(21):
            pose = np.array([0.1 * k, 0.0, 0.0])
            r = robot_at(k)
            pred.observe(0.1 * k, {}, ego={1: EgoObservation(pose, robot=r)})
        return np.asarray(pred.predict(40, 0.1).mean)[0]

    ahead = walk(ATLASPredictor(robot_run), lambda k: np.array([4.0 - 0.1 * k, 0.5, np.pi]))
    none = walk(ATLASPredictor(robot_run), lambda k: None)
    moved = walk(ATLASPredictor(robot_run), lambda k: np.array([4.0 - 0.1 * k, -0.5, np.pi]))
    assert not np.allclose(ahead, none) and not np.allclose(ahead, moved)
    pred = ATLASPredictor(robot_run)
    walk(pred, lambda k: np.array([4.0 - 0.1 * k, 0.5, np.pi]))
    R = pred._inputs([list(pred.tracks[1])]).R[0].numpy()
    last = np.array([2.0, 0.0])
    expect = robot_features(np.array([[2.0, 0.5, np.pi]]), last, 0.0)[0]  # at frame 20
    np.testing.assert_allclose(R[-1] * norm.std["R"] + norm.mean["R"], expect, atol=1e-6)
    plain = [ATLASPredictor(run), ATLASPredictor(run)]  # the run without the stream
    a = walk(plain[0], lambda k: np.array([4.0 - 0.1 * k, 0.5, np.pi]))
    np.testing.assert_allclose(a, walk(plain[1], lambda k: None))
    with pytest.raises(ValueError, match="robot pose"):
        pred.observe(3.0, {}, ego={1: EgoObservation(np.zeros(3), robot=np.array([0.0, np.nan]))})


def test_closed_loop_episode_with_atlas_and_simulated_headsets(trained):
    from xrdt.planning import HAMPPI, MPPIConfig
    from xrdt.prediction.atlas.predictor import ATLASPredictor
    from xrdt.sim.episode import run_episode
    from xrdt.sim.pedestrians import SocialForceCrowd
    from xrdt.sim.scenario import load_scenario
    from xrdt.sim.sensing import EgocentricRig

    spec = load_scenario("corridor")
    trial = spec.sample(0, 2)
    crowd = SocialForceCrowd(trial.walkers, trial.world)
    rig = EgocentricRig(trial.world, seed=0)
    predictor = ATLASPredictor.load(trained[0])
    seen = []

    def sensors(c, robot):
        frames = rig.observe(c, robot)
        seen.append(frames)
        return frames

    planner = HAMPPI(MPPIConfig(num_samples=64), world=trial.world, seed=0)
    res = run_episode(
        planner,
        trial.start,
        trial.goal,
        crowd,
        world=trial.world,
        predictor=predictor,
        max_time=1.0,
        sensors=sensors,
    )
    assert len(res.times) > 1
    assert len(seen) == 20 + len(res.times) - 1  # 2 s pre-roll at 10 Hz, then every step
    f = seen[-1][0]
    assert f.segmentation.shape == (48, 64) and f.pose.shape == (3,)
    assert predictor.track_ids() == [0, 1]
    # the people walk towards the robot, which their headsets draw
    assert any((fr[i].segmentation == ROBOT).any() for fr in seen for i in fr)
    # every frame carries the robot's pose as the twin knows it (the R stream's input): it starts
    # at the start pose and ends where the episode ended
    np.testing.assert_allclose(seen[0][0].robot, trial.start[:3])
    np.testing.assert_allclose(seen[-1][1].robot, res.robot[-2])


def test_untrained_model_stands_still():
    m = ATLAS(tiny()).eval()  # residual_output="position"
    m.set_normalisation(torch.tensor([1.0, 0.0, 0.0]), torch.ones(3), torch.zeros(3), torch.ones(3))
    out = m.generate(batch())
    torch.testing.assert_close(out, m.start.expand_as(out))  # the origin, normalised


def test_untrained_velocity_residual_extrapolates_the_last_displacement():
    m = ATLAS(tiny(residual_output="velocity")).eval()
    tm, ts = torch.tensor([1.0, 0.0, 0.1]), torch.tensor([2.0, 1.0, 0.5])
    em, es = torch.tensor([0.1, 0.0, 0.0]), torch.tensor([0.05, 0.02, 0.01])
    m.set_normalisation(tm, ts, em, es)
    b = batch()
    last = b["H"][:, -1] * es + em  # raw (Δx, Δy, Δθ)
    out = m.generate(b) * ts + tm  # raw predictions
    k = torch.arange(1, 13, dtype=torch.float32)[None, :, None]
    torch.testing.assert_close(out, last[:, None] * k, atol=1e-4, rtol=1e-4)
    p = m(b, (last[:, None] * k - tm) / ts) * ts + tm  # teacher forcing on that path agrees
    torch.testing.assert_close(p, out, atol=1e-4, rtol=1e-4)
