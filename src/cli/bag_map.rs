//! `conav map build --from FILE.mcap`: the robot's mapping pipeline run offline on a ROS 2
//! bag from any robot: its scans (a planar laser's LaserScan, a 3D LiDAR's PointCloud2,
//! or the velodyne driver's raw VelodyneScan packets) and its odometry (nav_msgs/Odometry).
//!
//! The topics are found by their types where the bag holds one of each, else named by
//! flags; the sensor's mounting comes from `/tf_static` (the chain from the odometry's
//! child frame to the scan's frame), else from the chair's description.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{bail, Context, Result};
use conav_drivers::velodyne::{Assembler, DataPacket, Model};
use conav_mapstore::{save, StoredMap};
use conav_protocol::ros2::msgs::Header;
use conav_protocol::ros2::msgs::Transform;
use conav_protocol::ros2::sensors::{
    read_laser_scan, read_odometry, read_point_cloud2, read_tf_message, read_velodyne_scan,
    LaserScanMsg, PointCloud2Msg, VelodynePackets,
};
use conav_protocol::{Mount, Place, PointCloud, Pose2};
use conav_robot::perception::depth::mount_isometry;
use conav_robot::slam::mapper::{Mapper, Revolution};
use conav_robot::NodeConfig;
use nalgebra::Isometry3;

use super::bag::read_mcap;

/// The kinds of scan a bag may hold, by their ROS 2 type.
#[derive(Debug, Clone, Copy, PartialEq)]
enum ScanKind {
    LaserScan,
    PointCloud2,
    VelodyneScan,
}

impl ScanKind {
    fn of(ty: &str) -> Option<Self> {
        match ty.replace("/msg/", "/").as_str() {
            "sensor_msgs/LaserScan" => Some(Self::LaserScan),
            "sensor_msgs/PointCloud2" => Some(Self::PointCloud2),
            "velodyne_msgs/VelodyneScan" => Some(Self::VelodyneScan),
            _ => None,
        }
    }

    fn name(self) -> &'static str {
        match self {
            Self::LaserScan => "sensor_msgs/msg/LaserScan, a planar laser",
            Self::PointCloud2 => "sensor_msgs/msg/PointCloud2",
            Self::VelodyneScan => "velodyne_msgs/msg/VelodyneScan, through the VLP-16 decoder",
        }
    }
}

fn is_odometry(ty: &str) -> bool {
    ty.replace("/msg/", "/") == "nav_msgs/Odometry"
}

/// What `--from` was given.
pub struct FromBag<'a> {
    pub bag: &'a Path,
    pub scan: Option<&'a str>,
    pub odom: Option<&'a str>,
    pub config: Option<&'a Path>,
    pub close_loops: bool,
    pub out: &'a Path,
}

/// The first pass's findings: each topic's type, the odometry of every odometry topic,
/// the static transforms, and the frames.
#[derive(Default)]
struct Survey {
    types: BTreeMap<String, String>,
    odometry: BTreeMap<String, Vec<(f64, Pose2)>>,
    child_frame: BTreeMap<String, String>,
    statics: Vec<Transform>,
    /// Odometry messages that did not decode, per topic: how many, and the first.
    refused: BTreeMap<String, (usize, String)>,
}

