//! The study's objective measures of one trial, from a stamped trajectory: the same
//! functions score a simulated trial and a real chair's recorded one (the CSV form below).
//!
//! - **Completion time** (s): from the first sample to the last, for a trial that reached the
//!   end (the trajectory stops at arrival).
//! - **Trajectory length** (m): Σ‖p(k+1) − p(k)‖.
//! - **Cumulative angle difference** (rad): Σ|θ(k+1) − θ(k)|, each difference wrapped to
//!   (−π, π], as the CoNav study defines it (a mean over trials is reported).
//! - **Control percentage** (%): the share of time the stick is beyond the deadzone on either
//!   axis (each interval weighted by its duration, the stick held from its start).
//! - **Collisions**: distinct contacts, the rising edges of the contact flag.
//! - **Minimum clearance** (m): the smallest footprint-to-obstacle distance, where known.
//!
//! Trials that do not reach the end have no completion time or length (the study excluded
//! them from those two), and keep the rest.
//!
//! The CSV form (`conav study score`): a header line naming the columns, then one row per
//! sample, comma-separated, `#` lines ignored. Required: `t` (s), `x`, `y` (m), `theta`
//! (rad), `forward`, `turn` (the stick, each in [−1, 1]). Optional: `contact` (0 or 1: the
//! chair touching something), `clearance` (m; empty where not known). Columns may come in any order; others are
//! ignored. Times must increase.

use std::fmt;

use conav_robot::geometry::wrap_angle;

/// One moment of a trial.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub t: f64,
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub forward: f64,
    pub turn: f64,
    pub contact: bool,
    pub clearance_m: Option<f64>,
}

/// A trial's measures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measures {
    pub reached: bool,
    pub completion_s: Option<f64>,
    pub length_m: Option<f64>,
    pub angle_rad: f64,
    pub control_pct: f64,
    pub collisions: u32,
    pub min_clearance_m: Option<f64>,
}

impl Measures {
    /// The CSV columns of [`Measures::csv`], comma-separated.
    pub const CSV_HEADER: &'static str =
        "reached,completion_s,length_m,angle_rad,control_pct,collisions,min_clearance_m";

    /// The measures as CSV fields (what is not known left empty), for every table that
    /// lists trials: the study's trials.csv and `conav study score`.
    pub fn csv(&self) -> String {
        let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.4}"));
        format!(
            "{},{},{},{:.4},{:.4},{},{}",
            u8::from(self.reached),
            opt(self.completion_s),
            opt(self.length_m),
            self.angle_rad,
            self.control_pct,
            self.collisions,
            opt(self.min_clearance_m),
        )
    }
}

/// The measures of `samples`; `deadzone` is the stick's (a fraction of full deflection).
pub fn measure(samples: &[Sample], deadzone: f64, reached: bool) -> Measures {
    let pairs = || samples.windows(2).map(|w| (w[0], w[1]));
    let length: f64 = pairs().map(|(a, b)| (b.x - a.x).hypot(b.y - a.y)).sum();
    let angle: f64 = pairs()
        .map(|(a, b)| wrap_angle(b.theta - a.theta).abs())
        .sum();
    let (mut active, mut total) = (0.0, 0.0);
    for (a, b) in pairs() {
        let dt = b.t - a.t;
        total += dt;
        if a.forward.abs() > deadzone || a.turn.abs() > deadzone {
            active += dt;
        }
    }
    let mut collisions = 0;
    let mut touching = false;
    for s in samples {
        if s.contact && !touching {
            collisions += 1;
        }
        touching = s.contact;
    }
    let duration = match (samples.first(), samples.last()) {
        (Some(a), Some(b)) => b.t - a.t,
        _ => 0.0,
    };
    Measures {
        reached,
        completion_s: reached.then_some(duration),
        length_m: reached.then_some(length),
        angle_rad: angle,
        control_pct: if total > 0.0 {
            100.0 * active / total
        } else {
            0.0
        },
        collisions,
        min_clearance_m: samples
            .iter()
            .filter_map(|s| s.clearance_m)
            .reduce(f64::min),
    }
}

/// Why a trajectory file was refused.
#[derive(Debug, Clone, PartialEq)]
pub struct CsvError {
    pub line: usize,
    pub problem: String,
}

impl fmt::Display for CsvError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "line {}: {}", self.line, self.problem)
    }
}

impl std::error::Error for CsvError {}

const REQUIRED: [&str; 6] = ["t", "x", "y", "theta", "forward", "turn"];

