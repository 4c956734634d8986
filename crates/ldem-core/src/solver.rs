//! Explicit central-difference integration with mass-proportional damping (`docs/model.md` §5),
//! and the energy bookkeeping of §7.
//!
//! Scheme (velocity form of the position update of `docs/model.md` §5), per free degree of
//! freedom with `c = Df dt / 2`:
//!
//! ```text
//! v_{n+1/2} = ((1 - c) v_{n-1/2} + dt f_n / m) / (1 + c)
//! x_{n+1}   = x_n + dt v_{n+1/2}
//! ```
//!
//! Eliminating the velocities gives `x_{n+1} = [dt^2 f_n/m + 2 x_n - (1 - c) x_{n-1}] / (1 + c)`,
//! the position form of `docs/model.md` §5. Constrained degrees of freedom follow their
//! prescribed displacement `x = x0 + amplitude * s(t)` exactly (no accumulated round-off).
//!
//! Determinism: each node gathers the forces of its bars in increasing bar order; the kinetic
//! and elastic energies are summed per fixed block of [`NODE_BLOCK`] nodes (the elastic energy
//! per block of the bars' first ends, in four lanes by bar index: `kernel::LANES`) and the
//! block sums added in block order; the fracture energy is summed over the damaged bars in bar
//! order, in fixed chunks of [`DAMAGED_CHUNK`] added in order. The result does not depend on
//! the number of threads.
//!
//! Bytes (see [`Solver::bytes`]): per node 144 (x_n, x_{n+1}, v, the force sum, the reference
//! position, dt/m, mass, constraint index, first-bar index); per bar 29 (ends, the index of its
//! constants in the model's table, secant stiffness, largest strain, a one-byte flag of its own
//! state); per entry of the table 41 (l0, EA, eps_p, eps_r, fracture area, family; a
//! homogeneous material has a few dozen entries, random fields or perturbed coordinates about
//! one per bar). A step streams, per bar, the ends, the class and the flag (13 bytes), and
//! `l0`, `EA` and `eps_p` of the bar's entry (in cache when the table is small): an undamaged
//! bar's secant and largest strain are its entry's `EA` and `eps_p` bit for bit, so they are
//! read only for the bars whose flag is set (those that entered the softening branch), eps_r
//! on the softening branch alone, and no per-bar force is stored. A sampled step adds each bar's
//! elastic energy from the force and strain of the same pass; the fracture energy comes from
//! the damaged bars alone (an undamaged bar has dissipated nothing), kept in a sorted list
//! from the bars' peak events (4 bytes per damaged bar), and the counts from that list and
//! the break events: no second pass over the bars.

use crate::kernel::{Kernel, KernelError};
use crate::kinds::{NodeClasses, NodeKinds};
use crate::law::{self, BarState};
use crate::model::Model;
use rayon::prelude::*;
use std::sync::atomic::AtomicU8;

pub(crate) const NONE: u32 = u32::MAX;
const MAX_BARS: usize = 1 << 31;

/// A node's bar-force sum during a step: `[fx, fy, fz, pad]`. The fourth lane pads the sum to
/// 32 bytes so that the vector kernels add, subtract, load and store it in one instruction
/// each; it is never read as a force (it may hold anything, NaN included).
pub type ForceSum = [f64; 4];

/// Two force sums in one 64-byte cache line: a ring's storage, so that no sum straddles two
/// lines whatever the allocator returns (a `Vec<ForceSum>` is only 8-byte aligned, and half
/// the sums of a ring 16 bytes off a line each crossed one: `docs/performance.md`, "The
/// rings' alignment").
#[derive(Clone, Copy)]
#[repr(C, align(64))]
pub(crate) struct SumLine([ForceSum; 2]);

const _: () = assert!(size_of::<SumLine>() == 2 * size_of::<ForceSum>());

impl SumLine {
    const ZERO: SumLine = SumLine([[0.0; 4]; 2]);

    /// Lines for at least `slots` sums, a power of two of them (at least 2).
    pub(crate) fn ring(slots: usize) -> Vec<SumLine> {
        vec![SumLine::ZERO; slots.max(2).next_power_of_two() / 2]
    }

    /// The sums of `lines`, two per line in order.
    pub(crate) fn sums_mut(lines: &mut [SumLine]) -> &mut [ForceSum] {
        // SAFETY: `SumLine` is `repr(C)` with one field, `[ForceSum; 2]`, and no padding (the
        // assertion above): `lines` is `2 lines.len()` sums laid out one after another, borrowed
        // mutably for the returned slice's lifetime.
        unsafe {
            std::slice::from_raw_parts_mut(lines.as_mut_ptr().cast::<ForceSum>(), 2 * lines.len())
        }
    }
}

/// The scalar history `s(t)` of prescribed displacements: unit final velocity, reached by a
/// linear velocity ramp over `ramp_time` (`s = t^2 / (2 t_r)` for `t < t_r`,
/// `s = t - t_r / 2` after), `s = 0` for `t <= 0`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ramp {
    /// Ramp time \[s\]; 0 means a step in velocity at `t = 0`.
    pub ramp_time: f64,
}

impl Ramp {
    /// `s(t)` \[s\] (multiply by a velocity to get a displacement).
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
    /// Velocity amplitude per axis \[m/s\].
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
    /// Recoverable elastic energy \[J\].
    pub elastic: f64,
    /// Energy dissipated by fracture \[J\].
    pub fracture: f64,
    /// Bars that have reached their peak strain.
    pub damaged: usize,
    /// Bars broken in tension.
    pub broken: usize,
}

/// What one step reports.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepReport {
    /// Time `t_n` of the state the forces were computed on \[s\].
    pub time: f64,
    /// Sum of bar forces on each reaction group's nodes at `t_n` \[N\].
    pub reactions: Vec<[f64; 3]>,
    /// Kinetic energy at `t_n` (free degrees of freedom) \[J\].
    pub kinetic: f64,
    /// External work up to `t_n` \[J\].
    pub work: f64,
    /// Energy dissipated by damping up to `t_n` \[J\].
    pub damping: f64,
    /// Bars that reached their peak strain during this step.
    pub newly_damaged: usize,
    /// The bars that reached their peak or broke during this step, in increasing bar order
    /// (a bar that does both in one step: its peak first).
    pub events: Vec<BarEvent>,
    /// Bar sums at `t_n`, when the step was asked for them.
    pub bars: Option<BarSums>,
}

/// What happened to a bar.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BarEventKind {
    /// It reached its peak strain: softening begins (`BarState::is_damaged` became true).
    Peak,
    /// It reached its ultimate strain: broken in tension for good (`BarState::is_broken`).
    Break,
}

impl BarEventKind {
    /// The word in files.
    pub fn name(self) -> &'static str {
        match self {
            BarEventKind::Peak => "peak",
            BarEventKind::Break => "break",
        }
    }
}

/// A bar that reached its peak or broke during a step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct BarEvent {
    /// The bar's index in the model.
    pub bar: u32,
    pub kind: BarEventKind,
}

/// Where a bar event happened and what it cost, as a catalogue of the events records it
/// (`docs/model.md` §11): the bar's midpoint in the reference configuration \[m\], the
/// fracture energy it has dissipated so far \[J\] and, for a break, the elastic energy it held
/// at its peak and released, `EA eps_p^2 l0 / 2` \[J\] (0 for a peak).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EventPlace {
    pub position: [f64; 3],
    pub dissipated: f64,
    pub released: f64,
}

/// Energies at a sample.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Energies {
    /// Kinetic \[J\].
    pub kinetic: f64,
    /// Elastic \[J\].
    pub elastic: f64,
    /// Dissipated by fracture \[J\].
    pub fracture: f64,
    /// Dissipated by damping \[J\].
    pub damping: f64,
    /// Work of the prescribed motions \[J\].
    pub work: f64,
}

