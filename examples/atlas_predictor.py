"""ATLAS as the planner's predictor: load a trained run (or train a tiny one in about a minute),
feed it simulated headset frames of two people in a corridor, and hand its prediction to HA-MPPI.

    python examples/atlas_predictor.py                 # trains a tiny model into out/example_atlas
    python examples/atlas_predictor.py --run RUN       # uses your run (xrdt train ... --out RUN)
    python examples/atlas_predictor.py --run RUN --int8  # int8-quantised inference (CPU)
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from xrdt.planning import HAMPPI, MPPIConfig
from xrdt.prediction.atlas.predictor import ATLASPredictor
from xrdt.sim.pedestrians import SocialForceCrowd
from xrdt.sim.scenario import load_scenario
from xrdt.sim.sensing import EgocentricRig


def tiny_run(out: Path) -> Path:
    """Six one-minute synthetic sessions and a d = 32 model trained for two epochs."""
    from xrdt.data.splits import split_sessions, write_manifest
    from xrdt.prediction.atlas.config import AutoencoderConfig, TrainConfig
    from xrdt.prediction.atlas.data import prepare
    from xrdt.prediction.atlas.model import ablation_config
    from xrdt.prediction.atlas.train import train
    from xrdt.sim.synthetic import SynthConfig, generate_session

    sessions = out / "sessions"
    sessions.mkdir(parents=True, exist_ok=True)
    ids = [f"s{i}" for i in range(6)]
    for i, sid in enumerate(ids):
        generate_session(sessions / f"{sid}.mcap", sid, SynthConfig(session_minutes=1.0), seed=i)
    write_manifest(sessions / "splits.json", split_sessions(ids, seed=0), 0)
    cfg = TrainConfig(
        model=ablation_config("ATLAS (TGXA)", d_model=32, heads=4),
        autoencoder=AutoencoderConfig(epochs=2, frames_per_session=100),
        epochs=2,
        batch_size=32,
        lr=1e-3,
    )
    run = out / "run"
    train(cfg, prepare(sessions, cfg), run)
    return run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--run", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=Path("out/example_atlas"))
    ap.add_argument("--int8", action="store_true", help="int8-quantised model (CPU only)")
    args = ap.parse_args()
    run = args.run or tiny_run(args.out)

    predictor = ATLASPredictor.load(run, int8=args.int8)
    trial = load_scenario("corridor").sample(seed=0, peds=2)
    crowd = SocialForceCrowd(trial.walkers, trial.world)
    rig = EgocentricRig(trial.world, seed=0)
    dt = predictor.cfg.dt
    for k in range(25):  # 2.5 s of headset frames at 10 Hz
        frames = rig.observe(crowd)
        predictor.observe(k * dt, {}, ego=frames)
        for _ in range(5):
            crowd.step(dt / 5, robot_pos=np.array([-50.0, 0.0]), robot_vel=np.zeros(2))
    pred = predictor.predict(40, dt)
    mean, cov = np.asarray(pred.mean), np.asarray(pred.cov)
    for i, tid in enumerate(predictor.track_ids()):
        s = np.sqrt(np.linalg.eigvalsh(cov[i, -1]))
        print(
            f"person {tid}: now {mean[i, 0].round(2)}, in 4 s {mean[i, -1].round(2)} "
            f"(1σ {s[0]:.2f} × {s[1]:.2f} m)"
        )
    planner = HAMPPI(MPPIConfig(num_samples=512), world=trial.world, seed=0)
    plan = planner.step(trial.start, trial.goal, pred)
    v, w = (float(x) for x in plan.control)
    print(f"HA-MPPI control now: v = {v:.2f} m/s, ω = {w:.2f} rad/s")


if __name__ == "__main__":
    main()
