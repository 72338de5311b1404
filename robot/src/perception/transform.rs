//! Rigid transforms of sensor points into `base_link`.

use conav_protocol::Mount;

/// `base_from_sensor` as a rotation matrix and a translation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rigid3 {
    pub rotation: [[f64; 3]; 3],
    pub translation: [f64; 3],
}

impl Rigid3 {
    /// From a mount's translation and roll, pitch, yaw (R = Rz(yaw)·Ry(pitch)·Rx(roll)).
    pub fn from_mount(m: &Mount) -> Self {
        let (sr, cr) = f64::from(m.roll).sin_cos();
        let (sp, cp) = f64::from(m.pitch).sin_cos();
        let (sy, cy) = f64::from(m.yaw).sin_cos();
        Self {
            rotation: [
                [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                [-sp, cp * sr, cp * cr],
            ],
            translation: [f64::from(m.x), f64::from(m.y), f64::from(m.z)],
        }
    }

    /// `point_in_base = base_from_sensor * point_in_sensor`.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        let t = &self.translation;
        [
            r[0][0] * p[0] + r[0][1] * p[1] + r[0][2] * p[2] + t[0],
            r[1][0] * p[0] + r[1][1] * p[1] + r[1][2] * p[2] + t[1],
            r[2][0] * p[0] + r[2][1] * p[1] + r[2][2] * p[2] + t[2],
        ]
    }

    /// `point_in_sensor = base_from_sensor⁻¹ * point_in_base`.
    pub fn apply_inverse(&self, p: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        let d = [
            p[0] - self.translation[0],
            p[1] - self.translation[1],
            p[2] - self.translation[2],
        ];
        [
            r[0][0] * d[0] + r[1][0] * d[1] + r[2][0] * d[2],
            r[0][1] * d[0] + r[1][1] * d[1] + r[2][1] * d[2],
            r[0][2] * d[0] + r[1][2] * d[1] + r[2][2] * d[2],
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_then_translate() {
        let m = Mount {
            x: 1.0,
            y: 2.0,
            z: 3.0,
            yaw: std::f32::consts::FRAC_PI_2,
            ..Mount::default()
        };
        let p = Rigid3::from_mount(&m).apply([1.0, 0.0, 0.0]);
        assert!(
            (p[0] - 1.0).abs() < 1e-6 && (p[1] - 3.0).abs() < 1e-6 && (p[2] - 3.0).abs() < 1e-6
        );
        let back = Rigid3::from_mount(&m).apply_inverse(p);
        assert!((back[0] - 1.0).abs() < 1e-6 && back[1].abs() < 1e-6 && back[2].abs() < 1e-6);
    }
}
