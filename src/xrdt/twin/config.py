"""The hub's configuration (`xrdt serve --config FILE`, YAML or TOML): what it plans with (the
experiments' `SetupConfig`: scenario world, predictor, planner settings, robot), how fast, and
its safety and input limits."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, model_validator

from xrdt.config_files import load_config
from xrdt.experiments.config import PlannerName, SetupConfig
from xrdt.twin.lost import LostConfig
from xrdt.twin.whatif import WhatIfConfig


class WatchdogConfig(BaseModel):
    """When the hub holds the robot (zero velocity), ours: the paper gives none."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    odom_max_age: float = Field(0.3, gt=0, le=10, description="odometry older than this holds, s")
    person_max_age: float = Field(
        0.5, gt=0, le=10, description="a person unseen for this long is lost (twin/lost.py), s"
    )
    check_hz: float = Field(20.0, ge=1, le=1000, description="how often freshness is checked")
    hold_on_operator_loss: bool = Field(
        True, description="hold when the client that set the goal disconnects"
    )
    lost: LostConfig = Field(
        default_factory=LostConfig, description="people whose stream stopped (twin/lost.py)"
    )

    @model_validator(mode="before")
    @classmethod
    def _no_forgetting(cls, v: Any) -> Any:
        # Configs and recordings written before lost people existed name `forget_after`: a
        # person is no longer dropped on a timer, so the value has no use left.
        if isinstance(v, dict) and "forget_after" in v:
            v = {k: x for k, x in v.items() if k != "forget_after"}
        return v


class HubConfig(SetupConfig):
    """`xrdt serve`: the twin hub."""

    host: str = Field("127.0.0.1", description="address to listen on")
    port: int = Field(9090, ge=0, le=65535, description="WebSocket + HTTP port (rosbridge's)")
    method: PlannerName = Field("ha-mppi", description="a name of planning.PLANNERS")
    peds: int | None = Field(None, ge=0, description="people of the scenario's trial (world)")
    tick_hz: float = Field(10.0, gt=0, le=100, description="planning rate")
    deadline_ms: float | None = Field(
        None, gt=0, description="a tick longer than this is a miss (default: the period)"
    )
    anytime: bool = Field(
        True,
        description="plan each tick with as many of the K samples as fit `plan_budget` of the "
        "deadline (down to K/4; twin/anytime.py), so that a slow tick degrades the plan instead "
        "of missing the deadline and holding the robot; false: always K",
    )
    plan_budget: float = Field(
        0.6, gt=0, le=1, description="the share of the deadline a tick's planning aims at"
    )
    goal_tolerance: float = Field(0.3, gt=0, description="goal reached within this, m")
    device: str = Field("cpu", description="torch device of the planner and predictor")
    threads: int = Field(1, ge=1, description="torch threads of the tick (1: exact replay)")
    tick_process: bool = Field(
        True, description="plan in a child process, away from the hub's I/O (False: a thread)"
    )
    watchdog: WatchdogConfig = Field(default_factory=WatchdogConfig)
    tokens: str | None = Field(
        None, description="token file (`xrdt token new`): every client authenticates"
    )
    insecure_local: bool = Field(
        False,
        description="development: unauthenticated clients get every right; the hub then "
        "listens on loopback only",
    )
    headset_goals: bool = Field(
        False, description="headset tokens may publish /xrdt/goal and /xrdt/strategy"
    )
    strategies: str | None = Field(
        None, description="strategy file (twin/strategies.py) added to the shipped four"
    )
    strategy: str | None = Field(None, description="the strategy at start (None: none, `go`)")
    whatif: WhatIfConfig = Field(default_factory=WhatIfConfig)
    whatif_every: float | None = Field(
        None, gt=0, description="run a what-if every this many s while planning (None: on call)"
    )
    auto_strategy: bool = Field(
        False, description="after each what-if the best-ranked strategy becomes the planner's"
    )
    auth_timeout: float = Field(
        10.0, gt=0, description="a client that has not authenticated by then is closed, s"
    )
    foxglove_port: int | None = Field(
        None, ge=0, le=65535, description="also serve the Foxglove live view on this port"
    )
    tls_cert: str | None = Field(None, description="PEM certificate: serve wss:// and https://")
    tls_key: str | None = Field(None, description="PEM private key of tls_cert")
    max_message_bytes: int = Field(
        4 << 20, ge=1024, le=1 << 30, description="largest accepted frame, bytes"
    )
    rate_limit: float = Field(1000.0, gt=0, le=1e6, description="messages per second per client")
    rate_burst: float = Field(
        2000.0, ge=1, le=1e7, description="messages a client may send at once"
    )
    role_rate_limit: float = Field(
        2000.0, gt=0, le=1e7, description="messages per second of all clients of one role"
    )
    total_rate_limit: float = Field(
        4000.0, gt=0, le=1e7, description="messages per second of all clients together"
    )
    max_connections: int = Field(
        256, ge=1, le=65536, description="open connections at most (more are refused)"
    )
    max_people: int = Field(
        256, ge=1, le=100_000, description="people the twin keeps at most (seen and lost)"
    )
    max_people_per_client: int = Field(
        64, ge=1, le=100_000, description="people one client (a tracker) may feed at most"
    )
    queue_length: int = Field(
        100, ge=1, le=10_000, description="per-subscription queue when the client asks for 0"
    )
    max_extrapolation: float = Field(
        0.2, ge=0, le=2, description="stream extrapolation to a tick, s"
    )
    align_ticks: bool = Field(
        True,
        description="tick just after the headsets' frames arrive (twin/phase.py) rather than "
        "at the phase the hub started with",
    )
    align_margin: float = Field(
        0.015, ge=0, description="how long after the headsets' frames arrive a tick starts, s"
    )

    @property
    def period(self) -> float:
        return 1.0 / self.tick_hz

    @property
    def deadline(self) -> float:
        return (self.deadline_ms / 1e3) if self.deadline_ms else self.period


def load_hub_config(path: str | Path) -> HubConfig:
    return load_config(path, HubConfig, what="hub config")
