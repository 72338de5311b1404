"""Reads a ROS 2 bag written by `conav record --ros2` with stock Python readers only (the
`mcap` package for the file, `rosbags` for the message definitions, their RIHS01 hashes and
the CDR), as `ros2 bag play` and Foxglove would take it:

    python ros2_bag.py FILE.mcap

Checks the profile, every channel's schema (parsed from the file's own `ros2msg` text, it
must hash as the stock Jazzy definition does) and decodes every message. Prints `ok: ...`
lines and `all ok`; exits non-zero on the first failure.
"""

import sys

from mcap.reader import make_reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

PATH = sys.argv[1]
STOCK = get_typestore(Stores.ROS2_JAZZY)
WANT = {
    "/odom": ("nav_msgs/msg/Odometry", 100),
    "/tf": ("tf2_msgs/msg/TFMessage", 100),
    "/tf_static": ("tf2_msgs/msg/TFMessage", 1),
    "/map": ("nav_msgs/msg/OccupancyGrid", 1),
    "/scan": ("sensor_msgs/msg/LaserScan", 20),
    "/velodyne_points": ("sensor_msgs/msg/PointCloud2", 20),
    "/diagnostics": ("diagnostic_msgs/msg/DiagnosticArray", 2),
    "/clock": ("rosgraph_msgs/msg/Clock", 100),
}


def fail(what):
    print(f"FAIL: {what}", flush=True)
    sys.exit(1)


with open(PATH, "rb") as f:
    reader = make_reader(f)
    header = reader.get_header()
    if header.profile != "ros2":
        fail(f"profile {header.profile!r}, not ros2")
    summary = reader.get_summary()
    schemas = summary.schemas
    by_topic = {}
    for channel in summary.channels.values():
        schema = schemas[channel.schema_id]
        if schema.encoding != "ros2msg" or channel.message_encoding != "cdr":
            fail(f"{channel.topic}: schema {schema.encoding}, messages {channel.message_encoding}")
        # The file's own definition, parsed and hashed, must be the stock type's.
        own = get_typestore(Stores.EMPTY)
        own.register(get_types_from_msg(schema.data.decode(), schema.name))
        if own.hash_rihs01(schema.name) != STOCK.hash_rihs01(schema.name):
            fail(f"{channel.topic}: the schema of {schema.name} hashes as another type")
        by_topic[channel.topic] = schema.name
    for topic, (ty, _) in WANT.items():
        if by_topic.get(topic) != ty:
            fail(f"{topic}: {by_topic.get(topic)} instead of {ty}; channels {by_topic}")
    print(f"ok: profile ros2, {len(by_topic)} channels, every schema hashes as the stock definition", flush=True)
    counts = {}
    last = {}
    for schema, channel, message in reader.iter_messages():
        msg = STOCK.deserialize_cdr(message.data, schema.name)
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        last[channel.topic] = msg
    for topic, (_, least) in WANT.items():
        if counts.get(topic, 0) < least:
            fail(f"{topic}: {counts.get(topic, 0)} messages, fewer than {least}")
    grid = last["/map"]
    if len(grid.data) != grid.info.width * grid.info.height:
        fail(f"/map: {len(grid.data)} cells for {grid.info.width} × {grid.info.height}")
    print(f"ok: every message decodes: {dict(sorted(counts.items()))}", flush=True)
print("all ok", flush=True)
