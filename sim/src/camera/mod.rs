//! A ZED-2-like RGB-D camera: depth of the scenario's solids from the camera's pose at its
//! firing time, with stereo-like noise.
//!
//! Two backends render the same geometry. [`Backend::Gpu`] rasterises it off-screen with
//! wgpu (any adapter wgpu finds: a GPU, or Mesa's CPU Vulkan device, lavapipe, on machines
//! without one) and reads the depth back; [`Backend::Cpu`] casts one ray per pixel through
//! [`World::first_hit`], the LiDAR's own ray cast. Where no adapter exists the camera says
//! so once and casts on the CPU. Both give the first surface along each pixel's ray as depth
//! along the optical axis; a surface nearer than the minimum range, or none within the
//! maximum, is "no depth" (0), as a stereo camera reports it.
//!
//! Noise, as a stereo matcher makes it: depth z is triangulated from disparity
//! f·b / z, so a disparity error σ_d (pixels) becomes σ_z = z²·σ_d / (f·b); and the matcher
//! finds nothing where one eye sees what the other cannot, at depth edges. The disparity
//! error is drawn from the camera's own seeded stream, so a run is the same for its seed,
//! as a four-term Irwin–Hall sum ([`quick_normal`]): the right mean and variance at a
//! tenth of Box–Muller's cost per pixel, with tails cut at 3.5 σ.

pub mod gpu;
mod view;

use conav_protocol::{DepthImage, Intrinsics, Mount, Pose2};
use conav_robot::perception::depth::base_from_optical;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use crate::geometry::{Column, World};
use crate::rng::{draw_at, quick_normal, Rng};
pub use view::View;

/// The image sizes the camera offers (ZED 2 modes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Resolution {
    /// 672 × 376 (VGA), up to 100 Hz on the real camera.
    Vga,
    /// 1280 × 720 (HD720), up to 60 Hz.
    Hd720,
}

impl Resolution {
    pub fn size(self) -> (u32, u32) {
        match self {
            Resolution::Vga => (672, 376),
            Resolution::Hd720 => (1280, 720),
        }
    }
}

/// How depth is rendered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// Rasterised with wgpu; falls back to the CPU ray cast where no adapter exists.
    Gpu,
    /// One ray per pixel on the CPU.
    Cpu,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraModel {
    /// Whether the chair carries the camera.
    pub enabled: bool,
    pub resolution: Resolution,
    /// The depth map is delivered at 1/n of the image's width and height, as the ZED SDK
    /// retrieves a measure at a lower resolution (4: 168 × 94 at VGA). The simulator renders
    /// at that size, and the frame's size and intrinsics say so; the stereo noise stays the
    /// full image's (its disparity in the sensor's own pixels).
    pub depth_binning: u32,
    pub rate_hz: f64,
    /// Horizontal and vertical field of view (deg).
    pub hfov_deg: f64,
    pub vfov_deg: f64,
    pub min_range_m: f64,
    pub max_range_m: f64,
    /// Stereo baseline (m).
    pub baseline_m: f64,
    /// Disparity noise (pixels, 1σ).
    pub disparity_noise_px: f64,
    /// A pixel whose depth differs from a neighbour's by more than this fraction of its own
    /// is at a depth edge: one eye sees what the other cannot, and it has no depth.
    pub edge_jump: f64,
    /// `base_from_camera` (the camera body frame: x forward, y left, z up; positive pitch
    /// looks down): on the right armrest rail, in front of the LiDAR, pitched down 35° so the
    /// floor from just ahead of the footrest (0.55 m from the axle) to the horizon is in view.
    pub mount: Mount,
    pub backend: Backend,
}

impl Default for CameraModel {
    fn default() -> Self {
        Self {
            enabled: true,
            resolution: Resolution::Vga,
            depth_binning: 4,
            rate_hz: 15.0,
            hfov_deg: 110.0,
            vfov_deg: 70.0,
            min_range_m: 0.3,
            max_range_m: 20.0,
            baseline_m: 0.12,
            disparity_noise_px: 0.1,
            edge_jump: 0.1,
            mount: Mount {
                x: 0.30,
                y: -0.30,
                z: 0.78,
                roll: 0.0,
                pitch: 35f32.to_radians(),
                yaw: 0.0,
            },
            backend: Backend::Gpu,
        }
    }
}

impl CameraModel {
    pub fn period_s(&self) -> f64 {
        1.0 / self.rate_hz
    }

    /// The size of the depth map delivered: the image's, binned.
    pub fn depth_size(&self) -> (u32, u32) {
        let (w, h) = self.resolution.size();
        let n = self.depth_binning.max(1);
        ((w / n).max(1), (h / n).max(1))
    }

