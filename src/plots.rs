//! The study's figures, as SVG and PNG (plotters): each arm's trajectories, one panel per
//! mode with the building's obstacles, like the paper's figure; and box plots of every
//! measure by arm and mode.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{anyhow, Context, Result};
use conav_protocol::Mode;
use conav_sim::geometry::{Outline, World};
use conav_sim::study::summary::{value, MEASURES};
use conav_sim::study::{mode_name, Trial};
use plotters::coord::Shift;
use plotters::prelude::*;

/// Where a sans-serif font is found for the figures' text (`CONAV_FONT` first).
const FONTS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
];

/// Registers a font once; the error names where one was looked for.
fn font() -> Result<()> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        let mut places: Vec<String> = std::env::var("CONAV_FONT").into_iter().collect();
        places.extend(FONTS.iter().map(|s| (*s).to_owned()));
        for place in &places {
            if let Ok(bytes) = std::fs::read(place) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return Ok(());
                }
            }
        }
        Err(format!(
            "no TrueType font for the figures' text (looked at {}; set CONAV_FONT, or install \
             fonts-dejavu-core)",
            places.join(", ")
        ))
    })
    .clone()
    .map_err(|e| anyhow!(e))
}

const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

fn err(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow!("drawing: {e}")
}

/// Writes `name.svg` and `name.png` in `dir`, `w × h` pixels; the files.
fn both(dir: &Path, name: &str, (w, h): (u32, u32), sketch: &dyn Sketch) -> Result<Vec<PathBuf>> {
    font()?;
    let svg = dir.join(format!("{name}.svg"));
    let png = dir.join(format!("{name}.png"));
    {
        let root = SVGBackend::new(&svg, (w, h)).into_drawing_area();
        sketch.on_svg(&root)?;
        root.present().map_err(err)?;
    }
    {
        let root = BitMapBackend::new(&png, (w, h)).into_drawing_area();
        sketch.on_bitmap(&root)?;
        root.present().map_err(err)?;
    }
    Ok(vec![svg, png])
}

/// A figure drawn on either backend.
trait Sketch {
    fn on_svg(&self, root: &DrawingArea<SVGBackend, Shift>) -> Result<()>;
    fn on_bitmap(&self, root: &DrawingArea<BitMapBackend, Shift>) -> Result<()>;
}

struct Trajectories<'a> {
    world: &'a World,
    modes: &'a [Mode],
    trials: Vec<&'a Trial>,
    arm: &'a str,
    bounds: ([f64; 2], [f64; 2]),
}

impl Trajectories<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        root.fill(&WHITE).map_err(err)?;
        let panels = root.split_evenly((self.modes.len(), 1));
        let (lo, hi) = self.bounds;
        for (panel, mode) in panels.iter().zip(self.modes) {
            let mut chart = ChartBuilder::on(panel)
                .caption(
                    format!("{} — arm {}", mode_name(*mode), self.arm),
                    ("sans-serif", 18),
                )
                .margin(8)
                .x_label_area_size(28)
                .y_label_area_size(40)
                .build_cartesian_2d(lo[0]..hi[0], lo[1]..hi[1])
                .map_err(err)?;
            chart
                .configure_mesh()
                .x_desc("x (m)")
                .y_desc("y (m)")
                .light_line_style(WHITE)
                .draw()
                .map_err(err)?;
            let grey = RGBColor(170, 170, 170).filled();
            for s in self
                .world
                .solids
                .iter()
                .filter(|s| s.z_max > 0.02 && s.z_min < 1.5)
            {
                let pts: Vec<(f64, f64)> = match &s.outline {
                    Outline::Polygon(p) => p.iter().map(|p| (p[0], p[1])).collect(),
                    Outline::Circle { center, radius } => (0..24)
                        .map(|k| {
                            let a = std::f64::consts::TAU * f64::from(k) / 24.0;
                            (center[0] + radius * a.cos(), center[1] + radius * a.sin())
                        })
                        .collect(),
                };
                chart
                    .draw_series(std::iter::once(Polygon::new(pts, grey)))
                    .map_err(err)?;
            }
            for (k, t) in self
                .trials
                .iter()
                .filter(|t| t.id.mode == *mode)
                .enumerate()
            {
                let colour = COLOURS[k % COLOURS.len()];
                let style = if t.measures.reached {
                    colour.stroke_width(1)
                } else {
                    colour.mix(0.4).stroke_width(1)
                };
                chart
                    .draw_series(LineSeries::new(t.samples.iter().map(|s| (s.x, s.y)), style))
                    .map_err(err)?;
            }
        }
        Ok(())
    }
}

impl Sketch for Trajectories<'_> {
    fn on_svg(&self, root: &DrawingArea<SVGBackend, Shift>) -> Result<()> {
        self.draw(root)
    }
    fn on_bitmap(&self, root: &DrawingArea<BitMapBackend, Shift>) -> Result<()> {
        self.draw(root)
    }
}

