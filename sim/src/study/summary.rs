//! The study's table: per arm and mode, mean ± SD (min – max) of each continuous measure
//! (over the trials that have it: completion time and length only over trials that reached
//! the end), collisions as median, inter-quartile range and total; and the per-trial and
//! summary CSV files.

use std::fmt::Write as _;

use conav_protocol::Mode;

use super::measures::Measures;
use super::{mode_name, Trial};

/// Mean, sample standard deviation, minimum and maximum; None for no values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    pub n: usize,
    pub mean: f64,
    pub sd: f64,
    pub min: f64,
    pub max: f64,
}

pub fn spread(values: &[f64]) -> Option<Spread> {
    let n = values.len();
    if n == 0 {
        return None;
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let sd = if n > 1 {
        (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
    } else {
        0.0
    };
    let min = values.iter().copied().fold(f64::INFINITY, f64::min);
    let max = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    Some(Spread {
        n,
        mean,
        sd,
        min,
        max,
    })
}

/// The `q`-quantile by linear interpolation between order statistics (R's type 7, the
/// default of R and NumPy).
pub fn quantile(values: &[f64], q: f64) -> Option<f64> {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        return None;
    }
    let h = (n - 1) as f64 * q.clamp(0.0, 1.0);
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    Some(v[lo] + (h - lo as f64) * (v[hi] - v[lo]))
}

/// The continuous measures, with their column names and units.
pub const MEASURES: [(&str, &str, &str); 5] = [
    ("completion_s", "Completion time", "s"),
    ("length_m", "Trajectory length", "m"),
    ("angle_rad", "Cumulative angle difference", "rad"),
    ("control_pct", "Control percentage", "%"),
    ("min_clearance_m", "Minimum clearance", "m"),
];

/// A trial's value of a continuous measure, by its column name.
pub fn value(t: &Trial, name: &str) -> Option<f64> {
    let m = &t.measures;
    match name {
        "completion_s" => m.completion_s,
        "length_m" => m.length_m,
        "angle_rad" => Some(m.angle_rad),
        "control_pct" => Some(m.control_pct),
        "min_clearance_m" => m.min_clearance_m,
        _ => None,
    }
}

/// One row of the summary: an arm's mode.
pub struct Row<'a> {
    pub arm: &'a str,
    pub mode: Mode,
    pub trials: Vec<&'a Trial>,
}

/// The rows, arm by arm, mode by mode in the plan's order.
pub fn rows<'a>(trials: &'a [Trial], arms: &'a [String], modes: &[Mode]) -> Vec<Row<'a>> {
    let mut out = Vec::new();
    for (a, arm) in arms.iter().enumerate() {
        for &mode in modes {
            out.push(Row {
                arm,
                mode,
                trials: trials
                    .iter()
                    .filter(|t| t.id.arm == a && t.id.mode == mode)
                    .collect(),
            });
        }
    }
    out
}

fn cell(s: Option<Spread>, decimals: usize) -> String {
    match s {
        Some(s) => format!(
            "{:.d$} ± {:.d$} ({:.d$} – {:.d$})",
            s.mean,
            s.sd,
            s.min,
            s.max,
            d = decimals
        ),
        None => "n/a".into(),
    }
}

impl Row<'_> {
    pub fn spread(&self, name: &str) -> Option<Spread> {
        let values: Vec<f64> = self.trials.iter().filter_map(|t| value(t, name)).collect();
        spread(&values)
    }

    pub fn collisions(&self) -> Vec<f64> {
        self.trials
            .iter()
            .map(|t| f64::from(t.measures.collisions))
            .collect()
    }

    pub fn reached(&self) -> usize {
        self.trials.iter().filter(|t| t.measures.reached).count()
    }

    /// Control percentage is not a measure of autonomous mode (the rider does not drive).
    fn shown(&self, name: &str) -> Option<Spread> {
        if name == "control_pct" && self.mode == Mode::Autonomous {
            return None;
        }
        self.spread(name)
    }
}

