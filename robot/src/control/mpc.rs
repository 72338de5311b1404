//! The shared-control MPC: one convex QP per cycle (real-time iteration), solved by Clarabel.
//!
//! Unicycle state s = (x, y, θ), control u = (v, ω), horizon N steps of `dt`. The QP's
//! variables are z = [s_0 … s_N, u_0 … u_{N−1}, σ_0 … σ_{N−1}]; its cost tracks the blended
//! reference ŝ, penalises effort and changes of command, and charges ρ for every unit of
//! slack. Dynamics are linearised around the nominal (last solution, shifted); obstacles are
//! discrete-time control-barrier rows h_j(p_{k+1}) ≥ (1−γ)·h_j(p_k) − σ_k with h_j the
//! clearance to obstacle j minus the chair's radius and margin, linearised the same way.
//! One slack per step (shared by that step's obstacles) keeps every QP feasible without
//! coupling rows of different steps, so the KKT system factors with little fill. Speed, turn
//! rate and their changes are bounded. The sparsity pattern never changes, so the solver is
//! built once (presolve off) and each cycle only overwrites values.
//!
//! The solve's budget is a policy ([`Budget`]): an iteration count in simulation, tests and
//! replay, so the same inputs give the same command on any machine at any load; a
//! wall-clock deadline on a real chair, where a late command is worse than none. Under an
//! iteration budget nothing here reads a clock.

use serde::{Deserialize, Serialize};

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

use conav_protocol::{Pose2, Twist2};

use crate::geometry::wrap_angle;

/// How much a solve may take.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Budget {
    /// At most this many interior-point iterations; deterministic.
    Iterations(u32),
    /// At most this many iterations and this much wall-clock time (s): a real chair's.
    Deadline { iterations: u32, seconds: f64 },
}

impl Budget {
    pub fn iterations(self) -> u32 {
        match self {
            Budget::Iterations(n) | Budget::Deadline { iterations: n, .. } => n,
        }
    }

    /// The wall-clock limit, under a deadline.
    pub fn seconds(self) -> Option<f64> {
        match self {
            Budget::Iterations(_) => None,
            Budget::Deadline { seconds, .. } => Some(seconds),
        }
    }
}

/// Settings of the MPC, with the defaults used on the chair.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MpcConfig {
    pub horizon: usize,
    pub dt_s: f64,
    /// Weights on (x, y) and on θ of the state error.
    pub q_pos: f64,
    pub q_theta: f64,
    /// Weights on v and ω.
    pub r_v: f64,
    pub r_w: f64,
    /// Weights on the change of v and ω between steps.
    pub s_dv: f64,
    pub s_dw: f64,
    /// Cost per metre of CBF slack (exact penalty) and a small quadratic term.
    pub slack_linear: f64,
    pub slack_quadratic: f64,
    /// CBF decay γ ∈ (0, 1]: smaller keeps farther away for longer.
    pub gamma: f64,
    /// Obstacle slots: at most this many obstacle points become CBF rows.
    pub max_obstacles: usize,
    /// The footprint in the barriers: `disk_count` disks of this radius (m) along the
    /// heading, `disk_spacing_m` apart and centred on the chair's centre (spacing 0: one
    /// circle), and the extra margin kept (m). Three disks of 0.36 m, 0.29 m apart
    /// ([`NARROW_DISKS`]), cover the chair's 0.87 m × 0.64 m and pass a 0.8 m opening with
    /// the margin; five of 0.335 m, 0.19 m apart ([`FIVE_DISKS`]), stand 1.5 cm beside
    /// its sides where three stand 4 cm; the one circle of the defaults, 0.5 m, needs
    /// 1.08 m.
    pub chair_radius_m: f64,
    /// Absent from configurations and recordings older than the disks: one circle.
    #[serde(default)]
    pub disk_spacing_m: f64,
    /// How many disks (1 to [`MAX_DISKS`]). Absent from configurations and recordings
    /// older than the count: three.
    #[serde(default = "three_disks")]
    pub disk_count: usize,
    pub margin_m: f64,
    /// Barriers tilted toward a side: an obstacle the reference runs into is passed on the
    /// side the chair is already on, else the side the reference passes it (left when it
    /// runs through its centre), and its barrier's half-plane turns from facing the chair
    /// toward the tangent of that side, the more the obstacle is straight ahead. Every such
    /// half-plane still keeps the chair out of the disk; the untilted one, facing the
    /// chair head-on, holds it behind the obstacle (a deadlock). Absent from older
    /// configurations and recordings: off.
    #[serde(default)]
    pub tangent_barriers: bool,
    pub v_min: f64,
    pub v_max: f64,
    pub w_max: f64,
    pub a_max: f64,
    pub alpha_max: f64,
    /// What one solve may take; a solve that runs out of it has failed.
    pub budget: Budget,
}

/// The footprint as three disks (radius, spacing; m) that pass a 0.9 m doorway: for
/// buildings with narrow doors. Not the default yet: in the study's corridor it takes the
/// chair within 3 cm of the boards, where the simulated riders take over (docs/shared-control.md).
pub const NARROW_DISKS: (f64, f64) = (0.36, 0.29);

/// Five disks (radius, spacing; m): the chair's rectangle covered with 1.5 cm to spare
/// beside it (the corners at the end disks' rims, the sides between disks at 0.321 m).
pub const FIVE_DISKS: (f64, f64) = (0.335, 0.19);

/// The most disks a footprint may have.
pub const MAX_DISKS: usize = 9;

fn three_disks() -> usize {
    3
}