impl Energies {
    /// `W - (K + U + F + D)`.
    pub fn residual(&self) -> f64 {
        self.work - (self.kinetic + self.elastic + self.fracture + self.damping)
    }
    /// The largest of the terms.
    pub fn largest(&self) -> f64 {
        [
            self.kinetic,
            self.elastic,
            self.fracture,
            self.damping,
            self.work,
        ]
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

/// The evolving state of a solver (what a checkpoint holds).
#[derive(Clone, Debug, PartialEq)]
pub struct SolverState {
    /// Steps taken.
    pub step: u64,
    /// Positions `x_n`.
    pub x: Vec<[f64; 3]>,
    /// Velocities `v_{n-1/2}`.
    pub v: Vec<[f64; 3]>,
    /// Secant stiffness per bar.
    pub secant: Vec<f64>,
    /// Largest strain per bar.
    pub eps_max: Vec<f64>,
    /// External work so far.
    pub work: f64,
    /// Damping dissipation so far.
    pub damping: f64,
}

/// A range of a solver's nodes and bars, to write their state in place
/// ([`Solver::share_mut`]).
pub struct ShareMut<'a> {
    /// Positions `x_n`, velocities `v_{n-1/2}` and positions `x_{n-1}`.
    pub x: &'a mut [[f64; 3]],
    pub v: &'a mut [[f64; 3]],
    pub previous: &'a mut [[f64; 3]],
    pub secant: &'a mut [f64],
    pub eps_max: &'a mut [f64],
}

/// The new positions of a step's early nodes ([`Solver::step_part_with`]).
pub struct EarlyNodes<'a> {
    /// Per early range, in node order: its first node and its nodes' new positions.
    ranges: Vec<(usize, &'a [[f64; 3]])>,
}

impl EarlyNodes<'_> {
    /// The new positions of nodes `from..to` (flattened), if they are early nodes.
    pub fn positions(&self, from: usize, to: usize) -> Option<Vec<f64>> {
        let mut out = Vec::with_capacity(3 * to.saturating_sub(from));
        let mut at = from;
        for &(lo, x) in &self.ranges {
            let hi = lo + x.len();
            if at < to && (lo..hi).contains(&at) {
                let end = to.min(hi);
                out.extend(x[at - lo..end - lo].iter().flatten());
                at = end;
            }
        }
        (at >= to).then_some(out)
    }
}

/// The solver state.
pub struct Solver {
    model: Model,
    loading: Loading,
    dt: f64,
    step: u64,
    /// Positions `x_n`.
    x: Vec<[f64; 3]>,
    /// Positions `x_{n+1}` being written during a step.
    x_next: Vec<[f64; 3]>,
    /// Velocities `v_{n-1/2}`.
    v: Vec<[f64; 3]>,
    /// Per range of [`Solver::partition`], the ring of its pending nodes' force sums during
    /// a step ([`crate::kernel::Ring`]; zero between steps), padded to four lanes
    /// ([`ForceSum`]).
    rings: Vec<Vec<SumLine>>,
    /// The whole lattice's index of each constraint of the loading (`0, 1, ..` for a whole
    /// lattice; a part's own in the whole's loading).
    constraint_ids: Vec<u32>,
    /// Whether `constraint_ids[k] == k` for every `k`.
    constraint_ids_are_own: bool,
    /// The whole lattice's reactions, work and damping from the step's contributions.
    assembly: crate::part::Assembly,
    dt_over_m: Vec<f64>,
    node_constraint: Vec<u32>,
    /// `bar_start[i]..bar_start\[i+1\]`: the bars whose first end is node `i`.
    bar_start: Vec<u32>,
    secant: Vec<f64>,
    eps_max: Vec<f64>,
    /// Per bar: 0 while `secant` and `eps_max` are, bit for bit, the undamaged `EA` and
    /// `eps_p` of its entry, 1 once they may differ (a bar that entered its law's softening
    /// branch): a step reads a bar's own state only where it is 1.
    own_state: Vec<u8>,
    /// Per group of `kernel::OWN_GROUP` bars (by index), 0 while every bar of the group has
    /// its `own_state` at 0, 1 once one may not: the vector kernels do not read the flags of
    /// a chunk of bars whose groups are 0. Set with the flags (by the kernels' softening
    /// branch, [`Solver::set_bar_state`]), made again with them when states are restored.
    own_groups: Vec<AtomicU8>,
    /// The smallest `eps_p` of the model's table (infinite for a model without bars): the
    /// vector kernels compare four undamaged bars' strains with it before gathering their own.
    eps_p_min: f64,
    /// The largest `j - i` of a bar `(i, j)` (0 without bars): a bar whose first end is more
    /// than this below a range's end has its second end in the range.
    reach: usize,
    partition: Vec<(usize, usize)>,
    /// The thread count `partition` was made for (`None`: to be made).
    partition_threads: Option<usize>,
    /// The threads that run a step's ranges (`crate::team`), made with the partition for
    /// two threads or more.
    team: Option<crate::team::Team>,
    /// Node ranges a step advances first ([`Solver::set_early_nodes`]: a part's boundary
    /// nodes, whose new positions its neighbours need), whole blocks from the own nodes'
    /// start; and per range of `partition`, whether it is one of them.
    early: Vec<(usize, usize)>,
    early_range: Vec<bool>,
    /// Per range, the bars whose second end lies in a later range.
    crossing_bars: Vec<crate::kernel::CrossingBars>,
    /// Per list of `crossing_bars`, the (position in the list, secant, largest strain) before
    /// the current step of its bars that hold a state of their own (`own_state`), in list
    /// order; every other bar's state is its entry's undamaged `EA` and `eps_p`, bit for bit.
    crossing_state: Vec<Vec<crate::kernel::HeldState>>,
    /// Per range, the output of the last fused pass (kept to reuse its buffers).
    outs: Vec<RangeOut>,
    /// The last step's contribution, combined (kept to reuse its buffers).
    spare_part: crate::part::PartStep,
    /// The kernel of [`Solver::step`].
    kernel: Kernel,
    /// Whether the vector kernels prefetch (`None`: by the lattice's size).
    prefetch: Option<bool>,
    /// Whether the vector kernels read the compact streams (`None`: by the lattice's size).
    compact: Option<bool>,
    /// The nodes' kinds, the bars' 1-byte entries (where the table has at most 256) and the
    /// nodes' classes ([`crate::kinds`]), made by the first step that reads them: `None`
    /// before, `Some(None)` for a lattice they cannot hold.
    kinds: Option<Option<(NodeKinds, NodeClasses)>>,
    /// The damaged bars (`BarState::is_damaged`), in increasing order: kept up to date from
    /// the peak events of every step.
    damaged: Vec<u32>,
    /// How many bars are broken (`BarState::is_broken`): kept from the break events.
    broken: usize,
    /// The nodes this solver advances, `own.0..own.1`: all of them, or a part's own nodes
    /// ([`crate::part`]); the others are its halo, whose positions come from the parts that
    /// own them.
    own: (usize, usize),
    /// The bars `0..halo_bars`, a part's halo bars: bars of another part whose second end is
    /// one of this part's nodes. They are evaluated for that end only; their states follow
    /// their owner's (the same law from the same strain).
    halo_bars: usize,
    /// `global = local + bar_base` (wrapping) for the bars from `halo_bars` on: their index
    /// in the whole lattice (0 for a whole lattice).
    bar_base: usize,
}

/// Damaged bars per chunk of the sampled fracture energy: each chunk summed in bar order (in
/// parallel), the chunks' sums added in order.
pub const DAMAGED_CHUNK: usize = 4096;
/// How many damaged bars ahead the fracture terms' pass asks for a bar's entry and state.
const FRACTURE_AHEAD: usize = 64;

/// Nodes per block: the unit of the kinetic-energy sums and of the split between threads.
pub const NODE_BLOCK: usize = 1024;

