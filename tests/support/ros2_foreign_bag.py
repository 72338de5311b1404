"""Writes a ROS 2 bag as another robot's recorder would, with stock Python writers only
(the `mcap` package's writer, `rosbags` for the definitions and the CDR):

    python ros2_foreign_bag.py OUT.mcap [none|zstd|lz4]

The chunks are compressed as the second argument says (none by default).

Topics: /points (sensor_msgs/PointCloud2), /scan (sensor_msgs/LaserScan, its third message
cut short), /imu (sensor_msgs/Imu), /odom (nav_msgs/Odometry), /tf (tf2_msgs/TFMessage),
/velodyne_packets (velodyne_msgs/VelodyneScan, a type outside the stock store, defined in
the file), and /mystery (a channel whose schema carries no definition). Prints `all ok`.
"""

import struct
import sys

import numpy as np
from mcap.writer import CompressionType, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

OUT = sys.argv[1]
COMPRESSION = {"none": CompressionType.NONE, "zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}[
    sys.argv[2] if len(sys.argv) > 2 else "none"]
TS = get_typestore(Stores.ROS2_JAZZY)
VELODYNE = {
    "velodyne_msgs/msg/VelodynePacket": "builtin_interfaces/Time stamp\nuint8[1206] data\n",
    "velodyne_msgs/msg/VelodyneScan": "std_msgs/Header header\nVelodynePacket[] packets\n",
}
for name, text in VELODYNE.items():
    TS.register(get_types_from_msg(text, name))
T = TS.types
Time = T["builtin_interfaces/msg/Time"]
Header = T["std_msgs/msg/Header"]


def header(i, frame):
    return Header(stamp=Time(sec=100 + i // 10, nanosec=(i % 10) * 100_000_000), frame_id=frame)


def vec3(x=0.0, y=0.0, z=0.0):
    return T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)


def quat():
    return T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)


def pose(x):
    return T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=0.0, z=0.0), orientation=quat())


def schema_text(ty):
    if ty == "velodyne_msgs/msg/VelodyneScan":
        sep = "=" * 80
        return (VELODYNE[ty] + f"{sep}\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
                f"{sep}\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
                f"{sep}\nMSG: velodyne_msgs/VelodynePacket\n" + VELODYNE["velodyne_msgs/msg/VelodynePacket"])
    text, _ = TS.generate_msgdef(ty, ros_version=2)
    return text


def messages(i):
    n = 64
    cloud = np.zeros(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"), ("ring", "<u2"), ("time", "<f4")])
    cloud["x"] = np.linspace(1, 5, n)
    cloud["ring"] = np.arange(n) % 16
    fields = [
        T["sensor_msgs/msg/PointField"](name=name, offset=off, datatype=dt, count=1)
        for name, off, dt in [("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("intensity", 12, 7), ("ring", 16, 4), ("time", 18, 7)]
    ]
    yield "/points", "sensor_msgs/msg/PointCloud2", T["sensor_msgs/msg/PointCloud2"](
        header=header(i, "velodyne"), height=1, width=n, fields=fields, is_bigendian=False,
        point_step=22, row_step=22 * n, data=np.frombuffer(cloud.tobytes(), dtype=np.uint8), is_dense=True)
    yield "/scan", "sensor_msgs/msg/LaserScan", T["sensor_msgs/msg/LaserScan"](
        header=header(i, "laser"), angle_min=-1.5, angle_max=1.5, angle_increment=0.01, time_increment=0.0,
        scan_time=0.1, range_min=0.1, range_max=20.0, ranges=np.full(301, 3.0, dtype=np.float32),
        intensities=np.zeros(0, dtype=np.float32))
    yield "/imu", "sensor_msgs/msg/Imu", T["sensor_msgs/msg/Imu"](
        header=header(i, "imu"), orientation=quat(), orientation_covariance=np.zeros(9),
        angular_velocity=vec3(z=0.1), angular_velocity_covariance=np.zeros(9),
        linear_acceleration=vec3(z=9.81), linear_acceleration_covariance=np.zeros(9))
    yield "/odom", "nav_msgs/msg/Odometry", T["nav_msgs/msg/Odometry"](
        header=header(i, "odom"), child_frame_id="base_link",
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose(0.1 * i), covariance=np.zeros(36)),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=vec3(x=1.0), angular=vec3()), covariance=np.zeros(36)))
    yield "/tf", "tf2_msgs/msg/TFMessage", T["tf2_msgs/msg/TFMessage"](transforms=[
        T["geometry_msgs/msg/TransformStamped"](header=header(i, "odom"), child_frame_id="base_link",
                                                transform=T["geometry_msgs/msg/Transform"](translation=vec3(x=0.1 * i), rotation=quat()))])
    packet = T["velodyne_msgs/msg/VelodynePacket"](stamp=Time(sec=100, nanosec=0), data=np.zeros(1206, dtype=np.uint8))
    yield "/velodyne_packets", "velodyne_msgs/msg/VelodyneScan", T["velodyne_msgs/msg/VelodyneScan"](
        header=header(i, "velodyne"), packets=[packet, packet])


with open(OUT, "wb") as f:
    w = Writer(f, compression=COMPRESSION)
    w.start(profile="ros2", library="ros2_foreign_bag.py")
    channels = {}
    for i in range(10):
        for topic, ty, msg in messages(i):
            if topic not in channels:
                schema = w.register_schema(name=ty, encoding="ros2msg", data=schema_text(ty).encode())
                channels[topic] = w.register_channel(topic=topic, message_encoding="cdr", schema_id=schema)
            data = bytes(TS.serialize_cdr(msg, ty))
            if topic == "/scan" and i == 2:
                data = data[: len(data) // 2]
            t = (100 + i // 10) * 1_000_000_000 + (i % 10) * 100_000_000
            w.add_message(channel_id=channels[topic], log_time=t, publish_time=t, data=data, sequence=i)
        if i == 0:
            empty = w.register_schema(name="mystery_msgs/msg/Thing", encoding="ros2msg", data=b"")
            channels["/mystery"] = w.register_channel(topic="/mystery", message_encoding="cdr", schema_id=empty)
        w.add_message(channel_id=channels["/mystery"], log_time=100 * 1_000_000_000 + i, publish_time=0, data=b"\x00\x01\x00\x00\x07", sequence=i)
    w.finish()
print("all ok", flush=True)
