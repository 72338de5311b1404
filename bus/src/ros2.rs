//! The chair as a ROS 2 node on the same Zenoh network (`--ros2-domain N`): its state as
//! the ROS 2 topics rmw_zenoh publishes (CDR payloads, attachments, liveliness tokens, the
//! caches transient-local subscribers ask), and RViz2's goal, pose estimate and a
//! `/cmd_vel` as commands. Conversions live in `conav_protocol::ros2`; docs/ros2.md lists
//! the topics and their QoS.

use std::sync::{Arc, Mutex};
use std::time::{SystemTime, UNIX_EPOCH};

use conav_protocol::ros2::graph::{cache_key, check_name, gid, EndpointKind};
use conav_protocol::ros2::msgs::{self, Transform};
use conav_protocol::ros2::{published, taken, Attachment, RosNode};
use conav_protocol::{
    bounded, Command, GoalCommand, InitialPose, JoyCommand, Mount, Pose2, MAX_COMMAND_BYTES,
    MAX_ECHO_BYTES,
};
use conav_robot::geometry::{compose, inverse};
use conav_robot::{DriveLimits, Outputs};
use tracing::warn;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::{CongestionControl, Reliability};
use zenoh::query::Queryable;
use zenoh::{Session, Wait};

use crate::error::{zenoh_error, BusError};
use crate::flow::{Inbound, Inlet, Pacer};

/// How the chair joins a ROS 2 graph.
#[derive(Debug, Clone)]
pub struct Ros2Options {
    /// ROS_DOMAIN_ID: the first chunk of every key.
    pub domain: u32,
    /// The node's namespace (`""` for none, else e.g. `/chair1`): every topic is under it.
    pub namespace: String,
    /// The node's name (`ros2 node list`).
    pub node: String,
    /// Publish `/clock` (the simulator's time, for `use_sim_time`).
    pub clock: bool,
    /// A `/cmd_vel` twist is turned into the deflection that drives at that speed.
    pub limits: DriveLimits,
}

impl Ros2Options {
    pub fn check(&self) -> Result<(), String> {
        if self.domain > 232 {
            return Err(format!(
                "--ros2-domain {}: ROS 2 domain ids are 0 to 232",
                self.domain
            ));
        }
        check_name("--ros2-namespace", &self.namespace)?;
        check_name("the node name", &self.node)
    }
}

/// The `/cmd_vel` joystick source's name (its commands pass the same one-owner rule).
pub const CMD_VEL_SOURCE: &str = "ros2_cmd_vel";

/// Frames of the published transforms and messages (REP 105).
pub const MAP_FRAME: &str = "map";
pub const ODOM_FRAME: &str = "odom";
pub const BASE_FRAME: &str = "base_link";
pub const LIDAR_FRAME: &str = "velodyne";

/// `/diagnostics` at this rate (Hz).
const DIAGNOSTICS_HZ: f64 = 1.0;

/// A transient-local topic's last sample and its attachment, kept for late joiners.
type Held = Arc<Mutex<Option<(Vec<u8>, Vec<u8>)>>>;

/// One ROS 2 publisher.
struct RosPublisher {
    publisher: Publisher<'static>,
    gid: [u8; 16],
    sequence: i64,
    /// For a transient-local topic: the last sample and its attachment, for late joiners.
    cache: Option<Held>,
}

impl RosPublisher {
    async fn put(&mut self, payload: Vec<u8>) -> Result<(), BusError> {
        self.sequence += 1;
        let source_time_ns = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX));
        let attachment = Attachment {
            sequence: self.sequence,
            source_time_ns,
            gid: self.gid,
        }
        .encode();
        if let Some(cache) = &self.cache {
            if let Ok(mut held) = cache.lock() {
                *held = Some((payload.clone(), attachment.clone()));
            }
        }
        self.publisher
            .put(payload)
            .attachment(attachment)
            .await
            .map_err(|e| BusError::Publish {
                key: self.publisher.key_expr().to_string(),
                detail: zenoh_error(&e),
            })
    }
}

/// The chair's ROS 2 node.
pub(crate) struct Ros2 {
    opts: Ros2Options,
    odom: RosPublisher,
    tf: RosPublisher,
    tf_static: RosPublisher,
    map: RosPublisher,
    scan: RosPublisher,
    cloud: RosPublisher,
    plan: RosPublisher,
    local_plan: RosPublisher,
    diagnostics: RosPublisher,
    clock: Option<RosPublisher>,
    diagnostics_pacer: Pacer,
    /// The LiDAR's mount last put on `/tf_static`.
    lidar_mount: Option<Mount>,
    _tokens: Vec<LivelinessToken>,
    _subscribers: Vec<Subscriber<()>>,
    _caches: Vec<Queryable<()>>,
}

