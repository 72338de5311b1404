//! The message definitions (`.msg` text) of the types the chair publishes, as an MCAP file
//! of the ROS 2 profile carries them in its `ros2msg` schemas: the type's own definition,
//! then each type it uses, once, after a line of 80 `=` and `MSG: pkg/Name` (the layout
//! rosbag2's MCAP storage writes and Foxglove reads). Field types are written qualified.

use super::msgs::RosType;

/// `pkg/Name` (every type here is a `msg`) and its definition.
const DEFINITIONS: &[(&str, &str)] = &[
    ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n"),
    (
        "std_msgs/Header",
        "builtin_interfaces/Time stamp\nstring frame_id\n",
    ),
    ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n"),
    ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n"),
    (
        "geometry_msgs/Quaternion",
        "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    ),
    (
        "geometry_msgs/Pose",
        "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    ),
    (
        "geometry_msgs/PoseWithCovariance",
        "geometry_msgs/Pose pose\nfloat64[36] covariance\n",
    ),
    (
        "geometry_msgs/Twist",
        "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
    ),
    (
        "geometry_msgs/TwistWithCovariance",
        "geometry_msgs/Twist twist\nfloat64[36] covariance\n",
    ),
    (
        "geometry_msgs/Transform",
        "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
    ),
    (
        "geometry_msgs/TransformStamped",
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n",
    ),
    (
        "geometry_msgs/PoseStamped",
        "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
    ),
    (
        "geometry_msgs/PoseWithCovarianceStamped",
        "std_msgs/Header header\ngeometry_msgs/PoseWithCovariance pose\n",
    ),
    (
        "nav_msgs/Odometry",
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n\
         geometry_msgs/TwistWithCovariance twist\n",
    ),
    (
        "tf2_msgs/TFMessage",
        "geometry_msgs/TransformStamped[] transforms\n",
    ),
    (
        "nav_msgs/MapMetaData",
        "builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\nuint32 height\n\
         geometry_msgs/Pose origin\n",
    ),
    (
        "nav_msgs/OccupancyGrid",
        "std_msgs/Header header\nnav_msgs/MapMetaData info\nint8[] data\n",
    ),
    (
        "sensor_msgs/LaserScan",
        "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n\
         float32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\n\
         float32[] ranges\nfloat32[] intensities\n",
    ),
    (
        "sensor_msgs/PointField",
        "uint8 INT8 = 1\nuint8 UINT8 = 2\nuint8 INT16 = 3\nuint8 UINT16 = 4\nuint8 INT32 = 5\n\
         uint8 UINT32 = 6\nuint8 FLOAT32 = 7\nuint8 FLOAT64 = 8\n\
         string name\nuint32 offset\nuint8 datatype\nuint32 count\n",
    ),
    (
        "sensor_msgs/PointCloud2",
        "std_msgs/Header header\nuint32 height\nuint32 width\nsensor_msgs/PointField[] fields\n\
         bool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense\n",
    ),
    (
        "nav_msgs/Path",
        "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n",
    ),
    ("diagnostic_msgs/KeyValue", "string key\nstring value\n"),
    (
        "diagnostic_msgs/DiagnosticStatus",
        "byte OK = 0\nbyte WARN = 1\nbyte ERROR = 2\nbyte STALE = 3\n\
         byte level\nstring name\nstring message\nstring hardware_id\n\
         diagnostic_msgs/KeyValue[] values\n",
    ),
    (
        "diagnostic_msgs/DiagnosticArray",
        "std_msgs/Header header\ndiagnostic_msgs/DiagnosticStatus[] status\n",
    ),
    ("rosgraph_msgs/Clock", "builtin_interfaces/Time clock\n"),
];

fn definition(short: &str) -> Option<&'static str> {
    DEFINITIONS
        .iter()
        .find(|(n, _)| *n == short)
        .map(|(_, d)| *d)
}

/// The types a definition's fields use (`pkg/Name`), in order.
fn uses(def: &str) -> impl Iterator<Item = &str> {
    def.lines()
        .filter_map(|l| l.split_whitespace().next())
        .map(|t| t.split('[').next().unwrap_or(t))
        .filter(|t| t.contains('/'))
}

/// The `ros2msg` schema text of `ty`; None for a type without a definition here.
pub fn schema_text(ty: &RosType) -> Option<String> {
    let short = ty.name.replace("/msg/", "/");
    let mut out = definition(&short)?.to_string();
    let mut done = vec![short.clone()];
    let mut todo: Vec<String> = uses(definition(&short)?).map(str::to_owned).collect();
    todo.reverse();
    while let Some(next) = todo.pop() {
        if done.contains(&next) {
            continue;
        }
        let def = definition(&next)?;
        out.push_str(&"=".repeat(80));
        out.push_str(&format!("\nMSG: {next}\n{def}"));
        let mut more: Vec<String> = uses(def).map(str::to_owned).collect();
        more.reverse();
        todo.extend(more);
        done.push(next);
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::super::msgs::ALL;
    use super::*;

    #[test]
    fn every_type_has_a_schema_with_each_dependency_once() {
        for ty in ALL {
            let text = schema_text(ty).unwrap_or_else(|| panic!("{}", ty.name));
            for dep in text.lines().filter_map(|l| l.strip_prefix("MSG: ")) {
                assert_eq!(
                    text.matches(&format!("MSG: {dep}\n")).count(),
                    1,
                    "{dep} in {}",
                    ty.name
                );
                assert!(definition(dep).is_some());
            }
        }
        let odom = schema_text(&super::super::msgs::ODOMETRY).unwrap();
        assert!(odom.starts_with("std_msgs/Header header\n"));
        assert!(odom.contains("\nMSG: geometry_msgs/Quaternion\n"));
    }
}