struct Boxes<'a> {
    trials: &'a [Trial],
    groups: Vec<(String, usize, Mode)>,
}

impl Boxes<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        root.fill(&WHITE).map_err(err)?;
        let panels = root.split_evenly((2, 3));
        let mut measures: Vec<(&str, String)> = MEASURES
            .iter()
            .map(|(n, title, unit)| (*n, format!("{title} ({unit})")))
            .collect();
        measures.push(("collisions", "Collisions".into()));
        for (panel, (name, title)) in panels.iter().zip(&measures) {
            let data: Vec<Vec<f64>> = self
                .groups
                .iter()
                .map(|(_, arm, mode)| {
                    self.trials
                        .iter()
                        .filter(|t| t.id.arm == *arm && t.id.mode == *mode)
                        .filter(|_| !(*name == "control_pct" && *mode == Mode::Autonomous))
                        .filter_map(|t| {
                            if *name == "collisions" {
                                Some(f64::from(t.measures.collisions))
                            } else {
                                value(t, name)
                            }
                        })
                        .collect()
                })
                .collect();
            let all: Vec<f64> = data.iter().flatten().copied().collect();
            let (mut lo, mut hi) = all
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                    (a.min(*v), b.max(*v))
                });
            if !lo.is_finite() {
                (lo, hi) = (0.0, 1.0);
            }
            let pad = ((hi - lo) * 0.1).max(0.5);
            let n = self.groups.len() as f64;
            let labels: Vec<String> = self.groups.iter().map(|(l, _, _)| l.clone()).collect();
            let mut chart = ChartBuilder::on(panel)
                .caption(title.as_str(), ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(30)
                .y_label_area_size(44)
                .build_cartesian_2d(0f64..n, (lo - pad) as f32..(hi + pad) as f32)
                .map_err(err)?;
            chart
                .configure_mesh()
                .disable_x_mesh()
                .x_labels(self.groups.len() * 2 + 1)
                .x_label_formatter(&|x| {
                    let k = x.floor() as usize;
                    if (x - x.floor() - 0.5).abs() < 1e-6 {
                        labels.get(k).cloned().unwrap_or_default()
                    } else {
                        String::new()
                    }
                })
                .draw()
                .map_err(err)?;
            for (k, values) in data.iter().enumerate() {
                if values.is_empty() {
                    continue;
                }
                let q = Quartiles::new(values);
                let colour = COLOURS[k % COLOURS.len()];
                chart
                    .draw_series(std::iter::once(
                        Boxplot::new_vertical(k as f64 + 0.5, &q)
                            .width(30)
                            .style(colour),
                    ))
                    .map_err(err)?;
            }
        }
        Ok(())
    }
}

impl Sketch for Boxes<'_> {
    fn on_svg(&self, root: &DrawingArea<SVGBackend, Shift>) -> Result<()> {
        self.draw(root)
    }
    fn on_bitmap(&self, root: &DrawingArea<BitMapBackend, Shift>) -> Result<()> {
        self.draw(root)
    }
}

/// Draws every figure of a study into `dir`; the files written.
pub fn study_figures(
    dir: &Path,
    world: &World,
    trials: &[Trial],
    arms: &[String],
    modes: &[Mode],
) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut files = Vec::new();
    // The drawn area: every trajectory, with a margin.
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for s in trials.iter().flat_map(|t| &t.samples) {
        lo = [lo[0].min(s.x), lo[1].min(s.y)];
        hi = [hi[0].max(s.x), hi[1].max(s.y)];
    }
    if !lo[0].is_finite() {
        return Ok(files);
    }
    let (lo, hi) = ([lo[0] - 1.5, lo[1] - 1.5], [hi[0] + 1.5, hi[1] + 1.5]);
    let width = 1400u32;
    let panel = ((f64::from(width) - 60.0) * (hi[1] - lo[1]) / (hi[0] - lo[0]) + 70.0)
        .clamp(160.0, 700.0) as u32;
    for (a, arm) in arms.iter().enumerate() {
        let fig = Trajectories {
            world,
            modes,
            trials: trials.iter().filter(|t| t.id.arm == a).collect(),
            arm,
            bounds: (lo, hi),
        };
        let size = (width, panel * modes.len() as u32);
        files.extend(both(dir, &format!("trajectories-{arm}"), size, &fig)?);
    }
    let groups: Vec<(String, usize, Mode)> = (0..arms.len())
        .flat_map(|a| {
            modes.iter().map(move |m| {
                let label = if arms.len() > 1 {
                    format!("{}/{}", arms[a], mode_name(*m))
                } else {
                    mode_name(*m).to_owned()
                };
                (label, a, *m)
            })
        })
        .collect();
    files.extend(both(
        dir,
        "measures",
        (1500, 900),
        &Boxes { trials, groups },
    )?);
    Ok(files)
}
