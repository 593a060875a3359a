"""Robot dynamics: a batched unicycle (differential drive) with velocity and acceleration limits.

State s = [x, y, yaw] (m, m, rad), control u = [v, omega] (m/s, rad/s), held constant over each
step of length dt (zero-order hold). The discretisation is exact for that hold:

    yaw'  = yaw + omega * dt
    x'    = x + v * dt * sinc(omega * dt / 2) * cos(yaw + omega * dt / 2)
    y'    = y + v * dt * sinc(omega * dt / 2) * sin(yaw + omega * dt / 2)

with sinc(a) = sin(a) / a (the chord of the arc driven in dt), which reduces to straight-line
motion as omega -> 0 without a branch.
"""

from __future__ import annotations

import math

import torch
from pydantic import BaseModel, ConfigDict, Field, model_validator

from xrdt.catalog import ROBOTS as _ROBOTS


class UnicycleLimits(BaseModel):
    """Velocity and acceleration limits of a unicycle robot (SI units)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    v_min: float = Field(0.0, description="minimum forward speed, m/s (0: no reversing)")
    v_max: float = Field(1.0, gt=0, description="maximum forward speed, m/s")
    omega_max: float = Field(1.5, gt=0, description="maximum |yaw rate|, rad/s")
    accel_max: float | None = Field(
        3.0, gt=0, description="maximum |dv/dt|, m/s²; None disables the limit"
    )
    alpha_max: float | None = Field(
        6.0, gt=0, description="maximum |d omega/dt|, rad/s²; None disables the limit"
    )
    radius: float = Field(0.5, gt=0, description="footprint radius, m")

    @model_validator(mode="after")
    def _check(self) -> UnicycleLimits:
        if self.v_min > self.v_max:
            raise ValueError(f"v_min ({self.v_min}) must not exceed v_max ({self.v_max})")
        return self


#: Clearpath Husky A200: it drives 1.0 m/s forwards and backwards and turns in place
#: (Clearpath's specification). Ours: reversing is limited to 0.5 m/s, because the robot backs
#: into space only its map covers (no rear-facing sensing in the paper's set-up); |omega| <= 1.5
#: rad/s, footprint radius 0.5 m. Acceleration limits 3 m/s² and 6 rad/s² follow the
#: husky_control package's diff-drive controller configuration. Reversing lets the robot hold
#: still: with v >= 0 the projection of MPPI's symmetric noise onto the limits biases the averaged
#: speed upwards, and a robot that means to wait creeps forwards and circles.
HUSKY = UnicycleLimits(v_min=-0.5)

#: The paper's configuration (PAPER.md): forwards only, v in [0, 1] m/s; otherwise as HUSKY.
HUSKY_FORWARD = UnicycleLimits(v_min=0.0)

#: Robot presets by name (`robot:` in experiment files): `xrdt.catalog.ROBOTS`.
ROBOTS = _ROBOTS


def wrap_angle(theta: torch.Tensor) -> torch.Tensor:
    """Wrap angles to (-pi, pi]."""
    return math.pi - torch.remainder(math.pi - theta, 2 * math.pi)


class Unicycle:
    """Batched unicycle model with limits. All tensors are float on one device."""

    def __init__(self, limits: UnicycleLimits | None = None) -> None:
        self.limits = limits if limits is not None else HUSKY
        self._cache: dict[tuple, tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = {}

    def _bounds(
        self, device: torch.device, dtype: torch.dtype, dt: float
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(lo, hi, per-step change limit), each (2,), cached per device, dtype and dt."""
        key = (device, dtype, float(dt))
        if key not in self._cache:
            lim = self.limits
            inf = float("inf")
            lo, hi = self.control_bounds(device, dtype)
            step = torch.tensor(
                [
                    lim.accel_max * dt if lim.accel_max is not None else inf,
                    lim.alpha_max * dt if lim.alpha_max is not None else inf,
                ],
                device=device,
                dtype=dtype,
            )
            self._cache[key] = (lo, hi, step)
        return self._cache[key]

    @property
    def radius(self) -> float:
        return self.limits.radius

    def control_bounds(
        self, device: torch.device | str = "cpu", dtype: torch.dtype = torch.float32
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Lower and upper control bounds, each (2,)."""
        lim = self.limits
        lo = torch.tensor([lim.v_min, -lim.omega_max], device=device, dtype=dtype)
        hi = torch.tensor([lim.v_max, lim.omega_max], device=device, dtype=dtype)
        return lo, hi

    def clamp_controls(
        self, controls: torch.Tensor, dt: float, previous: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Project controls (..., N, 2) onto the velocity and acceleration limits.

        `previous` (2,), or (..., 2) broadcastable to controls' leading dims (one per sequence),
        is the control applied in the step before the sequence starts; the acceleration limit
        bounds each step's change from the one before it. Returns a new tensor.
        """
        lo, hi, step = self._bounds(controls.device, controls.dtype, dt)
        out = torch.clamp(controls, lo, hi)
        lim = self.limits
        if previous is None or (lim.accel_max is None and lim.alpha_max is None):
            return out
        # A few sequences (the nominal's final clamp): plain Python beats per-op dispatch.
        if (
            out.numel() <= 4096
            and out.numel() <= 8 * out.shape[-2] * 2
            and out.device.type == "cpu"
        ):
            return self._clamp_small(out, dt, previous, lo, hi)
        prev = torch.clamp(previous.to(out), lo, hi)
        # The rate limit is a sequential scan over the horizon. Scanning a time-major contiguous
        # copy with in-place clamps is the fastest eager form measured here (about 3x faster
        # than strided slices of the (..., N, 2) layout).
        tm = out.movedim(-2, 0).contiguous()  # (N, ..., 2)
        p = prev.expand_as(tm[0])
        for t in range(tm.shape[0]):
            torch.clamp(tm[t], p - step, p + step, out=tm[t])
            p = tm[t]
        return tm.movedim(0, -2).contiguous()

    def _clamp_small(
        self,
        out: torch.Tensor,
        dt: float,
        previous: torch.Tensor,
        lo: torch.Tensor,
        hi: torch.Tensor,
    ) -> torch.Tensor:
        """The same rate limit for a few sequences, in plain Python (no per-op dispatch)."""
        lim = self.limits
        inf = float("inf")
        step = (
            lim.accel_max * dt if lim.accel_max is not None else inf,
            lim.alpha_max * dt if lim.alpha_max is not None else inf,
        )
        lo_l, hi_l = lo.tolist(), hi.tolist()
        flat = out.reshape(-1, out.shape[-2], 2)
        # previous: (2,) for every sequence, or one per sequence (broadcast to out's leading dims).
        prevs = previous.to(out).expand(*out.shape[:-2], 2).reshape(-1, 2).tolist()
        rows = flat.tolist()
        for seq, p0 in zip(rows, prevs, strict=True):
            p = [min(max(float(x), lo_l[i]), hi_l[i]) for i, x in enumerate(p0)]
            for u in seq:
                for i in range(2):
                    u[i] = min(max(u[i], p[i] - step[i]), p[i] + step[i])
                    p[i] = u[i]
        return torch.tensor(rows, dtype=out.dtype, device=out.device).reshape(out.shape)

    @staticmethod
    def step(state: torch.Tensor, control: torch.Tensor, dt: float) -> torch.Tensor:
        """One exact step: state (..., 3), control (..., 2) -> next state (..., 3)."""
        v, w = control[..., 0], control[..., 1]
        yaw = state[..., 2]
        half = w * (0.5 * dt)
        chord = v * dt * torch.sinc(half / math.pi)
        mid = yaw + half
        return torch.stack(
            (
                state[..., 0] + chord * torch.cos(mid),
                state[..., 1] + chord * torch.sin(mid),
                wrap_angle(yaw + w * dt),
            ),
            dim=-1,
        )

    @staticmethod
    def rollout(state: torch.Tensor, controls: torch.Tensor, dt: float) -> torch.Tensor:
        """Integrate controls (K, N, 2) from state (3,) or (K, 3); returns states (K, N+1, 3).

        Vectorised over time with cumulative sums (no Python loop): yaw is the running sum of
        omega * dt, and positions the running sum of the exact per-step chords.
        """
        K, N = controls.shape[0], controls.shape[1]
        s0 = state.expand(K, 3) if state.dim() == 1 else state
        v, w = controls[..., 0], controls[..., 1]
        dyaw = w * dt
        yaw_end = s0[:, 2:3] + torch.cumsum(dyaw, dim=1)  # yaw after each step, (K, N)
        mid = yaw_end - 0.5 * dyaw
        chord = v * dt * torch.sinc(dyaw / (2 * math.pi))
        x = s0[:, 0:1] + torch.cumsum(chord * torch.cos(mid), dim=1)
        y = s0[:, 1:2] + torch.cumsum(chord * torch.sin(mid), dim=1)
        out = torch.empty(K, N + 1, 3, dtype=controls.dtype, device=controls.device)
        out[:, 0] = s0
        out[:, 1:, 0] = x
        out[:, 1:, 1] = y
        out[:, 1:, 2] = wrap_angle(yaw_end)
        return out
