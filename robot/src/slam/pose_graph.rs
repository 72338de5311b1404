//! The keyframes' pose graph and its optimiser: planar poses (x, y, yaw) joined by the
//! odometry between consecutive keyframes and by verified loop closures, optimised on SE(2)
//! with the first keyframe held and a Cauchy kernel on loop edges.
//!
//! The solver is tiny-solver's Gauss–Newton (sparse Cholesky on faer, derivatives by dual
//! numbers). We compared it with a dense hand-written Gauss–Newton on a 240-keyframe ring
//! walked twice (docs/architecture.md): the same poses to within 5 µm, 7 ms against 92 ms,
//! and the same bits from run to run (it orders its residual blocks and columns, and sums
//! in sequence), which record and replay need. Here it only sees edges; the consistency
//! check that drops false loops is ours.

use conav_protocol::Pose2;
use tiny_solver::factors::Factor;
use tiny_solver::loss_functions::CauchyLoss;
use tiny_solver::na;
use tiny_solver::optimizer::{GaussNewtonOptimizer, Optimizer, OptimizerOptions};
use tiny_solver::problem::Problem;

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
    /// The most steps it was allowed (the solver stops earlier once the error stops falling).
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

/// An edge's error, weighted by the square root of its information, for the solver: the
/// measured pose of `j` in `i` against the estimated one, e = t2v(Z⁻¹ · Xi⁻¹ · Xj).
struct Between {
    z: [f64; 3],
    sqrt_info: [f64; 3],
}

impl<T: na::RealField> Factor<T> for Between {
    fn residual_func(&self, params: &[na::DVector<T>]) -> na::DVector<T> {
        let c = |v: f64| T::from_f64(v).unwrap_or_else(T::zero);
        let (pi, pj) = (&params[0], &params[1]);
        let (si, ci) = pi[2].clone().sin_cos();
        let (sz, cz) = self.z[2].sin_cos();
        let dx = pj[0].clone() - pi[0].clone();
        let dy = pj[1].clone() - pi[1].clone();
        let a = ci.clone() * dx.clone() + si.clone() * dy.clone() - c(self.z[0]);
        let b = -si * dx + ci * dy - c(self.z[1]);
        let ex = c(cz) * a.clone() + c(sz) * b.clone();
        let ey = -c(sz) * a + c(cz) * b;
        let dth = pj[2].clone() - pi[2].clone() - c(self.z[2]);
        // Wrapped by atan2, whose derivative is 1 away from ±π.
        let eth = dth.clone().sin().atan2(dth.cos());
        na::DVector::from_vec(vec![
            c(self.sqrt_info[0]) * ex,
            c(self.sqrt_info[1]) * ey,
            c(self.sqrt_info[2]) * eth,
        ])
    }
}

fn name(i: usize) -> String {
    format!("x{i}")
}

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

    /// Gauss–Newton with node 0 held, at most `max_iterations` steps. Nodes no edge
    /// reaches keep their pose.
    pub fn optimise(&mut self, max_iterations: usize) -> Optimised {
        let initial_chi2 = self.chi2();
        if self.nodes.len() < 2 || self.edges.is_empty() {
            return Optimised {
                iterations: 0,
                initial_chi2,
                final_chi2: initial_chi2,
            };
        }
        let mut problem = Problem::new();
        let mut used = vec![false; self.nodes.len()];
        for e in &self.edges {
            let factor = Between {
                z: [e.measured.x, e.measured.y, e.measured.theta],
                sqrt_info: e.info.map(f64::sqrt),
            };
            let loss: Option<Box<dyn tiny_solver::loss_functions::Loss + Send>> = if e.is_loop {
                Some(Box::new(CauchyLoss::new(LOOP_KERNEL)))
            } else {
                None
            };
            let (a, b) = (name(e.from), name(e.to));
            problem.add_residual_block(3, &[a.as_str(), b.as_str()], Box::new(factor), loss);
            used[e.from] = true;
            used[e.to] = true;
        }
        for k in 0..3 {
            problem.fix_variable("x0", k);
        }
        let initial: std::collections::HashMap<String, na::DVector<f64>> = self
            .nodes
            .iter()
            .enumerate()
            .filter(|(i, _)| used[*i])
            .map(|(i, p)| (name(i), na::DVector::from_vec(vec![p.x, p.y, p.theta])))
            .collect();
        let options = OptimizerOptions {
            max_iteration: max_iterations,
            ..OptimizerOptions::default()
        };
        if let Some(result) =
            GaussNewtonOptimizer::new().optimize(&problem, &initial, Some(options))
        {
            for (i, node) in self.nodes.iter_mut().enumerate() {
                if let Some(v) = result.get(&name(i)).filter(|v| v.len() == 3) {
                    if v.iter().all(|x| x.is_finite()) {
                        *node = Pose2::new(v[0], v[1], wrap_angle(v[2]));
                    }
                }
            }
        }
        Optimised {
            iterations: max_iterations,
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