pub fn build_from_bag(args: &FromBag<'_>) -> Result<()> {
    let started = std::time::Instant::now();
    let shown = args.bag.display().to_string();
    if args.bag == args.out {
        bail!("--out {}: that is the bag itself", args.out.display());
    }
    let bytes = read_mcap(args.bag)?;
    let (node, config_mount) = match args.config {
        Some(path) => {
            let chair = conav_drivers::config::Chair::load(path)?;
            (chair.node, Some((path, chair.lidar_setup.mount)))
        }
        None => (NodeConfig::default(), None),
    };
    let survey = first_pass(&bytes, &shown)?;
    let scans: Vec<(&String, ScanKind)> = survey
        .types
        .iter()
        .filter_map(|(topic, ty)| ScanKind::of(ty).map(|k| (topic, k)))
        .collect();
    let (scan_topic, kind) = pick(
        "--scan",
        args.scan,
        &scans,
        &survey.types,
        "a scan or cloud (sensor_msgs/msg/LaserScan, sensor_msgs/msg/PointCloud2, velodyne_msgs/msg/VelodyneScan)",
        &shown,
    )?;
    let odoms: Vec<(&String, ())> = survey
        .types
        .iter()
        .filter(|(_, ty)| is_odometry(ty))
        .map(|(topic, _)| (topic, ()))
        .collect();
    let (odom_topic, ()) = pick(
        "--odom",
        args.odom,
        &odoms,
        &survey.types,
        "odometry (nav_msgs/msg/Odometry)",
        &shown,
    )?;
    let odom_refused = survey.refused.get(&odom_topic);
    let mut poses = survey
        .odometry
        .get(&odom_topic)
        .cloned()
        .unwrap_or_default();
    poses.sort_by(|a, b| a.0.total_cmp(&b.0));
    if poses.len() < 2 {
        bail!(
            "{shown}: {odom_topic} holds {} odometry message(s) that decode; at least two are needed{}",
            poses.len(),
            odom_refused.map_or(String::new(), |(n, first)| format!(
                " ({n} refused; the first: {first})"
            ))
        );
    }
    let base = survey
        .child_frame
        .get(&odom_topic)
        .filter(|f| !f.is_empty())
        .cloned()
        .unwrap_or_else(|| "base_link".into());

    let mut cfg = node.localise;
    cfg.keyframes.close_loops = args.close_loops;
    if kind == ScanKind::LaserScan {
        cfg = cfg.planar_laser();
    }
    let self_body = node.perception.obstacles.self_body;
    let mut mapper = Mapper::new(&cfg, self_body);
    let driven: f64 = poses
        .windows(2)
        .map(|w| (w[1].1.x - w[0].1.x).hypot(w[1].1.y - w[0].1.y))
        .sum();
    let odometry_count = poses.len();
    let odom_span = (poses[0].0, poses[poses.len() - 1].0);
    mapper.set_odometry(poses);

    // Second pass: the scans, in the order the bag holds them.
    let mut mount: Option<(Mount, String)> = None;
    let mut assembler: Option<Assembler> = None;
    let mut tally = Tally::default();
    let mut last_stamp = 0.0;
    let mut scan_span = (f64::INFINITY, f64::NEG_INFINITY);
    let stream =
        mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
            .with_context(|| format!("{shown}: not an MCAP file"))?;
    for message in stream {
        let m = message.map_err(|e| anyhow::anyhow!("{shown}: {e}"))?;
        if m.channel.topic != scan_topic {
            continue;
        }
        tally.messages += 1;
        let index = tally.messages;
        let at = |e: &dyn std::fmt::Display| {
            format!(
                "{scan_topic} message {index} (log time {:.3} s): {e}",
                m.log_time as f64 * 1e-9
            )
        };
        let decoded = match kind {
            ScanKind::LaserScan => read_laser_scan(&m.data).map(Decoded::Laser),
            ScanKind::PointCloud2 => read_point_cloud2(&m.data).map(Decoded::Cloud),
            ScanKind::VelodyneScan => read_velodyne_scan(&m.data).map(Decoded::Packets),
        };
        let decoded = match decoded {
            Ok(d) => d,
            Err(e) => {
                tally.refuse(at(&e));
                continue;
            }
        };
        let frame = match &decoded {
            Decoded::Laser(s) => &s.header.frame_id,
            Decoded::Cloud(c) => &c.header.frame_id,
            Decoded::Packets((h, _)) => &h.frame_id,
        };
        let mount_now = match &mount {
            Some((m, _)) => *m,
            None => {
                let found = find_mount(frame, &base, &survey.statics, config_mount, &shown)?;
                mount.insert(found).0
            }
        };
        let clouds: Vec<PointCloud> = match decoded {
            Decoded::Laser(s) => vec![s.to_cloud(mount_now)],
            Decoded::Cloud(c) => match c.to_cloud(mount_now) {
                Ok(c) => vec![c],
                Err(e) => {
                    tally.refuse(at(&e));
                    continue;
                }
            },
            Decoded::Packets((_, packets)) => {
                let asm = assembler.get_or_insert_with(|| Assembler::new(0.0, mount_now));
                let mut done = Vec::new();
                for (stamp, data) in packets {
                    match DataPacket::parse(data, Model::Vlp16AnyProduct) {
                        Ok(p) => asm.push(&p, stamp, &mut done),
                        Err(e) => tally.refuse(at(&format!("a packet: {e}"))),
                    }
                }
                // A stream's first revolution begins anywhere: only whole ones are mapped.
                done.into_iter()
                    .filter(|r| r.complete)
                    .map(|r| r.cloud)
                    .collect()
            }
        };
        for cloud in clouds {
            last_stamp = cloud.stamp + f64::from(cloud.scan_duration_s);
            scan_span = (scan_span.0.min(cloud.stamp), scan_span.1.max(last_stamp));
            match mapper.scan(&cloud) {
                Revolution::Mapped(report) => {
                    if report.trusted {
                        tally.registered += 1;
                    } else {
                        tally.odometry_only += 1;
                    }
                    tally.first.get_or_insert(report.map_from_base);
                    tally.last = Some(report.map_from_base);
                }
                Revolution::NoOdometry => tally.no_odometry += 1,
                Revolution::OutOfOrder => tally.out_of_order += 1,
            }
        }
    }
    let mapped = tally.registered + tally.odometry_only;
    let Some(grid) = mapper.grid(last_stamp) else {
        bail!(
            "{shown}: no revolution of {scan_topic} could be mapped ({} message(s), {} outside the odometry's span, {} refused{}{})",
            tally.messages,
            tally.no_odometry,
            tally.refused,
            if scan_span.0 <= scan_span.1 {
                format!(
                    "; the scans are stamped {:.3}–{:.3} s, the odometry {:.3}–{:.3} s",
                    scan_span.0, scan_span.1, odom_span.0, odom_span.1
                )
            } else {
                String::new()
            },
            tally.listed.first().map_or(String::new(), |l| format!("; the first: {l}"))
        );
    };
    let (keyframes, edges) = mapper
        .keyframes()
        .map(conav_sim::mapping::stored_graph)
        .unwrap_or_default();
    let loops = edges.iter().filter(|e| e.is_loop).count();
    let mut missing = Vec::new();
    if tally.registered * 2 < mapped {
        missing.push(format!(
            "only {} of {mapped} revolutions of {scan_topic} registered: the rest follow the odometry alone",
            tally.registered
        ));
    }
    let destinations = [("start", tally.first), ("end", tally.last)]
        .into_iter()
        .filter_map(|(name, pose)| {
            pose.map(|pose| Place {
                name: name.into(),
                pose,
            })
        })
        .collect();
    let (mount, mount_from) = mount.expect("a mapped revolution had a mount");
    let stored = StoredMap {
        grid,
        destinations,
        source: format!(
            "conav map build --from {shown}: {scan_topic} ({}) and {odom_topic}",
            kind.name()
        ),
        keyframes,
        edges,
        missing,
    };
    save(args.out, &stored)?;
    let g = &stored.grid;
    let count = |v: u8| g.cells.iter().filter(|c| **c == v).count();
    println!(
        "conav map build: {} written from {shown} in {:.1} s: {} message(s) of {scan_topic} ({}), {mapped} revolution(s) mapped: {} registered, {} on the odometry alone; {} outside the odometry's span, {} out of order, {} refused",
        args.out.display(),
        started.elapsed().as_secs_f64(),
        tally.messages,
        kind.name(),
        tally.registered,
        tally.odometry_only,
        tally.no_odometry,
        tally.out_of_order,
        tally.refused,
    );
    println!(
        "  odometry {odom_topic}: {odometry_count} poses, {driven:.1} m; the sensor at ({:.3}, {:.3}, {:.3}) m, yaw {:.1}° in {base} ({mount_from})",
        mount.x,
        mount.y,
        mount.z,
        mount.yaw.to_degrees()
    );
    println!(
        "  {} keyframes, {loops} loop closure(s); {} × {} cells at {} m, {} occupied, {} free",
        stored.keyframes.len(),
        g.width,
        g.height,
        g.resolution_m,
        count(conav_protocol::grid::OCCUPIED),
        count(conav_protocol::grid::FREE)
    );
    if let Some((n, first)) = odom_refused {
        println!("refused: {n} message(s) of {odom_topic}, the first: {first}");
    }
    for line in &tally.listed {
        println!("refused: {line}");
    }
    if let Some(why) = stored.missing.first() {
        bail!("{} is incomplete: {why}", args.out.display());
    }
    Ok(())
}

