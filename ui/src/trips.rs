//! The session log: every chair's trips, each goal from its start to its end (reached,
//! cancelled, failed, or replaced by another goal), kept by the bridge from the samples it
//! relays so that a caregiver's page that opens late, or reloads, still sees the whole
//! session, and served as JSON and CSV (`/trips`, `/trips.csv`).
//!
//! Per trip: the distance driven (the sum of the steps between the status poses), the time
//! (status stamps, the robot's clock), the rider's control (η, the rider's share of the
//! blended reference, averaged over the trip's time: 0 % in autonomous mode), the
//! collisions the chair reported (`event/collision`) while the trip ran, and the smallest
//! clearance to a perceived obstacle the status gave.

use std::collections::{BTreeMap, VecDeque};
use std::fmt::Write as _;

use conav_protocol::{EventKind, GoalState, GoalStatus, Pose2, Status};
use serde::Serialize;

/// Trips kept per chair; older ones are dropped first.
pub const MAX_TRIPS: usize = 500;
/// Chairs logged at most: a network that names more (a misconfigured or hostile publisher)
/// cannot grow the log without bound; the later ones are not logged.
pub const MAX_CHAIRS: usize = 256;

/// How a trip ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// Still under way.
    Active,
    Reached,
    Cancelled,
    Failed,
    /// Another goal was given before this one ended.
    Replaced,
}

