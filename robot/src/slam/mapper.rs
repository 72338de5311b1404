//! Mapping from a recording: the chair's own mapping pipeline (LiDAR odometry, keyframes,
//! loop closure, the occupancy grid) run on scans and the odometry recorded beside them,
//! a ROS 2 bag from any robot. The recorded odometry takes the place of the wheels and
//! the gyro: it predicts each revolution and de-skews its points; the map's frame is the
//! odometry's.

use conav_protocol::{OccupancyGrid, PointCloud, Pose2};

use super::keyframes::KeyframeMap;
use super::{LidarOdometry, ScanReport};
use crate::geometry::PoseHistory;
use crate::stages::localise::LocaliseConfig;

/// Odometry this far (s) beyond a revolution's ends is not guessed at: the scan waits or
/// is skipped.
pub const ODOMETRY_SLACK_S: f64 = 0.2;

/// The least uncertainty of a recorded odometry's prediction over one revolution: a base
/// (m, rad) and a share of the motion: a wheel odometry a few per cent off in scale.
pub const RECORDED_ODOMETRY_SIGMA: [f64; 3] = [0.005, 0.005, 0.05];

/// What became of one recorded revolution.
#[derive(Debug, Clone, PartialEq)]
pub enum Revolution {
    /// Registered (or, where too little matched, placed by the odometry alone).
    Mapped(Box<ScanReport>),
    /// Outside the span the odometry covers: not placed.
    NoOdometry,
    /// Out of time order: skipped.
    OutOfOrder,
}

#[derive(Debug, Clone)]
pub struct Mapper {
    lio: LidarOdometry,
    odometry: PoseHistory,
    span: Option<(f64, f64)>,
    self_body: [f64; 4],
    last_end: f64,
}

impl Mapper {
    /// `cfg`'s LiDAR odometry, grid and keyframes; `self_body` the robot's own box in
    /// `base_link` (x from, x to, y from, y to), dropped from every scan.
    /// The recorded odometry is another robot's, of unknown quality: its prediction is
    /// trusted no more than [`RECORDED_ODOMETRY_SIGMA`] (the chair's own wheels and gyro are
    /// trusted to a millimetre a revolution).
    pub fn new(cfg: &LocaliseConfig, self_body: [f64; 4]) -> Self {
        let mut lio = cfg.lio;
        let [m, rad, share] = RECORDED_ODOMETRY_SIGMA;
        lio.odom_sigma_m = lio.odom_sigma_m.max(m);
        lio.odom_sigma_rad = lio.odom_sigma_rad.max(rad);
        lio.odom_sigma_per_motion = lio.odom_sigma_per_motion.max(share);
        Self {
            lio: LidarOdometry::new(lio, Some((cfg.occupancy, cfg.keyframes))),
            odometry: PoseHistory::new(f64::INFINITY),
            span: None,
            self_body,
            last_end: f64::NEG_INFINITY,
        }
    }

    /// The odometry's poses (`odom_from_base`), all of them before the scans: sorted here
    /// by time; a repeated stamp keeps its first pose.
    pub fn set_odometry(&mut self, mut poses: Vec<(f64, Pose2)>) {
        poses.retain(|(t, p)| t.is_finite() && p.x.is_finite() && p.y.is_finite());
        poses.sort_by(|a, b| a.0.total_cmp(&b.0));
        poses.dedup_by(|b, a| a.0 == b.0);
        self.odometry = PoseHistory::new(f64::INFINITY);
        for (t, p) in &poses {
            self.odometry.push(*t, *p);
        }
        self.span = poses.first().zip(poses.last()).map(|(a, b)| (a.0, b.0));
    }

    /// The odometry's pose at `t`, inside the recorded span (and its slack).
    pub fn odometry_at(&self, t: f64) -> Option<Pose2> {
        let (first, last) = self.span?;
        ((first - ODOMETRY_SLACK_S)..=(last + ODOMETRY_SLACK_S))
            .contains(&t)
            .then(|| self.odometry.at(t))
            .flatten()
    }