/// What the node declares, in order (entity ids count from 1 after the node's 0).
struct Declarer<'a> {
    session: &'a Session,
    node: RosNode,
    opts: &'a Ros2Options,
    next_entity: u32,
    tokens: Vec<LivelinessToken>,
    caches: Vec<Queryable<()>>,
}

impl Declarer<'_> {
    async fn token(&mut self, key: String) -> Result<(), BusError> {
        let token = self
            .session
            .liveliness()
            .declare_token(key.clone())
            .await
            .map_err(|e| BusError::Declare {
                what: "a ROS 2 liveliness token",
                key,
                detail: zenoh_error(&e),
            })?;
        self.tokens.push(token);
        Ok(())
    }

    /// One of `conav_protocol::ros2::PUBLISHED`.
    async fn publisher(&mut self, name: &str) -> Result<RosPublisher, BusError> {
        let topic = published(&self.opts.namespace, name).ok_or_else(|| BusError::Declare {
            what: "a ROS 2 publisher",
            key: name.into(),
            detail: "not a topic the chair publishes".into(),
        })?;
        let qos = topic.qos;
        let key = topic.key(self.opts.domain);
        self.next_entity += 1;
        let token = self
            .node
            .endpoint_token(self.next_entity, EndpointKind::Publisher, &topic);
        // A slow subscriber never holds the cycle up: only the latched topics (the map,
        // the static transforms, sent once) wait for room, as the native map does.
        let reliability = if qos.reliable {
            Reliability::Reliable
        } else {
            Reliability::BestEffort
        };
        let congestion = if qos.transient_local {
            CongestionControl::Block
        } else {
            CongestionControl::Drop
        };
        let publisher = self
            .session
            .declare_publisher(key.clone())
            .reliability(reliability)
            .congestion_control(congestion)
            .await
            .map_err(|e| BusError::Declare {
                what: "a ROS 2 publisher",
                key: key.clone(),
                detail: zenoh_error(&e),
            })?;
        let cache = if qos.transient_local {
            let held: Held = Arc::new(Mutex::new(None));
            let at = cache_key(&key, &self.session.zid().to_string());
            let (reply_key, latest) = (key.clone(), held.clone());
            let queryable = self
                .session
                .declare_queryable(at.clone())
                .callback(move |query| {
                    let sample = latest.lock().ok().and_then(|v| v.clone());
                    if let Some((payload, attachment)) = sample {
                        if let Err(e) = query
                            .reply(reply_key.clone(), payload)
                            .attachment(attachment)
                            .wait()
                        {
                            warn!(key = %reply_key, error = %zenoh_error(&e), "could not answer a late ROS 2 subscriber");
                        }
                    }
                })
                .await
                .map_err(|e| BusError::Declare {
                    what: "a ROS 2 cache",
                    key: at.clone(),
                    detail: zenoh_error(&e),
                })?;
            self.caches.push(queryable);
            self.token(at).await?;
            Some(held)
        } else {
            None
        };
        let publisher = RosPublisher {
            publisher,
            gid: gid(&token),
            sequence: 0,
            cache,
        };
        self.token(token).await?;
        Ok(publisher)
    }

    /// One of `conav_protocol::ros2::TAKEN`, whose samples `decode` turns into a command.
    async fn subscription(
        &mut self,
        name: &str,
        tx: Inlet,
        decode: impl Fn(&[u8]) -> Result<Command, String> + Send + Sync + 'static,
    ) -> Result<Subscriber<()>, BusError> {
        let topic = taken(&self.opts.namespace, name).ok_or_else(|| BusError::Declare {
            what: "a ROS 2 subscription",
            key: name.into(),
            detail: "not a topic the chair takes".into(),
        })?;
        let key = topic.key(self.opts.domain);
        self.next_entity += 1;
        let token = self
            .node
            .endpoint_token(self.next_entity, EndpointKind::Subscription, &topic);
        let echo = bounded(&format!("{} ({})", topic.name, key), MAX_ECHO_BYTES);
        let subscriber = self
            .session
            .declare_subscriber(key.clone())
            .callback(move |sample| {
                let payload = sample.payload();
                let msg = if payload.len() > MAX_COMMAND_BYTES {
                    Err(format!(
                        "{} bytes is larger than a command may be ({MAX_COMMAND_BYTES} bytes)",
                        payload.len()
                    ))
                } else {
                    decode(&payload.to_bytes())
                };
                let inbound = match msg {
                    Ok(cmd) => Inbound::Command(cmd),
                    Err(error) => Inbound::Rejected {
                        key: echo.clone(),
                        error: bounded(&error, MAX_ECHO_BYTES),
                    },
                };
                tx.put(inbound);
            })
            .await
            .map_err(|e| BusError::Declare {
                what: "a ROS 2 subscription",
                key,
                detail: zenoh_error(&e),
            })?;
        self.token(token).await?;
        Ok(subscriber)
    }
}

