//! The simulated chair in its building: physics, sensors and contacts on a stepped clock.
//!
//! [`Sim::step`] advances time by `step_s` (5 ms): the motors follow the delayed command,
//! the chair moves unless its footprint would enter an obstacle, the LiDAR fires the
//! columns due in that interval, the IMU samples. [`Sim`] implements the robot's hardware
//! traits, so the node drives it exactly as it would drive the real chair. One seed, one
//! run: all randomness comes from [`Rng`] streams forked from it.

use conav_protocol::{
    CloudPoint, DepthImage, Event, EventKind, Odometry, PointCloud, Pose2, Severity, Twist2,
};
use conav_robot::geometry::{wrap_angle, Rigid2};
use conav_robot::hal::{
    Camera as CameraHal, Clock, Drive, EncoderReading, Encoders, Imu, ImuSample, Lidar,
};

use crate::camera::{Camera, CameraModel};
use crate::chair::{Chair, ChairModel};
use crate::contacts::{overlapping, Contacts, RELEASE_MARGIN_M};
use crate::geometry::{Column, Outline, Rect, Solid, World};
use crate::lidar::{Lasers, LidarModel, RawColumn};
use crate::rng::Rng;
use crate::scenario::{Object, Scenario, DROP_OFF};
use crate::sensors::{EncoderModel, EncoderState, ImuModel, ImuState};
use crate::solid_grid::{Scene, SolidGrid};
use crate::walkers::{Crowd, Person, WalkerSpec};

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SimConfig {
    /// Physics step (s).
    pub step_s: f64,
    pub chair: ChairModel,
    pub lidar: LidarModel,
    /// The RGB-D camera under the LiDAR (depth only).
    pub camera: CameraModel,
    pub imu: ImuModel,
    pub encoders: EncoderModel,
    /// Cast the chair's own seat and rider into the LiDAR, as the real sensor sees them.
    pub self_body: bool,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            step_s: 0.005,
            chair: ChairModel::default(),
            lidar: LidarModel::default(),
            camera: CameraModel::default(),
            imu: ImuModel::default(),
            encoders: EncoderModel::default(),
            self_body: true,
        }
    }
}

/// The seat, backrest and rider in `base_link`: x from −0.40 to 0.20 m, y ±0.26 m, up to 1.35 m.
const SELF_BODY: ([f64; 2], f64, f64, f64) = ([-0.10, 0.0], 0.60, 0.52, 1.35);

/// The chair's own seat and rider as a solid in the world, for the chair at `pose`.
pub fn self_body_at(pose: Pose2) -> Solid {
    let (c, l, w, h) = SELF_BODY;
    let (s, co) = pose.theta.sin_cos();
    let center = [pose.x + co * c[0] - s * c[1], pose.y + s * c[0] + co * c[1]];
    Solid::new(
        usize::MAX,
        Solid::rectangle(center, l, w, pose.theta),
        0.0,
        h,
        60,
    )
}

/// The object kind of a person who walks.
pub const PERSON: &str = "person";

struct LidarState {
    lasers: Lasers,
    column: Column,
    revolution_start_s: f64,
    next_column: usize,
    points: Vec<CloudPoint>,
    done: Option<PointCloud>,
    /// Each column as measured, while a simulated sensor streams them as packets.
    stream: Option<Vec<RawColumn>>,
}

struct CameraState {
    camera: Camera,
    next_frame_s: f64,
    done: Option<DepthImage>,
    /// Frames are not delivered from this time on (a failed camera, for tests).
    fail_from_s: f64,
}

pub struct Sim {
    cfg: SimConfig,
    world: World,
    /// The world's solids by cell, rebuilt whenever a solid is added.
    grid: SolidGrid,
    objects: Vec<Object>,
    chair: Chair,
    steps: u64,
    lidar: LidarState,
    camera: Option<CameraState>,
    imu: ImuState,
    encoders: EncoderState,
    contacts: Contacts,
    events: Vec<Event>,
    falls: u32,
    hit: Vec<usize>,
    near: Vec<usize>,
    rng_chair: Rng,
    rng_lidar: Rng,
    rng_imu: Rng,
    rng_encoders: Rng,
    /// People who walk, and the stream their paces are drawn from.
    crowd: Crowd,
    rng_crowd: Rng,
}