impl MpcConfig {
    /// The disks' centres along the heading from the chair's centre (m), hindmost first.
    pub fn disk_offsets(&self) -> impl Iterator<Item = f64> + '_ {
        let n = self.disk_count.clamp(1, MAX_DISKS);
        (0..n).map(move |i| (i as f64 - (n - 1) as f64 / 2.0) * self.disk_spacing_m)
    }
}

impl Default for MpcConfig {
    fn default() -> Self {
        Self {
            horizon: 25,
            dt_s: 0.1,
            q_pos: 10.0,
            q_theta: 1.0,
            r_v: 0.1,
            r_w: 0.1,
            s_dv: 2.0,
            s_dw: 1.0,
            slack_linear: 1e5,
            slack_quadratic: 1e3,
            gamma: 0.3,
            max_obstacles: 20,
            chair_radius_m: 0.45,
            disk_spacing_m: 0.0,
            disk_count: 3,
            margin_m: 0.05,
            tangent_barriers: true,
            v_min: -0.3,
            v_max: 1.0,
            w_max: 1.0,
            a_max: 0.6,
            alpha_max: 2.0,
            budget: Budget::Iterations(40),
        }
    }
}

/// What a solve did, for the status message.
#[derive(Debug, Clone, PartialEq)]
pub struct MpcReport {
    pub status: String,
    pub ok: bool,
    pub iterations: u32,
    pub solve_time_s: f64,
    /// The largest CBF slack used (m): > 0 means a barrier had to give.
    pub slack_max: f64,
}

/// A solved horizon.
#[derive(Debug, Clone, PartialEq)]
pub struct MpcSolution {
    pub command: Twist2,
    pub states: Vec<Pose2>,
    pub controls: Vec<Twist2>,
    pub report: MpcReport,
}

/// Why there is no usable solution.
#[derive(Debug, Clone, PartialEq)]
pub struct MpcFailure {
    pub report: MpcReport,
}

/// Builds a CSC matrix whose pattern is fixed by the order entries are emitted in.
struct Pattern {
    /// For each emitted entry, its index in `nzval`.
    slot: Vec<usize>,
    matrix: CscMatrix<f64>,
}

impl Pattern {
    fn new(rows: usize, cols: usize, entries: &[(usize, usize, f64)]) -> Self {
        let mut order: Vec<usize> = (0..entries.len()).collect();
        order.sort_by_key(|&i| (entries[i].1, entries[i].0));
        let mut colptr = vec![0usize; cols + 1];
        let mut rowval = Vec::with_capacity(entries.len());
        let mut nzval = Vec::with_capacity(entries.len());
        let mut slot = vec![0usize; entries.len()];
        for (nz, &i) in order.iter().enumerate() {
            let (r, c, v) = entries[i];
            colptr[c + 1] += 1;
            rowval.push(r);
            nzval.push(v);
            slot[i] = nz;
        }
        for c in 0..cols {
            colptr[c + 1] += colptr[c];
        }
        Self {
            slot,
            matrix: CscMatrix::new(rows, cols, colptr, rowval, nzval),
        }
    }

    /// The values in `nzval` order for entries emitted in the original order.
    fn values(&self, entries: &[(usize, usize, f64)]) -> Vec<f64> {
        let mut v = vec![0.0; self.matrix.nzval.len()];
        for (i, e) in entries.iter().enumerate() {
            v[self.slot[i]] = e.2;
        }
        v
    }
}

/// One obstacle for a CBF row: centre (m) and radius (m; 0 for a LiDAR point), and its
/// velocity (m/s; zero for what stands): a moving one is predicted at constant velocity,
/// each step's barrier to where it will be then.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle {
    pub x: f64,
    pub y: f64,
    pub radius: f64,
    pub vx: f64,
    pub vy: f64,
}

impl Obstacle {
    pub fn point(x: f64, y: f64) -> Self {
        Self {
            x,
            y,
            radius: 0.0,
            vx: 0.0,
            vy: 0.0,
        }
    }

    /// A disk of `radius` at (x, y) moving at (vx, vy).
    pub fn moving(at: [f64; 2], radius: f64, velocity: [f64; 2]) -> Self {
        Self {
            x: at[0],
            y: at[1],
            radius,
            vx: velocity[0],
            vy: velocity[1],
        }
    }

    /// Where it is `t` seconds into the horizon (exactly (x, y) for what stands).
    pub fn at(&self, t: f64) -> [f64; 2] {
        if self.vx == 0.0 && self.vy == 0.0 {
            [self.x, self.y]
        } else {
            [self.x + self.vx * t, self.y + self.vy * t]
        }
    }
}

pub struct Mpc {
    cfg: MpcConfig,
    n_vars: usize,
    n_eq: usize,
    n_ineq: usize,
    p: Pattern,
    a: Pattern,
    solver: Option<DefaultSolver<f64>>,
    /// The nominal (x̄, ū) of the next solve: last solution shifted.
    nominal: Option<(Vec<Pose2>, Vec<Twist2>)>,
}

impl Mpc {
    pub fn new(cfg: MpcConfig) -> Self {
        let n = cfg.horizon;
        let m = cfg.max_obstacles;
        let n_vars = 3 * (n + 1) + 2 * n + n;
        let n_eq = 3 * (n + 1);
        let n_ineq = n * m + 8 * n + n;
        let p_entries = Self::cost_matrix(&cfg);
        let p = Pattern::new(n_vars, n_vars, &p_entries);
        let zero_states = vec![Pose2::default(); n + 1];
        let zero_controls = vec![Twist2::default(); n];
        let a_entries =
            Self::constraint_matrix(&cfg, &zero_states, &zero_controls, &zero_states, &[]).0;
        let a = Pattern::new(n_eq + n_ineq, n_vars, &a_entries);
        Self {
            cfg,
            n_vars,
            n_eq,
            n_ineq,
            p,
            a,
            solver: None,
            nominal: None,
        }
    }

