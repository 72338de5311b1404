"""Records a drive of the simulated chair as a ROS 2 peer would, and writes the bag with
stock Python writers only (the `mcap` package's writer, `rosbags` for the definitions):

    python ros2_drive_bag.py ENDPOINT OUT.mcap

Against `conav sim --ros2-domain 0` in the corridor: sends a /goal_pose to the training
area behind the chair (a turn about and 3.5 m), and records /scan (sensor_msgs/LaserScan,
the planar scan) and /odom (nav_msgs/Odometry) until the goal is reached, with
/tf_static as a late joiner gets it. The bag has no other topic: what a lab with a planar
laser and wheel odometry would have, in zstd chunks as rosbag2 writes them. Prints `all ok`.
"""

import json
import math
import struct
import sys
import threading
import time

import zenoh
from mcap.writer import CompressionType, Writer
from rosbags.typesys import Stores, get_typestore

ENDPOINT, OUT = sys.argv[1], sys.argv[2]
CHAIR = "chair1"
TS = get_typestore(Stores.ROS2_JAZZY)
TOPICS = {
    "/scan": "sensor_msgs/msg/LaserScan",
    "/odom": "nav_msgs/msg/Odometry",
    "/tf_static": "tf2_msgs/msg/TFMessage",
}


def fail(what):
    print(f"FAIL: {what}", flush=True)
    sys.exit(1)


def key(topic):
    ty = TOPICS[topic]
    pkg, kind, name = ty.split("/")
    return f"0/{topic.strip('/')}/{pkg}::{kind}::dds_::{name}_/{TS.hash_rihs01(ty)}"


def source_time_ns(sample):
    att = sample.attachment
    if att is None or len(att.to_bytes()) != 33:
        fail(f"a sample on {sample.key_expr} without rmw_zenoh's attachment")
    return struct.unpack_from("<qq", att.to_bytes())[1]


recorded = []
lock = threading.Lock()


def recorder(topic):
    def on_sample(sample):
        with lock:
            recorded.append((topic, source_time_ns(sample), bytes(sample.payload.to_bytes())))

    return on_sample


conf = zenoh.Config()
conf.insert_json5("connect/endpoints", json.dumps([ENDPOINT]))
conf.insert_json5("scouting/multicast/enabled", "false")
with zenoh.open(conf) as session:
    statuses = []
    subs = [session.declare_subscriber(key(t), recorder(t)) for t in ("/scan", "/odom")]
    subs.append(session.declare_subscriber(f"conav/{CHAIR}/state/status", lambda s: statuses.append(json.loads(s.payload.to_bytes()))))
    deadline = time.time() + 10
    while not statuses and time.time() < deadline:
        time.sleep(0.1)
    if not statuses:
        fail("no state/status from the chair")
    replies = [r.ok for r in session.get(f"{key('/tf_static')}/@adv/**", accept_replies=zenoh.ReplyKeyExpr.ANY) if r.ok]
    if len(replies) != 1:
        fail(f"/tf_static: {len(replies)} replies")
    with lock:
        recorded.append(("/tf_static", source_time_ns(replies[0]), bytes(replies[0].payload.to_bytes())))

    session.put(f"conav/{CHAIR}/cmd/mode", json.dumps({"mode": "autonomous"}))
    T = TS.types
    gx, gy, yaw = -3.5, 0.0, math.pi
    goal = T["geometry_msgs/msg/PoseStamped"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="map"),
        pose=T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=gx, y=gy, z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)),
        ),
    )
    goal_key = f"0/goal_pose/geometry_msgs::msg::dds_::PoseStamped_/{TS.hash_rihs01('geometry_msgs/msg/PoseStamped')}"
    time.sleep(1.0)
    session.put(goal_key, bytes(TS.serialize_cdr(goal, "geometry_msgs/msg/PoseStamped")),
                attachment=struct.pack("<qq", 1, time.time_ns()) + b"\x10" + bytes(range(16)))
    deadline = time.time() + 60
    reached = False
    while time.time() < deadline and not reached:
        g = statuses[-1].get("goal")
        reached = bool(g and g["state"] == "reached" and abs(g["target"]["x"] - gx) < 1e-6)
        time.sleep(0.2)
    if not reached:
        fail(f"the training area not reached; last status {statuses[-1]}")
    time.sleep(0.5)
    with lock:
        messages = sorted(recorded, key=lambda m: m[1])

counts = {t: sum(1 for m in messages if m[0] == t) for t in TOPICS}
if counts["/scan"] < 50 or counts["/odom"] < 200:
    fail(f"too little recorded: {counts}")

with open(OUT, "wb") as f:
    # zstd chunks, as `ros2 bag record -s mcap` writes them by default.
    w = Writer(f, compression=CompressionType.ZSTD)
    w.start(profile="ros2", library="ros2_drive_bag.py")
    channels = {}
    for topic, ty in TOPICS.items():
        text, _ = TS.generate_msgdef(ty, ros_version=2)
        schema = w.register_schema(name=ty, encoding="ros2msg", data=text.encode())
        channels[topic] = w.register_channel(topic=topic, message_encoding="cdr", schema_id=schema)
    for seq, (topic, t, data) in enumerate(messages):
        TS.deserialize_cdr(data, TOPICS[topic])
        w.add_message(channel_id=channels[topic], log_time=t, publish_time=t, data=data, sequence=seq)
    w.finish()
print(f"ok: {counts} written to {OUT}", flush=True)
print("all ok", flush=True)
