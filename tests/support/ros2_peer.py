"""A ROS 2 peer that speaks rmw_zenoh's format itself (keys, liveliness tokens and
attachments as rmw_zenoh's design document and code lay them out) and decodes with a stock
implementation (rosbags' CDR deserializer and RIHS01 hashes for ROS 2 Jazzy).

Run against `conav sim --ros2-domain 0` (no namespace, chair `chair1`):

    python ros2_peer.py ENDPOINT

It checks the graph (node, publishers, subscriptions, their type hashes), every published
topic's CDR and attachment, the map a late subscriber gets, then sends a /goal_pose and
waits for the chair to reach it, and sends a /cmd_vel while a rider streams cmd/joy.
Prints `ok: ...` per check and exits non-zero on the first failure.
"""

import json
import math
import struct
import sys
import threading
import time

import numpy
import zenoh
from rosbags.typesys import Stores, get_typestore

ENDPOINT = sys.argv[1]
CHAIR = "chair1"
DOMAIN = 0
TS = get_typestore(Stores.ROS2_JAZZY)

PUBLISHED = {
    "/odom": "nav_msgs/msg/Odometry",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/map": "nav_msgs/msg/OccupancyGrid",
    "/scan": "sensor_msgs/msg/LaserScan",
    "/velodyne_points": "sensor_msgs/msg/PointCloud2",
    "/plan": "nav_msgs/msg/Path",
    "/local_plan": "nav_msgs/msg/Path",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/clock": "rosgraph_msgs/msg/Clock",
}
SUBSCRIBED = {
    "/goal_pose": "geometry_msgs/msg/PoseStamped",
    "/initialpose": "geometry_msgs/msg/PoseWithCovarianceStamped",
    "/cmd_vel": "geometry_msgs/msg/Twist",
}


def fail(what):
    print(f"FAIL: {what}", flush=True)
    sys.exit(1)


def ok(what):
    print(f"ok: {what}", flush=True)


def dds_name(ros_type):
    pkg, kind, name = ros_type.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


def data_key(topic, ros_type):
    return f"{DOMAIN}/{topic.strip('/')}/{dds_name(ros_type)}/{TS.hash_rihs01(ros_type)}"


def parse_attachment(att):
    """Two little-endian int64 (sequence, source time in ns), then zenoh-ext's [u8; 16]:
    its length 0x10 and the GID."""
    if att is None:
        fail("a sample without the attachment rmw_zenoh requires")
    b = att.to_bytes()
    if len(b) != 33 or b[16] != 16:
        fail(f"attachment of {len(b)} bytes: {b.hex()}")
    seq, stamp_ns = struct.unpack_from("<qq", b)
    return seq, stamp_ns, b[17:]


my_gid = bytes(range(16))
my_seq = 0


def my_attachment():
    global my_seq
    my_seq += 1
    return struct.pack("<qq", my_seq, time.time_ns()) + b"\x10" + my_gid


