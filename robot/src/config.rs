//! Every setting of the node, with the defaults for the CoNav chair: one struct per stage,
//! gathered in [`NodeConfig`]. Units are in the names; docs/configuration.md lists them all.

use serde::{Deserialize, Serialize};

use crate::chair::{ChairGeometry, DriveLimits};
use crate::control::blend::BlendConfig;
use crate::control::mpc::FIVE_DISKS;
use crate::control::reference::TurnInPlace;
use crate::perception::scan::ScanConfig;
use crate::stages::guard::ZoneConfig;
use crate::stages::health::HealthConfig;
use crate::stages::localise::LocaliseConfig;
use crate::stages::owner::OwnerConfig;
use crate::stages::perceive::PerceptionConfig;
use crate::stages::plan::GoalConfig;
use crate::stages::solve::ControlConfig;

/// The node's settings, stage by stage in the order of the cycle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NodeConfig {
    /// Control cycle period (s): 50 Hz.
    pub period_s: f64,
    pub geometry: ChairGeometry,
    /// Which input source holds the joystick.
    pub owner: OwnerConfig,
    /// Watchdogs on the encoders, the LiDAR and the joystick.
    pub health: HealthConfig,
    /// Odometry and the pose history (localise).
    pub localise: LocaliseConfig,
    /// What of the LiDAR cloud counts as an obstacle, and how it is remembered (perceive).
    pub perception: PerceptionConfig,
    /// The goal lifecycle and the global planner (plan).
    pub goal: GoalConfig,
    /// The rider's joystick in manual driving (arbitrate).
    pub drive: DriveLimits,
    /// The blend weight η of shared control (arbitrate).
    pub blend: BlendConfig,
    /// The MPC and its inputs (solve).
    pub control: ControlConfig,
    /// The collision monitor's zones (guard).
    pub zones: ZoneConfig,
    /// The planar scan published for user interfaces (report).
    pub scan: ScanConfig,
}

impl Default for NodeConfig {
    /// The CoNav chair's.
    fn default() -> Self {
        Self {
            period_s: 0.02,
            geometry: ChairGeometry::default(),
            owner: OwnerConfig::default(),
            health: HealthConfig::default(),
            localise: LocaliseConfig::default(),
            perception: PerceptionConfig::default(),
            goal: GoalConfig::default(),
            drive: DriveLimits::default(),
            blend: BlendConfig::default(),
            control: ControlConfig::default(),
            zones: ZoneConfig::default(),
            scan: ScanConfig::default(),
        }
    }
}

impl NodeConfig {
    /// For buildings with 0.9 m doors, straight ahead and off 1.5 m corridors: the MPC's
    /// footprint as five disks ([`FIVE_DISKS`]) with a 2 cm margin, 3.5 cm beside the
    /// chair where the default circle asks 18 cm, and a sharp corner of the path turned on
    /// in place where the chair's footprint can turn ([`TurnInPlace`]). Not the default:
    /// in the study's corridor the turn in place costs the autonomous trial 14 s and some
    /// shared ones their arrival (docs/architecture.md).
    pub fn narrow_doors(mut self) -> Self {
        let mpc = &mut self.control.mpc;
        (mpc.chair_radius_m, mpc.disk_spacing_m) = FIVE_DISKS;
        mpc.disk_count = 5;
        mpc.margin_m = 0.02;
        self.goal.turn_in_place = Some(TurnInPlace::default());
        self
    }

