"""Shared value types: robot state, human tracks, predictions and plans.

These are plain containers with shape validation and no planning or prediction logic.
Arrays may be NumPy arrays or torch tensors; `as_tensor` converts them for the planner.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

ArrayLike = np.ndarray | torch.Tensor | list | tuple


def as_tensor(
    value: Any,
    name: str,
    *,
    shape: tuple[int | None, ...] | None = None,
    dtype: torch.dtype = torch.float32,
    device: torch.device | str = "cpu",
) -> torch.Tensor:
    """Convert `value` to a finite tensor, raising ValueError that names `name` otherwise.

    `shape` may contain None for free dimensions; its length fixes the number of dimensions.
    """
    if value is None:
        raise ValueError(f"{name} is required, got None")
    if isinstance(value, torch.Tensor):
        if value.is_complex():
            raise ValueError(f"{name} must be real, got a complex tensor")
    elif np.iscomplexobj(value):
        raise ValueError(f"{name} must be real, got complex values")
    try:
        t = torch.as_tensor(value, dtype=dtype, device=device)
    except (TypeError, ValueError, RuntimeError) as exc:
        raise ValueError(f"{name} must be a numeric array, got {type(value).__name__}") from exc
    if shape is not None:
        if t.dim() != len(shape) or any(
            s is not None and s != d for s, d in zip(shape, t.shape, strict=True)
        ):
            dims = ["*" if s is None else str(s) for s in shape]
            want = "(" + ", ".join(dims) + ("," if len(dims) == 1 else "") + ")"
            raise ValueError(f"{name} must have shape {want}, got {tuple(t.shape)}")
    if not bool(torch.isfinite(t).all()):
        raise ValueError(f"{name} contains NaN or inf")
    return t


@dataclass(frozen=True)
class RobotState:
    """Planar robot pose [x, y, yaw] (m, m, rad) at time `stamp` (s), with optional velocity."""

    x: float
    y: float
    yaw: float
    stamp: float = 0.0
    v: float = 0.0
    omega: float = 0.0

    def as_array(self) -> np.ndarray:
        """(3,) [x, y, yaw]."""
        return np.array([self.x, self.y, self.yaw], dtype=np.float64)


@dataclass
class HumanTrack:
    """Observed history of one person: `stamps` (T,) s and `positions` (T, 2) m."""

    track_id: int
    stamps: np.ndarray
    positions: np.ndarray

    def __post_init__(self) -> None:
        self.stamps = np.asarray(self.stamps, dtype=np.float64)
        self.positions = np.asarray(self.positions, dtype=np.float64)
        if self.positions.ndim != 2 or self.positions.shape[1] != 2:
            raise ValueError(f"positions must have shape (T, 2), got {self.positions.shape}")
        if self.stamps.shape != (self.positions.shape[0],):
            raise ValueError(
                f"stamps must have shape ({self.positions.shape[0]},), got {self.stamps.shape}"
            )
        if not (np.isfinite(self.stamps).all() and np.isfinite(self.positions).all()):
            raise ValueError(f"track {self.track_id} contains NaN or inf")


@dataclass
class Prediction:
    """Predicted future of H people over T steps.

    mean: (H, T, 2) positions in m, or (H, T, 3) with yaw in rad.
    cov:  (H, T, 2, 2) position covariance in m² (symmetric positive semi-definite), or None
          for a deterministic prediction.
    Step t of the prediction is the state one planner step dt * (t + 1) after "now".
    """

    mean: Any
    cov: Any = None

    @property
    def num_people(self) -> int:
        return int(self.mean.shape[0])

    @staticmethod
    def empty(horizon: int) -> Prediction:
        """A prediction with no people."""
        return Prediction(mean=np.zeros((0, horizon, 2)), cov=np.zeros((0, horizon, 2, 2)))

    def validated(
        self, horizon: int, *, dtype: torch.dtype, device: torch.device | str
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Return (mean (H, horizon, 2), cov (H, horizon, 2, 2) or None) as tensors.

        Raises ValueError naming the offending field when shapes, values or the horizon are wrong.
        Predictions longer than `horizon` are truncated.
        """
        mean = as_tensor(self.mean, "prediction.mean", dtype=dtype, device=device)
        if mean.dim() != 3 or mean.shape[-1] not in (2, 3):
            raise ValueError(
                f"prediction.mean must have shape (H, T, 2) or (H, T, 3), got {tuple(mean.shape)}"
            )
        H, T = int(mean.shape[0]), int(mean.shape[1])
        if T < horizon:
            raise ValueError(
                f"prediction.mean covers {T} steps but the planner horizon is {horizon}"
            )
        mean = mean[:, :horizon, :2]
        if self.cov is None:
            return mean.contiguous(), None
        cov = as_tensor(self.cov, "prediction.cov", dtype=dtype, device=device)
        if cov.dim() != 4 or tuple(cov.shape[2:]) != (2, 2) or cov.shape[0] != H:
            raise ValueError(
                f"prediction.cov must have shape ({H}, T, 2, 2), got {tuple(cov.shape)}"
            )
        if cov.shape[1] < horizon:
            raise ValueError(
                f"prediction.cov covers {cov.shape[1]} steps but the planner horizon is {horizon}"
            )
        cov = cov[:, :horizon]
        if H > 0:
            check_covariances(cov, "prediction.cov")
        return mean.contiguous(), cov.contiguous()