impl Outcome {
    fn name(self) -> &'static str {
        match self {
            Outcome::Active => "active",
            Outcome::Reached => "reached",
            Outcome::Cancelled => "cancelled",
            Outcome::Failed => "failed",
            Outcome::Replaced => "replaced",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Trip {
    pub destination: Option<String>,
    pub target: Pose2,
    pub started_s: f64,
    pub ended_s: f64,
    pub outcome: Outcome,
    pub distance_m: f64,
    pub time_s: f64,
    pub rider_control_pct: f64,
    pub collisions: u32,
    pub min_clearance_m: Option<f64>,
}

/// One chair's log: its finished trips and the one under way.
#[derive(Debug, Default)]
struct ChairLog {
    done: VecDeque<Trip>,
    active: Option<Running>,
}

#[derive(Debug)]
struct Running {
    trip: Trip,
    last_pose: Pose2,
    eta_s: f64,
}

impl Running {
    fn finish(mut self, outcome: Outcome) -> Trip {
        self.trip.outcome = outcome;
        self.trip
    }

    fn same_goal(&self, g: &GoalStatus) -> bool {
        self.trip.destination == g.destination && self.trip.target == g.target
    }
}

#[derive(Debug, Default)]
pub struct TripLog {
    chairs: BTreeMap<String, ChairLog>,
}

impl TripLog {
    /// One status of `chair`: starts, extends or ends its trip.
    pub fn status(&mut self, chair: &str, s: &Status) {
        if self.chairs.len() >= MAX_CHAIRS && !self.chairs.contains_key(chair) {
            return;
        }
        let log = self.chairs.entry(chair.to_owned()).or_default();
        if let Some(run) = log.active.as_mut() {
            let dt = (s.stamp - run.trip.ended_s).max(0.0);
            run.trip.distance_m += (s.pose.x - run.last_pose.x).hypot(s.pose.y - run.last_pose.y);
            run.last_pose = s.pose;
            run.eta_s += s.eta.clamp(0.0, 1.0) * dt;
            run.trip.ended_s = s.stamp;
            run.trip.time_s = s.stamp - run.trip.started_s;
            if run.trip.time_s > 0.0 {
                run.trip.rider_control_pct = 100.0 * run.eta_s / run.trip.time_s;
            }
            if let Some(c) = s.clearance_m {
                run.trip.min_clearance_m = Some(run.trip.min_clearance_m.map_or(c, |m| m.min(c)));
            }
        }
        let ended = match (&log.active, &s.goal) {
            (None, _) => None,
            (Some(_), None) => Some(Outcome::Cancelled),
            (Some(run), Some(g)) if !run.same_goal(g) => Some(Outcome::Replaced),
            (Some(_), Some(g)) => match g.state {
                GoalState::Active => None,
                GoalState::Reached => Some(Outcome::Reached),
                GoalState::Cancelled => Some(Outcome::Cancelled),
                GoalState::Failed => Some(Outcome::Failed),
            },
        };
        if let Some(outcome) = ended {
            if let Some(run) = log.active.take() {
                log.done.push_back(run.finish(outcome));
                while log.done.len() > MAX_TRIPS {
                    log.done.pop_front();
                }
            }
        }
        if let (None, Some(g)) = (&log.active, &s.goal) {
            if g.state == GoalState::Active {
                log.active = Some(Running {
                    trip: Trip {
                        destination: g.destination.clone(),
                        target: g.target,
                        started_s: s.stamp,
                        ended_s: s.stamp,
                        outcome: Outcome::Active,
                        distance_m: 0.0,
                        time_s: 0.0,
                        rider_control_pct: 0.0,
                        collisions: 0,
                        min_clearance_m: s.clearance_m,
                    },
                    last_pose: s.pose,
                    eta_s: 0.0,
                });
            }
        }
    }

    /// One event of `chair`: a collision counts against the trip under way.
    pub fn event(&mut self, chair: &str, kind: EventKind) {
        if kind != EventKind::Collision {
            return;
        }
        if let Some(run) = self.chairs.get_mut(chair).and_then(|l| l.active.as_mut()) {
            run.trip.collisions += 1;
        }
    }

    /// `chair`'s trips, oldest first, the one under way last.
    pub fn trips(&self, chair: &str) -> Vec<Trip> {
        self.chairs
            .get(chair)
            .map(|l| {
                l.done
                    .iter()
                    .cloned()
                    .chain(l.active.as_ref().map(|r| r.trip.clone()))
                    .collect()
            })
            .unwrap_or_default()
    }

    /// `chair`'s trips as CSV, with a header row.
    pub fn csv(&self, chair: &str) -> String {
        let mut out = String::from(CSV_HEADER);
        out.push('\n');
        for t in self.trips(chair) {
            let _ = writeln!(
                out,
                "{chair},{},{:.2},{:.2},{},{:.2},{:.2},{:.1},{},{}",
                csv_field(t.destination.as_deref().unwrap_or("")),
                t.started_s,
                t.ended_s,
                t.outcome.name(),
                t.distance_m,
                t.time_s,
                t.rider_control_pct,
                t.collisions,
                t.min_clearance_m
                    .map_or(String::new(), |c| format!("{c:.3}")),
            );
        }
        out
    }
}

pub const CSV_HEADER: &str = "chair,destination,started_s,ended_s,outcome,distance_m,time_s,rider_control_pct,collisions,min_clearance_m";

/// A destination's name as one CSV field: quoted when it holds a comma, a quote or a line
/// break (names come from scenario files); a leading formula sign is neutralised, so a
/// spreadsheet never runs a name as a formula.
fn csv_field(s: &str) -> String {
    let s = if s.starts_with(['=', '+', '-', '@']) {
        format!("'{s}")
    } else {
        s.to_owned()
    };
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use conav_protocol::Twist2;

    fn status(t: f64, x: f64, goal: Option<(&str, GoalState)>, eta: f64) -> Status {
        Status {
            stamp: t,
            pose: Pose2::new(x, 0.0, 0.0),
            eta,
            command: Twist2::default(),
            goal: goal.map(|(d, state)| GoalStatus {
                state,
                target: Pose2::new(10.0, 0.0, 0.0),
                destination: Some(d.to_owned()),
                remaining_m: 10.0 - x,
                reason: None,
            }),
            clearance_m: Some(1.0 - 0.01 * x),
            ..Status::default()
        }
    }

    #[test]
    fn a_goal_from_start_to_reached_is_one_trip_with_its_distance_time_and_share() {
        let mut log = TripLog::default();
        log.status("a", &status(0.0, 0.0, None, 0.0));
        // Ten seconds at 0.5 m/s, η 0.2, one contact on the way.
        for k in 0..=100 {
            let t = 1.0 + 0.1 * f64::from(k);
            log.status(
                "a",
                &status(
                    t,
                    0.05 * f64::from(k),
                    Some(("end", GoalState::Active)),
                    0.2,
                ),
            );
            if k == 50 {
                log.event("a", EventKind::Collision);
                log.event("a", EventKind::SafetyStop);
            }
        }
        log.status(
            "a",
            &status(11.1, 5.0, Some(("end", GoalState::Reached)), 0.0),
        );
        log.status(
            "a",
            &status(12.0, 5.0, Some(("end", GoalState::Reached)), 0.0),
        );
        let trips = log.trips("a");
        assert_eq!(trips.len(), 1, "{trips:?}");
        let t = &trips[0];
        assert_eq!(t.outcome, Outcome::Reached);
        assert!((t.distance_m - 5.0).abs() < 1e-9, "{t:?}");
        assert!((t.time_s - 10.1).abs() < 1e-9, "{t:?}");
        assert!(
            (t.rider_control_pct - 100.0 * 0.2 * 10.0 / 10.1).abs() < 0.01,
            "{t:?}"
        );
        assert_eq!(t.collisions, 1);
        assert!((t.min_clearance_m.unwrap() - 0.95).abs() < 1e-9);
        assert!(log.trips("b").is_empty());
    }

    #[test]
    fn a_new_goal_ends_the_last_as_replaced_and_a_cleared_one_as_cancelled() {
        let mut log = TripLog::default();
        log.status(
            "a",
            &status(0.0, 0.0, Some(("end", GoalState::Active)), 0.0),
        );
        log.status("a", &status(1.0, 0.5, Some(("b", GoalState::Active)), 0.0));
        log.status("a", &status(2.0, 1.0, None, 0.0));
        let outcomes: Vec<Outcome> = log.trips("a").iter().map(|t| t.outcome).collect();
        assert_eq!(outcomes, [Outcome::Replaced, Outcome::Cancelled]);
        log.status(
            "a",
            &status(3.0, 1.0, Some(("end", GoalState::Active)), 0.0),
        );
        assert_eq!(log.trips("a").last().unwrap().outcome, Outcome::Active);
    }

    #[test]
    fn the_csv_has_a_header_a_row_per_trip_and_quotes_what_needs_it() {
        let mut log = TripLog::default();
        log.status(
            "a",
            &status(0.0, 0.0, Some(("=cmd,1", GoalState::Active)), 0.0),
        );
        log.status(
            "a",
            &status(4.0, 2.0, Some(("=cmd,1", GoalState::Failed)), 0.0),
        );
        let csv = log.csv("a");
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines[0], CSV_HEADER);
        assert_eq!(lines.len(), 2);
        assert!(
            lines[1].starts_with("a,\"'=cmd,1\",0.00,4.00,failed,2.00,4.00,0.0,0,"),
            "{}",
            lines[1]
        );
    }
}
