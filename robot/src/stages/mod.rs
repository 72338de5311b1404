//! The stages of one control cycle, in the order the data flows. Each owns its state and
//! its settings, takes what the stages before it handed on, and returns its own typed
//! result; [`crate::node::Node::step`] composes them:
//!
//! ```text
//!  commands ─▶ owner, latch, planner, … (routed to the stage that owns each)
//!  Inputs ─▶ 1 health::observe ─Verdict─▶ 2 latch::check ─Latched─┐
//!        └─▶ 3 localise::step ─Located─▶ 4 perceive::update ──────┤ (points in map and base)
//!            5 arbitrate::decide (Verdict, Latched, Located) ─Intent─┤
//!            6 plan::update (Motion, news, Horizon?) ─Planned───────┤
//!            7 solve::run (Intent, Planned, obstacles) ─Solved───────┤
//!            8 guard::check (Solved, Watch) ─Guarded──────────────────┤
//!            9 report::outputs (all of them) ─▶ Outputs
//! ```
//!
//! 0. commands are routed to the stage that owns them; [`owner`] admits one joystick.
//! 1. [`health`]: watchdogs on the encoders, the LiDAR, the camera, the IMU and the joystick.
//! 2. [`latch`]: the e-stop, and the holds after its release.
//! 3. [`localise`]: the pose in `map`; while mapping, the grid built so far.
//! 4. [`perceive`]: obstacle points, remembered; what the map lacks.
//! 5. [`arbitrate`]: manual, shared or autonomous; the blend weight η.
//! 6. [`plan`]: the goal lifecycle, the global path, and s_global for the MPC.
//! 7. [`solve`]: the command proposed: the rider's stick, or the shared MPC's.
//! 8. [`guard`]: the collision monitor, always last before the drive.
//! 9. [`report`]: odometry, status, plans, events.

pub mod arbitrate;
pub mod guard;
pub mod health;
pub mod latch;
pub mod localise;
pub mod owner;
pub mod perceive;
pub mod plan;
pub mod report;
pub mod solve;

use conav_protocol::{Event, OccupancyGrid, Place, Pose2, SafetyState, Twist2};

use crate::config::NodeConfig;
use arbitrate::{Arbiter, Intent};
use guard::{Guard, Guarded};
use health::Health;
use latch::EstopLatch;
use localise::{Localiser, Located};
use owner::JoystickOwner;
use perceive::Perception;
use plan::{MapData, Motion, Planned, Planner};
use solve::Controller;

/// Every stage's state, one field each, in the order the data flows.
pub struct Stages {
    pub owner: JoystickOwner,
    pub health: Health,
    pub latch: EstopLatch,
    pub localiser: Localiser,
    pub perception: Perception,
    /// With a map only.
    pub planner: Option<Planner>,
    pub arbiter: Arbiter,
    pub controller: Controller,
    pub guard: Guard,
}

impl Stages {
    /// The stages for `cfg`, on `map` when there is one, the chair at `map_from_odom`.
    pub fn new(cfg: &NodeConfig, map: Option<&MapData>, map_from_odom: Pose2) -> Self {
        let mut localiser = Localiser::new(cfg.geometry, map_from_odom, cfg.localise);
        if let Some(m) = map {
            // The grid holds what stands in the chair's height band.
            let o = &cfg.perception.obstacles;
            localiser.localise_in(&m.grid, [o.floor_clearance_m, o.max_height_m]);
        }
        Self {
            owner: JoystickOwner::new(cfg.owner),
            health: Health::new(cfg.health),
            latch: EstopLatch::default(),
            localiser,
            perception: Perception::new(cfg.perception, map.map(|m| m.grid.clone())),
            planner: map.map(|m| Planner::new(cfg.goal, cfg.geometry, m)),
            arbiter: Arbiter::new(cfg.drive, cfg.blend),
            controller: Controller::new(cfg.control, cfg.drive, cfg.period_s),
            guard: Guard::new(cfg.geometry, cfg.zones),
        }
    }

    /// The chair is moving or a goal is under way: a silent stick would stop something.
    pub fn busy(&self) -> bool {
        self.planner.as_ref().is_some_and(Planner::has_active_goal)
            || self.controller.in_force() != Twist2::default()
    }

    /// Stage 6 when there is a map: the planner's update at `located`, on perception's
    /// news; s_global when the solve stage will want it for `intent`. `held`: something
    /// outside the planner holds the chair, so a goal's lack of progress is no news.
    pub fn plan(
        &mut self,
        now: f64,
        located: &Located,
        held: bool,
        intent: Intent,
        events: &mut Vec<Event>,
    ) -> Planned {
        let want = self.controller.wants(now, intent);
        let motion = Motion {
            pose: located.pose,
            relocated: located.relocated,
            speed_mps: self.controller.in_force().v,
            held,
        };
        match self.planner.as_mut() {
            Some(p) => p.update(now, motion, self.perception.news(), want, events),
            None => Planned::default(),
        }
    }

    /// While mapping, makes `built` (the grid the chair built so far, when one came) the map
    /// it plans and perceives on, with the operator's `marks` as its destinations.
    pub fn adopt(&mut self, built: Option<&OccupancyGrid>, marks: &[Place], cfg: &NodeConfig) {
        let Some(grid) = built else {
            return;
        };
        let map = MapData {
            grid: grid.clone(),
            destinations: marks.to_vec(),
        };
        match &mut self.planner {
            Some(p) => p.replace_map(cfg.geometry, &map),
            None => self.planner = Some(Planner::new(cfg.goal, cfg.geometry, &map)),
        }
        self.perception.set_map(map.grid);
    }

    /// The guard's verdict on what `intent` proposed: the command in force follows it, and
    /// the planner learns whether the collision monitor stopped its path.
    pub fn guarded(&mut self, now: f64, intent: Intent, guarded: Guarded) {
        self.controller.guarded(guarded);
        if let Some(p) = self.planner.as_mut() {
            p.guard_stopped(now, intent.tracks() && guarded.safety == SafetyState::Stop);
        }
    }
}