impl Sim {
    pub fn new(scenario: &Scenario, cfg: SimConfig, seed: u64) -> Self {
        let mut root = Rng::new(seed);
        let (rng_chair, rng_lidar, mut rng_imu, rng_encoders) =
            (root.fork(), root.fork(), root.fork(), root.fork());
        let rng_camera = root.fork();
        let mut rng_crowd = root.fork();
        let imu = ImuState::new(cfg.imu, &mut rng_imu);
        let mut objects = scenario.objects.clone();
        let crowd = Crowd::new(&scenario.walkers, objects.len(), &mut rng_crowd);
        objects.extend(scenario.walkers.iter().map(|w| Object {
            name: w.name.clone(),
            kind: PERSON,
        }));
        Self {
            cfg,
            world: scenario.world.clone(),
            grid: SolidGrid::of(&scenario.world),
            chair: Chair::new(cfg.chair, scenario.start),
            steps: 0,
            lidar: LidarState {
                lasers: Lasers::of(&cfg.lidar),
                column: Column::default(),
                revolution_start_s: 0.0,
                next_column: 0,
                points: Vec::with_capacity(cfg.lidar.columns * 16),
                done: None,
                stream: None,
            },
            camera: cfg.camera.enabled.then(|| CameraState {
                camera: Camera::new(cfg.camera, rng_camera),
                next_frame_s: 0.0,
                done: None,
                fail_from_s: f64::INFINITY,
            }),
            imu,
            encoders: EncoderState::default(),
            contacts: Contacts::new(objects.len()),
            objects,
            events: Vec::new(),
            falls: 0,
            hit: Vec::new(),
            near: Vec::new(),
            rng_chair,
            rng_lidar,
            rng_imu,
            rng_encoders,
            crowd,
            rng_crowd,
        }
    }

    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    pub fn time_s(&self) -> f64 {
        self.steps as f64 * self.cfg.step_s
    }

    /// The true pose of `base_link` in `map`.
    pub fn pose(&self) -> Pose2 {
        self.chair.pose
    }

    /// Ground truth as published on `sim/truth`.
    pub fn truth(&self) -> Odometry {
        Odometry {
            stamp: self.time_s(),
            frame: "map".into(),
            child_frame: "base_link".into(),
            pose: self.chair.pose,
            twist: self.chair.twist,
        }
    }

    /// Collisions so far (falls included).
    pub fn collisions(&self) -> u32 {
        self.contacts.total
    }

    /// Falls so far: entries into a drop-off.
    pub fn falls(&self) -> u32 {
        self.falls
    }

    /// What renders the camera's depth ("wgpu on <adapter>", or the CPU ray cast and why);
    /// None without a camera.
    pub fn camera_renderer(&self) -> Option<&str> {
        self.camera.as_ref().map(|c| c.camera.renderer())
    }

    /// Stops the camera's frames from `t` on (a failed camera or cable).
    pub fn fail_camera_from(&mut self, t: f64) {
        if let Some(c) = &mut self.camera {
            c.fail_from_s = t;
        }
    }

    /// Events raised since the last call (collisions).
    pub fn take_events(&mut self) -> Vec<Event> {
        std::mem::take(&mut self.events)
    }

    fn footprint(&self, pose: Pose2) -> Rect {
        let g = &self.cfg.chair.geometry;
        Rect::new(
            [pose.x, pose.y],
            pose.theta,
            0.5 * g.length_m,
            0.5 * g.width_m,
        )
    }

    fn self_body(&self, pose: Pose2) -> Vec<Solid> {
        if self.cfg.self_body {
            vec![self_body_at(pose)]
        } else {
            Vec::new()
        }
    }

