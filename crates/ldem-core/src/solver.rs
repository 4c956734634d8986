//! Explicit central-difference integration with mass-proportional damping (model reference §5),
//! and the energy bookkeeping of §7.
//!
//! Scheme (velocity form of the reference's position update), per free degree of freedom with
//! `c = Df dt / 2`:
//!
//! ```text
//! v_{n+1/2} = ((1 - c) v_{n-1/2} + dt f_n / m) / (1 + c)
//! x_{n+1}   = x_n + dt v_{n+1/2}
//! ```
//!
//! Eliminating the velocities gives `x_{n+1} = [dt^2 f_n/m + 2 x_n - (1 - c) x_{n-1}] / (1 + c)`,
//! the reference's form. Constrained degrees of freedom follow their prescribed displacement
//! `x = x0 + amplitude * s(t)` exactly (no accumulated round-off).
//!
//! Determinism: bar forces are computed per bar into a buffer, and each node gathers the
//! forces of its bars in increasing bar order; energies are summed per fixed-size chunk and the
//! chunk sums added in chunk order. The result does not depend on the number of threads.
//!
//! Bytes of solver state: per node 24 (x) + 24 (v) + 8 (dt/m) + 8 (mass) + 4 (constraint index)
//! + 4 (adjacency offset); per bar 24 (force buffer) + 8 + 8 (secant, eps_max) + 8 (adjacency,
//! two 4-byte entries) on top of the model's 8 (ends) + 32 (l0, ea, eps_p, eps_r).

use crate::law::{self, BarParams, BarState};
use crate::model::Model;
use rayon::prelude::*;

/// Bars per parallel work item (fixed, so sums do not depend on the thread count).
pub const BAR_CHUNK: usize = 4096;
/// Nodes per parallel work item.
pub const NODE_CHUNK: usize = 1024;
const NONE: u32 = u32::MAX;
const SIGN_BIT: u32 = 1 << 31;

/// The scalar history `s(t)` of prescribed displacements: unit final velocity, reached by a
/// linear velocity ramp over `ramp_time` (`s = t^2 / (2 t_r)` for `t < t_r`,
/// `s = t - t_r / 2` after), `s = 0` for `t <= 0`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ramp {
    /// Ramp time [s]; 0 means a step in velocity at `t = 0`.
    pub ramp_time: f64,
}

impl Ramp {
    /// `s(t)` [s] (multiply by a velocity to get a displacement).
    pub fn s(&self, t: f64) -> f64 {
        if t <= 0.0 {
            0.0
        } else if t < self.ramp_time {
            t * t / (2.0 * self.ramp_time)
        } else {
            t - 0.5 * self.ramp_time
        }
    }
}

/// Prescribed motion of one node: on each axis whose bit is set in `mask`, the displacement is
/// `amplitude[axis] * s(t)` (zero amplitude: fixed).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Constraint {
    /// Node index.
    pub node: u32,
    /// Bit `a` set: axis `a` is prescribed.
    pub mask: u8,
    /// Velocity amplitude per axis [m/s].
    pub amplitude: [f64; 3],
}

/// Loading: prescribed node motions, their time history, and groups of nodes whose reaction
/// forces are reported.
#[derive(Clone, Debug, PartialEq)]
pub struct Loading {
    /// Constraints; at most one per node.
    pub constraints: Vec<Constraint>,
    /// Time history of the prescribed displacements.
    pub ramp: Ramp,
    /// Reaction groups: for each, the node indices (each must be constrained).
    pub groups: Vec<Vec<u32>>,
}

/// Sums over bars at a sample.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BarSums {
    /// Recoverable elastic energy [J].
    pub elastic: f64,
    /// Energy dissipated by fracture [J].
    pub fracture: f64,
    /// Bars that have reached their peak strain.
    pub damaged: usize,
    /// Bars broken in tension.
    pub broken: usize,
}

#[derive(Clone, Copy, Debug, Default)]
struct BarPartial {
    sums: BarSums,
    newly_damaged: usize,
}

/// What one step reports.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepReport {
    /// Time `t_n` of the state the forces were computed on [s].
    pub time: f64,
    /// Sum of bar forces on each reaction group's nodes at `t_n` [N].
    pub reactions: Vec<[f64; 3]>,
    /// Kinetic energy at `t_n` (free degrees of freedom) [J].
    pub kinetic: f64,
    /// External work up to `t_n` [J].
    pub work: f64,
    /// Energy dissipated by damping up to `t_n` [J].
    pub damping: f64,
    /// Bars that reached their peak strain during this step.
    pub newly_damaged: usize,
    /// Bar sums at `t_n`, when the step was asked for them.
    pub bars: Option<BarSums>,
}