/// Goals and pose estimates are taken in `map` (an empty frame is read as `map`).
fn in_map(frame: &str) -> Result<(), String> {
    if frame.is_empty() || frame.trim_start_matches('/') == MAP_FRAME {
        Ok(())
    } else {
        Err(format!(
            "header.frame_id `{}`: poses are taken in `{MAP_FRAME}`",
            bounded(frame, 64)
        ))
    }
}

/// The deflection that drives at `speed` where full deflection drives at `max` (the
/// inverse of the joystick's deadzone and scale), within ±1.
fn deflection(speed: f64, max: f64, deadzone: f64) -> f64 {
    if speed == 0.0 || max <= 0.0 {
        return 0.0;
    }
    let d = deadzone + (1.0 - deadzone) * (speed.abs() / max);
    speed.signum() * d.min(1.0)
}

/// A `/cmd_vel` twist as a joystick sample from [`CMD_VEL_SOURCE`].
pub fn cmd_vel_to_joy(v: f64, w: f64, limits: &DriveLimits) -> JoyCommand {
    let max_v = if v >= 0.0 {
        limits.max_speed_mps
    } else {
        limits.max_reverse_mps
    };
    JoyCommand {
        forward: deflection(v, max_v, limits.deadzone),
        turn: deflection(w, limits.max_turn_rate_rps, limits.deadzone),
        source: Some(CMD_VEL_SOURCE.into()),
        release: false,
    }
}

impl Ros2 {
    pub(crate) async fn open(
        session: &Session,
        opts: Ros2Options,
        tx: &Inlet,
    ) -> Result<Self, BusError> {
        opts.check().map_err(|detail| BusError::Config {
            key: "ros2",
            value: format!("domain {}, namespace {:?}", opts.domain, opts.namespace),
            detail,
        })?;
        let node = RosNode {
            domain: opts.domain,
            zid: session.zid().to_string(),
            node_id: 0,
            namespace: if opts.namespace.is_empty() {
                "/".into()
            } else {
                opts.namespace.clone()
            },
            name: opts.node.clone(),
        };
        let mut d = Declarer {
            session,
            node: node.clone(),
            opts: &opts,
            next_entity: 0,
            tokens: Vec::new(),
            caches: Vec::new(),
        };
        d.token(node.node_token()).await?;
        let odom = d.publisher("odom").await?;
        let tf = d.publisher("tf").await?;
        let tf_static = d.publisher("tf_static").await?;
        let map = d.publisher("map").await?;
        let scan = d.publisher("scan").await?;
        let cloud = d.publisher("velodyne_points").await?;
        let plan = d.publisher("plan").await?;
        let local_plan = d.publisher("local_plan").await?;
        let diagnostics = d.publisher("diagnostics").await?;
        let clock = if opts.clock {
            Some(d.publisher("clock").await?)
        } else {
            None
        };
        let goal = d
            .subscription("goal_pose", tx.clone(), |bytes| {
                let (header, pose) = msgs::read_pose_stamped(bytes).map_err(|e| e.to_string())?;
                in_map(&header.frame_id)?;
                Ok(Command::Goal(GoalCommand {
                    pose: Some(pose),
                    ..GoalCommand::default()
                }))
            })
            .await?;
        let initial = d
            .subscription("initialpose", tx.clone(), |bytes| {
                let (header, pose) =
                    msgs::read_pose_with_covariance_stamped(bytes).map_err(|e| e.to_string())?;
                in_map(&header.frame_id)?;
                Ok(Command::InitialPose(InitialPose { pose }))
            })
            .await?;
        let limits = opts.limits;
        let cmd_vel = d
            .subscription("cmd_vel", tx.clone(), move |bytes| {
                let t = msgs::read_twist(bytes).map_err(|e| e.to_string())?;
                Ok(Command::Joy(cmd_vel_to_joy(t.v, t.w, &limits)))
            })
            .await?;
        let (tokens, caches) = (d.tokens, d.caches);
        Ok(Self {
            opts,
            odom,
            tf,
            tf_static,
            map,
            scan,
            cloud,
            plan,
            local_plan,
            diagnostics,
            clock,
            diagnostics_pacer: Pacer::new(DIAGNOSTICS_HZ),
            lidar_mount: None,
            _tokens: tokens,
            _subscribers: vec![goal, initial, cmd_vel],
            _caches: caches,
        })
    }