/// One scan message, decoded.
enum Decoded<'a> {
    Laser(LaserScanMsg),
    Cloud(PointCloud2Msg<'a>),
    Packets((Header, VelodynePackets<'a>)),
}

#[derive(Default)]
struct Tally {
    messages: usize,
    registered: usize,
    odometry_only: usize,
    no_odometry: usize,
    out_of_order: usize,
    refused: usize,
    listed: Vec<String>,
    first: Option<Pose2>,
    last: Option<Pose2>,
}

impl Tally {
    fn refuse(&mut self, line: String) {
        self.refused += 1;
        if self.listed.len() < 3 {
            self.listed.push(line);
        }
    }
}

/// Every topic's type; every odometry topic's poses and child frame; `/tf_static`.
fn first_pass(bytes: &[u8], shown: &str) -> Result<Survey> {
    let mut s = Survey::default();
    let stream =
        mcap::MessageStream::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into())
            .with_context(|| format!("{shown}: not an MCAP file"))?;
    for message in stream {
        let m = message.map_err(|e| anyhow::anyhow!("{shown}: {e}"))?;
        let topic = &m.channel.topic;
        let ty = m
            .channel
            .schema
            .as_ref()
            .map_or_else(String::new, |s| s.name.clone());
        if m.channel.message_encoding != "cdr" {
            s.types
                .entry(topic.clone())
                .or_insert_with(|| format!("{ty} ({})", m.channel.message_encoding));
            continue;
        }
        if is_odometry(&ty) {
            match read_odometry(&m.data) {
                Ok((h, child, pose)) => {
                    s.child_frame.entry(topic.clone()).or_insert(child);
                    s.odometry
                        .entry(topic.clone())
                        .or_default()
                        .push((h.stamp_s, pose));
                }
                Err(e) => {
                    let (n, _) = s.refused.entry(topic.clone()).or_insert_with(|| {
                        let first = format!("log time {:.3} s: {e}", m.log_time as f64 * 1e-9);
                        (0, first)
                    });
                    *n += 1;
                }
            }
        } else if topic.trim_start_matches('/').ends_with("tf_static") {
            if let Ok(t) = read_tf_message(&m.data) {
                s.statics.extend(t);
            }
        }
        s.types.entry(topic.clone()).or_insert(ty);
    }
    Ok(s)
}

/// The topic a flag names (checked to be one of `candidates`), or the only candidate.
fn pick<T: Copy>(
    flag: &str,
    named: Option<&str>,
    candidates: &[(&String, T)],
    types: &BTreeMap<String, String>,
    what: &str,
    shown: &str,
) -> Result<(String, T)> {
    let listed = || {
        candidates
            .iter()
            .map(|(t, _)| format!("{t} ({})", types.get(*t).map_or("", String::as_str)))
            .collect::<Vec<_>>()
            .join(", ")
    };
    match named {
        Some(name) => {
            if let Some((t, k)) = candidates.iter().find(|(t, _)| t.as_str() == name) {
                return Ok(((*t).clone(), *k));
            }
            match types.get(name) {
                Some(ty) => bail!("{flag} {name}: {shown} holds it as {ty}, not as {what}"),
                None if candidates.is_empty() => {
                    bail!("{flag} {name}: {shown} has no such topic, and none of {what}")
                }
                None => bail!(
                    "{flag} {name}: {shown} has no such topic; it has {}",
                    listed()
                ),
            }
        }
        None => match candidates {
            [(t, k)] => Ok(((*t).clone(), *k)),
            [] => bail!("{shown} holds no {what}; its topics: {}", {
                types
                    .iter()
                    .map(|(t, ty)| format!("{t} ({ty})"))
                    .collect::<Vec<_>>()
                    .join(", ")
            }),
            _ => bail!(
                "{shown} holds {} topics of {what}: name one with {flag} ({})",
                candidates.len(),
                listed()
            ),
        },
    }
}

/// `base_from_sensor`: the identity where the scan is in the base frame; else the chain of
/// static transforms from `base` to `frame`; else the chair's description.
fn find_mount(
    frame: &str,
    base: &str,
    statics: &[Transform],
    config: Option<(&Path, Mount)>,
    shown: &str,
) -> Result<(Mount, String)> {
    let frame = frame.trim_start_matches('/');
    let base = base.trim_start_matches('/');
    if frame == base || frame.is_empty() {
        return Ok((Mount::default(), format!("the scan is in {base}")));
    }
    // Walk from the sensor up its parents to the base.
    let mut chain = Isometry3::identity();
    let mut at = frame.to_owned();
    let mut path = vec![at.clone()];
    for _ in 0..32 {
        let Some(t) = statics
            .iter()
            .find(|t| t.child.trim_start_matches('/') == at)
        else {
            break;
        };
        chain = mount_isometry(&t.mount()) * chain;
        at = t.parent.trim_start_matches('/').to_owned();
        path.push(at.clone());
        if at == base {
            let (roll, pitch, yaw) = chain.rotation.euler_angles();
            let v = chain.translation.vector;
            path.reverse();
            let mount = Mount {
                x: v.x as f32,
                y: v.y as f32,
                z: v.z as f32,
                roll: roll as f32,
                pitch: pitch as f32,
                yaw: yaw as f32,
            };
            return Ok((mount, format!("/tf_static {}", path.join(" → "))));
        }
    }
    match config {
        Some((path, mount)) => Ok((
            mount,
            format!(
                "{}'s [lidar] mount: the bag has no /tf_static from {base} to {frame}",
                path.display()
            ),
        )),
        None => bail!(
            "{shown}: the scans are in `{frame}`, and the bag's /tf_static has no chain from `{base}` to it; \
             give the sensor's mounting with --config chair.toml ([lidar] mount)"
        ),
    }
}