    /// Checks what the node's structure depends on (periods, horizons, cell and voxel
    /// sizes): settings read from a file (a recording's header) must not be able to crash
    /// it. The path of the first bad setting and why.
    pub fn validate(&self) -> Result<(), String> {
        let positive = |name: &str, v: f64, max: f64| {
            if v.is_finite() && v > 0.0 && v <= max {
                Ok(())
            } else {
                Err(format!("{name} must be in (0, {max}], got {v}"))
            }
        };
        positive("period_s", self.period_s, 1.0)?;
        let disks = self.control.mpc.disk_count;
        if !(1..=crate::control::mpc::MAX_DISKS).contains(&disks) {
            return Err(format!(
                "control.mpc.disk_count must be in 1..={}, got {disks}",
                crate::control::mpc::MAX_DISKS
            ));
        }
        self.blend.check()?;
        positive("localise.history_s", self.localise.history_s, 10.0)?;
        positive(
            "localise.lio.scan_voxel_m",
            self.localise.lio.scan_voxel_m,
            10.0,
        )?;
        positive(
            "localise.lio.map_voxel_m",
            self.localise.lio.map_voxel_m,
            10.0,
        )?;
        positive("localise.adopt_grid_s", self.localise.adopt_grid_s, 600.0)?;
        let kf = &self.localise.keyframes;
        positive("localise.keyframes.every_m", kf.every_m, 10.0)?;
        positive("localise.keyframes.every_rad", kf.every_rad, 3.2)?;
        positive("localise.keyframes.verify_fit", kf.verify_fit, 1.0)?;
        positive(
            "localise.keyframes.verify_tolerance_m",
            kf.verify_tolerance_m,
            1.0,
        )?;
        positive("localise.keyframes.loop_sigma_m", kf.loop_sigma_m, 10.0)?;
        positive("localise.keyframes.loop_sigma_rad", kf.loop_sigma_rad, 3.2)?;
        positive("localise.keyframes.odom_sigma_m", kf.odom_sigma_m, 10.0)?;
        positive("localise.keyframes.odom_sigma_rad", kf.odom_sigma_rad, 3.2)?;
        let check = &self.localise.check;
        positive("localise.check.tolerance_m", check.tolerance_m, 2.0)?;
        positive("localise.check.min_fit", check.min_fit, 1.0)?;
        positive("localise.check.accept_fit", check.accept_fit, 1.0)?;
        positive("localise.check.search_m", check.search_m, 5.0)?;
        positive(
            "localise.check.search_rad",
            check.search_rad,
            std::f64::consts::PI,
        )?;
        let anywhere = &check.anywhere;
        positive(
            "localise.check.anywhere.max_range_m",
            anywhere.max_range_m,
            200.0,
        )?;
        positive("localise.check.anywhere.thin_m", anywhere.thin_m, 10.0)?;
        positive(
            "localise.check.anywhere.distinct_m",
            anywhere.distinct_m,
            100.0,
        )?;
        positive(
            "localise.check.anywhere.distinct_rad",
            anywhere.distinct_rad,
            3.2,
        )?;
        positive("localise.check.anywhere.ambiguity", anywhere.ambiguity, 1.0)?;
        positive("localise.check.anywhere.min_score", anywhere.min_score, 1.0)?;
        positive("localise.check.anywhere.window", anywhere.window, 1.0)?;
        positive(
            "localise.check.anywhere.coarse_tolerance_m",
            anywhere.coarse_tolerance_m,
            5.0,
        )?;
        positive(
            "localise.check.anywhere.clearance_m",
            anywhere.clearance_m,
            5.0,
        )?;
        for (name, n) in [
            ("max_points", anywhere.max_points),
            ("budget", anywhere.budget),
        ] {
            if !(1..=10_000_000).contains(&n) {
                return Err(format!(
                    "localise.check.anywhere.{name} must be 1 to 10000000, got {n}"
                ));
            }
        }
        positive(
            "localise.occupancy.resolution_m",
            self.localise.occupancy.resolution_m,
            10.0,
        )?;
        positive(
            "localise.matching.reach_m",
            self.localise.matching.reach_m,
            10.0,
        )?;
        positive(
            "perception.memory_cell_m",
            self.perception.memory_cell_m,
            10.0,
        )?;
        positive(
            "perception.obstacles.voxel_m",
            self.perception.obstacles.voxel_m,
            10.0,
        )?;
        if let Some(turn) = &self.goal.turn_in_place {
            positive(
                "goal.turn_in_place.min_turn_rad",
                turn.min_turn_rad,
                std::f64::consts::PI,
            )?;
            positive("goal.turn_in_place.rate_radps", turn.rate_radps, 10.0)?;
        }
        if let Some(carve) = &self.perception.carve {
            positive("perception.carve.beyond_m", carve.beyond_m, 1.0)?;
            positive("perception.carve.lateral_m", carve.lateral_m, 0.5)?;
            positive("perception.carve.band_m", carve.band_m, 2.0)?;
            if carve.rays == 0 {
                return Err("perception.carve.rays must be at least 1, got 0".into());
            }
        }
        if let Some(people) = &self.perception.people {
            people.check()?;
        }
        if let Some([lo, hi]) = self.perception.obstacles.vertical_fov_deg {
            if !(lo.is_finite() && hi.is_finite() && -90.0 < lo && lo <= hi && hi < 90.0) {
                return Err(format!(
                    "perception.obstacles.vertical_fov_deg must be [lowest, highest] beam \
                     within (-90, 90) degrees, got [{lo}, {hi}]"
                ));
            }
        }
        positive("goal.check_step_m", self.goal.check_step_m, 10.0)?;
        positive("control.mpc.dt_s", self.control.mpc.dt_s, 10.0)?;
        let mpc = &self.control.mpc;
        if !(1..=200).contains(&mpc.horizon) {
            return Err(format!(
                "control.mpc.horizon must be 1 to 200, got {}",
                mpc.horizon
            ));
        }
        if mpc.max_obstacles > 200 || self.scan.beams == 0 || self.scan.beams > 36_000 {
            return Err(
                "control.mpc.max_obstacles (≤ 200) or scan.beams (1–36000) out of range".into(),
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every leaf of the settings as a dotted path, with its default.
    fn leaves(prefix: &str, v: &serde_json::Value, out: &mut Vec<(String, String)>) {
        match v {
            serde_json::Value::Object(m) => {
                for (k, v) in m {
                    let path = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    leaves(&path, v, out);
                }
            }
            other => out.push((prefix.to_owned(), other.to_string())),
        }
    }

    #[test]
    fn docs_configuration_lists_every_setting_with_its_default() {
        let doc = include_str!("../../docs/configuration.md");
        let mut all = Vec::new();
        leaves(
            "",
            &serde_json::to_value(NodeConfig::default()).unwrap(),
            &mut all,
        );
        let missing: Vec<String> = all
            .iter()
            .filter(|(path, default)| !doc.contains(&format!("| `{path}` | {default} |")))
            .map(|(path, default)| format!("| `{path}` | {default} |"))
            .collect();
        assert!(
            missing.is_empty(),
            "docs/configuration.md lacks:\n{}",
            missing.join("\n")
        );
    }

    #[test]
    fn the_defaults_are_valid_and_a_broken_setting_is_named() {
        assert_eq!(NodeConfig::default().validate(), Ok(()));
        let mut cfg = NodeConfig::default();
        cfg.control.mpc.horizon = 0;
        assert!(cfg.validate().unwrap_err().contains("control.mpc.horizon"));
        let cfg = NodeConfig {
            period_s: f64::NAN,
            ..NodeConfig::default()
        };
        assert!(cfg.validate().unwrap_err().contains("period_s"));
        let mut cfg = NodeConfig::default();
        cfg.perception.obstacles.vertical_fov_deg = Some([15.0, -15.0]);
        assert!(cfg.validate().unwrap_err().contains("vertical_fov_deg"));
    }

    #[test]
    fn settings_round_trip_through_json() {
        let cfg = NodeConfig::default();
        let back: NodeConfig = serde_json::from_str(&serde_json::to_string(&cfg).unwrap()).unwrap();
        assert_eq!(back, cfg);
    }
}