    pub fn config(&self) -> &MpcConfig {
        &self.cfg
    }

    /// Changes the budget of a solve (the solver is set up again on the next solve).
    pub fn set_budget(&mut self, budget: Budget) {
        self.cfg.budget = budget;
        self.solver = None;
    }

    /// Forgets the nominal trajectory: the next solve starts from a rollout.
    pub fn reset(&mut self) {
        self.nominal = None;
    }

    fn xi(k: usize, i: usize) -> usize {
        3 * k + i
    }

    fn ui(cfg: &MpcConfig, k: usize, j: usize) -> usize {
        3 * (cfg.horizon + 1) + 2 * k + j
    }

    /// The slack of step k's barrier rows.
    fn si(cfg: &MpcConfig, k: usize) -> usize {
        3 * (cfg.horizon + 1) + 2 * cfg.horizon + k
    }

    /// The constant quadratic cost, upper triangle, as (row, col, value) with row ≤ col.
    fn cost_matrix(cfg: &MpcConfig) -> Vec<(usize, usize, f64)> {
        let n = cfg.horizon;
        let mut e = Vec::new();
        // s_0 is fixed by an equality row; give it a tiny weight to keep P's pattern simple.
        for k in 0..=n {
            let w = if k == 0 {
                [1e-6; 3]
            } else {
                [cfg.q_pos, cfg.q_pos, cfg.q_theta]
            };
            for (i, wi) in w.iter().enumerate() {
                e.push((Self::xi(k, i), Self::xi(k, i), 2.0 * wi));
            }
        }
        let r = [cfg.r_v, cfg.r_w];
        let s = [cfg.s_dv, cfg.s_dw];
        for k in 0..n {
            for j in 0..2 {
                // u_k appears in (u_k − u_{k−1}) and, if k < n−1, in (u_{k+1} − u_k).
                let ds = if k + 1 < n { 2.0 * s[j] } else { s[j] };
                e.push((Self::ui(cfg, k, j), Self::ui(cfg, k, j), 2.0 * (r[j] + ds)));
                if k + 1 < n {
                    e.push((Self::ui(cfg, k, j), Self::ui(cfg, k + 1, j), -2.0 * s[j]));
                }
            }
        }
        for k in 0..n {
            e.push((
                Self::si(cfg, k),
                Self::si(cfg, k),
                2.0 * cfg.slack_quadratic,
            ));
        }
        e
    }