/// The Markdown table of the paper's measures.
pub fn markdown_table(rows: &[Row]) -> String {
    let mut out = String::from("| arm | mode | reached |");
    for (_, title, unit) in MEASURES {
        let _ = write!(out, " {title} ({unit}) |");
    }
    out.push_str(" Collisions: median [IQR], total |\n|---|---|---|");
    out.push_str(&"---|".repeat(MEASURES.len() + 1));
    out.push('\n');
    for r in rows {
        let _ = write!(
            out,
            "| {} | {} | {}/{} |",
            r.arm,
            mode_name(r.mode),
            r.reached(),
            r.trials.len()
        );
        for (name, _, _) in MEASURES {
            let decimals = if name == "min_clearance_m" { 2 } else { 1 };
            let _ = write!(out, " {} |", cell(r.shown(name), decimals));
        }
        let c = r.collisions();
        let (q1, med, q3) = (quantile(&c, 0.25), quantile(&c, 0.5), quantile(&c, 0.75));
        let _ = writeln!(
            out,
            " {} [{} – {}], {} |",
            med.map_or("n/a".into(), |v| format!("{v:.1}")),
            q1.map_or("n/a".into(), |v| format!("{v:.1}")),
            q3.map_or("n/a".into(), |v| format!("{v:.1}")),
            c.iter().sum::<f64>()
        );
    }
    out
}

/// One line per trial; the last two columns, where the arm learns the blend, are the
/// participant's λ and window as the trial left them.
pub fn trials_csv(trials: &[Trial], arms: &[String]) -> String {
    let mut out = format!(
        "arm,participant,mode,rep,order,{},blend_lambda,blend_window_s\n",
        Measures::CSV_HEADER
    );
    for t in trials {
        let blend = t.blend.map_or_else(
            || ",".to_owned(),
            |b| format!("{:.4},{:.3}", b.lambda, b.window_s),
        );
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{blend}",
            arms.get(t.id.arm).map_or("?", String::as_str),
            t.id.participant + 1,
            mode_name(t.id.mode),
            t.id.rep + 1,
            t.id.order + 1,
            t.measures.csv(),
        );
    }
    out
}

/// One line per arm and mode: n, mean, sd, min, max of each measure; collisions' median,
/// quartiles and total.
pub fn summary_csv(rows: &[Row]) -> String {
    let mut out = String::from("arm,mode,trials,reached");
    for (name, _, _) in MEASURES {
        let _ = write!(out, ",{name}_n,{name}_mean,{name}_sd,{name}_min,{name}_max");
    }
    out.push_str(",collisions_median,collisions_q1,collisions_q3,collisions_total\n");
    for r in rows {
        let _ = write!(
            out,
            "{},{},{},{}",
            r.arm,
            mode_name(r.mode),
            r.trials.len(),
            r.reached()
        );
        for (name, _, _) in MEASURES {
            match r.spread(name) {
                Some(s) => {
                    let _ = write!(
                        out,
                        ",{},{:.4},{:.4},{:.4},{:.4}",
                        s.n, s.mean, s.sd, s.min, s.max
                    );
                }
                None => out.push_str(",0,,,,"),
            }
        }
        let c = r.collisions();
        let q = |p| quantile(&c, p).map_or(String::new(), |v| format!("{v:.2}"));
        let _ = writeln!(
            out,
            ",{},{},{},{}",
            q(0.5),
            q(0.25),
            q(0.75),
            c.iter().sum::<f64>()
        );
    }
    out
}

/// A p value as tables show it.
fn p_text(p: f64) -> String {
    if p.is_nan() {
        "n/a".into()
    } else if p < 0.001 {
        "< 0.001".into()
    } else {
        format!("{p:.3}")
    }
}

