//! Where the camera looks from and how it projects: what both backends render. A leaf, so the
//! GPU backend and the camera share it without importing each other.

use nalgebra::{Isometry3, Point3, Vector3};

/// Where the camera looks from and how it projects: what both backends render.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// The optical frame (x right, y down, z forward) in the world (z up).
    pub world_from_optical: Isometry3<f64>,
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// Surfaces nearer than this along the axis are "no depth" (m).
    pub near_m: f64,
    /// Nothing beyond this along the axis is seen (m).
    pub far_m: f64,
}

impl View {
    /// The direction of pixel (u, v)'s ray in the world, scaled so that its optical-axis
    /// component is 1: the point at depth d is `origin + d · ray`.
    pub fn ray(&self, u: u32, v: u32) -> Vector3<f64> {
        let x = (f64::from(u) - self.cx) / self.fx;
        let y = (f64::from(v) - self.cy) / self.fy;
        self.world_from_optical.rotation * Vector3::new(x, y, 1.0)
    }

    pub fn origin(&self) -> Point3<f64> {
        self.world_from_optical * Point3::origin()
    }
}