    /// Folds in one revolution (in time order).
    pub fn scan(&mut self, cloud: &PointCloud) -> Revolution {
        let end = cloud.stamp + f64::from(cloud.scan_duration_s);
        if end <= self.last_end {
            return Revolution::OutOfOrder;
        }
        if self.odometry_at(cloud.stamp).is_none() || self.odometry_at(end).is_none() {
            return Revolution::NoOdometry;
        }
        self.last_end = end;
        let odometry = &self.odometry;
        match self
            .lio
            .process(cloud, |t| odometry.at(t), self.self_body, Pose2::default())
        {
            Some(report) => Revolution::Mapped(Box::new(report)),
            None => Revolution::NoOdometry,
        }
    }

    /// The grid built so far.
    pub fn grid(&self, stamp: f64) -> Option<OccupancyGrid> {
        self.lio.occupancy()?.to_grid(stamp)
    }

    /// The keyframes and their pose graph.
    pub fn keyframes(&self) -> Option<&KeyframeMap> {
        self.lio.keyframes()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::slam::map_check::CheckConfig;
    use conav_protocol::grid::{OCCUPIED, UNKNOWN};
    use conav_protocol::{CloudPoint, Mount};

    /// A planar laser's scan, in `base_link` at `pose`, of a corridor 2.45 m wide along x
    /// (walls at y = ±1.225) with a door recess at x = 6..7 on the left and a closed end at
    /// x = 12: 720 beams, 1 cm of noise.
    fn corridor_scan(stamp: f64, pose: Pose2, seed: u64) -> PointCloud {
        // Off the 5 cm cells' edges, as a real wall would be.
        let (w, r, e) = (1.225, 1.825, 12.025);
        let walls: [([f64; 2], [f64; 2]); 6] = [
            ([-2.0, -w], [e, -w]),
            ([-2.0, w], [6.0, w]),
            ([6.0, w], [6.0, r]),
            ([6.0, r], [7.0, r]),
            ([7.0, r], [7.0, w]),
            ([7.0, w], [e, w]),
        ];
        let end = ([e, -w], [e, w]);
        let mut state = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
        let mut noise = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state % 2001) as f64 / 1000.0 - 1.0
        };
        let points = (0..720)
            .filter_map(|i| {
                let a = -std::f64::consts::PI + i as f64 * std::f64::consts::TAU / 720.0;
                let (s, c) = (pose.theta + a).sin_cos();
                let hit = walls
                    .iter()
                    .chain(std::iter::once(&end))
                    .filter_map(|(p, q)| {
                        // Ray (pose, (c, s)) against segment p–q.
                        let (ex, ey) = (q[0] - p[0], q[1] - p[1]);
                        let den = c * ey - s * ex;
                        if den.abs() < 1e-12 {
                            return None;
                        }
                        let (wx, wy) = (p[0] - pose.x, p[1] - pose.y);
                        let t = (wx * ey - wy * ex) / den;
                        let u = (wx * s - wy * c) / den;
                        (t > 0.05 && (0.0..=1.0).contains(&u)).then_some(t)
                    })
                    .fold(f64::INFINITY, f64::min);
                let r = hit + 0.01 * noise();
                (r < 25.0).then(|| CloudPoint {
                    x: (r * a.cos()) as f32,
                    y: (r * a.sin()) as f32,
                    z: 0.0,
                    t: 0.0,
                    ring: 0,
                    intensity: 0,
                })
            })
            .collect();
        PointCloud {
            stamp,
            scan_duration_s: 0.0,
            base_from_lidar: Mount {
                z: 0.3,
                ..Mount::default()
            },
            points,
        }
    }

    /// The drive down the corridor: 0.5 m/s for 18 s, a gentle weave.
    fn truth(t: f64) -> Pose2 {
        Pose2::new(0.5 * t, 0.2 * (0.3 * t).sin(), 0.06 * (0.3 * t).cos())
    }

    #[test]
    fn a_planar_lasers_recording_with_drifting_odometry_maps_the_corridor_and_localises_on_it() {
        // The recorded odometry drifts: 3 % long and 0.4°/s of heading.
        let odom = |t: f64| {
            let p = truth(t);
            let yaw_drift = 0.007 * t;
            let (s, c) = yaw_drift.sin_cos();
            Pose2::new(
                1.03 * (c * p.x - s * p.y),
                1.03 * (s * p.x + c * p.y),
                p.theta + yaw_drift,
            )
        };
        let cfg = LocaliseConfig::default().planar_laser();
        let mut mapper = Mapper::new(&cfg, [-0.3, 0.3, -0.3, 0.3]);
        let stamps: Vec<f64> = (0..=1800).map(|k| k as f64 * 0.01).collect();
        mapper.set_odometry(stamps.iter().map(|t| (*t, odom(*t))).collect());
        let mut last = None;
        let mut trusted = 0;
        for k in 0..180 {
            let t = k as f64 * 0.1;
            match mapper.scan(&corridor_scan(t, truth(t), k)) {
                Revolution::Mapped(r) => {
                    trusted += usize::from(r.trusted);
                    last = Some((t, r.map_from_base));
                }
                other => panic!("revolution {k}: {other:?}"),
            }
        }
        let (t, end) = last.unwrap();
        // The map's frame is the odometry's at the start, which is the truth's there.
        let err = (end.x - truth(t).x).hypot(end.y - truth(t).y);
        let drifted = {
            let o = odom(t);
            (o.x - truth(t).x).hypot(o.y - truth(t).y)
        };
        assert!(trusted >= 170, "{trusted} of 180 revolutions registered");
        assert!(
            err < 0.05 && err < 0.05 * drifted,
            "end {err:.3} m off; the odometry {drifted:.3} m"
        );
        let grid = mapper.grid(t).unwrap();
        let at = |x: f64, y: f64| {
            grid.cell_of(x, y)
                .and_then(|(cx, cy)| grid.get(cx, cy))
                .unwrap_or(UNKNOWN)
        };
        // Both walls and the recess's back, where they are.
        let near = |x: f64, y: f64| (-2..=2).any(|d| at(x, y + 0.05 * f64::from(d)) == OCCUPIED);
        for x in [1.0, 3.0, 5.0, 8.0] {
            assert!(near(x, -1.225) && near(x, 1.225), "the walls at x = {x}");
        }
        assert!(
            near(6.5, 1.825) && near(12.025, 0.0),
            "the recess and the end"
        );
        assert!(
            at(4.0, 0.0) != OCCUPIED && at(4.0, 0.0) != UNKNOWN,
            "the floor is free"
        );

        // Localising on it with the same laser: the map check tells a right pose from one
        // 0.4 m to the side, and the search finds the right one again.
        let check = CheckConfig::default();
        let here = truth(9.0);
        let fit_at = |placed: Pose2| {
            let mut lio = LidarOdometry::new(cfg.lio, None);
            lio.localise_in(&grid, None, check, [-10.0, 10.0]);
            let scan = corridor_scan(9.0, here, 99);
            let report = lio
                .process(&scan, |_| Some(Pose2::default()), [0.0; 4], placed)
                .unwrap();
            (report.map_fit.unwrap(), lio.search(placed))
        };
        let (right, _) = fit_at(here);
        let aside = Pose2::new(here.x, here.y + 0.4, here.theta);
        let (wrong, found) = fit_at(aside);
        assert!(
            right >= 0.9 && wrong < check.min_fit,
            "fit {right:.2} right, {wrong:.2} aside"
        );
        let (pose, fit) = found.expect("a pose is found");
        assert!(
            fit >= check.accept_fit && (pose.x - here.x).hypot(pose.y - here.y) < 0.1,
            "found ({:.2}, {:.2}) fitting {fit:.2}; the chair at ({:.2}, {:.2})",
            pose.x,
            pose.y,
            here.x,
            here.y
        );
    }

    #[test]
    fn scans_beyond_the_odometry_or_out_of_order_are_not_placed() {
        let cfg = LocaliseConfig::default().planar_laser();
        let mut mapper = Mapper::new(&cfg, [0.0; 4]);
        mapper.set_odometry(vec![(1.0, Pose2::default()), (2.0, Pose2::default())]);
        assert_eq!(
            mapper.scan(&corridor_scan(5.0, Pose2::default(), 1)),
            Revolution::NoOdometry
        );
        assert!(matches!(
            mapper.scan(&corridor_scan(1.5, Pose2::default(), 1)),
            Revolution::Mapped(_)
        ));
        assert_eq!(
            mapper.scan(&corridor_scan(1.2, Pose2::default(), 2)),
            Revolution::OutOfOrder
        );
    }
}
