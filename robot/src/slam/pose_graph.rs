//! The keyframes' pose graph and its optimiser: planar poses (x, y, yaw) joined by the
//! odometry between consecutive keyframes and by verified loop closures, optimised by
//! Gauss–Newton on SE(2) with the first keyframe held, a Cauchy kernel on loop edges.
//!
//! Hand-written on nalgebra rather than taken from a factor-graph crate: the robot's cycle
//! must give the same bits on every run (record and replay), and the crates we tried
//! (tiny-solver 0.18) assemble their problem from hash maps and threads, so their column
//! order and their sums change from run to run; they also bring faer and a second nalgebra.
//! A pose graph of a few hundred planar keyframes is small: the normal equations are solved
//! dense, by Cholesky, in a few milliseconds. See docs/architecture.md for the comparison.

use conav_protocol::Pose2;
use nalgebra::{DMatrix, DVector, Matrix2, Matrix3, Vector2, Vector3};

use crate::geometry::{relative, wrap_angle};

/// A measured pose of node `to` in the frame of node `from`, with its information.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Edge {
    pub from: usize,
    pub to: usize,
    pub measured: Pose2,
    /// Information (1/σ²) of x, y and yaw.
    pub info: [f64; 3],
    /// A loop closure: down-weighted by a robust kernel when it disagrees.
    pub is_loop: bool,
}

/// What one optimisation did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Optimised {
    pub iterations: usize,
    /// The weighted squared error before and after.
    pub initial_chi2: f64,
    pub final_chi2: f64,
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct PoseGraph {
    pub nodes: Vec<Pose2>,
    pub edges: Vec<Edge>,
}

/// The Cauchy kernel's scale on loop edges (in σ): a loop a few σ off keeps most weight,
/// a wrong one far off loses it.
const LOOP_KERNEL: f64 = 3.0;