    /// Pinhole intrinsics of the delivered depth map for its size and the field of view;
    /// pixel centres at integer coordinates, the principal point in the middle.
    pub fn intrinsics(&self) -> Intrinsics {
        let (w, h) = self.depth_size();
        let fx = 0.5 * f64::from(w) / (0.5 * self.hfov_deg.to_radians()).tan();
        let fy = 0.5 * f64::from(h) / (0.5 * self.vfov_deg.to_radians()).tan();
        Intrinsics {
            fx: fx as f32,
            fy: fy as f32,
            cx: 0.5 * (w as f32 - 1.0),
            cy: 0.5 * (h as f32 - 1.0),
        }
    }

    /// Checks the settings: a clear message naming the first one that is wrong.
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("rate_hz", self.rate_hz),
            ("min_range_m", self.min_range_m),
            ("baseline_m", self.baseline_m),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("camera.{name} must be > 0, got {v}"));
            }
        }
        for (name, v) in [("hfov_deg", self.hfov_deg), ("vfov_deg", self.vfov_deg)] {
            if !(v > 1.0 && v < 179.0) {
                return Err(format!("camera.{name} must be between 1 and 179, got {v}"));
            }
        }
        if !(self.max_range_m > self.min_range_m && self.max_range_m <= 65.0) {
            return Err(format!(
                "camera.max_range_m must be above min_range_m and at most 65 (the u16 \
                 millimetres), got {}",
                self.max_range_m
            ));
        }
        if !(1..=16).contains(&self.depth_binning) {
            return Err(format!(
                "camera.depth_binning must be between 1 and 16, got {}",
                self.depth_binning
            ));
        }
        if !(self.disparity_noise_px >= 0.0 && self.edge_jump >= 0.0) {
            return Err("camera noise settings must be >= 0".into());
        }
        Ok(())
    }
}

impl View {
    /// The camera of `model` on a chair at `pose` (on the floor, level).
    pub fn of(model: &CameraModel, pose: Pose2) -> Self {
        let world_from_base = Isometry3::from_parts(
            Translation3::new(pose.x, pose.y, 0.0),
            UnitQuaternion::from_euler_angles(0.0, 0.0, pose.theta),
        );
        let k = model.intrinsics();
        let (width, height) = model.depth_size();
        Self {
            world_from_optical: world_from_base * base_from_optical(&model.mount),
            width,
            height,
            fx: f64::from(k.fx),
            fy: f64::from(k.fy),
            cx: f64::from(k.cx),
            cy: f64::from(k.cy),
            near_m: model.min_range_m,
            far_m: model.max_range_m,
        }
    }
}

/// Noise-free depth by one CPU ray per pixel (m along the optical axis, 0 = no depth), row
/// by row from the top left into `out`.
pub fn cast_depth(world: &World, view: &View, out: &mut Vec<f32>) {
    out.clear();
    let o = view.origin();
    // Only what lies within range is cast against: a corner pixel's ray is the longest for
    // its depth.
    let corners = [
        (0, 0),
        (view.width - 1, 0),
        (0, view.height - 1),
        (view.width - 1, view.height - 1),
    ];
    let longest = corners
        .iter()
        .map(|&(u, v)| view.ray(u, v).norm())
        .fold(1.0, f64::max);
    let world = &world.within([o.x, o.y], view.far_m * longest);
    let mut col = Column::default();
    for v in 0..view.height {
        for u in 0..view.width {
            let ray = view.ray(u, v);
            let h = ray.x.hypot(ray.y);
            let depth = if h < 1e-12 {
                // Straight down or up: only the floor or the ceiling can be met.
                let d = if ray.z < 0.0 { o.z / -ray.z } else { 0.0 };
                if world.floor && ray.z < 0.0 {
                    d
                } else {
                    0.0
                }
            } else {
                world.column([o.x, o.y], [ray.x / h, ray.y / h], &[], &mut col);
                world
                    .first_hit(&col, o.z, ray.z / h, view.far_m * h)
                    .map_or(0.0, |hit| hit.horizontal_m / h)
            };
            out.push(if depth >= view.near_m && depth <= view.far_m {
                depth as f32
            } else {
                0.0
            });
        }
    }
}

