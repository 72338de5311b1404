//! Stage 9, report: what the cycle tells the world. It owns [`Status`] and the words a
//! rider reads while the chair waits, and builds every output from what the stages handed
//! on ([`Results`]) and what they keep: odometry, the status, the scan for user interfaces,
//! the map when it changed, the plans, the pose estimate and the events.

use conav_protocol::{
    ChairId, Event, Mode, OccupancyGrid, Odometry, SafetyState, Scan, Status, TrackedObject, Tracks,
};

use crate::chair::ChairGeometry;
use crate::config::NodeConfig;
use crate::cycle::{Inputs, Outputs};
use crate::geometry::point_relative;
use crate::perception::scan::{project, ScanConfig};
use crate::stages::guard::{clearance, Guarded};
use crate::stages::health::Verdict;
use crate::stages::latch::Latched;
use crate::stages::localise::Located;
use crate::stages::perceive::{Perception, SEEN_BY_CAMERA};
use crate::stages::plan::{Phase, Planned, Planner};
use crate::stages::solve::Solved;
use crate::stages::Stages;
use conav_protocol::messages::SCAN_MAX_POINTS;

/// What this cycle's stages handed on.
#[derive(Debug, Clone)]
pub struct Results {
    pub inputs: Inputs,
    pub latched: Latched,
    pub located: Located,
    /// Why something outside the planner holds the chair ([`held`]).
    pub held: Option<&'static str>,
    pub planned: Planned,
    pub solved: Solved,
    pub guarded: Guarded,
    pub events: Vec<Event>,
}

#[derive(Debug, Clone)]
pub struct Reporter {
    chair: ChairId,
    scan: ScanConfig,
    geometry: ChairGeometry,
    period_s: f64,
    cycles: u64,
    /// The map given, to publish at the first cycle (a built one is published as it comes).
    map: Option<OccupancyGrid>,
    /// ∫η dt and ∫dt over the time spent in shared mode.
    shared_eta_s: f64,
    shared_s: f64,
}

impl Reporter {
    pub fn new(chair: ChairId, cfg: &NodeConfig) -> Self {
        Self {
            chair,
            scan: cfg.scan,
            geometry: cfg.geometry,
            period_s: cfg.period_s,
            cycles: 0,
            map: None,
            shared_eta_s: 0.0,
            shared_s: 0.0,
        }
    }

    /// Publishes `grid` as the map at the next cycle.
    pub fn publish_map(&mut self, grid: OccupancyGrid) {
        self.map = Some(grid);
    }

    /// This cycle's outputs.
    pub fn outputs(&mut self, stages: &Stages, results: Results) -> Outputs {
        self.cycles += 1;
        let status = self.status(stages, &results);
        let Results {
            inputs,
            located,
            planned,
            solved,
            guarded,
            events,
            ..
        } = results;
        let now = inputs.now;
        let inputs_had_cloud = inputs.cloud.is_some();
        let perception = &stages.perception;
        let scan = inputs.cloud.as_ref().map(|c| Scan {
            camera: camera_only(perception, &located),
            drops: (perception.drops_in_base().iter().copied())
                .take(SCAN_MAX_POINTS)
                .collect(),
            ..project(c, &self.scan)
        });
        Outputs {
            command: guarded.command,
            odom: Odometry {
                stamp: now,
                frame: "odom".into(),
                child_frame: "base_link".into(),
                pose: stages.localiser.odom_from_base(),
                twist: stages.localiser.twist(),
            },
            status,
            events,
            scan,
            cloud: inputs.cloud,
            depth: inputs.depth,
            map: (self.map.take().or(located.built)).map(|g| OccupancyGrid { stamp: now, ..g }),
            global_plan: planned.path,
            local_plan: solved.local_plan,
            pose: located.estimate,
            tracks: inputs_had_cloud.then(|| tracks(perception, now)).flatten(),
            keep_blend: None,
            loop_work: located.loop_work,
        }
    }

    fn status(&mut self, stages: &Stages, results: &Results) -> Status {
        let mode = stages.arbiter.mode();
        let eta = if mode == Mode::Shared {
            stages.controller.eta()
        } else {
            0.0
        };
        if mode == Mode::Shared {
            self.shared_eta_s += eta * self.period_s;
            self.shared_s += self.period_s;
        }
        let pose = results.located.pose;
        let planner = stages.planner.as_ref();
        let places = planner.map_or_else(Vec::new, |p| p.destinations().to_vec());
        let safety = results.guarded.safety;
        Status {
            stamp: results.inputs.now,
            chair: self.chair.to_string(),
            mode,
            estop: results.latched.engaged,
            joystick_timeout: stages.health.joystick_timed_out(),
            awaiting_neutral: results.latched.awaiting_neutral,
            awaiting_resume: results.latched.awaiting_resume,
            joystick_owner: stages.owner.holder().map(str::to_owned),
            command: results.guarded.command,
            cycles: self.cycles,
            pose,
            eta,
            rider_share: if self.shared_s > 0.0 {
                self.shared_eta_s / self.shared_s
            } else {
                0.0
            },
            goal: planner.and_then(|p| p.status(pose)),
            solver: stages.controller.report().cloned(),
            safety,
            waiting: (results.held)
                .or_else(|| blocked(safety, mode, planner))
                .map(str::to_owned),
            places,
            footprint_m: Some([self.geometry.length_m, self.geometry.width_m]),
            clearance_m: clearance(stages.perception.points_in_base(), &self.geometry),
            devices: Vec::new(),
            cycle: None,
            blend: stages.arbiter.blend_status(),
        }
    }
}

