//! The R-Net alternative-control input: the motor board drives two analogue channels that
//! the chair reads as a joystick. 6.0 V is neutral; 4.8 V and 7.2 V are full deflection.
//! Channel 1 is forward/reverse (above 6 V forward), channel 2 is turn (above 6 V left).

use conav_protocol::Twist2;

pub const NEUTRAL_V: f64 = 6.0;
pub const SPAN_V: f64 = 1.2;

/// The two channel voltages for a body velocity, scaled by the chair's programmed top
/// forward speed, reverse speed and turn rate, and clamped to 4.8–7.2 V.
pub fn twist_to_voltages(
    cmd: Twist2,
    max_forward_mps: f64,
    max_reverse_mps: f64,
    max_turn_rps: f64,
) -> [f64; 2] {
    let ratio = |x: f64, full: f64| {
        if full > 0.0 && x.is_finite() {
            (x / full).clamp(-1.0, 1.0)
        } else {
            0.0
        }
    };
    let fwd = if cmd.v >= 0.0 {
        ratio(cmd.v, max_forward_mps)
    } else {
        -ratio(-cmd.v, max_reverse_mps)
    };
    let turn = ratio(cmd.w, max_turn_rps);
    [NEUTRAL_V + SPAN_V * fwd, NEUTRAL_V + SPAN_V * turn]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neutral_full_scale_and_clamping() {
        assert_eq!(
            twist_to_voltages(Twist2::default(), 1.0, 0.4, 1.0),
            [6.0, 6.0]
        );
        assert_eq!(
            twist_to_voltages(Twist2::new(1.0, 1.0), 1.0, 0.4, 1.0),
            [7.2, 7.2]
        );
        assert_eq!(
            twist_to_voltages(Twist2::new(-0.4, -1.0), 1.0, 0.4, 1.0),
            [4.8, 4.8]
        );
        assert_eq!(
            twist_to_voltages(Twist2::new(0.5, -0.5), 1.0, 0.4, 1.0),
            [6.6, 5.4]
        );
        assert_eq!(
            twist_to_voltages(Twist2::new(9.0, -9.0), 1.0, 0.4, 1.0),
            [7.2, 4.8]
        );
        assert_eq!(
            twist_to_voltages(Twist2::new(f64::NAN, f64::INFINITY), 1.0, 0.4, 1.0),
            [6.0, 6.0]
        );
    }
}