    /// The constraint matrix entries (in a fixed order) and the right-hand side.
    fn constraint_matrix(
        cfg: &MpcConfig,
        xs: &[Pose2],
        us: &[Twist2],
        reference: &[Pose2],
        obstacles: &[Obstacle],
    ) -> (Vec<(usize, usize, f64)>, Vec<f64>) {
        let n = cfg.horizon;
        let m = cfg.max_obstacles;
        let dt = cfg.dt_s;
        let mut e = Vec::new();
        let n_eq = 3 * (n + 1);
        let mut b = vec![0.0; n_eq + n * m + 8 * n + n];
        // s_0 = measured state (b filled by the caller).
        for i in 0..3 {
            e.push((i, Self::xi(0, i), 1.0));
        }
        // s_{k+1} − A_k s_k − B_k u_k = f(s̄_k, ū_k) − A_k s̄_k − B_k ū_k
        for k in 0..n {
            let (xb, ub) = (xs[k], us[k]);
            let (sn, cs) = xb.theta.sin_cos();
            let row = 3 + 3 * k;
            e.push((row, Self::xi(k + 1, 0), 1.0));
            e.push((row, Self::xi(k, 0), -1.0));
            e.push((row, Self::xi(k, 2), dt * ub.v * sn));
            e.push((row, Self::ui(cfg, k, 0), -dt * cs));
            e.push((row + 1, Self::xi(k + 1, 1), 1.0));
            e.push((row + 1, Self::xi(k, 1), -1.0));
            e.push((row + 1, Self::xi(k, 2), -dt * ub.v * cs));
            e.push((row + 1, Self::ui(cfg, k, 0), -dt * sn));
            e.push((row + 2, Self::xi(k + 1, 2), 1.0));
            e.push((row + 2, Self::xi(k, 2), -1.0));
            e.push((row + 2, Self::ui(cfg, k, 1), -dt));
            // f − A s̄ − B ū: the x and y rows keep the θ-linearisation constant.
            b[row] = dt * ub.v * sn * xb.theta;
            b[row + 1] = -dt * ub.v * cs * xb.theta;
            b[row + 2] = 0.0;
        }
        // CBF rows, for the footprint's disk nearest the obstacle at step k + 1, whose
        // centre is c(s) = p + d·(cos θ, sin θ): with h(s) = |c(s) − o| − r and its gradient
        // ∇h = (n, d·n·(−sin θ, cos θ)) at the nominal s̄,
        // −∇h̄_{k+1}·s_{k+1} + (1−γ) ∇h̄_k·s_k − σ_k ≤ h̄_{k+1} − ∇h̄_{k+1}·s̄_{k+1} − (1−γ)(h̄_k − ∇h̄_k·s̄_k)
        let r = cfg.chair_radius_m + cfg.margin_m;
        let g = 1.0 - cfg.gamma;
        let disks: Vec<f64> = cfg.disk_offsets().collect();
        let centre = |p: Pose2, d: f64| [p.x + d * p.theta.cos(), p.y + d * p.theta.sin()];
        let mut row = n_eq;
        for j in 0..m {
            let ob = obstacles.get(j);
            let side = match ob {
                Some(o) if cfg.tangent_barriers => pass_side(xs, reference, o, r + o.radius, dt),
                _ => 0.0,
            };
            for k in 0..n {
                let near = |o: &Obstacle, d: f64| {
                    let c = centre(xs[k + 1], d);
                    let at = o.at((k + 1) as f64 * dt);
                    (c[0] - at[0]).powi(2) + (c[1] - at[1]).powi(2)
                };
                let disk = ob.map_or(0.0, |o| {
                    disks
                        .iter()
                        .copied()
                        .min_by(|a, b| near(o, *a).total_cmp(&near(o, *b)))
                        .unwrap_or(0.0)
                });
                // (∂h/∂x, ∂h/∂y, ∂h/∂θ) and h at a nominal state.
                let lin = |p: Pose2, along: f64, step: usize| -> ([f64; 3], f64) {
                    match ob {
                        Some(o) => {
                            let c = centre(p, disk);
                            let at = o.at(step as f64 * dt);
                            let v = [c[0] - at[0], c[1] - at[1]];
                            let dist = (v[0] * v[0] + v[1] * v[1]).sqrt().max(1e-6);
                            let mut nv = [v[0] / dist, v[1] / dist];
                            if side != 0.0 {
                                nv = tilted(nv, dist, r + o.radius, along, side);
                            }
                            let dtheta = disk * (-p.theta.sin() * nv[0] + p.theta.cos() * nv[1]);
                            // The same value either way, but an untilted row keeps the
                            // plain form, so that a recording replays bit for bit.
                            let h = if side != 0.0 {
                                nv[0] * v[0] + nv[1] * v[1] - r - o.radius
                            } else {
                                dist - r - o.radius
                            };
                            ([nv[0], nv[1], dtheta], h)
                        }
                        None => ([0.0; 3], 0.0),
                    }
                };
                let heading = |i: usize| reference.get(i).map_or(xs[i].theta, |r| r.theta);
                let (n0, h0) = lin(xs[k], heading(k), k);
                let (n1, h1) = lin(xs[k + 1], heading(k + 1), k + 1);
                // One circle (no spacing) has no θ terms: its rows are left as they were,
                // so a recording made with it replays bit for bit.
                let terms = if cfg.disk_spacing_m == 0.0 { 2 } else { 3 };
                for (i, v) in n1.iter().enumerate().take(terms) {
                    e.push((row, Self::xi(k + 1, i), -v));
                }
                for (i, v) in n0.iter().enumerate().take(terms) {
                    e.push((row, Self::xi(k, i), g * v));
                }
                e.push((row, Self::si(cfg, k), if ob.is_some() { -1.0 } else { 0.0 }));
                let dot = |n: [f64; 3], p: Pose2| n[0] * p.x + n[1] * p.y + n[2] * p.theta;
                b[row] = if ob.is_some() {
                    h1 - dot(n1, xs[k + 1]) - g * (h0 - dot(n0, xs[k]))
                } else {
                    1e3
                };
                row += 1;
            }
        }
        // Bounds on u and on its change; b filled by the caller for k = 0 (needs u_{−1}).
        for k in 0..n {
            for (j, lim, rate) in [
                (0, (cfg.v_max, -cfg.v_min), cfg.a_max),
                (1, (cfg.w_max, cfg.w_max), cfg.alpha_max),
            ] {
                e.push((row, Self::ui(cfg, k, j), 1.0));
                b[row] = lim.0;
                e.push((row + 1, Self::ui(cfg, k, j), -1.0));
                b[row + 1] = lim.1;
                e.push((row + 2, Self::ui(cfg, k, j), 1.0));
                e.push((row + 3, Self::ui(cfg, k, j), -1.0));
                if k > 0 {
                    e.push((row + 2, Self::ui(cfg, k - 1, j), -1.0));
                    e.push((row + 3, Self::ui(cfg, k - 1, j), 1.0));
                }
                b[row + 2] = rate * dt;
                b[row + 3] = rate * dt;
                row += 4;
            }
        }
        for k in 0..n {
            e.push((row, Self::si(cfg, k), -1.0));
            b[row] = 0.0;
            row += 1;
        }
        (e, b)
    }

    /// The rows of the rate bounds of step 0, whose right-hand side holds u_{−1}.
    fn rate_rows_k0(&self) -> [(usize, usize, f64); 4] {
        let base = self.n_eq + self.cfg.horizon * self.cfg.max_obstacles;
        [
            (base + 2, 0, 1.0),  // v_0 − v_{−1} ≤ a dt
            (base + 3, 0, -1.0), // v_{−1} − v_0 ≤ a dt
            (base + 6, 1, 1.0),
            (base + 7, 1, -1.0),
        ]
    }

    fn settings(&self) -> DefaultSettings<f64> {
        DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .max_iter(self.cfg.budget.iterations())
            .time_limit(self.cfg.budget.seconds().unwrap_or(f64::INFINITY))
            .tol_gap_abs(1e-4)
            .tol_gap_rel(1e-4)
            .tol_feas(1e-5)
            // Refinement doubles the cost of each iteration; at control tolerances the
            // regularised factorisation is accurate enough without it.
            .iterative_refinement_enable(false)
            .build()
            .unwrap_or_default()
    }

    /// The nominal trajectory: the last solution shifted by one step, or a rollout of the
    /// previous command from `state`.
    fn nominal(&self, state: Pose2, previous: Twist2) -> (Vec<Pose2>, Vec<Twist2>) {
        let n = self.cfg.horizon;
        let controls = match &self.nominal {
            Some((_, us)) if us.len() == n => {
                let mut c: Vec<Twist2> = us[1..].to_vec();
                c.push(*us.last().unwrap_or(&previous));
                c
            }
            _ => vec![previous; n],
        };
        let mut states = Vec::with_capacity(n + 1);
        states.push(state);
        for u in &controls {
            let s = *states.last().unwrap_or(&state);
            states.push(step(s, *u, self.cfg.dt_s));
        }
        (states, controls)
    }