    /// Advances one physics step.
    pub fn step(&mut self) {
        let t0 = self.time_s();
        let dt = self.cfg.step_s;
        let before = self.chair.pose;
        let proposed = self.chair.propose(t0, dt, &mut self.rng_chair);
        let model = self.cfg.chair;
        overlapping(
            &self.world,
            &self.footprint(proposed),
            model.clearance_m,
            model.height_m,
            &mut self.hit,
        );
        let grown = self.footprint(before).grown(RELEASE_MARGIN_M);
        overlapping(
            &self.world,
            &grown,
            model.clearance_m,
            model.height_m,
            &mut self.near,
        );
        for s in self.crowd.solids() {
            let f = self.footprint(proposed);
            if s.overlaps(&f) && !self.hit.contains(&s.object) {
                self.hit.push(s.object);
            }
            if s.overlaps(&grown) && !self.near.contains(&s.object) {
                self.near.push(s.object);
            }
        }
        if self.hit.is_empty() {
            self.chair.commit(proposed);
        } else {
            self.chair.block();
        }
        let chair_now = self.footprint(self.chair.pose);
        self.crowd.step(t0, dt, &chair_now, &self.world);
        for obj in self.contacts.update(&self.hit, &self.near) {
            let (name, kind) = self
                .objects
                .get(obj)
                .map_or(("an obstacle", ""), |o| (o.name.as_str(), o.kind));
            let event = if kind == DROP_OFF {
                self.falls += 1;
                EventKind::Collision
                    .at(
                        t0 + dt,
                        format!("fall: the chair went over the edge of {name}"),
                    )
                    .with_severity(Severity::Critical)
            } else {
                EventKind::Collision.at(t0 + dt, format!("the chair touched {name}"))
            };
            self.events.push(event.with_pose(self.chair.pose));
        }
        self.steps += 1;
        let t1 = self.time_s();
        self.fire_lidar(t0, t1, before);
        self.fire_camera(t1);
        self.imu.update(t1, self.chair.twist, &mut self.rng_imu);
    }

    /// Casts every column whose firing time falls in [t0, t1), from the pose at that time.
    fn fire_lidar(&mut self, t0: f64, t1: f64, before: Pose2) {
        let lm = self.cfg.lidar;
        let col_dt = lm.column_interval_s();
        let after = self.chair.pose;
        let mut extra = self.self_body(before);
        extra.extend_from_slice(self.crowd.solids());
        let (start, turn) = (Rigid2::of(before), wrap_angle(after.theta - before.theta));
        let lidar = &mut self.lidar;
        loop {
            let t_col = lidar.revolution_start_s + lidar.next_column as f64 * col_dt;
            if t_col >= t1 {
                break;
            }
            let f = ((t_col - t0) / (t1 - t0)).clamp(0.0, 1.0);
            // The pose the step's fraction f along, its heading turned from the step's
            // start rather than worked out anew for every column.
            let pose = Rigid2::from_sin_cos(
                before.x + f * (after.x - before.x),
                before.y + f * (after.y - before.y),
                Rigid2::turned(start.sin_cos(), f * turn),
            );
            let returns = lm.cast_column(
                Scene::new(&self.world, &self.grid),
                &extra,
                &pose,
                lidar.next_column,
                t_col - lidar.revolution_start_s,
                &lidar.lasers,
                &mut self.rng_lidar,
                &mut lidar.column,
                &mut lidar.points,
            );
            if let Some(stream) = &mut lidar.stream {
                stream.push(RawColumn {
                    revolution_start_s: lidar.revolution_start_s,
                    column: lidar.next_column,
                    returns,
                });
            }
            lidar.next_column += 1;
            if lidar.next_column == lm.columns {
                let points =
                    std::mem::replace(&mut lidar.points, Vec::with_capacity(lm.columns * 16));
                lidar.done = Some(PointCloud {
                    stamp: lidar.revolution_start_s,
                    scan_duration_s: lm.scan_duration_s(),
                    base_from_lidar: lm.mount,
                    points,
                });
                lidar.next_column = 0;
                lidar.revolution_start_s += lm.period_s();
            }
        }
    }

