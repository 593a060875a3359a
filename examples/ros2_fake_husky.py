"""A fake Clearpath Husky for trying `xrdt robot-bridge` without a robot: a real rclpy node that
integrates `/cmd_vel` as a unicycle (Husky limits) and publishes `/odometry/filtered` at 50 Hz in
its `odom` frame, as `husky_control` does.

Run it in the ROS 2 environment the Makefile installs (`make ros2`):

    .venv/bin/xrdt-ros2 python examples/ros2_fake_husky.py [--stamped]

It keeps the last command until a new one arrives (no controller timeout), so what stops it is
the bridge's zero command. It prints one line per second: pose, speed and commands received.
"""

from __future__ import annotations

import argparse
import math
import time

import rclpy
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node

V_MAX, W_MAX = 1.0, 1.0  # Husky A200: m/s, rad/s


class FakeHusky(Node):
    def __init__(self, stamped: bool, rate: float) -> None:
        super().__init__("fake_husky")
        self.x = self.y = self.yaw = 0.0
        self.v = self.w = 0.0
        self.cmds = 0
        kind = TwistStamped if stamped else Twist
        self.create_subscription(kind, "/cmd_vel", self.on_cmd, 10)
        self.pub = self.create_publisher(Odometry, "/odometry/filtered", 10)
        self.last = time.monotonic()
        self.create_timer(1.0 / rate, self.tick)
        self.create_timer(1.0, self.report)

    def on_cmd(self, msg: Twist | TwistStamped) -> None:
        t = msg.twist if isinstance(msg, TwistStamped) else msg
        v, w = t.linear.x, t.angular.z
        if not (math.isfinite(v) and math.isfinite(w)):
            v = w = 0.0
        self.v = max(-V_MAX, min(V_MAX, v))
        self.w = max(-W_MAX, min(W_MAX, w))
        self.cmds += 1

    def tick(self) -> None:
        now = time.monotonic()
        dt, self.last = now - self.last, now
        # exact unicycle step over dt (the zero-order hold xrdt's planner assumes)
        if abs(self.w) > 1e-9:
            self.x += self.v / self.w * (math.sin(self.yaw + self.w * dt) - math.sin(self.yaw))
            self.y -= self.v / self.w * (math.cos(self.yaw + self.w * dt) - math.cos(self.yaw))
        else:
            self.x += self.v * math.cos(self.yaw) * dt
            self.y += self.v * math.sin(self.yaw) * dt
        self.yaw = math.atan2(math.sin(self.yaw + self.w * dt), math.cos(self.yaw + self.w * dt))
        m = Odometry()
        m.header.stamp = self.get_clock().now().to_msg()
        m.header.frame_id = "odom"
        m.child_frame_id = "base_link"
        m.pose.pose.position.x, m.pose.pose.position.y = self.x, self.y
        m.pose.pose.orientation.z = math.sin(self.yaw / 2)
        m.pose.pose.orientation.w = math.cos(self.yaw / 2)
        m.twist.twist.linear.x, m.twist.twist.angular.z = self.v, self.w
        self.pub.publish(m)

    def report(self) -> None:
        print(
            f"fake_husky x={self.x:.3f} y={self.y:.3f} yaw={self.yaw:.3f} v={self.v:.3f} "
            f"w={self.w:.3f} cmds={self.cmds}",
            flush=True,
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--stamped", action="store_true", help="/cmd_vel as TwistStamped (Jazzy)")
    ap.add_argument("--rate", type=float, default=50.0, help="odometry rate, Hz")
    ap.add_argument("--duration", type=float, default=None, help="stop after this many s")
    a = ap.parse_args()
    rclpy.init()
    node = FakeHusky(a.stamped, a.rate)
    t_end = math.inf if a.duration is None else time.monotonic() + a.duration
    try:
        while rclpy.ok() and time.monotonic() < t_end:
            rclpy.spin_once(node, timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