    /// Solves one horizon from `state` with the command `previous` in force, tracking
    /// `reference` (N + 1 states, the first ignored) and avoiding `obstacles`.
    pub fn solve(
        &mut self,
        state: Pose2,
        previous: Twist2,
        reference: &[Pose2],
        obstacles: &[Obstacle],
    ) -> Result<MpcSolution, MpcFailure> {
        let cfg = self.cfg;
        let n = cfg.horizon;
        let fail = |status: &str| MpcFailure {
            report: MpcReport {
                status: status.into(),
                ok: false,
                iterations: 0,
                solve_time_s: 0.0,
                slack_max: 0.0,
            },
        };
        if reference.len() != n + 1 {
            return Err(fail("reference has the wrong length"));
        }
        let finite = |p: &Pose2| p.x.is_finite() && p.y.is_finite() && p.theta.is_finite();
        if !finite(&state)
            || !reference.iter().all(finite)
            || !previous.v.is_finite()
            || !previous.w.is_finite()
        {
            return Err(fail("non-finite input"));
        }
        let (xs, us) = self.nominal(state, previous);
        // Unwrap the reference headings and the nominal relative to the current heading.
        let unwrap = |a: f64| state.theta + wrap_angle(a - state.theta);
        let xs: Vec<Pose2> = xs
            .into_iter()
            .map(|p| Pose2::new(p.x, p.y, unwrap(p.theta)))
            .collect();
        let mut obs: Vec<Obstacle> = obstacles
            .iter()
            .copied()
            .filter(|o| {
                [o.x, o.y, o.radius, o.vx, o.vy]
                    .iter()
                    .all(|v| v.is_finite())
            })
            .collect();
        obs.truncate(cfg.max_obstacles);

        let (entries, mut b) = Self::constraint_matrix(&cfg, &xs, &us, reference, &obs);
        b[0] = state.x;
        b[1] = state.y;
        b[2] = state.theta;
        for (row, j, sign) in self.rate_rows_k0() {
            let prev = if j == 0 { previous.v } else { previous.w };
            b[row] += sign * prev;
        }
        let mut q = vec![0.0; self.n_vars];
        let mut prev_theta = state.theta;
        for (k, r) in reference.iter().enumerate().skip(1) {
            let theta = prev_theta + wrap_angle(r.theta - prev_theta);
            prev_theta = theta;
            q[Self::xi(k, 0)] = -2.0 * cfg.q_pos * r.x;
            q[Self::xi(k, 1)] = -2.0 * cfg.q_pos * r.y;
            q[Self::xi(k, 2)] = -2.0 * cfg.q_theta * theta;
        }
        q[Self::ui(&cfg, 0, 0)] = -2.0 * cfg.s_dv * previous.v;
        q[Self::ui(&cfg, 0, 1)] = -2.0 * cfg.s_dw * previous.w;
        for k in 0..n {
            q[Self::si(&cfg, k)] = cfg.slack_linear;
        }
        let a_values = self.a.values(&entries);

        let solver = match &mut self.solver {
            Some(s) => {
                if s.update_A(&a_values).is_err()
                    || s.update_q(&q).is_err()
                    || s.update_b(&b).is_err()
                {
                    return Err(fail("solver data update refused"));
                }
                s
            }
            None => {
                let mut a = self.a.matrix.clone();
                a.nzval.copy_from_slice(&a_values);
                let cones = [
                    SupportedConeT::ZeroConeT(self.n_eq),
                    SupportedConeT::NonnegativeConeT(self.n_ineq),
                ];
                match DefaultSolver::new(&self.p.matrix, &q, &a, &b, &cones, self.settings()) {
                    Ok(s) => self.solver.insert(s),
                    Err(_) => return Err(fail("solver setup failed")),
                }
            }
        };
        solver.solve();
        let sol = &solver.solution;
        // Clarabel measures its own time; it is read (and reported) only under a deadline,
        // so an iteration budget's results never depend on the machine.
        let elapsed = cfg.budget.seconds().map(|_| sol.solve_time);
        let late = matches!((elapsed, cfg.budget.seconds()), (Some(t), Some(limit)) if t > limit);
        let status = sol.status;
        let x = &sol.x;
        let ok = matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved)
            && x.iter().all(|v| v.is_finite())
            && !late;
        let slack_max = (0..n)
            .map(|k| x.get(Self::si(&cfg, k)).copied().unwrap_or(0.0))
            .fold(0.0, f64::max);
        let report = MpcReport {
            status: if late && !matches!(status, SolverStatus::MaxTime) {
                "late".into()
            } else {
                format!("{status:?}")
            },
            ok,
            iterations: sol.iterations,
            solve_time_s: elapsed.unwrap_or(0.0),
            slack_max,
        };
        if !ok {
            self.nominal = None;
            return Err(MpcFailure { report });
        }
        let states: Vec<Pose2> = (0..=n)
            .map(|k| {
                Pose2::new(
                    x[Self::xi(k, 0)],
                    x[Self::xi(k, 1)],
                    wrap_angle(x[Self::xi(k, 2)]),
                )
            })
            .collect();
        let controls: Vec<Twist2> = (0..n)
            .map(|k| Twist2::new(x[Self::ui(&cfg, k, 0)], x[Self::ui(&cfg, k, 1)]))
            .collect();
        let command = controls[0];
        self.nominal = Some((states.clone(), controls.clone()));
        Ok(MpcSolution {
            command,
            states,
            controls,
            report,
        })
    }
}