/// The confirmed tracks, for `state/tracks` (None when nothing is tracked: no map, or
/// the tracker off).
fn tracks(perception: &Perception, now: f64) -> Option<Tracks> {
    let cfg = perception.people_config()?;
    let tracks = (perception.tracks(now).into_iter())
        .filter(|t| t.confirmed)
        .take(conav_protocol::messages::MAX_TRACKS)
        .map(|t| TrackedObject {
            id: t.id,
            x: t.at[0],
            y: t.at[1],
            vx: t.velocity[0],
            vy: t.velocity[1],
            sigma_m: t.sigma_m,
            person: t.person,
            radius_m: cfg.body_radius_m,
        })
        .collect();
    Some(Tracks {
        stamp: now,
        frame: "map".into(),
        tracks,
    })
}

/// Why the chair is held still this cycle by something outside the planner, in the words a
/// rider reads: the first of the holds that applies, or None.
pub fn held(
    mode: Mode,
    health: &Verdict,
    latched: Latched,
    localised: bool,
) -> Option<&'static str> {
    let reason = if latched.engaged {
        "e-stop engaged"
    } else if !health.encoders_ok {
        "the wheel encoders are silent"
    } else if latched.awaiting_neutral {
        "awaiting neutral after the e-stop: let go of the joystick"
    } else if mode != Mode::Autonomous && health.joystick.is_none() {
        "waiting for the rider's joystick"
    } else if mode == Mode::Manual {
        return None;
    } else if !health.lidar_ok {
        "the LiDAR is silent"
    } else if !localised {
        "position lost: set the chair's position on the map"
    } else if latched.awaiting_resume {
        "stopped: press Resume to go on"
    } else {
        return None;
    };
    Some(reason)
}

/// Why plan-driven motion is stopped by what lies ahead, when nothing else holds it.
fn blocked(safety: SafetyState, mode: Mode, planner: Option<&Planner>) -> Option<&'static str> {
    if safety == SafetyState::Stop {
        return Some("stopped: something is very close");
    }
    if mode == Mode::Manual {
        return None;
    }
    match planner.and_then(Planner::phase) {
        Some(Phase::Blocked { .. }) => Some("blocked by an obstacle: looking for a way round"),
        Some(Phase::Failed(_)) => Some("no path to the goal"),
        _ => None,
    }
}

/// What only the camera sees around the chair now, in `base_link`: for the scan.
fn camera_only(perception: &Perception, located: &Located) -> Vec<[f64; 2]> {
    (perception.remembered().iter())
        .zip(perception.seen_by())
        .filter(|(_, by)| **by == SEEN_BY_CAMERA)
        .map(|(p, _)| point_relative(located.pose, *p))
        .take(SCAN_MAX_POINTS)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use conav_protocol::Joystick;

    fn fine() -> Verdict {
        Verdict {
            encoders_ok: true,
            lidar_ok: true,
            joystick: Some(Joystick::default()),
            ..Verdict::default()
        }
    }

    #[test]
    fn the_rider_reads_the_first_hold_that_applies() {
        let engaged = Latched {
            engaged: true,
            ..Latched::default()
        };
        let waiting = Latched {
            awaiting_resume: true,
            ..Latched::default()
        };
        let ok = Latched::default();
        assert_eq!(held(Mode::Manual, &fine(), ok, true), None);
        assert_eq!(held(Mode::Autonomous, &fine(), ok, true), None);
        assert_eq!(
            held(Mode::Manual, &fine(), engaged, false),
            Some("e-stop engaged")
        );
        let silent = Verdict {
            joystick: None,
            ..fine()
        };
        assert_eq!(
            held(Mode::Shared, &silent, ok, true),
            Some("waiting for the rider's joystick")
        );
        assert_eq!(
            held(Mode::Autonomous, &silent, ok, true),
            None,
            "not needed"
        );
        assert!(held(Mode::Autonomous, &fine(), ok, false)
            .unwrap()
            .contains("position lost"));
        assert!(
            held(Mode::Manual, &fine(), ok, false).is_none(),
            "manual needs no map"
        );
        assert!(held(Mode::Shared, &fine(), waiting, true)
            .unwrap()
            .contains("Resume"));
    }
}