/// Reads the CSV form.
pub fn read_csv(text: &str) -> Result<Vec<Sample>, CsvError> {
    let mut rows = text
        .lines()
        .enumerate()
        .map(|(k, l)| (k + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    let (header_line, header) = rows.next().ok_or(CsvError {
        line: 1,
        problem: "no header line (t,x,y,theta,forward,turn[,contact][,clearance])".into(),
    })?;
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let col = |name: &str| names.iter().position(|n| *n == name);
    let mut index = [0usize; 6];
    for (slot, name) in index.iter_mut().zip(REQUIRED) {
        *slot = col(name).ok_or_else(|| CsvError {
            line: header_line,
            problem: format!("no `{name}` column (the header names {})", names.join(", ")),
        })?;
    }
    let (contact, clearance) = (col("contact"), col("clearance"));
    let mut out: Vec<Sample> = Vec::new();
    for (line, row) in rows {
        let cells: Vec<&str> = row.split(',').map(str::trim).collect();
        if cells.len() != names.len() {
            return Err(CsvError {
                line,
                problem: format!(
                    "{} fields where the header has {}",
                    cells.len(),
                    names.len()
                ),
            });
        }
        let number = |k: usize| -> Result<f64, CsvError> {
            cells[k]
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| CsvError {
                    line,
                    problem: format!("`{}` is {:?}, not a finite number", names[k], cells[k]),
                })
        };
        let v: Vec<f64> = index.iter().map(|&k| number(k)).collect::<Result<_, _>>()?;
        for (k, value) in [(index[4], v[4]), (index[5], v[5])] {
            if value.abs() > 1.0 {
                return Err(CsvError {
                    line,
                    problem: format!("`{}` is {value}, outside [-1, 1]", names[k]),
                });
            }
        }
        if out.last().is_some_and(|p| v[0] <= p.t) {
            return Err(CsvError {
                line,
                problem: format!("t = {} does not come after the previous sample", v[0]),
            });
        }
        let contact = match contact.map(|k| cells[k]) {
            None | Some("0") => false,
            Some("1") => true,
            Some(other) => {
                return Err(CsvError {
                    line,
                    problem: format!("`contact` is {other:?}, not 0 or 1"),
                })
            }
        };
        // An empty clearance is one not known at that sample.
        let clearance_m = clearance
            .filter(|&k| !cells[k].is_empty())
            .map(number)
            .transpose()?;
        out.push(Sample {
            t: v[0],
            x: v[1],
            y: v[2],
            theta: v[3],
            forward: v[4],
            turn: v[5],
            contact,
            clearance_m,
        });
    }
    Ok(out)
}

/// Writes the CSV form (with the optional columns), which [`read_csv`] reads back.
pub fn write_csv(samples: &[Sample]) -> String {
    let mut out = String::from("t,x,y,theta,forward,turn,contact,clearance\n");
    for s in samples {
        out.push_str(&format!(
            "{:.3},{:.4},{:.4},{:.5},{:.3},{:.3},{},{}\n",
            s.t,
            s.x,
            s.y,
            s.theta,
            s.forward,
            s.turn,
            u8::from(s.contact),
            s.clearance_m.map_or(String::new(), |c| format!("{c:.3}"))
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use std::f64::consts::{FRAC_PI_2, PI};

    use super::*;

    fn at(t: f64, x: f64, y: f64, theta: f64) -> Sample {
        Sample {
            t,
            x,
            y,
            theta,
            forward: 0.0,
            turn: 0.0,
            contact: false,
            clearance_m: None,
        }
    }

    #[test]
    fn a_straight_line() {
        // 10 m east at 0.5 m/s, sampled at 10 Hz, stick pushed the whole way.
        let samples: Vec<Sample> = (0..=200)
            .map(|k| Sample {
                forward: 0.5,
                ..at(f64::from(k) * 0.1, f64::from(k) * 0.05, 0.0, 0.0)
            })
            .collect();
        let m = measure(&samples, 0.05, true);
        assert!((m.completion_s.unwrap() - 20.0).abs() < 1e-9);
        assert!((m.length_m.unwrap() - 10.0).abs() < 1e-9);
        assert_eq!(m.angle_rad, 0.0);
        assert!((m.control_pct - 100.0).abs() < 1e-9);
        assert_eq!(m.collisions, 0);
        // Not reached: no time or length, the rest kept.
        let m = measure(&samples, 0.05, false);
        assert_eq!((m.completion_s, m.length_m), (None, None));
        assert!((m.control_pct - 100.0).abs() < 1e-9);
    }

    #[test]
    fn a_square() {
        // A 2 m square driven anticlockwise: four sides, three turns of π/2 on the spot
        // between them and a last one back to the start's heading; 2π in all, 8 m.
        let corners = [(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0), (0.0, 0.0)];
        let mut s = Vec::new();
        let mut t = 0.0;
        for (k, w) in corners.windows(2).enumerate() {
            let theta = FRAC_PI_2 * k as f64;
            for j in 0..=20 {
                let f = f64::from(j) / 20.0;
                s.push(at(
                    t,
                    w[0].0 + f * (w[1].0 - w[0].0),
                    w[0].1 + f * (w[1].1 - w[0].1),
                    theta,
                ));
                t += 0.1;
            }
            // Turn to the next side's heading, on the spot, in five steps.
            for j in 1..=5 {
                s.push(at(
                    t,
                    w[1].0,
                    w[1].1,
                    wrap_angle(theta + FRAC_PI_2 * f64::from(j) / 5.0),
                ));
                t += 0.1;
            }
        }
        let m = measure(&s, 0.05, true);
        assert!((m.length_m.unwrap() - 8.0).abs() < 1e-9, "{m:?}");
        assert!((m.angle_rad - 2.0 * PI).abs() < 1e-9, "{m:?}");
        // The heading wraps from π to −π on the third turn: still π/2 a turn.
        assert_eq!(m.control_pct, 0.0);
    }

    #[test]
    fn a_zigzag_with_contacts_and_a_stick_used_half_the_time() {
        // Five legs of 3-4-5 triangles: each leg 5 m, heading alternating ±atan(4/3).
        let a = (4.0f64).atan2(3.0);
        let mut s = Vec::new();
        let (mut x, mut y) = (0.0, 0.0);
        for k in 0..5 {
            let up = k % 2 == 0;
            let theta = if up { a } else { -a };
            s.push(Sample {
                forward: if k % 2 == 0 { 0.8 } else { 0.02 },
                contact: k == 1 || k == 2 || k == 4,
                clearance_m: Some(0.3 - 0.05 * f64::from(k)),
                ..at(f64::from(k), x, y, theta)
            });
            x += 3.0;
            y += if up { 4.0 } else { -4.0 };
        }
        // The last leg's end keeps its heading.
        s.push(at(5.0, x, y, a));
        let m = measure(&s, 0.05, true);
        assert!((m.length_m.unwrap() - 25.0).abs() < 1e-9);
        // Four reversals of 2·atan(4/3) each.
        assert!((m.angle_rad - 4.0 * 2.0 * a).abs() < 1e-9, "{m:?}");
        // Legs 0, 2 and 4 beyond the deadzone: 3 s of 5.
        assert!((m.control_pct - 60.0).abs() < 1e-9, "{m:?}");
        // Contact on legs 1–2 (one touch) and 4 (another).
        assert_eq!(m.collisions, 2);
        assert!((m.min_clearance_m.unwrap() - 0.1).abs() < 1e-12);
    }

    #[test]
    fn the_csv_form_round_trips_and_bad_files_name_the_line() {
        let s = vec![
            Sample {
                contact: true,
                clearance_m: Some(0.25),
                ..at(0.0, 1.0, 2.0, 0.5)
            },
            Sample {
                forward: 0.4,
                ..at(0.1, 1.05, 2.0, 0.5)
            },
        ];
        let back = read_csv(&write_csv(&s)).unwrap();
        assert_eq!(back.len(), 2);
        assert!(back[0].contact && back[0].clearance_m == Some(0.25));
        assert_eq!(back[1].forward, 0.4);
        // Columns in another order, a comment, no optional columns.
        let other = "# a real chair\nturn,forward,theta,y,x,t\n0,0.5,0,0,0,0\n0,0.5,0,0,0.1,0.2\n";
        let m = measure(&read_csv(other).unwrap(), 0.05, true);
        assert!((m.length_m.unwrap() - 0.1).abs() < 1e-12);
        for (text, says) in [
            ("", "no header"),
            ("t,x,y,theta,forward\n", "no `turn` column"),
            ("t,x,y,theta,forward,turn\n0,0,0,0,0\n", "line 2: 5 fields"),
            (
                "t,x,y,theta,forward,turn\n0,0,a,0,0,0\n",
                "line 2: `y` is \"a\"",
            ),
            ("t,x,y,theta,forward,turn\n0,0,0,0,2,0\n", "outside [-1, 1]"),
            (
                "t,x,y,theta,forward,turn\n1,0,0,0,0,0\n1,0,0,0,0,0\n",
                "line 3: t = 1 does not come after",
            ),
            (
                "t,x,y,theta,forward,turn,contact\n0,0,0,0,0,0,yes\n",
                "not 0 or 1",
            ),
            (
                "t,x,y,theta,forward,turn\n0,0,NaN,0,0,0\n",
                "not a finite number",
            ),
        ] {
            let err = read_csv(text).unwrap_err().to_string();
            assert!(err.contains(says), "{text:?}: {err}");
        }
    }
}