    /// Takes a depth frame when one is due by `t1`, from the pose now (the frame's exposure
    /// is within one 5 ms physics step of its stamp).
    fn fire_camera(&mut self, t1: f64) {
        let Some(c) = &mut self.camera else { return };
        if t1 < c.next_frame_s {
            return;
        }
        let stamp = c.next_frame_s;
        c.next_frame_s += c.camera.model().period_s();
        if stamp >= c.fail_from_s {
            return;
        }
        // People who walk are in the frame as they stand now (a copy of the world with
        // them in it; the renderer's mesh follows whatever world it is given).
        let with_people;
        let world = if self.crowd.is_empty() {
            &self.world
        } else {
            let mut w = self.world.clone();
            w.solids.extend_from_slice(self.crowd.solids());
            with_people = w;
            &with_people
        };
        c.done = Some(c.camera.capture(world, self.chair.pose, stamp));
    }

    /// From now on, keeps each LiDAR column as measured for [`Sim::take_lidar_columns`]
    /// (a simulated sensor that sends them as packets).
    pub fn stream_lidar(&mut self) {
        self.lidar.stream.get_or_insert_with(Vec::new);
    }

    /// The LiDAR columns measured since the last call (see [`Sim::stream_lidar`]).
    pub fn take_lidar_columns(&mut self, out: &mut Vec<RawColumn>) {
        if let Some(stream) = &mut self.lidar.stream {
            out.append(stream);
        }
    }

    /// The world as built from the scenario.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The world with its grid, for casting rays in it.
    pub fn scene(&self) -> Scene<'_> {
        Scene::new(&self.world, &self.grid)
    }

    /// Places a new obstacle while the simulation runs (a pedestrian stepping in).
    pub fn add_obstacle(&mut self, name: &str, outline: Outline, z: [f64; 2]) {
        let id = self.objects.len();
        self.objects.push(Object {
            name: name.into(),
            kind: "added",
        });
        self.world
            .solids
            .push(Solid::new(id, outline, z[0], z[1], 150));
        self.grid = SolidGrid::of(&self.world);
        self.contacts.track(self.objects.len());
    }

    /// Wheels a whiteboard on legs in while the simulation runs (`yaw` along its face).
    pub fn add_whiteboard(&mut self, name: &str, center: [f64; 2], yaw: f64, width: f64) {
        let id = self.objects.len();
        self.objects.push(Object {
            name: name.into(),
            kind: "whiteboard",
        });
        self.world
            .solids
            .extend(crate::scenario::whiteboard(id, center, yaw, width));
        self.grid = SolidGrid::of(&self.world);
        self.contacts.track(self.objects.len());
    }

    /// Sends a person walking while the simulation runs.
    pub fn add_walker(&mut self, spec: WalkerSpec) {
        let id = self.objects.len();
        self.objects.push(Object {
            name: spec.name.clone(),
            kind: PERSON,
        });
        self.crowd.add(spec, id, &mut self.rng_crowd);
        self.contacts.track(self.objects.len());
    }

    /// Where the people who walk are now (ground truth, for scoring).
    pub fn people(&self) -> Vec<Person> {
        self.crowd.people()
    }

    /// The command the motors are following now (after the latency).
    pub fn applied_command(&self) -> Twist2 {
        self.chair.applied()
    }
}

impl Clock for Sim {
    fn now_s(&self) -> f64 {
        self.time_s()
    }
}

impl Lidar for Sim {
    fn take_cloud(&mut self) -> Option<PointCloud> {
        self.lidar.done.take()
    }
}

impl CameraHal for Sim {
    fn take_depth(&mut self) -> Option<DepthImage> {
        self.camera.as_mut().and_then(|c| c.done.take())
    }
}

impl Imu for Sim {
    fn take_samples(&mut self, out: &mut Vec<ImuSample>) {
        self.imu.take(out);
    }
}

impl Encoders for Sim {
    fn read(&mut self) -> Option<EncoderReading> {
        let now = self.time_s();
        Some(self.encoders.read(
            &self.cfg.encoders,
            now,
            self.chair.wheel_angle,
            &mut self.rng_encoders,
        ))
    }
}

impl Drive for Sim {
    fn send(&mut self, command: Twist2) {
        let now = self.time_s();
        self.chair.command(now, command);
    }
}