/// Energies at a sample.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Energies {
    /// Kinetic [J].
    pub kinetic: f64,
    /// Elastic [J].
    pub elastic: f64,
    /// Dissipated by fracture [J].
    pub fracture: f64,
    /// Dissipated by damping [J].
    pub damping: f64,
    /// Work of the prescribed motions [J].
    pub work: f64,
}

impl Energies {
    /// `W - (K + U + F + D)`.
    pub fn residual(&self) -> f64 {
        self.work - (self.kinetic + self.elastic + self.fracture + self.damping)
    }
    /// The largest of the terms.
    pub fn largest(&self) -> f64 {
        [self.kinetic, self.elastic, self.fracture, self.damping, self.work]
            .into_iter()
            .map(f64::abs)
            .fold(0.0, f64::max)
    }
}

/// Errors in setting up a solver.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SolverError {
    /// The time step is not a positive finite number.
    #[error("time step {0} s is not a positive finite number")]
    BadTimeStep(f64),
    /// A constraint or group names a node that does not exist or is constrained twice.
    #[error("loading: {0}")]
    BadLoading(String),
    /// The model is larger than 32-bit indices allow.
    #[error("the model has {0} bars; at most 2^31 - 1 are supported")]
    TooLarge(usize),
}

/// The solver state.
pub struct Solver {
    model: Model,
    loading: Loading,
    dt: f64,
    step: u64,
    x: Vec<[f64; 3]>,
    v: Vec<[f64; 3]>,
    dt_over_m: Vec<f64>,
    node_constraint: Vec<u32>,
    adj_start: Vec<u32>,
    adj: Vec<u32>,
    secant: Vec<f64>,
    eps_max: Vec<f64>,
    force: Vec<[f64; 3]>,
    work: f64,
    damping: f64,
}