/// Splits the nodes `lo..hi` into `parts` contiguous ranges of whole blocks of
/// [`NODE_BLOCK`] nodes counted from `lo` (the last ends at `hi`; some may be empty), balanced
/// by the count of the bars whose first end they hold (`bar_start[i]..bar_start[i + 1]` are
/// node `i`'s). The split of a step between threads, and of a lattice between parts.
pub fn split_nodes(bar_start: &[u32], lo: usize, hi: usize, parts: usize) -> Vec<(usize, usize)> {
    let b0 = bar_start[lo] as usize;
    let nb = bar_start[hi] as usize - b0;
    let mut out = Vec::with_capacity(parts);
    let mut a = lo;
    for k in 1..=parts {
        let target = b0 + nb * k / parts;
        let mut e = a;
        while e < hi && (bar_start[e] as usize) < target {
            e = (e + NODE_BLOCK).min(hi);
        }
        if k == parts {
            e = hi;
        }
        out.push((a, e));
        a = e;
    }
    out
}

/// The reaction of each group of `loading` and the external work increment of the step from
/// `t` (the centred increment of the prescribed displacements times the constrained nodes'
/// force sums `held`, one per constraint); `constraint(g, k)` is the constraint of the `k`-th
/// node of group `g`.
pub(crate) fn reactions_of(
    loading: &Loading,
    held: &[ForceSum],
    constraint: impl Fn(usize, usize) -> u32,
    t: f64,
    dt: f64,
) -> (Vec<[f64; 3]>, f64) {
    let r = &loading.ramp;
    let ds = 0.5 * (r.s(t + dt) - r.s(t - dt));
    let mut work = 0.0;
    for (c, f) in loading.constraints.iter().zip(held) {
        for a in 0..3 {
            if c.mask & (1 << a) != 0 {
                work -= f[a] * c.amplitude[a] * ds;
            }
        }
    }
    let reactions = loading
        .groups
        .iter()
        .enumerate()
        .map(|(g, nodes)| {
            let mut sum = [0.0; 3];
            for k in 0..nodes.len() {
                let f = held[constraint(g, k) as usize];
                for a in 0..3 {
                    sum[a] += f[a];
                }
            }
            sum
        })
        .collect();
    (reactions, work)
}

/// Per-range output of the fused pass. Each range's thread writes its own (the counters of a
/// sampled step every chunk of bars, the kinetic sums through the vectors' headers): aligned
/// to two cache lines so that no two ranges' outputs share one (false sharing made a sampled
/// step on two threads no faster than on one).
#[derive(Default)]
#[repr(align(128))]
pub(crate) struct RangeOut {
    /// `sum m |v_n|^2` per node block of the range, in block order.
    pub(crate) kinetic: Vec<f64>,
    /// The range's bar events, in bar order.
    pub(crate) events: Vec<BarEvent>,
    /// The force sums of the range's constrained nodes, with their constraints' indices.
    pub(crate) held: Vec<(u32, ForceSum)>,
    /// On a sampled step, per node block of the range in block order: the elastic energy of
    /// the bars whose first end is in the block (`kernel::BlockEnergy`).
    pub(crate) energy: Vec<f64>,
}

impl RangeOut {
    /// Empty, for a range of `blocks` node blocks.
    pub(crate) fn reset(&mut self, blocks: usize, sample: bool) {
        self.kinetic.clear();
        self.kinetic.resize(blocks, 0.0);
        self.events.clear();
        self.held.clear();
        self.energy.clear();
        if sample {
            self.energy.resize(blocks, 0.0);
        }
    }
}

/// `v` with every page of it written, on the threads of the pool: a zeroed allocation is
/// mapped to the zero page until written, so that the first step, which reads the velocities
/// and the bars' flags and then writes the velocities, took a fault for each page twice, one
/// thread at a time (at 12 M bars, its pass took 81 ms against 16 ms for the next ones).
/// Its allocation is advised huge pages first (`crate::pages`), which it is faulted in with.
fn touched<T: Copy + Send>(mut v: Vec<T>) -> Vec<T> {
    crate::pages::advise(&v);
    let per_page = (4096 / size_of::<T>().max(1)).max(1);
    v.par_chunks_mut(per_page).for_each(|page| {
        // SAFETY: `page[0]` is an element of `v`, written with its own value: a write that
        // the compiler must keep (a plain one of the value just read could be dropped).
        unsafe { std::ptr::write_volatile(&mut page[0], page[0]) };
    });
    v
}

/// Per node of `nn`, the first of the bars `ends` (sorted by their first end) whose first end it
/// is, and the bar count last: node `i`'s bars are `bar_start[i]..bar_start[i + 1]`.
pub(crate) fn bar_start(ends: &[[u32; 2]], nn: usize) -> Vec<u32> {
    let mut s = vec![0u32; nn + 1];
    for e in ends {
        s[e[0] as usize + 1] += 1;
    }
    for i in 0..nn {
        s[i + 1] += s[i];
    }
    s
}