/// The tests between the levels of one factor (the modes of an arm, or the arms of a
/// mode), over `trials`: the mixed model for each continuous measure, Kruskal–Wallis for
/// collisions, pairwise comparisons with Bonferroni's correction.
pub fn tests_markdown(
    trials: &[&Trial],
    level_of: &dyn Fn(&Trial) -> usize,
    labels: &[String],
) -> String {
    use super::stats::{bonferroni, kruskal_wallis, mann_whitney, mixed_model};
    let mut out = String::from("| measure | test | statistic | p | pairwise (difference, Bonferroni p) |\n|---|---|---|---|---|\n");
    let pairs: Vec<(usize, usize)> = (0..labels.len())
        .flat_map(|a| ((a + 1)..labels.len()).map(move |b| (a, b)))
        .collect();
    for (name, title, unit) in MEASURES {
        // Control percentage is not a measure of autonomous driving.
        let rows: Vec<(&Trial, f64)> = trials
            .iter()
            .filter(|t| !(name == "control_pct" && t.id.mode == conav_protocol::Mode::Autonomous))
            .filter_map(|t| value(t, name).map(|v| (*t, v)))
            .collect();
        // The levels that have data, renumbered with the first as the reference.
        let present: Vec<usize> = (0..labels.len())
            .filter(|l| rows.iter().any(|(t, _)| level_of(t) == *l))
            .collect();
        let fit = (present.len() >= 2)
            .then(|| {
                let y: Vec<f64> = rows.iter().map(|(_, v)| *v).collect();
                let level: Vec<usize> = rows
                    .iter()
                    .map(|(t, _)| present.iter().position(|l| *l == level_of(t)).unwrap_or(0))
                    .collect();
                let group: Vec<usize> = rows
                    .iter()
                    .map(|(t, _)| t.id.participant as usize)
                    .collect();
                mixed_model(&y, &level, &group, present.len())
            })
            .flatten();
        let Some(m) = fit else {
            let _ = writeln!(
                out,
                "| {title} | mixed model | n/a | n/a | too few levels or trials |"
            );
            continue;
        };
        let (chi2, df, p) = m.wald_levels().unwrap_or((f64::NAN, 0, f64::NAN));
        let npairs = present.len() * (present.len() - 1) / 2;
        let mut pw = Vec::new();
        for (a, b) in &pairs {
            let (Some(ia), Some(ib)) = (
                present.iter().position(|l| l == a),
                present.iter().position(|l| l == b),
            ) else {
                continue;
            };
            let (diff, _, z, p) = m.contrast(ia, ib);
            pw.push(format!(
                "{}→{}: {diff:+.2} {unit} (z {z:.2}, p {})",
                labels[*a],
                labels[*b],
                p_text(bonferroni(p, npairs))
            ));
        }
        let _ = writeln!(
            out,
            "| {title} | mixed model, random intercept per participant | Wald χ²({df}) = {chi2:.2} | {} | {} |",
            p_text(p),
            pw.join("; ")
        );
    }
    let groups: Vec<Vec<f64>> = (0..labels.len())
        .map(|l| {
            trials
                .iter()
                .filter(|t| level_of(t) == l)
                .map(|t| f64::from(t.measures.collisions))
                .collect()
        })
        .collect();
    match kruskal_wallis(&groups) {
        Some((h, df, p)) => {
            let present = groups.iter().filter(|g| !g.is_empty()).count();
            let npairs = present * present.saturating_sub(1) / 2;
            let pw: Vec<String> = pairs
                .iter()
                .filter_map(|(a, b)| {
                    let (_, _, p) = mann_whitney(&groups[*a], &groups[*b])?;
                    Some(format!(
                        "{}–{}: p {}",
                        labels[*a],
                        labels[*b],
                        p_text(bonferroni(p, npairs))
                    ))
                })
                .collect();
            let _ = writeln!(
                out,
                "| Collisions | Kruskal–Wallis; Mann–Whitney U pairwise | H({df}) = {h:.2} | {} | {} |",
                p_text(p),
                pw.join("; ")
            );
        }
        None => {
            let _ = writeln!(out, "| Collisions | Kruskal–Wallis | n/a | n/a | the same count everywhere, or one level |");
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_and_quantiles_match_hand_computation() {
        let s = spread(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]).unwrap();
        assert_eq!((s.n, s.mean, s.min, s.max), (8, 5.0, 2.0, 9.0));
        // Sample SD: sqrt(32 / 7).
        assert!((s.sd - (32.0f64 / 7.0).sqrt()).abs() < 1e-12);
        assert!(spread(&[]).is_none());
        // R: quantile(c(1, 2, 3, 4), c(.25, .5, .75)) = 1.75 2.50 3.25
        let v = [4.0, 1.0, 3.0, 2.0];
        assert_eq!(quantile(&v, 0.25), Some(1.75));
        assert_eq!(quantile(&v, 0.5), Some(2.5));
        assert_eq!(quantile(&v, 0.75), Some(3.25));
    }
}