/// How near the disk (m) a barrier begins to turn toward its tangent: farther off, the
/// plain barrier only slows the chair.
const TILT_BAND_M: f64 = 1.0;

/// For an obstacle the reference runs into (comes within `reach` of its centre), the side
/// (+1 left, −1 right, as the reference goes) the chair passes it on: the side the nominal
/// is on where it comes nearest, unless that is within 5 cm of the obstacle's centre line
/// (a chair still stopped behind it); then the side the reference passes it on, left when
/// it runs through the centre. 0 for an obstacle the reference keeps clear of: its
/// barrier stays as it was.
fn pass_side(xs: &[Pose2], reference: &[Pose2], o: &Obstacle, reach: f64, dt: f64) -> f64 {
    // Each state against where the obstacle is at that step (a moving one's prediction).
    let near = |i: usize, p: &Pose2| {
        let at = o.at(i as f64 * dt);
        (p.x - at[0]).powi(2) + (p.y - at[1]).powi(2)
    };
    let closest = |ps: &[Pose2]| {
        ps.iter()
            .copied()
            .enumerate()
            .min_by(|(i, a), (j, b)| near(*i, a).total_cmp(&near(*j, b)))
    };
    let (Some((ri, r)), Some((xi, x))) = (closest(reference), closest(xs)) else {
        return 0.0;
    };
    if near(ri, &r) >= reach * reach {
        return 0.0;
    }
    let lateral = |i: usize, p: Pose2| {
        let (s, c) = r.theta.sin_cos();
        let at = o.at(i as f64 * dt);
        c * (p.y - at[1]) - s * (p.x - at[0])
    };
    const DECIDED_M: f64 = 0.05;
    let nominal = lateral(xi, x);
    if nominal.abs() > DECIDED_M {
        nominal.signum()
    } else if lateral(ri, r).abs() > DECIDED_M {
        lateral(ri, r).signum()
    } else {
        1.0
    }
}

/// The barrier's normal `nv` (unit, from the obstacle toward the chair's disk at `dist`)
/// turned toward the tangent on `side` of the disk of radius `reach`, in proportion to how
/// squarely the chair (heading `along`) comes at it: any unit normal keeps the chair out
/// of the disk, and the tangent one lets it slide round instead of stopping.
fn tilted(nv: [f64; 2], dist: f64, reach: f64, along: f64, side: f64) -> [f64; 2] {
    let t = [along.cos(), along.sin()];
    let headlong = (-(nv[0] * t[0] + nv[1] * t[1])).clamp(0.0, 1.0);
    let close = ((reach + TILT_BAND_M - dist) / TILT_BAND_M).clamp(0.0, 1.0);
    let angle = headlong * close * (reach / dist).clamp(0.0, 1.0).acos();
    if angle == 0.0 {
        return nv;
    }
    // The passing side's outward normal, and the two ways of turning `nv` by `angle`.
    let out = [-t[1] * side, t[0] * side];
    let (sn, cs) = angle.sin_cos();
    let a = [cs * nv[0] - sn * nv[1], sn * nv[0] + cs * nv[1]];
    let b = [cs * nv[0] + sn * nv[1], -sn * nv[0] + cs * nv[1]];
    if a[0] * out[0] + a[1] * out[1] >= b[0] * out[0] + b[1] * out[1] {
        a
    } else {
        b
    }
}