/// Adds the stereo matcher's faults to noise-free depth: drop-outs at depth edges, then
/// σ_z = z²·σ_d / (f·b), with f the full image's focal length (pixels); quantised to
/// millimetres.
pub fn stereo_noise(model: &CameraModel, view: &View, depth: &[f32], rng: &mut Rng) -> Vec<u16> {
    let (w, h) = (view.width as usize, view.height as usize);
    let full_fx =
        0.5 * f64::from(model.resolution.size().0) / (0.5 * model.hfov_deg.to_radians()).tan();
    let fb = full_fx * model.baseline_m;
    let jump = model.edge_jump as f32;
    let max_mm = (model.max_range_m * 1000.0).min(f64::from(u16::MAX));
    let mut out = vec![0u16; depth.len()];
    if w == 0 || depth.len() != w * h {
        return out;
    }
    let sigma_per_z2 = model.disparity_noise_px / fb;
    // One draw a frame keys the pixels' draws, each by its index.
    let key = rng.next_u64();
    let rows: Vec<&[f32]> = depth.chunks_exact(w).collect();
    for (v, (row, out_row)) in rows.iter().zip(out.chunks_exact_mut(w)).enumerate() {
        let (up, down) = (v.checked_sub(1).map(|k| rows[k]), rows.get(v + 1));
        for (u, (&d, px)) in row.iter().zip(out_row.iter_mut()).enumerate() {
            if d <= 0.0 {
                continue;
            }
            // The farther pixel of a large jump is hidden from one eye.
            let limit = d - jump * d;
            let nearer = |e: f32| e > 0.0 && e < limit;
            let edge = (u > 0 && nearer(row[u - 1]))
                || row.get(u + 1).is_some_and(|&e| nearer(e))
                || up.is_some_and(|r| nearer(r[u]))
                || down.is_some_and(|r| nearer(r[u]));
            if edge {
                continue;
            }
            let z = f64::from(d);
            let n = quick_normal(draw_at(key, (v * w + u) as u64));
            // Rounded to millimetres (positive, so adding a half and truncating rounds).
            let mm = (z + z * z * sigma_per_z2 * n) * 1000.0 + 0.5;
            if mm >= 1.0 && mm < max_mm + 1.0 {
                *px = mm as u16;
            }
        }
    }
    out
}

/// Which adapters the GPU backend may use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Adapters {
    /// Whatever wgpu's Vulkan backend finds (a GPU, or lavapipe).
    Any,
    /// None: as on a machine without Vulkan (for tests of the fallback).
    None,
}

/// The camera: its model, its renderer and its own random stream.
pub struct Camera {
    model: CameraModel,
    gpu: Option<gpu::GpuDepth>,
    rng: Rng,
    scratch: Vec<f32>,
    /// What renders: the adapter's name, or why the CPU does.
    renderer: String,
}

impl Camera {
    /// A camera of `model`. With the GPU backend and no adapter, says so once (a warning in
    /// the log) and casts on the CPU.
    pub fn new(model: CameraModel, rng: Rng) -> Self {
        Self::with_backends(model, rng, Adapters::Any)
    }

    /// The same, choosing among `adapters` only.
    pub fn with_backends(model: CameraModel, rng: Rng, adapters: Adapters) -> Self {
        let (w, h) = model.depth_size();
        let (gpu, renderer) = match model.backend {
            Backend::Cpu => (None, "CPU ray cast (chosen)".to_owned()),
            Backend::Gpu => match gpu::GpuDepth::with_backends(
                w,
                h,
                match adapters {
                    Adapters::Any => wgpu::Backends::VULKAN.with_env(),
                    Adapters::None => wgpu::Backends::empty(),
                },
            ) {
                Ok(g) => {
                    let name = format!("wgpu on {}", g.adapter());
                    (Some(g), name)
                }
                Err(why) => {
                    let msg = format!(
                        "camera: {why}; rendering depth with the CPU ray cast instead (slower, \
                         same geometry)"
                    );
                    tracing::warn!("{msg}");
                    (None, format!("CPU ray cast ({why})"))
                }
            },
        };
        Self {
            model,
            gpu,
            rng,
            scratch: Vec::new(),
            renderer,
        }
    }

    pub fn model(&self) -> &CameraModel {
        &self.model
    }

    /// What renders the depth: "wgpu on <adapter>" or "CPU ray cast (<why>)".
    pub fn renderer(&self) -> &str {
        &self.renderer
    }

    /// Noise-free depth (m, 0 = none) of `world` from a chair at `pose`.
    pub fn render(&mut self, world: &World, pose: Pose2) -> (View, &[f32]) {
        let view = View::of(&self.model, pose);
        match &mut self.gpu {
            Some(g) => g.render(world, &view, &mut self.scratch),
            None => cast_depth(world, &view, &mut self.scratch),
        }
        (view, &self.scratch)
    }

    /// One frame as the robot receives it, exposed at `stamp` from a chair at `pose`.
    pub fn capture(&mut self, world: &World, pose: Pose2, stamp: f64) -> DepthImage {
        let model = self.model;
        let view = self.render(world, pose).0;
        let depth_mm = stereo_noise(&model, &view, &self.scratch, &mut self.rng);
        DepthImage {
            stamp,
            width: view.width,
            height: view.height,
            intrinsics: model.intrinsics(),
            base_from_camera: model.mount,
            depth_mm,
        }
    }
}