impl Solver {
    /// A solver at rest in the reference configuration.
    pub fn new(model: Model, loading: Loading, dt: f64) -> Result<Solver, SolverError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(SolverError::BadTimeStep(dt));
        }
        let nn = model.node_count();
        let nb = model.bar_count();
        if nb >= SIGN_BIT as usize || nn >= NONE as usize {
            return Err(SolverError::TooLarge(nb));
        }
        let mut node_constraint = vec![NONE; nn];
        for (k, c) in loading.constraints.iter().enumerate() {
            let i = c.node as usize;
            if i >= nn {
                return Err(SolverError::BadLoading(format!("node {i} does not exist")));
            }
            if node_constraint[i] != NONE {
                return Err(SolverError::BadLoading(format!(
                    "node {i} is constrained twice"
                )));
            }
            node_constraint[i] = k as u32;
        }
        for g in &loading.groups {
            for &i in g {
                if node_constraint.get(i as usize).is_none_or(|&c| c == NONE) {
                    return Err(SolverError::BadLoading(format!(
                        "reaction node {i} is not constrained"
                    )));
                }
            }
        }
        // Adjacency: for every node, its bars in increasing bar order, the sign bit set where
        // the node is the bar's second end.
        let mut degree = vec![0u32; nn + 1];
        for e in &model.ends {
            degree[e[0] as usize + 1] += 1;
            degree[e[1] as usize + 1] += 1;
        }
        for i in 0..nn {
            degree[i + 1] += degree[i];
        }
        let adj_start = degree;
        let mut fill = adj_start.clone();
        let mut adj = vec![0u32; 2 * nb];
        for (b, e) in model.ends.iter().enumerate() {
            for (end, &n) in e.iter().enumerate() {
                let slot = &mut fill[n as usize];
                adj[*slot as usize] = b as u32 | if end == 1 { SIGN_BIT } else { 0 };
                *slot += 1;
            }
        }
        let dt_over_m = model
            .mass
            .iter()
            .map(|&m| if m > 0.0 { dt / m } else { 0.0 })
            .collect();
        Ok(Solver {
            x: model.positions.clone(),
            v: vec![[0.0; 3]; nn],
            dt_over_m,
            node_constraint,
            adj_start,
            adj,
            secant: model.ea.clone(),
            eps_max: model.eps_p.clone(),
            force: vec![[0.0; 3]; nb],
            work: 0.0,
            damping: 0.0,
            step: 0,
            dt,
            model,
            loading,
        })
    }

    /// The model.
    pub fn model(&self) -> &Model {
        &self.model
    }
    /// The loading.
    pub fn loading(&self) -> &Loading {
        &self.loading
    }
    /// The time step [s].
    pub fn dt(&self) -> f64 {
        self.dt
    }
    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.step
    }
    /// Current time `t_n = n dt` [s].
    pub fn time(&self) -> f64 {
        self.step as f64 * self.dt
    }
    /// Current positions `x_n`.
    pub fn positions(&self) -> &[[f64; 3]] {
        &self.x
    }
    /// Velocities `v_{n-1/2}`.
    pub fn velocities(&self) -> &[[f64; 3]] {
        &self.v
    }
    /// Bar state of bar `b`.
    pub fn bar_state(&self, b: usize) -> BarState {
        BarState {
            secant: self.secant[b],
            eps_max: self.eps_max[b],
        }
    }
    /// Current strain of bar `b` from the positions `x_n`.
    pub fn bar_strain(&self, b: usize) -> f64 {
        let [i, j] = self.model.ends[b];
        let l = crate::lattice::distance(self.x[i as usize], self.x[j as usize]);
        (l - self.model.l0[b]) / self.model.l0[b]
    }
    /// Force of bar `b` at the current positions without changing its state [N].
    pub fn bar_force(&self, b: usize) -> f64 {
        let mut s = self.bar_state(b);
        law::force(&self.model.params(b), &mut s, self.bar_strain(b))
    }

    /// Takes one step; with `sample` the report carries the bar sums at `t_n`.
    pub fn step(&mut self, sample: bool) -> StepReport {
        let partials = if sample {
            self.bar_pass::<true>()
        } else {
            self.bar_pass::<false>()
        };
        let mut bars = BarSums::default();
        let mut newly_damaged = 0;
        for p in &partials {
            bars.elastic += p.sums.elastic;
            bars.fracture += p.sums.fracture;
            bars.damaged += p.sums.damaged;
            bars.broken += p.sums.broken;
            newly_damaged += p.newly_damaged;
        }
        let (reactions, dwork) = self.reactions();
        let t = self.time();
        let (s0, s1) = (self.loading.ramp.s(t), self.loading.ramp.s(t + self.dt));
        let kinetic2: f64 = self.node_pass(s0, s1).iter().sum();
        let report = StepReport {
            time: t,
            reactions,
            kinetic: 0.5 * kinetic2,
            // Centred increments cover [t_n - dt/2, t_n + dt/2]: half of this step's
            // belongs before t_n.
            work: self.work + 0.5 * dwork,
            damping: self.damping + 0.5 * self.model.damping * self.dt * kinetic2,
            newly_damaged,
            bars: sample.then_some(bars),
        };
        self.work += dwork;
        self.damping += self.model.damping * self.dt * kinetic2;
        self.step += 1;
        report
    }

    fn bar_pass<const SAMPLE: bool>(&mut self) -> Vec<BarPartial> {
        let x = &self.x;
        let m = &self.model;
        self.force
            .par_chunks_mut(BAR_CHUNK)
            .zip(self.secant.par_chunks_mut(BAR_CHUNK))
            .zip(self.eps_max.par_chunks_mut(BAR_CHUNK))
            .enumerate()
            .map(|(c, ((fo, se), em))| {
                let base = c * BAR_CHUNK;
                let n = fo.len();
                let ends = &m.ends[base..base + n];
                let l0 = &m.l0[base..base + n];
                let ea = &m.ea[base..base + n];
                let eps_p = &m.eps_p[base..base + n];
                let eps_r = &m.eps_r[base..base + n];
                let mut part = BarPartial::default();
                for k in 0..n {
                    let [i, j] = ends[k];
                    let xi = x[i as usize];
                    let xj = x[j as usize];
                    let d = [xj[0] - xi[0], xj[1] - xi[1], xj[2] - xi[2]];
                    let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                    let eps = (l - l0[k]) / l0[k];
                    let f = if eps < em[k] {
                        let kk = if eps < 0.0 { ea[k] } else { se[k] };
                        kk * eps
                    } else {
                        let p = BarParams {
                            ea: ea[k],
                            eps_p: eps_p[k],
                            eps_r: eps_r[k],
                        };
                        let mut s = BarState {
                            secant: se[k],
                            eps_max: em[k],
                        };
                        let first = s.eps_max == p.eps_p;
                        let f = law::soften(&p, &mut s, eps);
                        se[k] = s.secant;
                        em[k] = s.eps_max;
                        part.newly_damaged += usize::from(first && s.eps_max > p.eps_p);
                        f
                    };
                    let t = f / l;
                    fo[k] = [t * d[0], t * d[1], t * d[2]];
                    if SAMPLE {
                        let p = BarParams {
                            ea: ea[k],
                            eps_p: eps_p[k],
                            eps_r: eps_r[k],
                        };
                        let s = BarState {
                            secant: se[k],
                            eps_max: em[k],
                        };
                        part.sums.elastic += law::elastic(f, eps, l0[k]);
                        part.sums.fracture += law::dissipated(&p, &s, l0[k]);
                        part.sums.damaged += usize::from(s.is_damaged(&p));
                        part.sums.broken += usize::from(s.is_broken(&p));
                    }
                }
                part
            })
            .collect()
    }

    /// Force of all bars on node `i`, gathered in increasing bar order.
    #[inline]
    fn gather(adj: &[u32], force: &[[f64; 3]]) -> [f64; 3] {
        let mut f = [0.0; 3];
        for &e in adj {
            let b = (e & !SIGN_BIT) as usize;
            let fb = force[b];
            if e & SIGN_BIT == 0 {
                f[0] += fb[0];
                f[1] += fb[1];
                f[2] += fb[2];
            } else {
                f[0] -= fb[0];
                f[1] -= fb[1];
                f[2] -= fb[2];
            }
        }
        f
    }

    /// Reactions of the groups at `t_n` and the external work increment over
    /// `[t_n - dt/2, t_n + dt/2]`: `-f_n . amplitude (s(t_{n+1}) - s(t_{n-1})) / 2`.
    fn reactions(&self) -> (Vec<[f64; 3]>, f64) {
        let t = self.time();
        let r = &self.loading.ramp;
        let ds = 0.5 * (r.s(t + self.dt) - r.s(t - self.dt));
        let mut work = 0.0;
        for c in &self.loading.constraints {
            let i = c.node as usize;
            let f = Self::gather(
                &self.adj[self.adj_start[i] as usize..self.adj_start[i + 1] as usize],
                &self.force,
            );
            for a in 0..3 {
                if c.mask & (1 << a) != 0 {
                    work -= f[a] * c.amplitude[a] * ds;
                }
            }
        }
        let reactions = self
            .loading
            .groups
            .iter()
            .map(|g| {
                let mut sum = [0.0; 3];
                for &i in g {
                    let i = i as usize;
                    let f = Self::gather(
                        &self.adj[self.adj_start[i] as usize..self.adj_start[i + 1] as usize],
                        &self.force,
                    );
                    for a in 0..3 {
                        sum[a] += f[a];
                    }
                }
                sum
            })
            .collect();
        (reactions, work)
    }

    /// Updates velocities and positions; returns per-chunk sums of `m |v_n|^2` over free
    /// degrees of freedom, with `v_n = (v_{n-1/2} + v_{n+1/2}) / 2`.
    fn node_pass(&mut self, s0: f64, s1: f64) -> Vec<f64> {
        let c = 0.5 * self.model.damping * self.dt;
        let (a, b) = (1.0 - c, 1.0 / (1.0 + c));
        let dt = self.dt;
        let force = &self.force;
        let adj = &self.adj;
        let adj_start = &self.adj_start;
        let dt_over_m = &self.dt_over_m;
        let mass = &self.model.mass;
        let x0 = &self.model.positions;
        let node_constraint = &self.node_constraint;
        let constraints = &self.loading.constraints;
        self.x
            .par_chunks_mut(NODE_CHUNK)
            .zip(self.v.par_chunks_mut(NODE_CHUNK))
            .enumerate()
            .map(|(ch, (xc, vc))| {
                let base = ch * NODE_CHUNK;
                let mut sum = 0.0;
                for k in 0..xc.len() {
                    let i = base + k;
                    let f = Self::gather(
                        &adj[adj_start[i] as usize..adj_start[i + 1] as usize],
                        force,
                    );
                    let h = dt_over_m[i];
                    let ci = node_constraint[i];
                    let (mask, amp) = if ci == NONE {
                        (0u8, [0.0; 3])
                    } else {
                        let c = &constraints[ci as usize];
                        (c.mask, c.amplitude)
                    };
                    let mut e = 0.0;
                    for ax in 0..3 {
                        if mask & (1 << ax) == 0 {
                            let vo = vc[k][ax];
                            let vn = (a * vo + h * f[ax]) * b;
                            let vm = 0.5 * (vo + vn);
                            e += vm * vm;
                            vc[k][ax] = vn;
                            xc[k][ax] += dt * vn;
                        } else {
                            let u1 = amp[ax] * s1;
                            xc[k][ax] = x0[i][ax] + u1;
                            vc[k][ax] = (u1 - amp[ax] * s0) / dt;
                        }
                    }
                    sum += mass[i] * e;
                }
                sum
            })
            .collect()
    }

    /// One step by the plain method: bars scatter their forces into the nodes in bar order and
    /// nodes are updated one by one, with no chunks and no threads. Kept as the reference that
    /// the optimised kernel is tested against; it returns the new `sum m |v_n|^2`.
    pub fn step_plain(&mut self) -> f64 {
        let m = &self.model;
        let nn = m.node_count();
        let mut f = vec![[0.0f64; 3]; nn];
        for b in 0..m.bar_count() {
            let [i, j] = m.ends[b];
            let (i, j) = (i as usize, j as usize);
            let d = [
                self.x[j][0] - self.x[i][0],
                self.x[j][1] - self.x[i][1],
                self.x[j][2] - self.x[i][2],
            ];
            let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            let eps = (l - m.l0[b]) / m.l0[b];
            let p = m.params(b);
            let mut s = BarState {
                secant: self.secant[b],
                eps_max: self.eps_max[b],
            };
            let force = law::force(&p, &mut s, eps);
            self.secant[b] = s.secant;
            self.eps_max[b] = s.eps_max;
            let t = force / l;
            for a in 0..3 {
                f[i][a] += t * d[a];
                f[j][a] -= t * d[a];
            }
        }
        let t = self.time();
        let (s0, s1) = (self.loading.ramp.s(t), self.loading.ramp.s(t + self.dt));
        let c = 0.5 * m.damping * self.dt;
        let mut sum = 0.0;
        for i in 0..nn {
            let (mask, amp) = match self.node_constraint[i] {
                NONE => (0u8, [0.0; 3]),
                k => {
                    let c = &self.loading.constraints[k as usize];
                    (c.mask, c.amplitude)
                }
            };
            let mut e = 0.0;
            for ax in 0..3 {
                if mask & (1 << ax) == 0 {
                    let vo = self.v[i][ax];
                    let vn = ((1.0 - c) * vo + self.dt_over_m[i] * f[i][ax]) * (1.0 / (1.0 + c));
                    e += (0.5 * (vo + vn)) * (0.5 * (vo + vn));
                    self.v[i][ax] = vn;
                    self.x[i][ax] += self.dt * vn;
                } else {
                    let u1 = amp[ax] * s1;
                    self.x[i][ax] = m.positions[i][ax] + u1;
                    self.v[i][ax] = (u1 - amp[ax] * s0) / self.dt;
                }
            }
            sum += m.mass[i] * e;
        }
        self.step += 1;
        sum
    }

    /// Energies at `t_n` given the bar sums at `t_n` and the step's report.
    pub fn energies(report: &StepReport, bars: &BarSums) -> Energies {
        Energies {
            kinetic: report.kinetic,
            elastic: bars.elastic,
            fracture: bars.fracture,
            damping: report.damping,
            work: report.work,
        }
    }

    /// Per-bar damage in `[0, 1]`.
    pub fn damage(&self) -> Vec<f64> {
        (0..self.model.bar_count())
            .map(|b| self.bar_state(b).damage(&self.model.params(b)))
            .collect()
    }

    /// Per-bar broken flags.
    pub fn broken(&self) -> Vec<bool> {
        (0..self.model.bar_count())
            .map(|b| self.eps_max[b] >= self.model.eps_r[b])
            .collect()
    }

    /// Replaces the current positions `x_n` (for initial conditions and restarts).
    pub fn set_positions(&mut self, x: Vec<[f64; 3]>) {
        assert_eq!(x.len(), self.x.len(), "one position per node");
        self.x = x;
    }

    /// Overwrites the per-bar parameters' state: only for tests that need a given bar state.
    #[doc(hidden)]
    pub fn set_bar_state(&mut self, b: usize, s: BarState) {
        self.secant[b] = s.secant;
        self.eps_max[b] = s.eps_max;
    }
}
