"""Windows of T_obs observed + T_pred predicted frames with ATLAS's four modalities.

Per window (paper Sec. IV-C):
* H (T_obs, 3): ego-displacement (Δx, Δy, Δθ) between consecutive frames of the headset pose,
  (Δx, Δy) rotated into the heading frame of the last observed pose (the frame of the target, so
  the model never needs the absolute yaw), Δθ wrapped; the first one from the frame before the
  window;
* P (T_obs, max_people, 17, 2) keypoints of people in view, with mask (T_obs, max_people);
* C (T_obs,) indices of the segmentation frames (the scene autoencoder that compresses them belongs
  to the ATLAS model); −1 where none was matched;
* G (T_obs, 2) gaze fixation (u, v) in pixels, with mask (T_obs,);
* R (T_obs, 4) the robot's pose relative to the last observed pose (`features.robot_features`),
  with mask (T_obs,) (False without a robot); ATLAS reads it only with `use_robot`;
* target (T_pred, 3): future (x, y, θ) relative to the last observed pose, rotated into its
  heading frame.
Windows need a valid pose at every frame they span; they are cut with a stride.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from xrdt.data.features import ego_motion, robot_features, targets
from xrdt.data.sync import SyncedSession


@dataclass
class WindowSet:
    """Raw windows (W of them; shapes in the module docstring): the windowing output of the data
    layer, before normalisation and scene encoding (`prediction.atlas.data.WindowTensors` is the
    model-ready form)."""

    H: np.ndarray
    P: np.ndarray
    P_mask: np.ndarray
    C: np.ndarray
    G: np.ndarray
    G_mask: np.ndarray
    target: np.ndarray
    start: np.ndarray  # (W,) grid index of each window's first observed frame
    R: np.ndarray | None = None  # None: no robot stream (e.g. ETH/UCY)
    R_mask: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.H.shape[0])


def make_windows(
    s: SyncedSession, obs: int = 20, pred: int = 40, stride: int = 10, max_people: int = 8
) -> WindowSet:
    """All windows of one synchronised session (see the module docstring)."""
    if obs < 1 or pred < 1 or stride < 1:
        raise ValueError("obs, pred and stride must be positive")
    xy, yaw = s.pose[:, :2], s.pose[:, 3]
    G = len(s.t)
    span = obs + pred + 1  # one frame before the window for the first displacement
    kp_msgs = s.session.messages.get(s.keypoint_topic, [])
    keys = ("H", "P", "Pm", "C", "G", "Gm", "T", "S", "R", "Rm")
    out: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    robot = s.robot if s.robot is not None else np.zeros((G, 3))
    robot_valid = s.robot_valid if s.robot_valid is not None else np.zeros(G, bool)
    for a in range(0, G - span + 1, stride):
        if not s.pose_valid[a : a + span].all():
            continue
        o = slice(a + 1, a + 1 + obs)  # observed frames
        out["H"].append(ego_motion(xy[a : a + 1 + obs], yaw[a : a + 1 + obs]))
        P = np.zeros((obs, max_people, 17, 2))
        Pm = np.zeros((obs, max_people), bool)
        for k, gi in enumerate(range(o.start, o.stop)):
            idx = s.keypoint_index[gi]
            if idx < 0:
                continue
            for j, person in enumerate(kp_msgs[idx].people[:max_people]):
                P[k, j] = np.asarray(person.keypoints)
                Pm[k, j] = True
        out["P"].append(P)
        out["Pm"].append(Pm)
        out["C"].append(s.frame_index[o].copy())
        out["G"].append(np.nan_to_num(s.gaze[o]))
        out["Gm"].append(s.gaze_valid[o].copy())
        last = o.stop - 1
        fut = slice(last + 1, last + 1 + pred)
        out["T"].append(targets(xy[fut], yaw[fut], xy[last], yaw[last]))
        out["S"].append(np.array(a + 1))
        rv = robot_valid[o]
        out["R"].append(robot_features(robot[o], xy[last], yaw[last]) * rv[:, None])
        out["Rm"].append(rv.copy())
    if not out["H"]:
        return WindowSet(
            np.zeros((0, obs, 3)),
            np.zeros((0, obs, max_people, 17, 2)),
            np.zeros((0, obs, max_people), bool),
            np.zeros((0, obs), int),
            np.zeros((0, obs, 2)),
            np.zeros((0, obs), bool),
            np.zeros((0, pred, 3)),
            np.zeros(0, int),
            np.zeros((0, obs, 4)),
            np.zeros((0, obs), bool),
        )
    st = {k: np.stack(v) for k, v in out.items()}
    return WindowSet(
        st["H"], st["P"], st["Pm"], st["C"], st["G"], st["Gm"], st["T"], st["S"], st["R"], st["Rm"]
    )


@dataclass
class Normaliser:
    """Per-feature mean/std of H, P (keypoint pixels), G, R (when the windows have a robot) and
    target, fitted on the training windows only."""

    mean: dict[str, np.ndarray]
    std: dict[str, np.ndarray]

    @staticmethod
    def fit(train: WindowSet) -> Normaliser:
        if len(train) == 0:
            raise ValueError("cannot fit normalisation statistics on zero windows")
        mean, std = {}, {}
        for k in ("H", "target"):
            x = getattr(train, k).reshape(-1, 3)
            mean[k], std[k] = x.mean(0), np.maximum(x.std(0), 1e-6)
        kp = train.P[train.P_mask]  # (n, K, 2): per keypoint (or feature) statistics
        mean["P"] = kp.mean(0) if len(kp) else np.zeros(train.P.shape[-2:])
        std["P"] = np.maximum(kp.std(0), 1e-6) if len(kp) else np.ones(train.P.shape[-2:])
        g = train.G[train.G_mask]
        mean["G"] = g.mean(0) if len(g) else np.zeros(2)
        std["G"] = np.maximum(g.std(0), 1e-6) if len(g) else np.ones(2)
        if train.R is not None and train.R_mask is not None and train.R_mask.any():
            r = train.R[train.R_mask]
            mean["R"], std["R"] = r.mean(0), np.maximum(r.std(0), 1e-6)
        return Normaliser(mean, std)

    def apply(self, key: str, x: np.ndarray) -> np.ndarray:
        return (x - self.mean[key]) / self.std[key]

    def invert(self, key: str, x: np.ndarray) -> np.ndarray:
        return x * self.std[key] + self.mean[key]

    def normalise(self, w: WindowSet) -> WindowSet:
        """The windows with H, P, G and the target normalised and absent P / G zeroed: the one
        normalisation step of training and evaluation (`WindowTensors.from_windows`)."""
        P = self.apply("P", w.P) * w.P_mask[..., None, None] if "P" in self.mean else w.P
        R = w.R
        if R is not None and w.R_mask is not None and "R" in self.mean:
            R = self.apply("R", R) * w.R_mask[..., None]
        return WindowSet(
            H=self.apply("H", w.H),
            P=P,
            P_mask=w.P_mask,
            C=w.C,
            G=self.apply("G", w.G) * w.G_mask[..., None],
            G_mask=w.G_mask,
            target=self.apply("target", w.target),
            start=w.start,
            R=R,
            R_mask=w.R_mask,
        )

    def to_json(self) -> dict[str, dict[str, list[float]]]:
        return {
            "mean": {k: np.asarray(v).tolist() for k, v in self.mean.items()},
            "std": {k: np.asarray(v).tolist() for k, v in self.std.items()},
        }

    @staticmethod
    def from_json(data: dict[str, dict[str, list[float]]]) -> Normaliser:
        try:
            mean = {k: np.asarray(v, dtype=np.float64) for k, v in data["mean"].items()}
            std = {k: np.asarray(v, dtype=np.float64) for k, v in data["std"].items()}
        except (KeyError, AttributeError, TypeError) as exc:
            raise ValueError(f"malformed normalisation statistics: {exc}") from exc
        return Normaliser(mean, std)
