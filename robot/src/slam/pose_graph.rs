//! The keyframes' pose graph and its optimiser: planar poses (x, y, yaw) joined by the
//! odometry between consecutive keyframes and by verified loop closures, optimised on SE(2)
//! with the first keyframe held and a Cauchy kernel on loop edges.
//!
//! The solver is Gauss–Newton on (x, y, yaw) with analytic Jacobians, the normal equations
//! solved sparse ([`super::envelope`]): a keyframe chain with loops keeps its matrix
//! banded. Loop edges are weighed by the Cauchy kernel as iteratively reweighted least
//! squares. Every sum runs in a fixed order, so the same graph gives the same bits, which
//! record and replay need. Here it only sees edges; the consistency check that drops false
//! loops is ours.

use conav_protocol::Pose2;

use super::envelope::BlockSystem;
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
    /// The steps taken (a step that would raise the cost is tried, counted, and undone).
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
    /// The error of `edge` at the current nodes (x, y, yaw in the measured pose's frame).
    fn error(&self, edge: &Edge) -> [f64; 3] {
        let (xi, xj, z) = (self.nodes[edge.from], self.nodes[edge.to], edge.measured);
        let (si, ci) = xi.theta.sin_cos();
        let (sz, cz) = z.theta.sin_cos();
        let (dx, dy) = (xj.x - xi.x, xj.y - xi.y);
        let (a, b) = (ci * dx + si * dy - z.x, -si * dx + ci * dy - z.y);
        [
            cz * a + sz * b,
            -sz * a + cz * b,
            wrap_angle(xj.theta - xi.theta - z.theta),
        ]
    }

    /// An edge's weighted squared error.
    fn chi2_of(&self, edge: &Edge) -> f64 {
        let e = self.error(edge);
        (0..3).map(|k| edge.info[k] * e[k] * e[k]).sum()
    }

    /// The weighted squared error of every edge (no kernel).
    pub fn chi2(&self) -> f64 {
        self.edges.iter().map(|e| self.chi2_of(e)).sum()
    }

    /// An edge's weight under the robust kernel at its current error (1 for odometry).
    fn kernel_weight(&self, edge: &Edge) -> f64 {
        if edge.is_loop {
            1.0 / (1.0 + self.chi2_of(edge) / (LOOP_KERNEL * LOOP_KERNEL))
        } else {
            1.0
        }
    }

    /// The cost Gauss–Newton lowers: the weighted squared errors, loop edges through the
    /// Cauchy kernel ρ(s) = c²·ln(1 + s/c²).
    fn robust_cost(&self) -> f64 {
        let c2 = LOOP_KERNEL * LOOP_KERNEL;
        self.edges
            .iter()
            .map(|e| {
                let s = self.chi2_of(e);
                if e.is_loop {
                    c2 * (s / c2).ln_1p()
                } else {
                    s
                }
            })
            .sum()
    }

    /// Gauss–Newton with node 0 held, at most `max_iterations` steps; it stops earlier
    /// once the cost falls by less than a millionth, and a step that would raise the cost
    /// is not taken. Nodes no edge reaches keep their pose.
    pub fn optimise(&mut self, max_iterations: usize) -> Optimised {
        let initial_chi2 = self.chi2();
        let mut report = Optimised {
            iterations: 0,
            initial_chi2,
            final_chi2: initial_chi2,
        };
        let n = self.nodes.len();
        if n < 2 || self.edges.iter().any(|e| e.from >= n || e.to >= n) {
            return report;
        }
        // The free nodes (reached by an edge, not node 0), numbered for the solve.
        let mut index = vec![None; n];
        let mut free = 0;
        for e in self.edges.iter().filter(|e| e.from != e.to) {
            for v in [e.from, e.to] {
                if v != 0 && index[v].is_none() {
                    index[v] = Some(free);
                    free += 1;
                }
            }
        }
        if free == 0 {
            return report;
        }
        let mut cost = self.robust_cost();
        for _ in 0..max_iterations {
            report.iterations += 1;
            let mut h = BlockSystem::new(free);
            let mut g = vec![0.0; 3 * free];
            for e in self.edges.iter().filter(|e| e.from != e.to) {
                let (err, ja, jb) = self.linearised(e);
                let w = self.kernel_weight(e);
                let info = e.info.map(|v| v * w);
                let sides = [(index[e.from], &ja), (index[e.to], &jb)];
                for (ia, a) in sides {
                    let Some(ia) = ia else { continue };
                    for (ib, b) in sides {
                        let Some(ib) = ib else { continue };
                        if ib > ia {
                            continue;
                        }
                        // Aᵀ Λ B, once per pair of ends (the system mirrors it).
                        let mut m = [[0.0; 3]; 3];
                        for (r, row) in m.iter_mut().enumerate() {
                            for (c, v) in row.iter_mut().enumerate() {
                                *v = (0..3).map(|k| a[k][r] * info[k] * b[k][c]).sum();
                            }
                        }
                        h.add(ia, ib, &m);
                    }
                    for (r, gr) in g[3 * ia..3 * ia + 3].iter_mut().enumerate() {
                        *gr += (0..3).map(|k| a[k][r] * info[k] * err[k]).sum::<f64>();
                    }
                }
            }
            let Some(step) = h.solve(&g) else {
                break;
            };
            let before = self.nodes.clone();
            for (v, slot) in index.iter().enumerate() {
                if let Some(i) = slot {
                    let p = &mut self.nodes[v];
                    *p = Pose2::new(
                        p.x - step[3 * i],
                        p.y - step[3 * i + 1],
                        wrap_angle(p.theta - step[3 * i + 2]),
                    );
                }
            }
            let next = self.robust_cost();
            if !next.is_finite() || next > cost {
                self.nodes = before;
                break;
            }
            let fell = cost - next;
            cost = next;
            if fell <= 1e-6 * cost.max(1e-12) {
                break;
            }
        }
        report.final_chi2 = self.chi2();
        report
    }

    /// An edge's error and its Jacobians with respect to its two nodes (rows: x, y, yaw of
    /// the error; columns: x, y, yaw of the node).
    fn linearised(&self, edge: &Edge) -> ([f64; 3], [[f64; 3]; 3], [[f64; 3]; 3]) {
        let (xi, xj, z) = (self.nodes[edge.from], self.nodes[edge.to], edge.measured);
        let (si, ci) = xi.theta.sin_cos();
        let (sz, cz) = z.theta.sin_cos();
        let (dx, dy) = (xj.x - xi.x, xj.y - xi.y);
        // a = R(θi)ᵀ (tj − ti) − tz, then e = R(θz)ᵀ a.
        let rot = |u: [f64; 2]| [cz * u[0] + sz * u[1], -sz * u[0] + cz * u[1]];
        let da_dxi = rot([-ci, si]);
        let da_dyi = rot([-si, -ci]);
        let da_dthi = rot([-si * dx + ci * dy, -ci * dx - si * dy]);
        let da_dxj = rot([ci, -si]);
        let da_dyj = rot([si, ci]);
        let ja = [
            [da_dxi[0], da_dyi[0], da_dthi[0]],
            [da_dxi[1], da_dyi[1], da_dthi[1]],
            [0.0, 0.0, -1.0],
        ];
        let jb = [
            [da_dxj[0], da_dyj[0], 0.0],
            [da_dxj[1], da_dyj[1], 0.0],
            [0.0, 0.0, 1.0],
        ];
        (self.error(edge), ja, jb)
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
            .partition(|e| !e.is_loop || self.chi2_of(e) <= gate_chi2);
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