impl PoseGraph {
    /// The error of `edge` at the current nodes, and its Jacobians in both nodes.
    fn linearise(&self, edge: &Edge) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>) {
        let (xi, xj, z) = (self.nodes[edge.from], self.nodes[edge.to], edge.measured);
        let (si, ci) = xi.theta.sin_cos();
        let (sz, cz) = z.theta.sin_cos();
        let ri_t = Matrix2::new(ci, si, -si, ci);
        let rz_t = Matrix2::new(cz, sz, -sz, cz);
        let dri_t = Matrix2::new(-si, ci, -ci, -si);
        let dt = Vector2::new(xj.x - xi.x, xj.y - xi.y);
        let et = rz_t * (ri_t * dt - Vector2::new(z.x, z.y));
        let e = Vector3::new(et.x, et.y, wrap_angle(xj.theta - xi.theta - z.theta));
        let rot = rz_t * ri_t;
        let dtheta = rz_t * dri_t * dt;
        let a = Matrix3::new(
            -rot[(0, 0)],
            -rot[(0, 1)],
            dtheta.x,
            -rot[(1, 0)],
            -rot[(1, 1)],
            dtheta.y,
            0.0,
            0.0,
            -1.0,
        );
        let b = Matrix3::new(
            rot[(0, 0)],
            rot[(0, 1)],
            0.0,
            rot[(1, 0)],
            rot[(1, 1)],
            0.0,
            0.0,
            0.0,
            1.0,
        );
        (e, a, b)
    }

    /// Each edge's weighted squared error and its robust weight.
    fn weighed(&self, edge: &Edge) -> (f64, f64) {
        let (e, _, _) = self.linearise(edge);
        let chi2: f64 = (0..3).map(|k| edge.info[k] * e[k] * e[k]).sum();
        let w = if edge.is_loop {
            1.0 / (1.0 + chi2 / LOOP_KERNEL.powi(2))
        } else {
            1.0
        };
        (chi2, w)
    }

    pub fn chi2(&self) -> f64 {
        self.edges.iter().map(|e| self.weighed(e).0).sum()
    }

    /// Gauss–Newton (re-weighted for the loop edges) with node 0 held, until a step moves
    /// no node by more than 0.1 mm or 0.01 mrad, or `max_iterations`.
    pub fn optimise(&mut self, max_iterations: usize) -> Optimised {
        let initial_chi2 = self.chi2();
        let n = self.nodes.len();
        let mut iterations = 0;
        while n > 1 && iterations < max_iterations {
            iterations += 1;
            let dim = 3 * (n - 1);
            let mut h = DMatrix::<f64>::zeros(dim, dim);
            let mut g = DVector::<f64>::zeros(dim);
            for edge in &self.edges {
                let (e, a, b) = self.linearise(edge);
                let (_, w) = self.weighed(edge);
                let omega = Matrix3::from_diagonal(&Vector3::from(edge.info)) * w;
                let blocks = [(edge.from, a), (edge.to, b)];
                for (i, ji) in blocks {
                    if i == 0 {
                        continue;
                    }
                    let oi = 3 * (i - 1);
                    let gi = ji.transpose() * omega * e;
                    for r in 0..3 {
                        g[oi + r] += gi[r];
                    }
                    for (j, jj) in blocks {
                        if j == 0 {
                            continue;
                        }
                        let oj = 3 * (j - 1);
                        let hij = ji.transpose() * omega * jj;
                        for r in 0..3 {
                            for c in 0..3 {
                                h[(oi + r, oj + c)] += hij[(r, c)];
                            }
                        }
                    }
                }
            }
            let Some(chol) = h.cholesky() else {
                break;
            };
            let step = chol.solve(&(-g));
            let mut largest: f64 = 0.0;
            for i in 1..n {
                let o = 3 * (i - 1);
                let p = &mut self.nodes[i];
                *p = Pose2::new(
                    p.x + step[o],
                    p.y + step[o + 1],
                    wrap_angle(p.theta + step[o + 2]),
                );
                largest = largest
                    .max(step[o].abs())
                    .max(step[o + 1].abs())
                    .max(10.0 * step[o + 2].abs());
            }
            if largest < 1e-4 {
                break;
            }
        }
        Optimised {
            iterations,
            initial_chi2,
            final_chi2: self.chi2(),
        }
    }

    /// [`PoseGraph::optimise`], then the consistency check: a loop edge still more than
    /// `gate_chi2` off after it (it disagrees with everything else: a false match the
    /// kernel could only soften) is dropped, and the graph optimised again without it from
    /// where it started. Returns the report and the edges dropped.
    pub fn optimise_consistent(
        &mut self,
        max_iterations: usize,
        gate_chi2: f64,
    ) -> (Optimised, Vec<Edge>) {
        let start = self.nodes.clone();
        let report = self.optimise(max_iterations);
        let (keep, dropped): (Vec<Edge>, Vec<Edge>) = self
            .edges
            .iter()
            .partition(|e| !e.is_loop || self.weighed(e).0 <= gate_chi2);
        if dropped.is_empty() {
            return (report, dropped);
        }
        self.edges = keep;
        self.nodes = start;
        (self.optimise(max_iterations), dropped)
    }

    /// The pose of `to` in `from` at the current nodes.
    pub fn between(&self, from: usize, to: usize) -> Pose2 {
        relative(self.nodes[from], self.nodes[to])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::compose;

    /// A square loop of 4 × 10 steps, walked with a heading bias, closed by one loop edge.
    #[test]
    fn a_loop_edge_pulls_a_drifted_square_back_into_shape() {
        let step = |k: usize| {
            if k % 10 == 9 {
                Pose2::new(1.0, 0.0, std::f64::consts::FRAC_PI_2)
            } else {
                Pose2::new(1.0, 0.0, 0.0)
            }
        };
        let mut truth = vec![Pose2::default()];
        let mut drifted = vec![Pose2::default()];
        let mut graph = PoseGraph::default();
        for k in 0..40 {
            let z = step(k);
            truth.push(compose(*truth.last().unwrap(), z));
            // The odometry believes each step turned 0.5° more than it did.
            let biased = Pose2::new(z.x, z.y, z.theta + 0.5f64.to_radians());
            drifted.push(compose(*drifted.last().unwrap(), biased));
            graph.edges.push(Edge {
                from: k,
                to: k + 1,
                measured: biased,
                info: [1e4, 1e4, 1e4],
                is_loop: false,
            });
        }
        let err = |nodes: &[Pose2]| {
            let (a, b) = (nodes[40], truth[40]);
            (a.x - b.x).hypot(a.y - b.y)
        };
        graph.nodes = drifted.clone();
        assert!(err(&graph.nodes) > 1.0, "drifted: {:?}", graph.nodes[40]);
        // The end is seen again from the start: it is the start.
        graph.edges.push(Edge {
            from: 0,
            to: 40,
            measured: relative(truth[0], truth[40]),
            info: [1e4, 1e4, 1e5],
            is_loop: true,
        });
        let (report, dropped) = graph.optimise_consistent(20, 16.0);
        assert!(dropped.is_empty());
        assert!(report.final_chi2 < 0.01 * report.initial_chi2, "{report:?}");
        assert!(err(&graph.nodes) < 0.05, "closed: {:?}", graph.nodes[40]);
        // The middle of the loop moves toward the truth too.
        let mid = (graph.nodes[20].x - truth[20].x).hypot(graph.nodes[20].y - truth[20].y);
        let before = (drifted[20].x - truth[20].x).hypot(drifted[20].y - truth[20].y);
        assert!(mid < 0.5 * before, "mid {mid:.3} m against {before:.3} m");
        assert_eq!(graph.nodes[0], Pose2::default(), "the first node is held");
    }

    #[test]
    fn a_wrong_loop_edge_is_outweighed_by_the_odometry() {
        let mut graph = PoseGraph::default();
        for k in 0..20 {
            graph.nodes.push(Pose2::new(f64::from(k as u32), 0.0, 0.0));
            if k > 0 {
                graph.edges.push(Edge {
                    from: k - 1,
                    to: k,
                    measured: Pose2::new(1.0, 0.0, 0.0),
                    info: [1e4, 1e4, 1e4],
                    is_loop: false,
                });
            }
        }
        // A false match claiming node 19 is 3 m to the side of node 0.
        graph.edges.push(Edge {
            from: 0,
            to: 19,
            measured: Pose2::new(19.0, 3.0, 0.0),
            info: [1e2, 1e2, 1e2],
            is_loop: true,
        });
        let (_, dropped) = graph.optimise_consistent(20, 16.0);
        assert_eq!(dropped.len(), 1, "the false loop is dropped");
        assert!(graph.nodes[19].y.abs() < 1e-6, "{:?}", graph.nodes[19]);
    }
}