def check_covariances(cov: torch.Tensor, name: str) -> None:
    """Raise ValueError unless every 2×2 matrix of cov (..., 2, 2) is symmetric positive
    semi-definite, each to a tolerance scaled by its own size (so one person's large Σ cannot
    hide another's invalid one). Names the first offending index."""
    sxx, syy = cov[..., 0, 0], cov[..., 1, 1]
    sxy, syx = cov[..., 0, 1], cov[..., 1, 0]
    scale = torch.maximum(sxx.abs(), syy.abs()).clamp_min(1e-12)  # per matrix
    tol = 1e-6 * scale
    bad_sym = (sxy - syx).abs() > 1e-5 * scale + 1e-12
    det = sxx * syy - sxy * syx
    bad_psd = (sxx < -tol) | (syy < -tol) | (det < -1e-6 * scale * scale)
    for bad, what in ((bad_sym, "symmetric"), (bad_psd, "positive semi-definite")):
        if bool(bad.any()):
            idx = tuple(int(i) for i in bad.nonzero()[0])
            m = cov[idx].tolist()
            where = f"[{', '.join(map(str, idx))}]"
            raise ValueError(f"{name}{where} must be {what}, got {m}")


@dataclass
class Plan:
    """Result of one planner step.

    control:    (2,) [v (m/s), omega (rad/s)] to apply now.
    trajectory: (N+1, 3) nominal state trajectory after the update, starting at the current state.
    controls:   (N, 2) optimised nominal control sequence before the receding-horizon shift.
    info:       diagnostics (min_cost, risk per pedestrian, timings in ms, flags).
    """

    control: torch.Tensor
    trajectory: torch.Tensor
    controls: torch.Tensor
    info: dict[str, Any] = field(default_factory=dict)


@dataclass
class PlanBatch:
    """Result of one planner step for B problems at once (`MPPIPlanner.step_batch`).

    control:    (B, 2) controls to apply now; trajectory: (B, N+1, 3); controls: (B, N, 2).
    info:       per-problem flags as (B,) bool tensors (`all_unsafe`, `all_blocked`,
                `waiting`) and the step's timings in ms.
    """

    control: torch.Tensor
    trajectory: torch.Tensor
    controls: torch.Tensor
    info: dict[str, Any] = field(default_factory=dict)


@dataclass
class EgoObservation:
    """One person's headset frame.

    pose (3,) x, y (m), yaw (rad) in the world; gaze (2,) pixels or None (blink, dropout);
    keypoints (M, 17, 2) pixels of the people in view or None; segmentation (H, W) uint8 class
    map or None (frame dropped); robot (3,) the robot's pose x, y (m), yaw (rad) in the world at
    this frame, as the twin knows it (odometry), or None (no robot): not something the headset
    sees, but what a predictor with a robot stream (`ATLASConfig.use_robot`) reads beside it.
    """

    pose: np.ndarray
    gaze: np.ndarray | None = None
    keypoints: np.ndarray | None = None
    segmentation: np.ndarray | None = None
    robot: np.ndarray | None = None
