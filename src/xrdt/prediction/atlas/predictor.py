"""`ATLASPredictor`: a trained ATLAS run behind the `Predictor` interface used by the planner.

Each tracked person wears a headset (or is observed by one) and gives, per frame, an
`EgoObservation`: the headset pose and, when available, the gaze point, the keypoints of the
people in view and the segmentation map. The predictor keeps the last T_obs + 1 frames per track
and, for every track with a full history, runs ATLAS on all of them in one batch. The predicted
(x, y) in the last pose's heading frame are rotated back to the world, and Σ_h(t) is rotated
from the frame it was measured in (`Run.frame`): Σ_world = R Σ_h Rᵀ with R the rotation of each
prediction's walking direction (from the last observed position to the last predicted one; the
heading where it stands still), or of the last pose's heading for runs measured in that frame.
Σ_h(t) is the one measured in closed loop (`xrdt sigma`) when the run has it, else the
validation split's (`sigma=`).

A run with the robot stream (`use_robot`) reads the robot's pose from each frame's
`EgoObservation.robot` (the twin's odometry); frames without it are "no robot".

Tracks observed by position only (`observe(stamp, positions)` without `ego`) get a pose whose
yaw is their walking direction and no P, C or G (the masks say "missing"). Tracks younger than
T_obs + 1 frames are extrapolated at constant velocity with the same Σ_h(t) until their history
fills up.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from xrdt.data.features import (
    ego_motion,
    robot_features,
    rotate_covariances,
    to_world,
    walking_yaws,
)
from xrdt.prediction.atlas.model import ATLAS, ROBOT_FEATURES, ATLASBatch, quantize_int8
from xrdt.prediction.atlas.onnxrt import OnnxATLAS, cached_onnx
from xrdt.prediction.atlas.run import Run, load_run
from xrdt.types import EgoObservation, Prediction

BACKENDS = ("torch", "onnx")  # what runs the network: PyTorch, or ONNX Runtime (`onnxrt`)


@dataclass
class _Frame:
    stamp: float
    pose: np.ndarray  # (3,)
    gaze: np.ndarray | None
    keypoints: np.ndarray | None  # (M, 17, 2)
    code: np.ndarray | None  # (F_c,)
    robot: np.ndarray | None = None  # (3,) the robot's world pose at this frame


class ATLASPredictor:
    """Implements `Predictor` with a trained ATLAS run (see the module docstring)."""

    def __init__(
        self,
        run: Run,
        device: str = "cpu",
        max_age: float = 1.0,
        int8: bool = False,
        sigma: str = "auto",
        backend: str = "torch",
    ) -> None:
        """max_age: s after which an unseen track is dropped; int8: run a dynamically int8-
        quantised copy of the model (CPU only; ≈ 3× faster, positions within a few cm);
        sigma: which Σ_h(t) of the run ("auto", "offline", "closed-loop"; `Run.sigma`);
        backend: "torch", or "onnx" for ONNX Runtime on the CPU (`OnnxATLAS`, extra `onnx`:
        the same rollout, exported when the predictor is built, a few seconds)."""
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
        if int8 and torch.device(device).type != "cpu":
            raise ValueError(f"int8 inference runs on the CPU only, not on {device!r}")
        if backend == "onnx" and torch.device(device).type != "cpu":
            raise ValueError(f"the ONNX Runtime backend runs on the CPU only, not on {device!r}")
        self.run = run
        self.sigma_h = run.sigma(sigma)  # (T_pred, 2, 2) m², in frame `self.sigma_frame`
        self.sigma_frame = run.frame(sigma)
        self.device = device
        self.max_age = max_age
        self.cfg = run.config.model
        if self.cfg.use_social and self.cfg.person_features != 34:
            raise ValueError(
                "this run's social stream is not 17 keypoints per person (an ETH/UCY run?); "
                "ATLASPredictor needs a run trained on egocentric sessions"
            )
        if self.cfg.use_robot and "R" not in run.normaliser.mean:
            raise ValueError("this run reads the robot stream but its normaliser has no R")
        self.max_people = run.config.max_people
        self.tracks: dict[int, deque[_Frame]] = {}
        self.stamp = 0.0
        run.model.to(device).eval()
        self.backend = backend
        if backend == "onnx":
            self.model: ATLAS | OnnxATLAS = cached_onnx(run.model, int8=int8)
        else:
            self.model = quantize_int8(run.model) if int8 else run.model

    @classmethod
    def load(
        cls,
        run: str | Path,
        device: str = "cpu",
        max_age: float = 1.0,
        int8: bool = False,
        sigma: str = "auto",
        backend: str = "torch",
    ) -> ATLASPredictor:
        """A predictor from a run folder written by `xrdt train` (see `__init__`)."""
        return cls(load_run(run, device), device, max_age, int8, sigma, backend)

    def last_poses(self) -> dict[int, np.ndarray]:
        """Each track's last observed pose (x, y, yaw): the frame its Σ_h(t) is given in."""
        return {t: h[-1].pose.copy() for t, h in self.tracks.items()}

    def reset(self) -> None:
        self.tracks.clear()

    def track_ids(self) -> list[int]:
        return list(self.tracks)

    # ------------------------------------------------------------------ observations
    def observe(
        self,
        stamp: float,
        positions: Mapping[int, np.ndarray],
        ego: Mapping[int, EgoObservation] | None = None,
    ) -> None:
        """positions: track id → (2,) m; ego (optional): track id → that person's headset frame
        (its pose wins over the position)."""
        if not np.isfinite(stamp):
            raise ValueError(f"stamp must be finite, got {stamp}")
        ego = ego or {}
        ids = list(dict.fromkeys([*positions, *ego]))
        segs = {t: e.segmentation for t, e in ego.items() if e.segmentation is not None}
        codes = self._codes(segs)
        for tid in ids:
            if tid in ego:
                e = ego[tid]
                pose = np.asarray(e.pose, dtype=np.float64)
                if pose.shape != (3,) or not np.isfinite(pose).all():
                    raise ValueError(f"pose of track {tid} must be a finite (3,) array")
                gaze = None if e.gaze is None else np.asarray(e.gaze, dtype=np.float64)
                kp = None if e.keypoints is None else np.asarray(e.keypoints, dtype=np.float64)
                if kp is not None and (kp.ndim != 3 or kp.shape[1:] != (17, 2)):
                    raise ValueError(f"keypoints of track {tid} must be (M, 17, 2), got {kp.shape}")
                robot = None if e.robot is None else np.asarray(e.robot, dtype=np.float64)
                if robot is not None and (robot.shape != (3,) or not np.isfinite(robot).all()):
                    raise ValueError(f"robot pose of track {tid} must be a finite (3,) array")
                frame = _Frame(float(stamp), pose, gaze, kp, codes.get(tid), robot)
            else:
                p = np.asarray(positions[tid], dtype=np.float64)
                if p.shape != (2,) or not np.isfinite(p).all():
                    raise ValueError(f"position of track {tid} must be a finite (2,) array")
                frame = _Frame(
                    float(stamp), np.array([*p, self._walk_yaw(tid, p)]), None, None, None
                )
            hist = self.tracks.setdefault(tid, deque(maxlen=self.cfg.obs + 1))
            if hist and stamp < hist[-1].stamp:
                raise ValueError(f"observation at {stamp} s is older than track {tid}'s last")
            hist.append(frame)
        self.stamp = float(stamp)
        for tid in [t for t, h in self.tracks.items() if stamp - h[-1].stamp > self.max_age]:
            del self.tracks[tid]

    def _walk_yaw(self, tid: int, p: np.ndarray) -> float:
        hist = self.tracks.get(tid)
        if not hist:
            return 0.0
        d = p - hist[-1].pose[:2]
        return (
            float(np.arctan2(d[1], d[0])) if np.linalg.norm(d) > 1e-3 else float(hist[-1].pose[2])
        )

    @torch.no_grad()
    def _codes(self, segs: Mapping[int, np.ndarray]) -> dict[int, np.ndarray]:
        ae = self.run.autoencoder
        if not segs or ae is None or not self.cfg.use_scene:
            return {}
        ids = list(segs)
        z = ae.encode(torch.as_tensor(np.stack([segs[t] for t in ids])))
        return {t: z[i].numpy() for i, t in enumerate(ids)}

    # ------------------------------------------------------------------ prediction
    def _inputs(self, hists: list[list[_Frame]]) -> ATLASBatch:
        """Normalised model inputs for full histories (obs + 1 frames each)."""
        norm, T, M = self.run.normaliser, self.cfg.obs, self.max_people
        n = len(hists)
        H = np.zeros((n, T, 3))
        P = np.zeros((n, T, M, 17, 2))
        Pm = np.zeros((n, T, M), bool)
        C = np.zeros((n, T, self.cfg.scene_features), np.float32)
        Cm = np.zeros((n, T), bool)
        G = np.zeros((n, T, 2))
        Gm = np.zeros((n, T), bool)
        R = np.zeros((n, T, ROBOT_FEATURES))
        Rm = np.zeros((n, T), bool)
        for i, h in enumerate(hists):
            pose = np.stack([f.pose for f in h])  # (T + 1, 3)
            H[i] = ego_motion(pose[:, :2], pose[:, 2])
            for k, f in enumerate(h[1:]):
                if f.robot is not None and self.cfg.use_robot:
                    R[i, k] = robot_features(f.robot[None], pose[-1, :2], pose[-1, 2])[0]
                    Rm[i, k] = True
                if f.keypoints is not None and len(f.keypoints):
                    m = min(M, len(f.keypoints))
                    P[i, k, :m] = f.keypoints[:m]
                    Pm[i, k, :m] = True
                if f.code is not None:
                    C[i, k], Cm[i, k] = f.code, True
                if f.gaze is not None and np.isfinite(f.gaze).all():
                    G[i, k], Gm[i, k] = f.gaze, True
        P = norm.apply("P", P) * Pm[..., None, None] if "P" in norm.mean else P
        G = norm.apply("G", G) * Gm[..., None]
        if self.cfg.use_robot:
            R = norm.apply("R", R) * Rm[..., None]
        f32, dev = torch.float32, self.device
        return ATLASBatch(
            H=torch.as_tensor(norm.apply("H", H), dtype=f32, device=dev),
            P=torch.as_tensor(P.reshape(n, T, M, 34), dtype=f32, device=dev),
            P_mask=torch.as_tensor(Pm, device=dev),
            C=torch.as_tensor(C, device=dev),
            C_mask=torch.as_tensor(Cm, device=dev),
            G=torch.as_tensor(G, dtype=f32, device=dev),
            G_mask=torch.as_tensor(Gm, device=dev),
            R=torch.as_tensor(R, dtype=f32, device=dev),
            R_mask=torch.as_tensor(Rm, device=dev),
        )

    def predict(self, horizon: int, dt: float) -> Prediction:
        if abs(dt - self.cfg.dt) > 1e-9:
            raise ValueError(f"this ATLAS run predicts at dt = {self.cfg.dt} s, asked for {dt} s")
        if not 1 <= horizon <= self.cfg.pred:
            raise ValueError(f"horizon must be in 1..{self.cfg.pred} steps, got {horizon}")
        ids = self.track_ids()
        if not ids:
            return Prediction.empty(horizon)
        sigma = self.sigma_h[:horizon]
        mean = np.zeros((len(ids), horizon, 2))
        yaws = np.zeros(len(ids))
        here = np.zeros((len(ids), 2))  # last observed positions
        full = [i for i, t in enumerate(ids) if len(self.tracks[t]) == self.cfg.obs + 1]
        if full:
            hists = [list(self.tracks[ids[i]]) for i in full]
            # The traced decoder step gives the same numbers 2.5-3x faster on a CPU.
            traced = torch.device(self.device).type == "cpu"
            out = self.model.generate(self._inputs(hists), steps=horizon, traced=traced)
            rel = self.run.normaliser.invert("target", out.cpu().numpy().astype(np.float64))
            for j, i in enumerate(full):
                last = hists[j][-1].pose
                mean[i] = to_world(rel[j], last[:2], last[2])
                yaws[i], here[i] = last[2], last[:2]
        for i, t in enumerate(ids):  # warm-up: constant velocity
            if i in full:
                continue
            h = self.tracks[t]
            p = h[-1].pose[:2]
            v = (p - h[0].pose[:2]) / max(h[-1].stamp - h[0].stamp, 1e-9) if len(h) > 1 else 0 * p
            mean[i] = p + v * dt * np.arange(1, horizon + 1)[:, None]
            yaws[i], here[i] = h[-1].pose[2], p
        if self.sigma_frame == "walking":
            yaws = walking_yaws(mean, here, yaws)
        return Prediction(mean=mean, cov=rotate_covariances(sigma, yaws))
