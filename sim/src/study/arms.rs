//! Arms of a study: named configurations of the stack, `NAME:KEY=VALUE[,KEY=VALUE…]`.
//!
//! A key is a field of the robot's `NodeConfig` by its path, as in its TOML/JSON form
//! (`blend.lambda`, `blend.window_s`, `control.actuation_delay_s` (the MPC's delay
//! compensation; 0 turns it off), `drive.max_speed_mps`, …), or of the simulator's
//! `SimConfig` under `sim.` (`sim.chair.command_latency_s`: the drive's actuation latency,
//! `sim.chair.motor_lag_s`, …). The value is JSON (a number, `true`, a string). An unknown
//! key, a value of the wrong type, or settings the node refuses fail with the key named,
//! before any trial runs.

use conav_robot::NodeConfig;
use serde_json::Value;

use super::Arm;
use crate::sim::SimConfig;

/// Parses one arm.
pub fn parse_arm(spec: &str) -> Result<Arm, String> {
    let (name, settings) = spec.split_once(':').unwrap_or((spec, ""));
    let settings: Vec<&str> = settings.split(',').collect();
    arm(name, &settings)
}

/// The arm `name` of `settings`, each one `KEY=VALUE` whole (as `--set` gives them: a
/// value may hold commas, a JSON table such as
/// `goal.turn_in_place={"min_turn_rad":0.5,"rate_radps":0.6}`).
pub fn arm(name: &str, settings: &[&str]) -> Result<Arm, String> {
    let name = name.trim();
    if name.is_empty()
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
    {
        return Err(format!(
            "arm {name:?}: the name before ':' must be letters, digits, '-', '_' or '.'"
        ));
    }
    let mut node = serde_json::to_value(NodeConfig::default()).map_err(|e| e.to_string())?;
    let mut sim = serde_json::to_value(SimConfig::default()).map_err(|e| e.to_string())?;
    for setting in settings.iter().map(|s| s.trim()).filter(|s| !s.is_empty()) {
        let (key, raw) = setting
            .split_once('=')
            .ok_or_else(|| format!("arm {name}: {setting:?} is not KEY=VALUE"))?;
        let (key, raw) = (key.trim(), raw.trim());
        let value: Value = serde_json::from_str(raw).unwrap_or_else(|_| Value::String(raw.into()));
        let (root, path) = match key.strip_prefix("sim.") {
            Some(rest) => (&mut sim, rest),
            None => (&mut node, key),
        };
        set(root, path, value).map_err(|e| format!("arm {name}: {key}: {e}"))?;
    }
    let node: NodeConfig = serde_path_to_error::deserialize(node)
        .map_err(|e| format!("arm {name}: {}: {}", e.path(), e.inner()))?;
    node.validate().map_err(|e| format!("arm {name}: {e}"))?;
    let sim: SimConfig = serde_path_to_error::deserialize(sim)
        .map_err(|e| format!("arm {name}: sim.{}: {}", e.path(), e.inner()))?;
    Ok(Arm {
        name: name.to_owned(),
        node,
        sim,
    })
}

fn set(root: &mut Value, path: &str, value: Value) -> Result<(), String> {
    let mut at = root;
    let parts: Vec<&str> = path.split('.').collect();
    for (k, part) in parts.iter().enumerate() {
        let Value::Object(map) = at else {
            return Err(format!(
                "{} is not a group of settings",
                parts[..k].join(".")
            ));
        };
        let known: Vec<String> = map.keys().cloned().collect();
        let Some(next) = map.get_mut(*part) else {
            return Err(format!(
                "no such setting {part:?} (here: {})",
                known.join(", ")
            ));
        };
        at = next;
    }
    if at.is_object() {
        return Err("names a group of settings, not one".into());
    }
    let same_kind = matches!(
        (&*at, &value),
        (Value::Number(_), Value::Number(_))
            | (Value::Bool(_), Value::Bool(_))
            | (Value::String(_), Value::String(_))
    ) || at.is_null();
    if !same_kind {
        return Err(format!(
            "{value} is not of the setting's kind (it is {at} by default)"
        ));
    }
    *at = value;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_arm_sets_node_and_simulator_fields_and_bad_ones_are_named() {
        let arm =
            parse_arm("lag2:sim.chair.command_latency_s=0.3,control.actuation_delay_s=0").unwrap();
        assert_eq!(arm.name, "lag2");
        assert_eq!(arm.sim.chair.command_latency_s, 0.3);
        assert_eq!(arm.node.control.actuation_delay_s, 0.0);
        // A setting given whole may hold commas: a table for a setting that is off.
        let turn = super::arm(
            "narrow",
            &[r#"goal.turn_in_place={"min_turn_rad":0.5,"rate_radps":0.6}"#],
        )
        .unwrap();
        assert_eq!(
            turn.node.goal.turn_in_place,
            Some(conav_robot::control::reference::TurnInPlace::default())
        );
        let plain = parse_arm("base:").unwrap();
        assert_eq!(plain.node, NodeConfig::default());
        assert_eq!(parse_arm("base").unwrap().sim, SimConfig::default());
        for (spec, says) in [
            (
                "x:blend.lamda=0.5",
                "blend.lamda: no such setting \"lamda\"",
            ),
            ("x:blend=1", "names a group"),
            ("x:blend.lambda=fast", "not of the setting's kind"),
            ("x:blend.lambda", "not KEY=VALUE"),
            (":blend.lambda=1", "the name before"),
            ("x:control.mpc.horizon=0", "control.mpc.horizon"),
            ("x:sim.chair.nothing=1", "sim.chair.nothing"),
        ] {
            let err = parse_arm(spec).unwrap_err();
            assert!(err.contains(says), "{spec}: {err}");
        }
    }
}