impl Solver {
    /// A solver at rest in the reference configuration. The bars must be sorted by their
    /// (first, second) end with first < second, as [`Model::sort_bars`] leaves them.
    pub fn new(model: Model, loading: Loading, dt: f64) -> Result<Solver, SolverError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(SolverError::BadTimeStep(dt));
        }
        let nn = model.node_count();
        let nb = model.bar_count();
        if nb >= MAX_BARS || nn >= NONE as usize {
            return Err(SolverError::TooLarge(nb));
        }
        for (b, e) in model.ends.iter().enumerate() {
            if e[0] >= e[1] || e[1] as usize >= nn {
                return Err(SolverError::BadLoading(format!(
                    "bar {b} has ends {e:?}: ends must be distinct existing nodes, first < second (Model::sort_bars)"
                )));
            }
            if b > 0 && model.ends[b - 1] >= *e {
                return Err(SolverError::BadLoading(format!(
                    "bars {} and {b} are not in increasing order of their ends (Model::sort_bars)",
                    b - 1
                )));
            }
        }
        let mut node_constraint = crate::pages::collected(nn, std::iter::repeat_n(NONE, nn));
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
        let bar_start = bar_start(&model.ends, nn);
        // The arrays a step streams in advised allocations (`crate::pages`).
        let dt_over_m = crate::pages::collected_with(nn, |i| {
            let m = model.mass[i];
            if m > 0.0 { dt / m } else { 0.0 }
        });
        let mut solver = Solver {
            damaged: Vec::new(),
            broken: 0,
            x: crate::pages::collected_with(nn, |i| model.positions[i]),
            x_next: crate::pages::collected_with(nn, |i| model.positions[i]),
            v: touched(vec![[0.0; 3]; nn]),
            rings: Vec::new(),
            constraint_ids: (0..loading.constraints.len() as u32).collect(),
            constraint_ids_are_own: true,
            assembly: crate::part::Assembly::new(loading.clone(), dt, model.damping),
            dt_over_m,
            node_constraint,
            bar_start,
            secant: (0..nb).into_par_iter().map(|b| model.ea(b)).collect(),
            eps_max: (0..nb).into_par_iter().map(|b| model.eps_p(b)).collect(),
            own_state: touched(vec![0; nb]),
            own_groups: (0..nb.div_ceil(crate::kernel::OWN_GROUP))
                .map(|_| AtomicU8::new(0))
                .collect(),
            // NaN if any entry's is (then no strain is below it and every bar is compared
            // with its own, as the law does).
            eps_p_min: model.table().eps_p.iter().fold(f64::INFINITY, |a, &b| {
                if a.is_nan() || b.is_nan() {
                    f64::NAN
                } else {
                    a.min(b)
                }
            }),
            reach: model
                .ends
                .iter()
                .map(|&[i, j]| (j - i) as usize)
                .max()
                .unwrap_or(0),
            step: 0,
            dt,
            model,
            loading,
            partition: Vec::new(),
            partition_threads: None,
            team: None,
            early: Vec::new(),
            early_range: Vec::new(),
            crossing_bars: Vec::new(),
            crossing_state: Vec::new(),
            spare_part: Default::default(),
            outs: Vec::new(),
            kernel: Kernel::Auto,
            prefetch: None,
            compact: None,
            kinds: None,
            own: (0, nn),
            halo_bars: 0,
            bar_base: 0,
        };
        solver.recount();
        Ok(solver)
    }

    /// A solver of a part of a lattice ([`crate::part`]): `model` holds the part's nodes and
    /// its halo, its bars the part's halo bars (`0..halo_bars`, first ends below `own.0`,
    /// second ends in `own`) and then its own (first ends in `own`); `bar_base` turns the
    /// index of an own bar into the whole lattice's (`global = local + bar_base`, wrapping).
    /// The loading's constraints must be on own nodes; `constraint_ids` are their indices in
    /// the whole lattice's loading.
    pub fn new_part(
        model: Model,
        loading: Loading,
        dt: f64,
        own: (usize, usize),
        halo_bars: usize,
        bar_base: usize,
        constraint_ids: Vec<u32>,
    ) -> Result<Solver, SolverError> {
        if constraint_ids.len() != loading.constraints.len() {
            return Err(SolverError::BadLoading(format!(
                "{} constraints and {} whole-lattice indices for them",
                loading.constraints.len(),
                constraint_ids.len()
            )));
        }
        let mut s = Solver::new(model, loading, dt)?;
        s.constraint_ids_are_own = constraint_ids
            .iter()
            .enumerate()
            .all(|(k, &c)| c as usize == k);
        s.constraint_ids = constraint_ids;
        let nn = s.model.node_count();
        if own.0 > own.1 || own.1 > nn {
            return Err(SolverError::BadLoading(format!(
                "own nodes {}..{} of a part of {nn} nodes",
                own.0, own.1
            )));
        }
        let nb = s.model.bar_count();
        if s.bar_start[own.0] as usize != halo_bars || s.bar_start[own.1] as usize != nb {
            return Err(SolverError::BadLoading(format!(
                "a part's bars must be its {halo_bars} halo bars (first ends below node {}) and then its own (first ends in {}..{})",
                own.0, own.0, own.1
            )));
        }
        for &[i, j] in &s.model.ends[..halo_bars] {
            if !(own.0..own.1).contains(&(j as usize)) {
                return Err(SolverError::BadLoading(format!(
                    "halo bar ({i}, {j}) does not end on an own node ({}..{})",
                    own.0, own.1
                )));
            }
        }
        if let Some(c) = s
            .loading
            .constraints
            .iter()
            .find(|c| !(own.0..own.1).contains(&(c.node as usize)))
        {
            return Err(SolverError::BadLoading(format!(
                "node {} is constrained but not one of the part's own nodes {}..{}",
                c.node, own.0, own.1
            )));
        }
        s.own = own;
        s.halo_bars = halo_bars;
        s.bar_base = bar_base;
        s.recount();
        Ok(s)
    }

    /// The damaged bars and the broken count from the bar states (after they were set other
    /// than by stepping).
    fn recount(&mut self) {
        let m = &self.model;
        let nb = self.secant.len();
        self.own_state =
            crate::pages::collected_with(nb, |b| u8::from(!self.has_undamaged_state(b)));
        self.own_groups = self
            .own_state
            .chunks(crate::kernel::OWN_GROUP)
            .map(|g| AtomicU8::new(u8::from(g.iter().any(|&o| o != 0))))
            .collect();
        // A part's halo bars are counted by the parts that own them.
        let own = self.halo_bars..self.secant.len();
        self.damaged = own
            .clone()
            .filter(|&b| self.eps_max[b] > m.eps_p(b))
            .map(|b| b as u32)
            .collect();
        self.broken = own.filter(|&b| self.eps_max[b] >= m.eps_r(b)).count();
    }

    /// Whether bar `b`'s secant and largest strain are its entry's `EA` and `eps_p`, bit for
    /// bit.
    fn has_undamaged_state(&self, b: usize) -> bool {
        crate::kernel::is_undamaged_state(
            self.secant[b],
            self.eps_max[b],
            self.model.ea(b),
            self.model.eps_p(b),
        )
    }

    /// Adds the bars that reached their peak in this step (`events`, in bar order) to the
    /// sorted list of damaged bars, and counts the breaks.
    fn note_events(&mut self, events: &[BarEvent]) {
        let old = self.damaged.len();
        for e in events {
            match e.kind {
                BarEventKind::Peak => self.damaged.push(e.bar),
                BarEventKind::Break => self.broken += 1,
            }
        }
        // Merge the new (sorted) tail into the old (sorted) list, from the back.
        let new = self.damaged.len() - old;
        if new > 0 && old > 0 && self.damaged[old - 1] > self.damaged[old] {
            let tail: Vec<u32> = self.damaged[old..].to_vec();
            let (mut i, mut j, mut k) = (old, new, old + new);
            while j > 0 {
                if i > 0 && self.damaged[i - 1] > tail[j - 1] {
                    self.damaged[k - 1] = self.damaged[i - 1];
                    i -= 1;
                } else {
                    self.damaged[k - 1] = tail[j - 1];
                    j -= 1;
                }
                k -= 1;
            }
        }
    }

    /// Bytes held by the solver's state and its model, per node, per bar and per entry of the
    /// table of distinct bar constants (excluding the loading): the figures of the byte budget
    /// in the module docs.
    pub fn bytes(&self) -> (usize, usize, usize) {
        // Node: x, x_next, v (3 x 24), dt/m and mass (2 x 8), constraint index and bar
        // start (2 x 4), reference position (24). The force sums are rings of a few planes
        // of nodes per range, not counted per node.
        // Bar: ends (8), class (4), secant and eps_max (2 x 8), own-state flag (1).
        // Entry: l0, ea, eps_p, eps_r, fracture area (5 x 8), family (1).
        (3 * 24 + 2 * 8 + 2 * 4 + 24, 8 + 4 + 2 * 8 + 1, 5 * 8 + 1)
    }

    /// Chooses the kernel of [`Solver::step`] (the default is [`Kernel::Auto`]); refuses one
    /// the CPU cannot run, leaving the choice as it was. Every kernel gives the same bits.
    pub fn set_kernel(&mut self, kernel: Kernel) -> Result<(), KernelError> {
        if !kernel.is_supported() {
            return Err(KernelError::Unsupported(kernel));
        }
        self.kernel = kernel;
        Ok(())
    }
    /// Whether the vector kernels sweep with software prefetch: `None` (the default) when
    /// the arrays a step streams exceed 24 MiB, so that they come from memory rather than
    /// the cache (`docs/performance.md`, "Prefetch"); `Some` to choose. Prefetch changes no
    /// result, only the speed; the scalar kernel never prefetches.
    pub fn set_prefetch(&mut self, prefetch: Option<bool>) {
        self.prefetch = prefetch;
    }
    /// Whether the vector kernels prefetch ([`Solver::set_prefetch`]).
    pub fn prefetches(&self) -> bool {
        self.prefetch.unwrap_or_else(|| self.streams_from_memory())
    }
    /// Whether a step's streamed arrays exceed what the cache keeps from one step to the next
    /// ([`crate::kernel::prefetch_wanted`]): the default of both the prefetch and the compact
    /// streams.
    fn streams_from_memory(&self) -> bool {
        crate::kernel::prefetch_wanted(self.model.bar_count(), self.model.node_count())
    }
    /// Whether the vector kernels read the compact streams: per node the 2-byte index of its
    /// kind, per bar a 1-byte entry, in place of the bars' 8-byte ends and 4-byte entries
    /// (`docs/performance.md`, "Compact streams"). `None` (the default) where a step's arrays
    /// come from memory (as for [`Solver::set_prefetch`]); `Some` to choose. With more than
    /// 256 table entries (random fields, perturbed coordinates) the ends are rebuilt and the
    /// entries read from `Model::class` (5 bytes per bar in place of 13). A lattice the kinds
    /// cannot hold (a node with more than 8 bars, more than 65,536 kinds, more than 128
    /// distinct node masses and `dt / m`) is swept from the bars' own arrays whatever the
    /// choice. The results do not depend on it.
    pub fn set_compact(&mut self, compact: Option<bool>) {
        self.compact = compact;
    }
    /// Whether the vector kernels read the compact streams ([`Solver::set_compact`]), where
    /// the lattice allows them; the scalar kernel never does.
    pub fn compacts(&self) -> bool {
        self.compact_wanted() && matches!(self.kinds, Some(Some(_)))
    }
    /// Whether the compact streams hold the bars' entries in one byte each (a table of at
    /// most 256 entries; [`Solver::set_compact`]): `false` where the step does not read the
    /// compact streams.
    pub fn compact_entries(&self) -> bool {
        self.compacts() && matches!(&self.kinds, Some(Some((k, _))) if k.class.is_some())
    }
    /// Whether the compact streams take every bar's entry as its own index, reading no
    /// entries (a table with an entry per bar in bar order, as with random fields or moved
    /// nodes); `false` where the step does not read the compact streams.
    pub fn own_entries(&self) -> bool {
        self.compacts() && matches!(&self.kinds, Some(Some((k, _))) if k.class.is_none() && k.own)
    }
    /// Whether the step's kernel is to read the compact streams, the lattice allowing.
    fn compact_wanted(&self) -> bool {
        self.kernel.resolve() != Kernel::Scalar
            && self.compact.unwrap_or_else(|| self.streams_from_memory())
    }
    /// Makes what the first step on the current thread pool would make if it were not made
    /// yet: the split of the nodes into one range per thread (and the team of threads that
    /// steps them), and, where the step reads the compact streams, the nodes' kinds and
    /// classes. A run calls it before it times its steps, as `ldem bench` steps once before
    /// it times; no result depends on it (a step makes them where they are missing, and only
    /// the work's split depends on the thread count). At 12 M bars on two threads they take
    /// about 20 ms.
    pub fn prepare_steps(&mut self) {
        self.partition_for(rayon::current_num_threads());
        self.prepare_kinds();
    }

    /// Makes the kinds if a step is to read them and they are not made yet.
    fn prepare_kinds(&mut self) {
        if self.compact_wanted() && self.kinds.is_none() {
            let constraint = &self.node_constraint;
            self.kinds = Some(
                NodeKinds::new(&self.model.ends, &self.model.class, &self.bar_start).and_then(
                    |kinds| {
                        let classes = NodeClasses::new(&self.dt_over_m, &self.model.mass, &|i| {
                            constraint[i] != NONE
                        })?;
                        Some((kinds, classes))
                    },
                ),
            );
        }
    }
    /// The kernel chosen for [`Solver::step`] (`Auto` unless [`Solver::set_kernel`] was
    /// called); [`Kernel::resolve`] tells which one runs.
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }
    /// The model.
    pub fn model(&self) -> &Model {
        &self.model
    }
    /// The loading.
    pub fn loading(&self) -> &Loading {
        &self.loading
    }
    /// The time step \[s\].
    pub fn dt(&self) -> f64 {
        self.dt
    }
    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.step
    }
    /// Current time `t_n = n dt` \[s\].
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
    /// Positions `x_{n-1}` at the start of the last step (the positions its forces, and so
    /// the bar states and the history row of that step, belong to); the reference positions
    /// before the first step.
    pub fn previous_positions(&self) -> &[[f64; 3]] {
        &self.x_next
    }
    /// The [`EventPlace`] of an event of kind `kind` of bar `b`, from the bar's state now.
    pub fn event_place(&self, b: usize, kind: BarEventKind) -> EventPlace {
        let m = &self.model;
        let p = m.params(b);
        let [i, j] = m.ends[b];
        let (xi, xj) = (m.positions[i as usize], m.positions[j as usize]);
        let l0 = m.l0(b);
        EventPlace {
            position: [
                0.5 * (xi[0] + xj[0]),
                0.5 * (xi[1] + xj[1]),
                0.5 * (xi[2] + xj[2]),
            ],
            dissipated: law::dissipated(&p, &self.bar_state(b), l0),
            released: match kind {
                BarEventKind::Peak => 0.0,
                BarEventKind::Break => law::elastic(p.ea * p.eps_p, p.eps_p, l0),
            },
        }
    }

    /// Asks the caches for bar `b`'s entry index and state (`bar_state`, `Model::params`),
    /// which a pass over scattered bars reads later; nothing is read or changed.
    #[inline(always)]
    fn prefetch_bar_state(&self, b: usize) {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
            // SAFETY: SSE, which `_mm_prefetch` needs, is part of every x86_64 CPU; a
            // prefetch is a hint that reads nothing, whatever the address (`wrapping_add`).
            unsafe {
                _mm_prefetch::<_MM_HINT_T0>(self.model.class.as_ptr().wrapping_add(b).cast());
                _mm_prefetch::<_MM_HINT_T0>(self.secant.as_ptr().wrapping_add(b).cast());
                _mm_prefetch::<_MM_HINT_T0>(self.eps_max.as_ptr().wrapping_add(b).cast());
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = b;
    }

    /// Asks the caches for the table's `(l0, EA)`, `eps_p` and `eps_r` of bar `b`'s entry
    /// (`Model::params`, `Model::l0`); reads the bar's class, changes nothing.
    #[inline(always)]
    fn prefetch_entry(&self, b: usize) {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
            let t = &self.model.table;
            let c = self.model.class[b] as usize;
            // SAFETY: as in `prefetch_bar_state`: a hint that reads nothing.
            unsafe {
                _mm_prefetch::<_MM_HINT_T0>(t.l0_ea.as_ptr().wrapping_add(c).cast());
                _mm_prefetch::<_MM_HINT_T0>(t.eps_p.as_ptr().wrapping_add(c).cast());
                _mm_prefetch::<_MM_HINT_T0>(t.eps_r.as_ptr().wrapping_add(c).cast());
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = b;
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
        (l - self.model.l0(b)) / self.model.l0(b)
    }
    /// Force of bar `b` at the current positions without changing its state \[N\].
    pub fn bar_force(&self, b: usize) -> f64 {
        let mut s = self.bar_state(b);
        law::force(&self.model.params(b), &mut s, self.bar_strain(b))
    }

    /// Splits the nodes into one contiguous range of whole blocks per thread, balanced by bar
    /// count. Only the work split depends on the thread count, never the arithmetic.
    fn partition_for(&mut self, threads: usize) {
        if self.partition_threads == Some(threads) {
            return;
        }
        self.partition_threads = Some(threads);
        // No more threads than the CPUs: a spinning thread without a CPU of its own holds
        // up the others (the notched beam on 3 threads and 2 CPUs took 1.9 times as long).
        let cpus = std::thread::available_parallelism().map_or(threads, |n| n.get());
        let team_threads = threads.min(cpus);
        if self.team.as_ref().map_or(1, |t| t.threads()) != team_threads {
            self.team = (team_threads > 1).then(|| crate::team::Team::new(team_threads));
        }
        let (own_lo, own_hi) = self.own;
        // The own nodes in segments: the early ranges and the nodes between them, each split
        // between the threads by bars (one segment without early ranges).
        let mut segments = Vec::new();
        let mut at = own_lo;
        for &(a, b) in &self.early {
            if a > at {
                segments.push((at, a, false));
            }
            segments.push((a, b, true));
            at = b;
        }
        if at < own_hi || segments.is_empty() {
            segments.push((at, own_hi, false));
        }
        let mut out = Vec::new();
        self.early_range.clear();
        for (lo, hi, early) in segments {
            let blocks = (hi - lo).div_ceil(NODE_BLOCK).max(1);
            let ranges = split_nodes(&self.bar_start, lo, hi, threads.clamp(1, blocks));
            self.early_range.extend(ranges.iter().map(|_| early));
            out.extend(ranges);
        }
        self.crossing_bars = out
            .iter()
            .map(|&(lo, hi)| {
                // Only a bar whose first end is within the reach of `hi` can reach past it.
                let from = hi.saturating_sub(self.reach).max(lo);
                let bars: Vec<u32> = (self.bar_start[from]..self.bar_start[hi])
                    .filter(|&b| self.model.ends[b as usize][1] as usize >= hi)
                    .collect();
                let m = &self.model;
                crate::kernel::CrossingBars {
                    ends: bars.iter().map(|&b| m.ends[b as usize]).collect(),
                    class: bars.iter().map(|&b| m.class[b as usize]).collect(),
                    bars,
                }
            })
            .collect();
        self.crossing_state = vec![Vec::new(); out.len()];
        // The ranges' windows in parallel (each a pass over the range's bars).
        self.rings = out
            .par_iter()
            .map(|&(lo, hi)| {
                let ends =
                    &self.model.ends[self.bar_start[lo] as usize..self.bar_start[hi] as usize];
                SumLine::ring(crate::kernel::ring_window(ends, lo, hi, self.reach))
            })
            .collect();
        self.partition = out;
    }

    /// Node ranges (of the model's nodes) that every step advances before the others: a
    /// part's boundary nodes, whose new positions [`Solver::step_part_with`] hands out while
    /// the other nodes are stepped. Each is widened to whole blocks of [`NODE_BLOCK`] nodes
    /// from the start of the own nodes and clipped to them. The results do not change (every
    /// node sums its bars in bar order whatever the ranges and their order).
    pub fn set_early_nodes(&mut self, ranges: &[(usize, usize)]) {
        let (lo, hi) = self.own;
        let mut early: Vec<(usize, usize)> = ranges
            .iter()
            .filter(|&&(a, b)| a < b && b > lo && a < hi)
            .map(|&(a, b)| {
                let a = lo + (a.max(lo) - lo) / NODE_BLOCK * NODE_BLOCK;
                let b = (lo + (b.min(hi) - lo).div_ceil(NODE_BLOCK) * NODE_BLOCK).min(hi);
                (a, b)
            })
            .collect();
        early.sort_unstable();
        let mut merged: Vec<(usize, usize)> = Vec::new();
        for (a, b) in early {
            match merged.last_mut() {
                Some(last) if a <= last.1 => last.1 = last.1.max(b),
                _ => merged.push((a, b)),
            }
        }
        self.early = merged;
        self.partition_threads = None;
    }

    /// Takes one step; with `sample` the report carries the bar sums at `t_n`.
    ///
    /// One fused pass per thread over its node range: for each node `i` in order, the bars
    /// whose first end is `i` are evaluated and their forces added to both ends; node `i` then
    /// has all its forces (its other bars have smaller first ends) and is advanced at once.
    /// A bar that reaches from one thread's range into a later one is evaluated twice: by
    /// its own range, which updates its state, and by the later range for its other end, from
    /// a copy of its state taken before the step (the law gives the same force from the same
    /// strain and state). So a step is one parallel region, and every node sums its bar forces
    /// in increasing bar order whatever the split, exactly as [`Solver::step_plain`] does.
    ///
    /// With `sample`, the same pass also takes each bar's elastic and fracture energy and its
    /// damaged and broken flags from the force, strain and new state it has just computed
    /// (a crossing bar by its own range only): no second pass over the bars.
    pub fn step(&mut self, sample: bool) -> StepReport {
        self.step_with(sample, &mut |_| {})
    }

    /// [`Solver::step`], handing the new positions of the early nodes
    /// ([`Solver::set_early_nodes`]) to `early` before the other nodes are stepped.
    pub fn step_with(
        &mut self,
        sample: bool,
        early: &mut dyn FnMut(&EarlyNodes<'_>),
    ) -> StepReport {
        // A whole lattice is one part: its report is its one contribution combined.
        let part = self.step_part_with(sample, early);
        let report =
            self.assembly
                .combine_on(std::slice::from_ref(&part), sample, self.team.as_ref());
        // Its buffers serve the next step.
        self.spare_part = part;
        report
    }

    /// The fused pass of a step from `t_n` (the forces at `x_n`, the new positions in
    /// `x_next`, the ranges' outputs in `self.outs`), then a part's halo bars' states.
    fn pass(&mut self, sample: bool, early: &mut dyn FnMut(&EarlyNodes<'_>)) {
        self.partition_for(rayon::current_num_threads());
        self.prepare_kinds();
        let t = self.time();
        let (s0, s1) = (self.loading.ramp.s(t), self.loading.ramp.s(t + self.dt));
        for (list, snap) in self
            .crossing_bars
            .iter()
            .zip(self.crossing_state.iter_mut())
        {
            snap.clear();
            snap.extend(list.bars.iter().enumerate().filter_map(|(k, &b)| {
                let b = b as usize;
                (self.own_state[b] != 0).then(|| crate::kernel::HeldState {
                    at: k as u32,
                    secant: self.secant[b],
                    eps_max: self.eps_max[b],
                })
            }));
        }
        if sample {
            self.fused_pass::<true>(s0, s1, early);
        } else {
            self.fused_pass::<false>(s0, s1, early);
        }
        self.follow_halo_bars();
    }

    /// A part's halo bars take the step their owner takes: the law from the strain at `x_n`
    /// and the state before the step, which gives the owner's new state bit for bit (the
    /// kernels equal the plain law). Their events are the owner's.
    fn follow_halo_bars(&mut self) {
        let m = &self.model;
        let mut unused = Vec::new();
        for b in 0..self.halo_bars {
            let [i, j] = m.ends[b];
            Self::eval_bar(
                self.x[i as usize],
                self.x[j as usize],
                m.l0(b),
                m.ea(b),
                &mut self.secant[b],
                &mut self.eps_max[b],
                m.eps_p(b),
                m.eps_r(b),
                b,
                &mut unused,
                m.softening,
            );
            unused.clear();
        }
    }

    /// Takes one step of a part of a lattice ([`crate::part`]): the step of [`Solver::step`]
    /// on the own nodes, returning what the part contributes to the whole lattice's report
    /// (the halo's new positions must then come from their owners before the next step).
    pub fn step_part(&mut self, sample: bool) -> crate::part::PartStep {
        self.step_part_with(sample, &mut |_| {})
    }

    /// [`Solver::step_part`], calling `early` as soon as the early nodes
    /// ([`Solver::set_early_nodes`]) are advanced, with their new positions, and before the
    /// other nodes are (a part sends its boundary positions there, so that they travel while
    /// the interior is stepped).
    pub fn step_part_with(
        &mut self,
        sample: bool,
        early: &mut dyn FnMut(&EarlyNodes<'_>),
    ) -> crate::part::PartStep {
        self.pass(sample, early);
        // The buffers of the last step's contribution, emptied (a whole lattice's step gives
        // them back once combined).
        let mut out = std::mem::take(&mut self.spare_part);
        out.clear();
        let mut events = std::mem::take(&mut out.events);
        out.held
            .reserve(self.outs.iter().map(|o| o.held.len()).sum());
        out.kinetic
            .reserve(self.outs.iter().map(|o| o.kinetic.len()).sum());
        for o in &mut self.outs {
            events.append(&mut o.events);
            // (A whole lattice's constraints are the loading's, in order: the lists as they are.)
            let from = out.held.len();
            out.held.extend_from_slice(&o.held);
            if !self.constraint_ids_are_own {
                for (k, _) in &mut out.held[from..] {
                    *k = self.constraint_ids[*k as usize];
                }
            }
            out.kinetic.extend_from_slice(&o.kinetic);
            if sample {
                out.elastic.extend_from_slice(&o.energy);
            }
        }
        self.note_events(&events);
        if sample {
            // Each damaged bar's dissipated energy, in chunks on the team (its own term
            // whichever thread computes it).
            let m = &self.model;
            // The buffer of the last sampled step's terms, emptied (kept, so that a step does
            // not map, fault in and unmap a fresh one: 8 bytes per damaged bar).
            let mut fracture = std::mem::take(&mut out.fracture);
            fracture.resize(self.damaged.len(), 0.0);
            let mut chunks: Vec<&mut [f64]> = fracture.chunks_mut(DAMAGED_CHUNK).collect();
            let this = &*self;
            // A table of about one entry per bar (random fields, moved nodes) lies in
            // memory too: each term's entry is asked for half as far ahead, its index
            // read from the class that the bar's own prefetch asked for before.
            let entries_apart = crate::kernel::entries_apart(m);
            crate::team::for_each_mut(self.team.as_ref(), &mut chunks, |t, chunk| {
                let bars = &this.damaged[t * DAMAGED_CHUNK..];
                for (k, (v, &b)) in chunk.iter_mut().zip(bars).enumerate() {
                    // The damaged bars lie apart (about one in ten of a broken body's bars):
                    // each term's entry and state are loads from memory, which the loads
                    // of the bars some terms ahead overlap.
                    if let Some(&a) = bars.get(k + FRACTURE_AHEAD) {
                        this.prefetch_bar_state(a as usize);
                    }
                    if entries_apart && let Some(&a) = bars.get(k + FRACTURE_AHEAD / 2) {
                        this.prefetch_entry(a as usize);
                    }
                    let b = b as usize;
                    *v = law::dissipated(&m.params(b), &this.bar_state(b), m.l0(b));
                }
            });
            drop(chunks);
            out.fracture = fracture;
        }
        out.damaged = self.damaged.len() as u64;
        out.broken = self.broken as u64;
        out.states.extend(
            events
                .iter()
                .map(|e| (self.secant[e.bar as usize], self.eps_max[e.bar as usize])),
        );
        for e in &mut events {
            e.bar = (e.bar as usize).wrapping_add(self.bar_base) as u32;
        }
        out.events = events;
        std::mem::swap(&mut self.x, &mut self.x_next);
        self.step += 1;
        out
    }

    /// `global = local + bar_base` (wrapping) for the own bars: a part's offset of its own
    /// bars' indices in the whole lattice (0 for a whole lattice).
    pub fn bar_base(&self) -> usize {
        self.bar_base
    }

    /// The own nodes (all of them for a whole lattice).
    pub fn own_nodes(&self) -> (usize, usize) {
        self.own
    }

    /// The positions `x_n` of nodes `from..to`, to set a part's halo (nodes outside its own
    /// ones) from their owners; `None` if the range reaches into the own nodes or past the
    /// last node.
    pub fn halo_positions_mut(&mut self, from: usize, to: usize) -> Option<&mut [[f64; 3]]> {
        let (lo, hi) = self.own;
        let outside = to <= lo || from >= hi;
        (from <= to && to <= self.x.len() && outside).then(|| &mut self.x[from..to])
    }

    /// Replaces the positions `x_{n-1}` that [`Solver::previous_positions`] returns (a state
    /// gathered from the parts of a lattice, whose outputs use them).
    pub fn set_previous_positions(&mut self, x: Vec<[f64; 3]>) {
        assert_eq!(x.len(), self.x_next.len(), "one position per node");
        self.x_next = x;
    }

    /// Evaluates one bar at positions `x`: the force vector on its first end, with the state
    /// updated in place; `first_damage` counts a bar that reaches its peak for the first time.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn eval_bar(
        xi: [f64; 3],
        xj: [f64; 3],
        l0: f64,
        ea: f64,
        se: &mut f64,
        em: &mut f64,
        eps_p: f64,
        eps_r: f64,
        bar: usize,
        events: &mut Vec<BarEvent>,
        softening: law::Softening,
    ) -> [f64; 3] {
        let d = [xj[0] - xi[0], xj[1] - xi[1], xj[2] - xi[2]];
        let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let eps = (l - l0) / l0;
        let f = if eps < *em {
            let k = if eps < 0.0 { ea } else { *se };
            k * eps
        } else {
            crate::kernel::eval_slow(ea, se, em, eps_p, eps_r, eps, bar, events, softening)
        };
        let t = f / l;
        [t * d[0], t * d[1], t * d[2]]
    }

    /// Second pass: every range evaluates its own bars and advances its nodes, into
    /// `self.outs`; `SAMPLE`: with the bar sums at `x_n`.
    fn fused_pass<const SAMPLE: bool>(
        &mut self,
        s0: f64,
        s1: f64,
        early: &mut dyn FnMut(&EarlyNodes<'_>),
    ) {
        let crossing_bars = &self.crossing_bars;
        let crossing_state = &self.crossing_state;
        let parts = self.partition.clone();
        let c = 0.5 * self.model.damping * self.dt;
        let compact = if self.compacts() {
            self.kinds.as_ref().and_then(|k| k.as_ref())
        } else {
            None
        };
        let ctx = crate::kernel::Ctx {
            kernel: self.kernel,
            ca: 1.0 - c,
            cb: 1.0 / (1.0 + c),
            dt: self.dt,
            s0,
            s1,
            m: &self.model,
            x: &self.x,
            bar_start: &self.bar_start,
            dt_over_m: &self.dt_over_m,
            node_constraint: &self.node_constraint,
            constraints: &self.loading.constraints,
            eps_p_min: self.eps_p_min,
            reach: self.reach,
            bar_base: self.bar_base,
            prefetch: self.prefetches(),
            kinds: compact.map(|k| &k.0),
            nodes: compact.map(|k| &k.1),
        };
        let bar_start = &self.bar_start;
        let (own_lo, hb) = (self.own.0, self.halo_bars);
        let halo_state: (&[f64], &[f64]);
        let mut outs = std::mem::take(&mut self.outs);
        outs.resize_with(parts.len(), RangeOut::default);
        // Disjoint mutable pieces per range.
        let mut pieces = Vec::with_capacity(parts.len());
        {
            let mut xn = &mut self.x_next[own_lo..];
            let mut v = &mut self.v[own_lo..];
            let mut rings = self.rings.iter_mut();
            let (halo_se, own_se) = self.secant.split_at_mut(hb);
            let (halo_em, own_em) = self.eps_max.split_at_mut(hb);
            halo_state = (&*halo_se, &*halo_em);
            let mut se = own_se;
            let mut em = own_em;
            let mut own = &mut self.own_state[hb..];
            // The model's index of the next range's first bar.
            let mut bar_lo = hb;
            for &(lo, hi) in &parts {
                let nn = hi - lo;
                let nb = (bar_start[hi] - bar_start[lo]) as usize;
                debug_assert_eq!(bar_lo, bar_start[lo] as usize);
                let (a, r) = std::mem::take(&mut xn).split_at_mut(nn);
                xn = r;
                let (b, r) = std::mem::take(&mut v).split_at_mut(nn);
                v = r;
                let (d, r) = std::mem::take(&mut se).split_at_mut(nb);
                se = r;
                let (e, r) = std::mem::take(&mut em).split_at_mut(nb);
                em = r;
                let (o, r) = std::mem::take(&mut own).split_at_mut(nb);
                own = r;
                pieces.push(crate::kernel::Piece {
                    lo,
                    hi,
                    xn: a,
                    v: b,
                    f: crate::kernel::Ring::new(SumLine::sums_mut(
                        rings.next().expect("a ring per range"),
                    )),
                    se: d,
                    em: e,
                    own: o,
                    bar_lo,
                    groups: &self.own_groups,
                });
                bar_lo += nb;
            }
        }
        let ctx = &ctx;
        let run = |k: usize, piece: &mut crate::kernel::Piece<'_>, out: &mut RangeOut| {
            // Every ring slot is zero: each node's sum was reset when it advanced
            // (`kernel::advance`). The nodes pending while the earlier ranges' bars add
            // to this one, or while the scalar kernel takes any node's bars, are at most
            // the reach's: one slot each.
            if piece.hi > piece.lo {
                piece
                    .f
                    .check(piece.lo, (piece.lo + ctx.reach).min(piece.hi - 1));
            }
            // The forces of earlier ranges' bars on this range's nodes, in bar order,
            // from the states those bars had before the step.
            let m = ctx.m;
            // Their events belong to the range that owns them.
            let mut unused = Vec::new();
            // A part's halo bars first (the lowest bar indices), from their states
            // before the step (`follow_halo_bars` updates them after the pass); then the
            // earlier ranges' crossing bars, from the copies of their states, list by list
            // (a vector kernel takes a list four bars at a time, the same operations lane
            // by lane: `kernel::crossing`).
            let halo = (halo_state.0.iter().zip(halo_state.1))
                .enumerate()
                .map(|(b, (&se, &em))| (b, (se, em)));
            let mut scalar =
                |piece: &mut crate::kernel::Piece<'_>,
                 bars: &mut dyn Iterator<Item = (usize, (f64, f64))>| {
                    for (b, (se0, em0)) in bars {
                        let [i, j] = m.ends[b];
                        let j = j as usize;
                        if (piece.lo..piece.hi).contains(&j) {
                            let (mut se, mut em) = (se0, em0);
                            let fb = Self::eval_bar(
                                ctx.x[i as usize],
                                ctx.x[j],
                                m.l0(b),
                                m.ea(b),
                                &mut se,
                                &mut em,
                                m.eps_p(b),
                                m.eps_r(b),
                                b,
                                &mut unused,
                                m.softening,
                            );
                            let fj = piece.f.get_mut(j);
                            fj[0] -= fb[0];
                            fj[1] -= fb[1];
                            fj[2] -= fb[2];
                        }
                    }
                };
            scalar(piece, &mut halo.into_iter());
            for (list, held) in crossing_bars[..k].iter().zip(&crossing_state[..k]) {
                if !crate::kernel::crossing(ctx, piece, list, held) {
                    let mut held = held.iter().peekable();
                    scalar(
                        piece,
                        &mut list.bars.iter().enumerate().map(|(k, &b)| {
                            let b = b as usize;
                            match held.next_if(|h| h.at as usize == k) {
                                Some(h) => (b, (h.secant, h.eps_max)),
                                None => (b, (m.ea(b), m.eps_p(b))),
                            }
                        }),
                    );
                }
            }
            crate::kernel::range_kernel_dispatch::<SAMPLE>(ctx, piece, out)
        };
        // The early ranges first (all of them when there are none), then the others: the
        // ranges are independent within a pass (each reads `x` and the states before the
        // step, and writes its own nodes and bars), so the order changes nothing.
        let mut work: Vec<(usize, crate::kernel::Piece<'_>, &mut RangeOut)> = pieces
            .into_iter()
            .zip(outs.iter_mut())
            .enumerate()
            .map(|(k, (p, o))| (k, p, o))
            .collect();
        let split = self.early_range.iter().filter(|&&e| e).count();
        let team = self.team.as_ref();
        // The ranges of `w` on the team (or on this thread alone), each taken by one thread,
        // the last first: the calling thread, which takes the first task while the team's
        // workers wake, takes the last range, and with it the most work (every range but the
        // first also evaluates the bars that reach into it from the one before), and a worker
        // the first range, which has none. A worker's range was the slower of the two in the
        // same work: `docs/performance.md`, "Where a two-thread step's time goes".
        let on_team = |w: &mut [(usize, crate::kernel::Piece<'_>, &mut RangeOut)]| {
            w.reverse();
            crate::team::for_each_mut(team, w, |_, (k, p, o)| run(*k, p, o))
        };
        if split == 0 {
            on_team(&mut work);
        } else {
            // Stable: the early ranges first, each group in node order.
            work.sort_by_key(|(k, _, _)| !self.early_range[*k]);
            let (first, rest) = work.split_at_mut(split);
            on_team(first);
            early(&EarlyNodes {
                ranges: first.iter().map(|(_, p, _)| (p.lo, &*p.xn)).collect(),
            });
            on_team(rest);
        }
        drop(work);
        self.outs = outs;
    }

    /// The bar sums by a plain second pass over the bars in bar order: elastic and fracture
    /// energy and the bar counts at the positions `x` with the current bar states (the law
    /// evaluated again on a copy of each state). After [`Solver::step`] with `sample`,
    /// `bar_sums_plain(previous_positions())` is what its report's sums add up to, in another
    /// order: kept as the reference the fused sums are tested against.
    pub fn bar_sums_plain(&self, x: &[[f64; 3]]) -> BarSums {
        let m = &self.model;
        assert_eq!(x.len(), m.node_count(), "one position per node");
        let mut s = BarSums::default();
        for b in 0..m.bar_count() {
            let [i, j] = m.ends[b];
            let l = crate::lattice::distance(x[i as usize], x[j as usize]);
            let eps = (l - m.l0(b)) / m.l0(b);
            let p = m.params(b);
            let mut st = self.bar_state(b);
            let f = law::force(&p, &mut st, eps);
            s.elastic += law::elastic(f, eps, m.l0(b));
            s.fracture += law::dissipated(&p, &st, m.l0(b));
            s.damaged += usize::from(st.is_damaged(&p));
            s.broken += usize::from(st.is_broken(&p));
        }
        s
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
            let eps = (l - m.l0(b)) / m.l0(b);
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
        self.recount();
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
            .map(|b| self.eps_max[b] >= self.model.eps_r(b))
            .collect()
    }

    /// The whole evolving state, for checkpoints.
    pub fn state(&self) -> SolverState {
        SolverState {
            step: self.step,
            x: self.x.clone(),
            v: self.v.clone(),
            secant: self.secant.clone(),
            eps_max: self.eps_max.clone(),
            work: self.assembly.work(),
            damping: self.assembly.damping(),
        }
    }

    /// Restores a state taken by [`Solver::state`] from a solver of the same model, loading and
    /// time step; the run then continues bit for bit as if it had never stopped.
    pub fn restore(&mut self, s: SolverState) -> Result<(), SolverError> {
        let (nn, nb) = (self.model.node_count(), self.model.bar_count());
        if s.x.len() != nn || s.v.len() != nn || s.secant.len() != nb || s.eps_max.len() != nb {
            return Err(SolverError::BadLoading(format!(
                "the saved state has {} nodes and {} bars, the model {nn} and {nb}",
                s.x.len(),
                s.secant.len()
            )));
        }
        self.step = s.step;
        self.x_next = s.x.clone();
        self.x = s.x;
        self.v = s.v;
        self.secant = s.secant;
        self.eps_max = s.eps_max;
        self.assembly.continue_from(s.step, s.work, s.damping);
        self.recount();
        Ok(())
    }

    /// The state of nodes `nodes` and bars `bars`, to be written in place (a whole lattice's
    /// copy filled from its parts, [`crate::part::Distributed::gather_into`]); then
    /// [`Solver::share_restored`].
    pub fn share_mut(
        &mut self,
        nodes: std::ops::Range<usize>,
        bars: std::ops::Range<usize>,
    ) -> ShareMut<'_> {
        ShareMut {
            x: &mut self.x[nodes.clone()],
            v: &mut self.v[nodes.clone()],
            previous: &mut self.x_next[nodes],
            secant: &mut self.secant[bars.clone()],
            eps_max: &mut self.eps_max[bars],
        }
    }

    /// After every node's and bar's state was written ([`Solver::share_mut`]): the step, the
    /// work and damping so far, and the damage counts from the bars' states.
    pub fn share_restored(&mut self, step: u64, work: f64, damping: f64) {
        self.step = step;
        self.assembly.continue_from(step, work, damping);
        self.recount();
    }

    /// Replaces the current positions `x_n` (for initial conditions and restarts).
    pub fn set_positions(&mut self, x: Vec<[f64; 3]>) {
        assert_eq!(x.len(), self.x.len(), "one position per node");
        self.x = x;
    }

    /// Overwrites bar `b`'s state (its damaged and broken counts follow): a test that needs a
    /// given state, or a whole lattice's copy kept current from its parts' events.
    pub fn set_bar_state(&mut self, b: usize, s: BarState) {
        let p = self.model.params(b);
        let was = (
            self.bar_state(b).is_damaged(&p),
            self.bar_state(b).is_broken(&p),
        );
        self.secant[b] = s.secant;
        self.eps_max[b] = s.eps_max;
        self.own_state[b] = u8::from(!self.has_undamaged_state(b));
        if self.own_state[b] != 0 {
            *self.own_groups[b / crate::kernel::OWN_GROUP].get_mut() = 1;
        }
        let now = (s.is_damaged(&p), s.is_broken(&p));
        if now.0 != was.0 {
            let k = self.damaged.partition_point(|&d| (d as usize) < b);
            if now.0 {
                self.damaged.insert(k, b as u32);
            } else {
                self.damaged.remove(k);
            }
        }
        self.broken = self.broken + usize::from(now.1) - usize::from(was.1);
    }
}
