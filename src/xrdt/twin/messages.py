"""The live protocol's message types as pydantic models of their rosbridge JSON layout.

Standard ROS 2 types (`nav_msgs/msg/Odometry`, `geometry_msgs/msg/Twist`, ...) follow the field
layout rosbridge gives them in JSON (ROS 2 stamps `{sec, nanosec}`; ROS 1 clients' `{secs,
nsecs}` are accepted too, so ROS#'s ROS 1 mode works); `xrdt_msgs/msg/*` are ours. Unknown
fields and non-finite numbers are errors, so a message that validates is one the hub can use.
`SCHEMAS` maps every type name to its model: the hub validates with it, serves its JSON schema
at `/schemas`, and records channels with it (MCAP `jsonschema` encoding, which Foxglove reads).
"""

from __future__ import annotations

import base64
import math
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

#: Bounds on what a client may send: finite is not enough, a coordinate of 1e200 m overflows
#: the arithmetic that follows (a norm, a yaw) and 1e308 m goals make every plan NaN.
COORD = 1e6  # m (and px, m/s): far beyond any map, headset image or robot
Coord = Annotated[float, Field(ge=-COORD, le=COORD)]
#: ROS 2 `int32 sec` (negative allowed) up to ROS 1's `uint32 secs`.
Sec = Annotated[int, Field(ge=-(2**31), le=2**32 - 1)]
#: ids on the wire: a signed 64-bit integer, as a ROS int64 field.
Id64 = Annotated[int, Field(ge=-(2**63), le=2**63 - 1)]
#: how far a quaternion's norm may be from 1 (float32 clients normalise to 1e-7)
QUATERNION_TOLERANCE = 1e-2