    /// One cycle's outputs as ROS 2 messages.
    pub(crate) async fn publish(&mut self, out: &Outputs) -> Result<(), BusError> {
        let now = out.odom.stamp;
        if let Some(clock) = &mut self.clock {
            clock.put(msgs::clock(now)).await?;
        }
        if let Some(map) = &out.map {
            self.map.put(msgs::occupancy_grid(map, MAP_FRAME)).await?;
        }
        if let Some(cloud) = &out.cloud {
            if self.lidar_mount != Some(cloud.base_from_lidar) {
                let m = cloud.base_from_lidar;
                let t = Transform {
                    stamp_s: cloud.stamp,
                    parent: BASE_FRAME.into(),
                    child: LIDAR_FRAME.into(),
                    translation: [m.x, m.y, m.z].map(f64::from),
                    rotation: msgs::rpy_quaternion(
                        f64::from(m.roll),
                        f64::from(m.pitch),
                        f64::from(m.yaw),
                    ),
                };
                self.tf_static.put(msgs::tf_message(&[t])).await?;
                self.lidar_mount = Some(m);
            }
            self.cloud
                .put(msgs::point_cloud2(cloud, LIDAR_FRAME))
                .await?;
        }
        let odom_pose = out.odom.pose;
        self.odom
            .put(msgs::odometry(
                now,
                ODOM_FRAME,
                BASE_FRAME,
                &odom_pose,
                &out.odom.twist,
            ))
            .await?;
        // map → odom is what makes the odometry's pose the localised one now.
        let map_from_odom = compose(out.status.pose, inverse(odom_pose));
        self.tf
            .put(msgs::tf_message(&[
                Transform::planar(now, MAP_FRAME, ODOM_FRAME, &map_from_odom),
                Transform::planar(now, ODOM_FRAME, BASE_FRAME, &odom_pose),
            ]))
            .await?;
        if let Some(scan) = &out.scan {
            self.scan.put(msgs::laser_scan(scan, 0.1)).await?;
        }
        if let Some(plan) = &out.global_plan {
            let poses = plan_poses(&plan.points, plan.goal);
            self.plan
                .put(msgs::path(plan.stamp, &plan.frame, &poses))
                .await?;
        }
        if let Some(local) = &out.local_plan {
            self.local_plan
                .put(msgs::path(local.stamp, &local.frame, &local.predicted))
                .await?;
        }
        if self.diagnostics_pacer.due(now) {
            self.diagnostics
                .put(msgs::diagnostics(&out.status, &self.opts.node))
                .await?;
        }
        Ok(())
    }
}

/// A path's points with headings along it (the last point facing the goal's heading).
fn plan_poses(points: &[[f64; 2]], goal: Pose2) -> Vec<Pose2> {
    points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let theta = points
                .get(i + 1)
                .map_or(goal.theta, |q| (q[1] - p[1]).atan2(q[0] - p[0]));
            Pose2::new(p[0], p[1], theta)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cmd_vel_drives_at_its_own_speed_through_the_joystick_mapping() {
        let limits = DriveLimits::default();
        for (v, w) in [(0.5, 0.0), (-0.2, 0.4), (0.0, -0.7), (0.9, 0.3)] {
            let joy = cmd_vel_to_joy(v, w, &limits);
            let t = conav_robot::teleop::joystick_to_twist(joy.stick(), &limits);
            assert!(
                (t.v - v).abs() < 1e-12 && (t.w - w).abs() < 1e-12,
                "{v} {w} → {t:?}"
            );
            assert_eq!(joy.source(), CMD_VEL_SOURCE);
        }
        let fast = cmd_vel_to_joy(5.0, -9.0, &limits);
        assert_eq!(
            (fast.forward, fast.turn),
            (1.0, -1.0),
            "clamped to full deflection"
        );
    }

    #[test]
    fn the_map_to_odom_transform_puts_the_odometry_where_the_localisation_says() {
        let map_pose = Pose2::new(3.0, -1.0, 0.7);
        let odom_pose = Pose2::new(1.2, 0.4, -0.3);
        let m = compose(compose(map_pose, inverse(odom_pose)), odom_pose);
        assert!((m.x - map_pose.x).abs() < 1e-12 && (m.y - map_pose.y).abs() < 1e-12);
        assert!((m.theta - map_pose.theta).abs() < 1e-12);
    }

    #[test]
    fn poses_in_another_frame_are_refused() {
        assert!(in_map("map").is_ok() && in_map("").is_ok() && in_map("/map").is_ok());
        assert!(in_map("odom").unwrap_err().contains("odom"));
    }
}