/// One unicycle step.
pub fn step(s: Pose2, u: Twist2, dt: f64) -> Pose2 {
    Pose2::new(
        s.x + dt * u.v * s.theta.cos(),
        s.y + dt * u.v * s.theta.sin(),
        s.theta + dt * u.w,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn straight_reference(cfg: &MpcConfig, from: Pose2, v: f64) -> Vec<Pose2> {
        (0..=cfg.horizon)
            .map(|k| Pose2::new(from.x + v * cfg.dt_s * k as f64, from.y, 0.0))
            .collect()
    }

    #[test]
    fn a_two_step_problem_has_the_hand_computed_solution() {
        // N = 2, no θ error, no obstacles. From rest, tracking x_1 = x_2 = d along a line,
        // the symmetric optimum with only position weights has v_0 = d/dt and v_1 = 0 when
        // effort and change costs vanish and the rate bounds are wide.
        let cfg = MpcConfig {
            horizon: 2,
            r_v: 0.0,
            r_w: 0.0,
            s_dv: 0.0,
            s_dw: 0.0,
            q_theta: 1.0,
            a_max: 100.0,
            alpha_max: 100.0,
            max_obstacles: 1,
            ..MpcConfig::default()
        };
        let mut mpc = Mpc::new(cfg);
        let d = 0.05;
        let reference = vec![
            Pose2::default(),
            Pose2::new(d, 0.0, 0.0),
            Pose2::new(d, 0.0, 0.0),
        ];
        let sol = mpc
            .solve(Pose2::default(), Twist2::default(), &reference, &[])
            .unwrap();
        assert!(
            (sol.controls[0].v - d / cfg.dt_s).abs() < 1e-3,
            "{:?}",
            sol.controls
        );
        assert!(sol.controls[1].v.abs() < 1e-3, "{:?}", sol.controls);
        assert!(sol.controls.iter().all(|u| u.w.abs() < 1e-6));
        assert!((sol.states[2].x - d).abs() < 1e-4);
        assert!(sol.report.ok && sol.report.slack_max < 1e-6);
    }

    #[test]
    fn speed_and_acceleration_bounds_hold() {
        let cfg = MpcConfig::default();
        let mut mpc = Mpc::new(cfg);
        let far = straight_reference(&cfg, Pose2::default(), 5.0);
        let sol = mpc
            .solve(Pose2::default(), Twist2::default(), &far, &[])
            .unwrap();
        let mut prev = 0.0;
        for u in &sol.controls {
            assert!(u.v <= cfg.v_max + 1e-4);
            assert!(
                u.v - prev <= cfg.a_max * cfg.dt_s + 1e-4,
                "{} -> {}",
                prev,
                u.v
            );
            prev = u.v;
        }
        assert!(sol.command.v > 0.0);
    }

    #[test]
    fn the_barrier_keeps_the_chair_off_an_obstacle_on_its_line() {
        let cfg = MpcConfig::default();
        let mut mpc = Mpc::new(cfg);
        let obstacle = Obstacle::point(2.0, 0.0);
        let mut state = Pose2::default();
        let mut command = Twist2::default();
        let mut closest = f64::INFINITY;
        for _ in 0..60 {
            let reference = straight_reference(&cfg, Pose2::new(state.x, 0.0, 0.0), 0.8);
            let sol = mpc.solve(state, command, &reference, &[obstacle]).unwrap();
            command = sol.command;
            state = step(state, command, cfg.dt_s);
            closest = closest.min(outside_footprint(state, [obstacle.x, obstacle.y]));
        }
        assert!(
            closest >= cfg.margin_m - 0.01,
            "came within {closest} m of the footprint"
        );
    }

    /// A receding-horizon run along y = 0 at 0.8 m/s past one obstacle: where the chair
    /// ends (x, y at its passing), and the nearest its circle came to the obstacle's.
    fn head_on_run(tangent_barriers: bool, obstacle: Obstacle) -> (f64, f64, f64) {
        let cfg = MpcConfig {
            tangent_barriers,
            ..MpcConfig::default()
        };
        let mut mpc = Mpc::new(cfg);
        let (mut state, mut command) = (Pose2::default(), Twist2::default());
        let (mut closest, mut passing_y) = (f64::INFINITY, 0.0);
        for _ in 0..120 {
            let reference = straight_reference(&cfg, Pose2::new(state.x, 0.0, 0.0), 0.8);
            let sol = mpc.solve(state, command, &reference, &[obstacle]).unwrap();
            command = sol.command;
            state = step(state, command, cfg.dt_s);
            let d = (state.x - obstacle.x).hypot(state.y - obstacle.y);
            closest = closest.min(d - obstacle.radius - cfg.chair_radius_m);
            if (state.x - obstacle.x).abs() < 0.05 {
                passing_y = state.y;
            }
        }
        (state.x, passing_y, closest)
    }

    /// A person walking toward the chair at 1 m/s, 0.3 m to the left of its line, from 7 m
    /// ahead; the MPC told of them each solve where they are now, moving (`predicted`) or
    /// as if standing. The nearest the chair's circle came to their disk.
    fn oncoming_run(predicted: bool) -> f64 {
        let cfg = MpcConfig::default();
        let mut mpc = Mpc::new(cfg);
        let (mut state, mut command) = (Pose2::default(), Twist2::default());
        let mut closest = f64::INFINITY;
        let radius = 0.65;
        for k in 0..80 {
            let t = f64::from(k) * cfg.dt_s;
            let at = [7.0 - 1.0 * t, 0.3];
            let v = if predicted { [-1.0, 0.0] } else { [0.0; 2] };
            let person = Obstacle::moving(at, radius, v);
            let reference = straight_reference(&cfg, Pose2::new(state.x, 0.0, 0.0), 0.8);
            let sol = mpc.solve(state, command, &reference, &[person]).unwrap();
            command = sol.command;
            state = step(state, command, cfg.dt_s);
            let now = [7.0 - 1.0 * (t + cfg.dt_s), 0.3];
            let d = (state.x - now[0]).hypot(state.y - now[1]);
            closest = closest.min(d - radius - cfg.chair_radius_m);
        }
        closest
    }

    #[test]
    fn a_person_coming_the_other_way_is_given_room_by_predicting_where_they_will_be() {
        // Closing at 1.8 m/s, the disk of body and personal space (0.65 m) is entered by
        // 4 cm with the prediction; taken as standing each solve, by 49 cm, the chair's
        // circle into the body itself.
        let (seen_moving, seen_standing) = (oncoming_run(true), oncoming_run(false));
        assert!(
            seen_moving >= -0.1,
            "predicted: {seen_moving:.3} m into their personal space"
        );
        assert!(
            seen_standing < seen_moving - 0.3,
            "as if standing: {seen_standing:.3} m, predicted: {seen_moving:.3} m"
        );
    }

    #[test]
    fn an_obstacle_straight_ahead_is_passed_on_a_side_not_waited_behind() {
        let cfg = MpcConfig::default();
        let centred = Obstacle::moving([3.0, 0.0], 0.3, [0.0; 2]);
        let (x, y, closest) = head_on_run(true, centred);
        assert!(x > 6.0, "passed and went on: x = {x:.2}");
        assert!(y > 0.5, "by the left, a tie's side: y = {y:.2}");
        assert!(closest >= cfg.margin_m - 0.01, "came within {closest:.3} m");
        // A hair to the left of the line: passed on the right, the side the line is on.
        let (x, y, closest) = head_on_run(
            true,
            Obstacle {
                y: 0.05 + 1e-3,
                ..centred
            },
        );
        assert!(
            x > 6.0 && y < -0.5 && closest >= cfg.margin_m - 0.01,
            "{x} {y} {closest}"
        );
        // The plain barrier faces the chair head-on and holds it behind the obstacle.
        let (x, _, _) = head_on_run(false, centred);
        assert!(x < 3.0, "the plain barrier let it through to x = {x:.2}");
    }

    /// How far `p` lies outside the chair's 0.87 m × 0.64 m footprint at `s` (negative:
    /// inside it).
    fn outside_footprint(s: Pose2, p: [f64; 2]) -> f64 {
        let (sn, cs) = s.theta.sin_cos();
        let (dx, dy) = (p[0] - s.x, p[1] - s.y);
        let (lx, ly) = ((cs * dx + sn * dy).abs(), (-sn * dx + cs * dy).abs());
        let (ex, ey) = (lx - 0.435, ly - 0.32);
        if ex <= 0.0 && ey <= 0.0 {
            ex.max(ey)
        } else {
            ex.max(0.0).hypot(ey.max(0.0))
        }
    }

    /// A 0.9 m doorway in a 15 cm wall at x = 2 m, its jambs and the wall's face beside
    /// them as barrier points, and a straight reference through it.
    fn doorway_run(cfg: MpcConfig) -> (f64, f64) {
        door_run(cfg, 0.45)
    }

    /// As [`doorway_run`], through a door `half_m` either side of the chair's line.
    fn door_run(cfg: MpcConfig, half_m: f64) -> (f64, f64) {
        let mut points = Vec::new();
        for side in [-1.0, 1.0] {
            for x in [2.0, 2.05, 2.1, 2.15] {
                points.push(Obstacle::point(x, side * half_m));
            }
            for y in [0.6, 0.8, 1.0] {
                points.push(Obstacle::point(2.0, side * y));
                points.push(Obstacle::point(2.15, side * y));
            }
        }
        let mut mpc = Mpc::new(cfg);
        let (mut state, mut command) = (Pose2::new(0.0, 0.05, 0.0), Twist2::default());
        let mut closest = f64::INFINITY;
        for _ in 0..100 {
            let reference = straight_reference(&cfg, Pose2::new(state.x, 0.0, 0.0), 0.5);
            let Ok(sol) = mpc.solve(state, command, &reference, &points) else {
                command = Twist2::default();
                continue;
            };
            command = sol.command;
            state = step(state, command, cfg.dt_s);
            for o in &points {
                closest = closest.min(outside_footprint(state, [o.x, o.y]));
            }
        }
        (state.x, closest)
    }

    #[test]
    fn five_disks_pass_a_door_that_three_cannot() {
        // 0.75 m: 5.5 cm beside the chair on each side. Five disks with a 2 cm margin ask
        // 3.5 cm; three ask 6.
        let (chair_radius_m, disk_spacing_m) = FIVE_DISKS;
        let five = MpcConfig {
            chair_radius_m,
            disk_spacing_m,
            disk_count: 5,
            margin_m: 0.02,
            ..MpcConfig::default()
        };
        assert_eq!(
            five.disk_offsets().collect::<Vec<_>>(),
            [-0.38, -0.19, 0.0, 0.19, 0.38]
        );
        let (x, closest) = door_run(five, 0.375);
        assert!(x > 3.5, "stopped at x = {x:.2} m");
        assert!(closest > 0.0, "within {closest:.3} m of a jamb");
        let (chair_radius_m, disk_spacing_m) = NARROW_DISKS;
        let three = MpcConfig {
            chair_radius_m,
            disk_spacing_m,
            margin_m: 0.02,
            ..MpcConfig::default()
        };
        // Three disks are the order the barriers were always written in.
        assert_eq!(three.disk_offsets().collect::<Vec<_>>(), [-0.29, 0.0, 0.29]);
        let (x, _) = door_run(three, 0.375);
        assert!(x < 2.0, "three disks went through to x = {x:.2} m");
    }

    #[test]
    fn three_disks_pass_a_door_that_one_circle_cannot() {
        let (chair_radius_m, disk_spacing_m) = NARROW_DISKS;
        let (x, closest) = doorway_run(MpcConfig {
            chair_radius_m,
            disk_spacing_m,
            ..MpcConfig::default()
        });
        assert!(x > 3.5, "stopped at x = {x:.2} m");
        assert!(
            closest > 0.0,
            "the footprint came within {closest:.3} m of a jamb"
        );
        // The one circle round the footprint (0.54 m) does not fit through 0.9 m.
        let circle = MpcConfig {
            chair_radius_m: 0.54,
            disk_spacing_m: 0.0,
            margin_m: 0.0,
            ..MpcConfig::default()
        };
        let (x, _) = doorway_run(circle);
        assert!(x < 2.0, "one circle went through to x = {x:.2} m");
    }

    #[test]
    fn an_impossible_budget_is_a_failure_not_a_command() {
        for budget in [
            Budget::Iterations(1),
            Budget::Deadline {
                iterations: 40,
                seconds: 1e-9,
            },
        ] {
            let cfg = MpcConfig {
                budget,
                ..MpcConfig::default()
            };
            let mut mpc = Mpc::new(cfg);
            let reference = straight_reference(&cfg, Pose2::default(), 0.8);
            let err = mpc
                .solve(Pose2::default(), Twist2::default(), &reference, &[])
                .unwrap_err();
            assert!(!err.report.ok, "{budget:?}");
        }
    }

    #[test]
    fn an_iteration_budget_reads_no_clock_and_repeats_exactly() {
        let cfg = MpcConfig::default();
        let reference = straight_reference(&cfg, Pose2::default(), 0.8);
        let obstacle = [Obstacle::point(2.0, 0.1)];
        let solve = || {
            Mpc::new(cfg)
                .solve(Pose2::default(), Twist2::default(), &reference, &obstacle)
                .unwrap()
        };
        let (a, b) = (solve(), solve());
        assert_eq!(a, b);
        assert_eq!(a.report.solve_time_s, 0.0, "not measured");
    }
}
