"""A headset in 20 lines: stock roslibpy streams a head pose to the xrdt hub and prints the plan.

xrdt serve --insecure-local &     # the hub on ws://127.0.0.1:9090, no tokens
python examples/roslibpy_headset.py [--port 9090] [--seconds 5]
"""

import argparse
import math
import time

import roslibpy

ap = argparse.ArgumentParser()
ap.add_argument("--port", type=int, default=9090)
ap.add_argument("--seconds", type=float, default=5.0)
args = ap.parse_args()

ros = roslibpy.Ros(host="127.0.0.1", port=args.port)
ros.run(timeout=10)
pose = roslibpy.Topic(ros, "/headset/quest1/pose", "geometry_msgs/msg/PoseStamped")
plan = roslibpy.Topic(ros, "/xrdt/plan", "nav_msgs/msg/Path")
plan.subscribe(lambda m: print(f"plan: {len(m['poses'])} poses"))
t0 = time.time()
while time.time() - t0 < args.seconds:  # walk along -x at 1.2 m/s, 10 Hz
    t, x, yaw = time.time(), 10.0 - 1.2 * (time.time() - t0), math.pi
    pose.publish(roslibpy.Message({
        "header": {"stamp": {"sec": int(t), "nanosec": int(t % 1 * 1e9)}, "frame_id": "map"},
        "pose": {"position": {"x": x, "y": 0.5, "z": 1.65},
                 "orientation": {"x": 0, "y": 0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}},
    }))  # fmt: skip
    time.sleep(0.1)
ros.close()