conf = zenoh.Config()
conf.insert_json5("connect/endpoints", json.dumps([ENDPOINT]))
conf.insert_json5("scouting/multicast/enabled", "false")
with zenoh.open(conf) as session:
    # -- the graph: liveliness tokens as `ros2 node list` / `ros2 topic list` read them.
    tokens = []
    deadline = time.time() + 10
    while time.time() < deadline:
        tokens = [str(r.ok.key_expr) for r in session.liveliness().get(f"@ros2_lv/{DOMAIN}/**") if r.ok]
        if len(tokens) >= 1 + len(PUBLISHED) + len(SUBSCRIBED):
            break
        time.sleep(0.2)
    nodes = [t for t in tokens if t.split("/")[5] == "NN"]
    if not any(t.endswith("/NN/%/%/conav") for t in nodes):
        fail(f"no node token for /conav: {tokens}")
    for kind, topics in (("MP", PUBLISHED), ("MS", SUBSCRIBED)):
        for topic, ros_type in topics.items():
            want = f"/{kind}/%/%/conav/{topic.replace('/', '%')}/{dds_name(ros_type)}/{TS.hash_rihs01(ros_type)}/"
            if not any(want in t for t in tokens):
                fail(f"no {kind} token with {want}: {tokens}")
    latched = [t for t in tokens if "/MP/" in t and (("%map/" in t) or ("%tf_static/" in t))]
    if len(latched) != 2 or not all(t.endswith("/:1:,1:,:,:,,") for t in latched):
        fail(f"/map and /tf_static are not transient local, depth 1: {latched}")
    ok(f"graph: node /conav, {len(PUBLISHED)} publishers, {len(SUBSCRIBED)} subscriptions, RIHS01 hashes as rosbags computes them")

    # -- every published topic: its key, attachment and CDR.
    received = {}
    seqs = {}
    lock = threading.Lock()
    native_odom = {}

    def on_ros(sample):
        key = str(sample.key_expr)
        seq, stamp_ns, gid = parse_attachment(sample.attachment)
        with lock:
            received.setdefault(key, []).append(bytes(sample.payload.to_bytes()))
            seqs.setdefault(key, []).append(seq)

    def on_native(sample):
        odom = json.loads(sample.payload.to_bytes())
        with lock:
            native_odom[round(odom["stamp"], 6)] = odom

    subs = [
        session.declare_subscriber(data_key(topic, ros_type), on_ros)
        for topic, ros_type in PUBLISHED.items()
        if topic not in ("/map", "/tf_static")
    ]
    subs.append(session.declare_subscriber(f"conav/{CHAIR}/state/odom", on_native))
    time.sleep(4.0)
    with lock:
        got = {k: list(v) for k, v in received.items()}
        seq_got = {k: list(v) for k, v in seqs.items()}
        natives = dict(native_odom)
    for topic, ros_type in PUBLISHED.items():
        if topic in ("/map", "/tf_static", "/plan", "/local_plan"):
            continue
        key = data_key(topic, ros_type)
        if not got.get(key):
            fail(f"nothing on {topic} ({key}); keys seen: {sorted(got)}")
        s = seq_got[key]
        if any(b <= a for a, b in zip(s, s[1:])):
            fail(f"{topic}: sequence numbers do not rise: {s[:10]}")
        for payload in got[key]:
            TS.deserialize_cdr(payload, ros_type)

    odoms = [TS.deserialize_cdr(p, PUBLISHED["/odom"]) for p in got[data_key("/odom", PUBLISHED["/odom"])]]
    matched = 0
    for o in odoms:
        if o.header.frame_id != "odom" or o.child_frame_id != "base_link":
            fail(f"/odom frames {o.header.frame_id} → {o.child_frame_id}")
        stamp = round(o.header.stamp.sec + o.header.stamp.nanosec * 1e-9, 6)
        n = natives.get(stamp)
        if n is not None:
            matched += 1
            yaw = 2 * math.atan2(o.pose.pose.orientation.z, o.pose.pose.orientation.w)
            if abs(o.pose.pose.position.x - n["pose"]["x"]) > 1e-9 or abs(o.pose.pose.position.y - n["pose"]["y"]) > 1e-9:
                fail(f"/odom at {stamp}: {o.pose.pose.position} against state/odom {n['pose']}")
            if abs(math.remainder(yaw - n["pose"]["theta"], math.tau)) > 1e-9:
                fail(f"/odom yaw {yaw} against {n['pose']['theta']}")
            if abs(o.twist.twist.linear.x - n["twist"]["v"]) > 1e-9 or abs(o.twist.twist.angular.z - n["twist"]["w"]) > 1e-9:
                fail(f"/odom twist at {stamp}")
    if matched < 10:
        fail(f"only {matched} /odom samples matched a state/odom stamp")
    ok(f"/odom: {len(odoms)} samples, {matched} equal to state/odom at the same stamp")

    tf = TS.deserialize_cdr(got[data_key("/tf", PUBLISHED["/tf"])][-1], PUBLISHED["/tf"])
    pairs = [(t.header.frame_id, t.child_frame_id) for t in tf.transforms]
    if pairs != [("map", "odom"), ("odom", "base_link")]:
        fail(f"/tf holds {pairs}")
    ok("/tf: map → odom → base_link")

    clouds = [TS.deserialize_cdr(p, PUBLISHED["/velodyne_points"]) for p in got[data_key("/velodyne_points", PUBLISHED["/velodyne_points"])]]
    c = clouds[-1]
    names = [f.name for f in c.fields]
    if names != ["x", "y", "z", "intensity", "ring", "time"] or c.height != 1 or c.width < 1000:
        fail(f"/velodyne_points: fields {names}, {c.height} × {c.width}")
    if len(c.data) != c.width * c.point_step or c.row_step != c.width * c.point_step:
        fail(f"/velodyne_points: {len(c.data)} bytes for {c.width} points of {c.point_step}")
    rings = {struct.unpack_from("<H", bytes(c.data), i * c.point_step + 16)[0] for i in range(c.width)}
    if not rings or max(rings) > 15 or c.header.frame_id != "velodyne":
        fail(f"/velodyne_points: rings {sorted(rings)}, frame {c.header.frame_id}")
    ok(f"/velodyne_points: {c.width} points, fields {names}, rings 0–{max(rings)}")

    scan = TS.deserialize_cdr(got[data_key("/scan", PUBLISHED["/scan"])][-1], PUBLISHED["/scan"])
    if len(scan.ranges) < 90 or not any(math.isfinite(r) for r in scan.ranges):
        fail(f"/scan: {len(scan.ranges)} ranges")
    ok(f"/scan: {len(scan.ranges)} ranges from {scan.angle_min:.2f} rad by {scan.angle_increment:.4f}")

    diag = TS.deserialize_cdr(got[data_key("/diagnostics", PUBLISHED["/diagnostics"])][-1], PUBLISHED["/diagnostics"])
    values = {kv.key: kv.value for kv in diag.status[0].values}
    if values.get("mode") != "manual" or values.get("estop") != "false":
        fail(f"/diagnostics: {values}")
    ok(f"/diagnostics: {diag.status[0].name}: {values}")

    # -- a late subscriber's query for the transient-local topics, as zenoh-ext's advanced
    # subscriber asks (any reply key: the cache answers on the data key).
    for topic in ("/map", "/tf_static"):
        key = data_key(topic, PUBLISHED[topic])
        replies = [r.ok for r in session.get(f"{key}/@adv/**", accept_replies=zenoh.ReplyKeyExpr.ANY) if r.ok]
        if len(replies) != 1 or str(replies[0].key_expr) != key:
            fail(f"late {topic}: {[str(r.key_expr) for r in replies]}")
        parse_attachment(replies[0].attachment)
        msg = TS.deserialize_cdr(bytes(replies[0].payload.to_bytes()), PUBLISHED[topic])
        if topic == "/map":
            info = msg.info
            cells = set(int(v) for v in msg.data)
            if len(msg.data) != info.width * info.height or not cells <= set(range(-1, 101)) or 100 not in cells:
                fail(f"/map: {info.width} × {info.height}, {len(msg.data)} cells, values {sorted(cells)[:10]}")
            ok(f"late /map: {info.width} × {info.height} at {info.resolution:.3f} m, origin ({info.origin.position.x:.2f}, {info.origin.position.y:.2f})")
        else:
            t = msg.transforms[0]
            if (t.header.frame_id, t.child_frame_id) != ("base_link", "velodyne") or t.transform.translation.z <= 0.0:
                fail(f"/tf_static: {t}")
            ok(f"late /tf_static: base_link → velodyne at z = {t.transform.translation.z:.2f} m")

    # -- /goal_pose as RViz2's "2D Goal Pose" sends it: the chair plans and drives there.
    statuses = []

    def on_status(sample):
        statuses.append(json.loads(sample.payload.to_bytes()))

    events = []

    def on_event(sample):
        events.append((str(sample.key_expr), json.loads(sample.payload.to_bytes())))

    subs.append(session.declare_subscriber(f"conav/{CHAIR}/state/status", on_status))
    subs.append(session.declare_subscriber(f"conav/{CHAIR}/event/**", on_event))
    while not statuses:
        time.sleep(0.1)
    start = statuses[-1]["pose"]
    session.put(f"conav/{CHAIR}/cmd/mode", json.dumps({"mode": "autonomous"}))
    Time = TS.types["builtin_interfaces/msg/Time"]
    Header = TS.types["std_msgs/msg/Header"]
    Pose = TS.types["geometry_msgs/msg/Pose"]
    Point = TS.types["geometry_msgs/msg/Point"]
    Quaternion = TS.types["geometry_msgs/msg/Quaternion"]
    PoseStamped = TS.types["geometry_msgs/msg/PoseStamped"]
    gx = start["x"] + 1.5 * math.cos(start["theta"])
    gy = start["y"] + 1.5 * math.sin(start["theta"])
    half = start["theta"] / 2
    goal = PoseStamped(
        header=Header(stamp=Time(sec=0, nanosec=0), frame_id="map"),
        pose=Pose(position=Point(x=gx, y=gy, z=0.0), orientation=Quaternion(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))),
    )
    time.sleep(0.5)
    session.put(
        data_key("/goal_pose", SUBSCRIBED["/goal_pose"]),
        bytes(TS.serialize_cdr(goal, SUBSCRIBED["/goal_pose"])),
        attachment=my_attachment(),
    )
    deadline = time.time() + 40
    reached = None
    while time.time() < deadline and reached is None:
        for s in list(statuses):
            g = s.get("goal")
            if g and g["state"] == "reached" and abs(g["target"]["x"] - gx) < 1e-6 and abs(g["target"]["y"] - gy) < 1e-6:
                reached = s
        time.sleep(0.2)
    if reached is None:
        fail(f"/goal_pose ({gx:.2f}, {gy:.2f}) not reached; last status {statuses[-1] if statuses else None}")
    p = reached["pose"]
    ok(f"/goal_pose ({gx:.2f}, {gy:.2f}) reached: the chair at ({p['x']:.2f}, {p['y']:.2f})")
    with lock:
        plans = list(received.get(data_key("/plan", PUBLISHED["/plan"]), []))
        local = list(received.get(data_key("/local_plan", PUBLISHED["/local_plan"]), []))
    if not plans or not local:
        fail(f"/plan ({len(plans)}) and /local_plan ({len(local)}) while driving to the goal")
    plan = TS.deserialize_cdr(plans[-1], PUBLISHED["/plan"])
    end = plan.poses[-1].pose.position
    if plan.header.frame_id != "map" or len(plan.poses) < 2 or math.hypot(end.x - gx, end.y - gy) > 0.1:
        fail(f"/plan in {plan.header.frame_id}, {len(plan.poses)} poses, ending at ({end.x:.2f}, {end.y:.2f})")
    lp = TS.deserialize_cdr(local[-1], PUBLISHED["/local_plan"])
    ok(f"/plan: {len(plan.poses)} poses to the goal; /local_plan: {len(lp.poses)} predicted poses")

    # -- a message that does not decode is refused with an event naming the topic and field.
    del events[:]
    session.put(
        data_key("/goal_pose", SUBSCRIBED["/goal_pose"]),
        bytes(TS.serialize_cdr(goal, SUBSCRIBED["/goal_pose"]))[:30],
        attachment=my_attachment(),
    )
    deadline = time.time() + 5
    rejected = None
    while time.time() < deadline and rejected is None:
        rejected = next((e for k, e in events if k.endswith("command_rejected") and "/goal_pose" in e.get("message", "")), None)
        time.sleep(0.1)
    if rejected is None or "pose.position" not in rejected["message"]:
        fail(f"a cut-short /goal_pose: {rejected}")
    ok(f"a cut-short /goal_pose is refused: {rejected['message']}")

    # -- a /cmd_vel from a second source while the rider streams is refused as for cmd/joy.
    session.put(f"conav/{CHAIR}/cmd/mode", json.dumps({"mode": "manual"}))
    Twist = TS.types["geometry_msgs/msg/Twist"]
    Vector3 = TS.types["geometry_msgs/msg/Vector3"]
    twist = bytes(TS.serialize_cdr(Twist(linear=Vector3(x=0.5, y=0.0, z=0.0), angular=Vector3(x=0.0, y=0.0, z=0.0)), SUBSCRIBED["/cmd_vel"]))
    del events[:]
    refused = None
    for i in range(40):
        session.put(f"conav/{CHAIR}/cmd/joy", json.dumps({"forward": 0.0, "turn": 0.0, "source": "rider"}))
        if i >= 10:
            session.put(data_key("/cmd_vel", SUBSCRIBED["/cmd_vel"]), twist, attachment=my_attachment())
        time.sleep(0.05)
        refused = next((e for k, e in events if k.endswith("command_rejected") and "ros2_cmd_vel" in e.get("message", "")), None)
        if refused and i > 15:
            break
    if refused is None:
        fail(f"/cmd_vel beside a streaming rider was not refused: {events}, {statuses[-1].get('joystick_owner')}")
    if statuses[-1].get("joystick_owner") != "rider":
        fail(f"the joystick went to {statuses[-1].get('joystick_owner')}")
    ok(f"/cmd_vel refused while the rider streams: {refused['message']}")

    # -- and a /cmd_vel alone drives the chair: it owns the stick once the rider is silent.
    time.sleep(1.0)
    for _ in range(30):
        session.put(data_key("/cmd_vel", SUBSCRIBED["/cmd_vel"]), twist, attachment=my_attachment())
        time.sleep(0.05)
    s = statuses[-1]
    if s.get("joystick_owner") != "ros2_cmd_vel" or s["command"]["v"] <= 0.1:
        fail(f"/cmd_vel alone: owner {s.get('joystick_owner')}, command {s['command']}")
    ok(f"/cmd_vel alone drives: {s['command']['v']:.2f} m/s")

    # -- /initialpose as RViz2's "2D Pose Estimate" sends it: the position is set there.
    here = statuses[-1]["pose"]
    half = here["theta"] / 2
    estimate = TS.types["geometry_msgs/msg/PoseWithCovarianceStamped"](
        header=Header(stamp=Time(sec=0, nanosec=0), frame_id="map"),
        pose=TS.types["geometry_msgs/msg/PoseWithCovariance"](
            pose=Pose(position=Point(x=here["x"], y=here["y"], z=0.0), orientation=Quaternion(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))),
            covariance=numpy.zeros(36),
        ),
    )
    del events[:]
    session.put(
        data_key("/initialpose", SUBSCRIBED["/initialpose"]),
        bytes(TS.serialize_cdr(estimate, SUBSCRIBED["/initialpose"])),
        attachment=my_attachment(),
    )
    want = f"position set to ({here['x']:.2f}, {here['y']:.2f})"
    deadline = time.time() + 5
    while time.time() < deadline and not any(k.endswith("relocalised") and want in e.get("message", "") for k, e in events):
        time.sleep(0.1)
    if not any(k.endswith("relocalised") and want in e.get("message", "") for k, e in events):
        fail(f"/initialpose: no relocalised event saying {want!r}: {events}")
    ok(f"/initialpose: {want}")
print("all ok", flush=True)