class Msg(BaseModel):
    """Base of every message: unknown fields and NaN/inf are errors."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class Time(Msg):
    """builtin_interfaces/msg/Time."""

    sec: Sec = 0
    nanosec: int = Field(0, ge=0, lt=1_000_000_000)

    @model_validator(mode="before")
    @classmethod
    def _ros1(cls, v: Any) -> Any:
        # ROS 1 clients (roslibjs/ROS# in ROS 1 mode) send {secs, nsecs}.
        if isinstance(v, dict) and ("secs" in v or "nsecs" in v):
            v = dict(v)
            v["sec"] = v.pop("secs", 0)
            v["nanosec"] = v.pop("nsecs", 0)
        return v

    def to_sec(self) -> float:
        return self.sec + self.nanosec * 1e-9

    @staticmethod
    def of(t: float) -> Time:
        sec = math.floor(t)
        ns = min(999_999_999, round((t - sec) * 1e9))
        return Time(sec=sec, nanosec=ns)


class Header(Msg):
    stamp: Time = Field(default_factory=Time)
    frame_id: str = "map"
    seq: Id64 | None = Field(None, description="ROS 1 only; ignored")


class Vector3(Msg):
    x: Coord = 0.0
    y: Coord = 0.0
    z: Coord = 0.0


class Quaternion(Msg):
    """A unit quaternion (norm within 1 % of 1): a zero or absurd one names no orientation,
    and the twin could not take a yaw from it."""

    x: float = Field(0.0, ge=-1.1, le=1.1)
    y: float = Field(0.0, ge=-1.1, le=1.1)
    z: float = Field(0.0, ge=-1.1, le=1.1)
    w: float = Field(1.0, ge=-1.1, le=1.1)

    @model_validator(mode="after")
    def _unit(self) -> Quaternion:
        n = math.sqrt(self.x**2 + self.y**2 + self.z**2 + self.w**2)
        if abs(n - 1.0) > QUATERNION_TOLERANCE:
            raise ValueError(
                f"orientation must be a unit quaternion, its norm is {n:.4g} "
                "(the identity is x = y = z = 0, w = 1)"
            )
        return self

    def yaw(self) -> float:
        """Rotation about z (rad), from a quaternion that need not be normalised."""
        n = math.sqrt(self.x**2 + self.y**2 + self.z**2 + self.w**2)
        if n < 1e-9:
            raise ValueError("orientation quaternion has zero norm")
        x, y, z, w = self.x / n, self.y / n, self.z / n, self.w / n
        return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))

    def pitch(self) -> float:
        n = math.sqrt(self.x**2 + self.y**2 + self.z**2 + self.w**2) or 1.0
        x, y, z, w = self.x / n, self.y / n, self.z / n, self.w / n
        return math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))

    @staticmethod
    def of_yaw(yaw: float, pitch: float = 0.0) -> Quaternion:
        cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
        cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
        return Quaternion(x=-sy * sp, y=cy * sp, z=sy * cp, w=cy * cp)


class Pose(Msg):
    position: Vector3 = Field(default_factory=Vector3)
    orientation: Quaternion = Field(default_factory=Quaternion)


class PoseStamped(Msg):
    """geometry_msgs/msg/PoseStamped."""

    header: Header = Field(default_factory=Header)
    pose: Pose = Field(default_factory=Pose)


class Twist(Msg):
    """geometry_msgs/msg/Twist: linear.x = v (m/s), angular.z = ω (rad/s)."""

    linear: Vector3 = Field(default_factory=Vector3)
    angular: Vector3 = Field(default_factory=Vector3)


class PoseWithCovariance(Msg):
    pose: Pose = Field(default_factory=Pose)
    covariance: list[float] = Field(
        default_factory=lambda: [0.0] * 36, min_length=36, max_length=36
    )


class TwistWithCovariance(Msg):
    twist: Twist = Field(default_factory=Twist)
    covariance: list[float] = Field(
        default_factory=lambda: [0.0] * 36, min_length=36, max_length=36
    )


class Odometry(Msg):
    """nav_msgs/msg/Odometry (pose in `map`, twist in the robot's frame)."""

    header: Header = Field(default_factory=Header)
    child_frame_id: str = "base_link"
    pose: PoseWithCovariance = Field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = Field(default_factory=TwistWithCovariance)


class Path(Msg):
    """nav_msgs/msg/Path."""

    header: Header = Field(default_factory=Header)
    poses: list[PoseStamped] = Field(default_factory=list)


class Image(Msg):
    """sensor_msgs/msg/Image; `data` is base64 in JSON, as rosbridge sends uint8[]."""

    header: Header = Field(default_factory=Header)
    height: int = Field(ge=0, le=8192)
    width: int = Field(ge=0, le=8192)
    encoding: str = "mono8"
    is_bigendian: int = 0
    step: int = Field(ge=0)
    data: str = Field(json_schema_extra={"contentEncoding": "base64"})

    @model_validator(mode="after")
    def _size(self) -> Image:
        if self.encoding != "mono8":
            raise ValueError(f"encoding must be mono8 (class labels), got {self.encoding!r}")
        try:
            n = len(base64.b64decode(self.data, validate=True))
        except ValueError as exc:
            raise ValueError(f"data is not base64: {exc}") from exc
        if self.step != self.width or n != self.height * self.step:
            raise ValueError(
                f"data holds {n} bytes; a {self.width}x{self.height} mono8 image with step "
                f"{self.step} holds {self.height * self.width}"
            )
        return self

    def pixels(self) -> Any:
        import numpy as np

        raw = np.frombuffer(base64.b64decode(self.data), dtype=np.uint8)
        return raw.reshape(self.height, self.width).copy()

    @staticmethod
    def of(pixels: Any, stamp: float) -> Image:
        import numpy as np

        a = np.ascontiguousarray(pixels, dtype=np.uint8)
        return Image(
            header=Header(stamp=Time.of(stamp), frame_id="camera"),
            height=a.shape[0],
            width=a.shape[1],
            step=a.shape[1],
            data=base64.b64encode(a.tobytes()).decode(),
        )


class MapMetaData(Msg):
    """nav_msgs/msg/MapMetaData: cell size (m), size in cells, the pose of cell (0, 0)'s corner."""

    map_load_time: Time = Field(default_factory=Time)
    resolution: float = Field(gt=0, le=10)
    width: int = Field(gt=0, le=4096)
    height: int = Field(gt=0, le=4096)
    origin: Pose = Field(default_factory=Pose)


class OccupancyGrid(Msg):
    """nav_msgs/msg/OccupancyGrid: row-major cells, -1 unknown, 0..100 occupancy probability."""

    header: Header = Field(default_factory=Header)
    info: MapMetaData
    data: list[int] = Field(max_length=4096 * 4096)

    @model_validator(mode="after")
    def _cells(self) -> OccupancyGrid:
        n = self.info.width * self.info.height
        if len(self.data) != n:
            raise ValueError(
                f"data holds {len(self.data)} cells; a {self.info.width}x{self.info.height} "
                f"grid holds {n}"
            )
        if self.data and (min(self.data) < -1 or max(self.data) > 100):
            raise ValueError("cells must be -1 (unknown) or 0..100")
        return self


class LaserScan(Msg):
    """sensor_msgs/msg/LaserScan (in the robot's frame; ranges outside [range_min, range_max]
    are no return)."""

    header: Header = Field(default_factory=Header)
    angle_min: float = Field(ge=-4 * math.pi, le=4 * math.pi)
    angle_max: float = Field(ge=-4 * math.pi, le=4 * math.pi)
    angle_increment: float = Field(gt=0, le=2 * math.pi)
    time_increment: Coord = 0.0
    scan_time: Coord = 0.0
    range_min: float = Field(ge=0)
    range_max: float = Field(gt=0, le=100)
    ranges: list[Coord | None] = Field(max_length=8192)
    intensities: list[Coord] = Field(default_factory=list, max_length=8192)


class RegionOfInterest(Msg):
    x_offset: int = 0
    y_offset: int = 0
    height: int = 0
    width: int = 0
    do_rectify: bool = False


class CameraInfo(Msg):
    """sensor_msgs/msg/CameraInfo (pinhole: k = [fx 0 cx; 0 fy cy; 0 0 1])."""

    header: Header = Field(default_factory=Header)
    height: int = Field(gt=0)
    width: int = Field(gt=0)
    distortion_model: str = "plumb_bob"
    d: list[Coord] = Field(default_factory=list, max_length=16)
    k: list[Coord] = Field(min_length=9, max_length=9)
    r: list[Coord] = Field(default_factory=lambda: [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0])
    p: list[Coord] = Field(default_factory=lambda: [0.0] * 12)
    binning_x: int = 0
    binning_y: int = 0
    roi: RegionOfInterest = Field(default_factory=RegionOfInterest)

    @field_validator("k")
    @classmethod
    def _focal(cls, k: list[float]) -> list[float]:
        if k[0] <= 0 or k[4] <= 0:
            raise ValueError("k[0] (fx) and k[4] (fy) must be positive")
        return k


class EyeGaze(Msg):
    """xrdt_msgs/msg/EyeGaze: the gaze ray in `map` (origin, unit direction), the tracker's
    validity, and the fixation in the headset camera's pixels (u, v) where the headset knows it."""

    header: Header = Field(default_factory=Header)
    origin: Vector3 = Field(default_factory=Vector3)
    direction: Vector3 = Field(default_factory=lambda: Vector3(x=1.0))
    valid: bool = True
    u: Coord | None = None
    v: Coord | None = None

    @model_validator(mode="after")
    def _unit(self) -> EyeGaze:
        d = self.direction
        n = math.sqrt(d.x**2 + d.y**2 + d.z**2)
        if abs(n - 1.0) > 1e-3:
            raise ValueError(f"direction must be a unit vector, its norm is {n:.4g}")
        return self


class Keypoint(Msg):
    x: Coord
    y: Coord
    score: float = Field(1.0, ge=0, le=1)


class PersonKeypoints(Msg):
    id: Id64
    keypoints: list[Keypoint] = Field(min_length=17, max_length=17)


class Keypoints2D(Msg):
    """xrdt_msgs/msg/Keypoints2D: 17 COCO joints (pixels) per person in view."""

    header: Header = Field(default_factory=Header)
    people: list[PersonKeypoints] = Field(default_factory=list, max_length=256)


class TrackedPerson(Msg):
    id: Id64
    position: Vector3
    velocity: Vector3 = Field(default_factory=Vector3)


class TrackedPersonArray(Msg):
    """xrdt_msgs/msg/TrackedPersonArray: people seen by a tracker (no headset), in `map`."""

    header: Header = Field(default_factory=Header)
    people: list[TrackedPerson] = Field(default_factory=list, max_length=1024)
    coverage: list[Vector3] = Field(
        default_factory=list,
        max_length=256,
        description="the area the tracker observes, a polygon in map (empty: not said); the "
        "twin counts it empty but for the people listed",
    )


class PersonPrediction(Msg):
    id: int
    t0: float = Field(description="time of the first predicted step minus dt, s (hub clock)")
    dt: float = Field(gt=0)
    means: list[list[float]] = Field(description="(N, 2) predicted positions, m")
    covariances: list[list[float]] = Field(description="(N, 4) row-major 2x2 covariances, m²")


class PredictionArray(Msg):
    """xrdt_msgs/msg/PredictionArray."""

    header: Header = Field(default_factory=Header)
    predictions: list[PersonPrediction] = Field(default_factory=list)


class Color(Msg):
    r: float = Field(1.0, ge=0, le=1)
    g: float = Field(1.0, ge=0, le=1)
    b: float = Field(1.0, ge=0, le=1)
    a: float = Field(1.0, ge=0, le=1)


class Overlay(Msg):
    """One thing the AR layer draws: a polyline (path), a box (footprint), an ellipse
    (uncertainty, points = [centre], size = semi-axes, angle) or a label."""

    id: str
    kind: Literal["path", "box", "ellipse", "label"]
    points: list[Vector3] = Field(default_factory=list)
    size: Vector3 = Field(default_factory=Vector3)
    angle: float = 0.0
    color: Color = Field(default_factory=Color)
    text: str = ""


class OverlayArray(Msg):
    """xrdt_msgs/msg/OverlayArray."""

    header: Header = Field(default_factory=Header)
    overlays: list[Overlay] = Field(default_factory=list)


class TwinRobot(Msg):
    x: float
    y: float
    yaw: float
    v: float
    omega: float
    age: float = Field(description="age of the odometry at the tick, s")


class TwinPerson(Msg):
    id: int
    x: float
    y: float
    source: str = Field(description="headset/<id> or tracked")
    age: float = Field(description="age of the newest observation at the tick, s")
    stamp: float = Field(0.0, description="sender's stamp of that observation (its clock), s")


class Watchdog(Msg):
    state: Literal["ok", "slow", "hold"] = Field(
        description="hold: zero velocity; slow: capped near a lost person; ok"
    )
    reasons: list[str] = Field(default_factory=list)
    speed_limit: float | None = Field(None, description="the cap while slow, m/s")


class LostPerson(Msg):
    """A person whose stream stopped (twin/lost.py): kept until their region is observed
    empty or an operator clears them (`/xrdt/clear_lost`)."""

    id: int
    source: str = Field(description="headset/<id> or tracked")
    x: float = Field(description="where they were last seen, m (map)")
    y: float
    since: float = Field(description="hub time they were last seen, s")
    unseen_s: float = Field(description="s since then, at the tick")
    distance: float = Field(
        description="robot centre to the nearest place they could be, m (-1: no robot)"
    )
    region: list[list[float]] = Field(
        default_factory=list, description="(V, 2) outline of where they could be, m (map)"
    )


class TwinState(Msg):
    """xrdt_msgs/msg/TwinState: what one tick saw and did."""

    header: Header = Field(default_factory=Header)
    tick: int
    robot: TwinRobot | None = None
    people: list[TwinPerson] = Field(default_factory=list)
    lost: list[LostPerson] = Field(default_factory=list, description="people the twin has lost")
    goal: list[float] | None = None
    risk: list[float] = Field(default_factory=list, description="per person, the planner's")
    command: list[float] = Field(description="[v, ω] published")
    planned: list[float] = Field(description="[v, ω] the planner chose, before the gate")
    watchdog: Watchdog
    estop: bool = False
    tick_ms: float = 0.0
    deadline_misses: int = 0
    samples: int = Field(
        0,
        ge=0,
        description="the planner's samples this tick: fewer than K when the tick's "
        "time budget was short (twin/anytime.py); 0: it did not plan",
    )


class SetBoolRequest(Msg):
    """std_srvs/srv/SetBool request."""

    data: bool = False


class SetBoolResponse(Msg):
    success: bool
    message: str = ""


class ClearLostRequest(Msg):
    """xrdt_msgs/srv/ClearLost request (`/xrdt/clear_lost`, operator): the lost people the
    operator confirms are gone, by track id (empty: every lost person)."""

    ids: list[Id64] = Field(default_factory=list, max_length=4096)


class ClearLostResponse(Msg):
    success: bool
    message: str = ""
    cleared: list[int] = Field(default_factory=list)


class StrategyChoice(Msg):
    """xrdt_msgs/msg/StrategyChoice (`/xrdt/strategy`, the operator): the strategy the planner
    follows, by name (a name of the hub's strategies, `/xrdt/whatif`'s list)."""

    name: str = Field(min_length=1, max_length=40)


class Interval(Msg):
    """A mean and its 95% confidence interval."""

    mean: float
    lo: float
    hi: float


class StrategyScore(Msg):
    """One strategy's simulated outcome (twin/whatif.py): times s, distances m."""

    name: str
    description: str = ""
    behaviour: str = "go"
    rank: int
    score: float
    time_to_goal: Interval
    reached: float = Field(ge=0, le=1, description="fraction of rollouts that reached the goal")
    spread: list[float] = Field(description="5th and 95th percentile time to goal of the rollouts")
    min_distance: Interval
    contact: Interval = Field(description="P(within the collision distance at some step)")
    people_delay: Interval = Field(description="person-seconds lost against walking freely")
    person: int = Field(-1, description="track id of the person approached closest (-1: none)")
    crossing: list[float] = Field(
        default_factory=list, description="[s from now, x, y] of that closest approach, or []"
    )
    path: list[Vector3] = Field(default_factory=list, description="mean robot path, 0.5 s apart")


class WhatIfResult(Msg):
    """xrdt_msgs/msg/WhatIfResult (`/xrdt/whatif` topic and the service's response): every
    strategy simulated from the twin at t, ranked (best first)."""

    header: Header
    duration: float
    rollouts: int
    samples: int
    sigma: float = Field(description="the chance constraint's risk level, beside `contact`")
    wall_ms: float
    age: float = Field(
        0.0,
        ge=0,
        description="s from the twin snapshot it simulated from (the header's stamp) "
        "to its publication: what it says is about the twin that long ago",
    )
    strategies: list[StrategyScore]


class WhatIfRequest(Msg):
    """xrdt_msgs/srv/WhatIf request: 0 keeps the hub's setting."""

    duration: float = Field(0.0, ge=0, le=120)
    rollouts: int = Field(0, ge=0, le=256)


class DecisionReasons(Msg):
    person: int = Field(-1, description="track id of the person the decision is about")
    crossing_t: float = Field(-1.0, description="s from the what-if's time to the crossing")
    crossing: Vector3 = Field(default_factory=Vector3, description="where (map)")
    risk: float = Field(0.0, description="simulated contact probability of the strategy")
    sigma: float = 0.0
    expected_time_s: float = Field(0.0, description="simulated time to the goal")
    expected_delay_s: float = Field(0.0, description="against the fastest strategy")
    people_delay_s: float = 0.0
    text: str = ""


class Decision(Msg):
    """xrdt_msgs/msg/Decision (`/xrdt/decision`): the strategy the planner follows, why, and
    the alternatives' scores (from the latest what-if)."""

    header: Header
    strategy: str
    auto: bool = Field(description="chosen by the hub (best-ranked), not by the operator")
    reasons: DecisionReasons
    alternatives: list[StrategyScore] = Field(default_factory=list)
    age: float = Field(
        -1.0, description="s since the snapshot of the what-if behind the reasons (-1: none)"
    )
    current: bool = Field(
        False,
        description="that what-if is at most 1 s old; an older one is not the twin now, "
        "so its reasons are marked stale",
    )


#: Every message type of the protocol by its ROS name.
SCHEMAS: dict[str, type[Msg]] = {
    "nav_msgs/msg/Odometry": Odometry,
    "nav_msgs/msg/Path": Path,
    "geometry_msgs/msg/Twist": Twist,
    "geometry_msgs/msg/PoseStamped": PoseStamped,
    "sensor_msgs/msg/Image": Image,
    "sensor_msgs/msg/CameraInfo": CameraInfo,
    "nav_msgs/msg/OccupancyGrid": OccupancyGrid,
    "sensor_msgs/msg/LaserScan": LaserScan,
    "xrdt_msgs/msg/EyeGaze": EyeGaze,
    "xrdt_msgs/msg/Keypoints2D": Keypoints2D,
    "xrdt_msgs/msg/TrackedPersonArray": TrackedPersonArray,
    "xrdt_msgs/msg/PredictionArray": PredictionArray,
    "xrdt_msgs/msg/OverlayArray": OverlayArray,
    "xrdt_msgs/msg/TwinState": TwinState,
    "xrdt_msgs/msg/StrategyChoice": StrategyChoice,
    "xrdt_msgs/msg/WhatIfResult": WhatIfResult,
    "xrdt_msgs/msg/Decision": Decision,
    "xrdt_msgs/srv/WhatIf_Request": WhatIfRequest,
    "std_srvs/srv/SetBool_Request": SetBoolRequest,
    "std_srvs/srv/SetBool_Response": SetBoolResponse,
    "xrdt_msgs/srv/ClearLost_Request": ClearLostRequest,
    "xrdt_msgs/srv/ClearLost_Response": ClearLostResponse,
}


def stamp_of(msg: dict[str, Any]) -> float:
    """The header stamp of a message in its JSON form, s."""
    s = msg["header"]["stamp"]
    return float(s["sec"] + s["nanosec"] * 1e-9)


def normalise_type(name: str) -> str:
    """`nav_msgs/Odometry` (ROS 1 and roslibpy's short form) → `nav_msgs/msg/Odometry`."""
    parts = name.split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return name


def json_schemas() -> dict[str, Any]:
    """Every type's JSON schema, by type name (`/schemas`)."""
    return {name: model.model_json_schema() for name, model in SCHEMAS.items()}
