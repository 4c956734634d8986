//! The fused bar-and-node kernel of [`crate::solver::Solver::step`] for one node range.
//!
//! Contract (tested against [`crate::solver::Solver::step_plain`] bit for bit): for each node
//! `i` of the range in increasing order, the bars whose first end is `i` are evaluated with the
//! law of [`crate::law`] at the positions `x_n`; each bar's force vector `t d` (`d = x_j - x_i`,
//! `t = F / l`) is added to node `i` and subtracted from node `j` (when `j` is in the range),
//! every node summing its contributions in increasing bar order; as soon as a node has all its
//! forces it is advanced by the central-difference update. Only IEEE-exact operations in a fixed
//! order: no fused multiply-add, no reassociation.

use crate::kinds::{KIND_BARS, NodeClasses, NodeKinds};
use crate::law::{self, BarParams, BarState};
use crate::model::Model;
use crate::solver::{BarEvent, BarEventKind, Constraint, ForceSum, NODE_BLOCK, NONE, RangeOut};
use std::sync::atomic::{AtomicU8, Ordering};

/// Which implementation of the fused kernel a [`crate::solver::Solver`] runs. All of them give
/// the same bits (the same IEEE operations in the same order); they differ in speed only.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Kernel {
    /// The fastest one the CPU supports: AVX-512, else AVX2, else the batched scalar kernel.
    /// The default.
    #[default]
    Auto,
    /// The batched scalar kernel (any CPU).
    Scalar,
    /// The explicit AVX2 kernel (x86-64 with AVX2).
    Avx2,
    /// The AVX2 kernel compiled for AVX-512F and AVX-512VL (x86-64 with AVX2, AVX-512F and
    /// AVX-512VL).
    Avx512,
}

/// A kernel name that [`Kernel::from_str`](std::str::FromStr::from_str) does not know, or a
/// kernel the CPU cannot run.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum KernelError {
    /// Not one of the names of [`Kernel::name`].
    #[error("unknown kernel {0:?}: expected one of auto, scalar, avx2, avx512")]
    Unknown(String),
    /// The CPU lacks the instructions of this kernel.
    #[error("the {} kernel is not supported by this CPU", .0.name())]
    Unsupported(Kernel),
}

impl Kernel {
    /// Every kernel, `Auto` first.
    pub const ALL: [Kernel; 4] = [Kernel::Auto, Kernel::Scalar, Kernel::Avx2, Kernel::Avx512];

    /// The name parsed by [`Kernel::from_str`](std::str::FromStr::from_str): `auto`,
    /// `scalar`, `avx2`, `avx512`.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Auto => "auto",
            Kernel::Scalar => "scalar",
            Kernel::Avx2 => "avx2",
            Kernel::Avx512 => "avx512",
        }
    }

    /// Whether this CPU can run the kernel (`Auto` and `Scalar` always).
    pub fn is_supported(self) -> bool {
        match self {
            Kernel::Auto | Kernel::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => {
                std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512vl")
                    && std::arch::is_x86_feature_detected!("avx2")
            }
            #[cfg(not(target_arch = "x86_64"))]
            Kernel::Avx2 | Kernel::Avx512 => false,
        }
    }

    /// The kernels this CPU can run, in the order of [`Kernel::ALL`] (`Auto` first).
    pub fn supported() -> Vec<Kernel> {
        Kernel::ALL
            .into_iter()
            .filter(|k| k.is_supported())
            .collect()
    }

    /// The kernel that runs: `Auto` resolved to the fastest supported one, any other kernel
    /// itself.
    pub fn resolve(self) -> Kernel {
        match self {
            Kernel::Auto => {
                if Kernel::Avx512.is_supported() {
                    Kernel::Avx512
                } else if Kernel::Avx2.is_supported() {
                    Kernel::Avx2
                } else {
                    Kernel::Scalar
                }
            }
            k => k,
        }
    }
}

impl std::fmt::Display for Kernel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Kernel {
    type Err = KernelError;
    /// One of the names of [`Kernel::name`], in any case.
    fn from_str(s: &str) -> Result<Kernel, KernelError> {
        Kernel::ALL
            .into_iter()
            .find(|k| k.name().eq_ignore_ascii_case(s.trim()))
            .ok_or_else(|| KernelError::Unknown(s.to_string()))
    }
}

/// The law's softening branch (`eps >= eps_max`) for bar `bar`, with its state updated in
/// place; a bar that reaches its peak or breaks in this evaluation is added to `events`.
#[inline(never)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn eval_slow(
    ea: f64,
    se: &mut f64,
    em: &mut f64,
    eps_p: f64,
    eps_r: f64,
    eps: f64,
    bar: usize,
    events: &mut Vec<BarEvent>,
    softening: law::Softening,
) -> f64 {
    let p = BarParams {
        ea,
        eps_p,
        eps_r,
        softening,
    };
    let mut s = BarState {
        secant: *se,
        eps_max: *em,
    };
    let intact = !s.is_damaged(&p);
    let unbroken = !s.is_broken(&p);
    let f = law::soften(&p, &mut s, eps);
    *se = s.secant;
    *em = s.eps_max;
    // The same tests as `BarState::is_damaged` and `BarState::is_broken`, before and after.
    if intact && s.eps_max > p.eps_p {
        events.push(BarEvent {
            bar: bar as u32,
            kind: BarEventKind::Peak,
        });
    }
    if unbroken && s.eps_max >= p.eps_r {
        events.push(BarEvent {
            bar: bar as u32,
            kind: BarEventKind::Break,
        });
    }
    f
}

/// Lanes of the sample's elastic energy: a node block's bar terms (`law::elastic` of each
/// bar's force and strain, as the pass computes them) are summed in [`LANES`] partial sums,
/// lane `r` taking the bars whose model index is `r` modulo [`LANES`], each in bar order, and
/// the block's sum is `((s_0 + s_1) + s_2) + s_3`. The order depends on the bars' indices
/// only, not on the thread count or on where a thread's range starts; the vector kernels keep
/// the lanes in registers (no serial chain of additions through every bar).
pub(crate) const LANES: usize = 4;

/// `((s_0 + s_1) + s_2) + s_3` of the lanes of one sum.
#[inline(always)]
pub(crate) fn lane_total(s: &[f64; LANES]) -> f64 {
    ((s[0] + s[1]) + s[2]) + s[3]
}

/// The elastic energy of the node block being walked on a sampled step: the bars whose first
/// end is in the block, in the lanes of [`LANES`], from 0. Ranges are whole node blocks, so
/// these sums, and so the step's total (the blocks in order), are the same on any thread
/// count.
#[derive(Clone, Copy)]
pub(crate) struct BlockEnergy {
    lo: usize,
    block: usize,
    end: usize,
    lanes: [f64; LANES],
}

impl BlockEnergy {
    /// Before the first bar of the range of nodes from `lo`.
    #[inline(always)]
    pub(crate) fn new(lo: usize) -> Self {
        BlockEnergy {
            lo,
            block: 0,
            end: lo,
            lanes: [0.0; LANES],
        }
    }

    /// Moves to the block of node `i` (nodes come in increasing order), storing the sum of
    /// the block left.
    #[inline(always)]
    pub(crate) fn enter(&mut self, sums: &mut [f64], i: usize) {
        if i >= self.end {
            sums[self.block] = lane_total(&self.lanes);
            self.block = (i - self.lo) / NODE_BLOCK;
            self.end = self.lo + (self.block + 1) * NODE_BLOCK;
            self.lanes = [0.0; LANES];
        }
    }

    /// Adds the term of bar `b` of the model, whose first end is in the block entered last.
    #[inline(always)]
    pub(crate) fn add(&mut self, b: usize, elastic: f64) {
        self.lanes[b % LANES] += elastic;
    }

    /// Stores the last block's sum.
    #[inline(always)]
    pub(crate) fn finish(&self, sums: &mut [f64]) {
        if let Some(s) = sums.get_mut(self.block) {
            *s = lane_total(&self.lanes);
        }
    }
}

/// Read-only data of a fused pass.
pub(crate) struct Ctx<'a> {
    pub(crate) kernel: Kernel,
    pub(crate) ca: f64,
    pub(crate) cb: f64,
    pub(crate) dt: f64,
    pub(crate) s0: f64,
    pub(crate) s1: f64,
    pub(crate) m: &'a Model,
    pub(crate) x: &'a [[f64; 3]],
    pub(crate) bar_start: &'a [u32],
    pub(crate) dt_over_m: &'a [f64],
    pub(crate) node_constraint: &'a [u32],
    pub(crate) constraints: &'a [Constraint],
    /// The smallest `eps_p` of the model's table: a strain below it is below every bar's
    /// peak strain (`Solver::eps_p_min`).
    pub(crate) eps_p_min: f64,
    /// The largest `j - i` of the model's bars (`Solver::reach`).
    pub(crate) reach: usize,
    /// What turns the model's index of a stepped bar into its index in the whole lattice
    /// (`global = local + bar_base`, wrapping; 0 for a whole lattice, `Solver::bar_base`):
    /// the energy lanes ([`LANES`]) go by the whole lattice's index, so that a part of it
    /// sums its bars as the whole does.
    pub(crate) bar_base: usize,
    /// Sweep with software prefetch ([`prefetch_wanted`]).
    pub(crate) prefetch: bool,
    /// Read the compact streams: the chunks' ends rebuilt from the nodes' kinds, the bars'
    /// entries from their 1-byte copy where the kinds hold one, else from the model
    /// ([`crate::kinds`]); `None`: both from the model.
    pub(crate) kinds: Option<&'a NodeKinds>,
    /// With the compact streams (`Some` where `kinds` is): the nodes' `dt / m`, masses and
    /// constraints from their classes; `None`: from the solver's arrays.
    pub(crate) nodes: Option<&'a NodeClasses>,
}

/// A bar's entry in the table of constants as a kernel reads it: `Model::class`, or its
/// 1-byte copy ([`NodeKinds::class`]).
pub(crate) trait Entry: Copy {
    /// The entry's index.
    fn at(self) -> usize;
}

impl Entry for u32 {
    #[inline(always)]
    fn at(self) -> usize {
        self as usize
    }
}

impl Entry for u8 {
    #[inline(always)]
    fn at(self) -> usize {
        self as usize
    }
}

/// Bytes a step streams per bar and per node: the bar arrays `ends`, `class` and `own_state`
/// (8 + 4 + 1), and the node arrays `x_n`, `x_{n+1}`, `v` (read and written), `dt / m`, the
/// constraints and the masses (24 + 24 + 48 + 8 + 4 + 8): the byte budget of
/// `docs/performance.md`, "What one step moves through memory".
pub const STREAM_BYTES: (usize, usize) = (13, 116);

/// Streamed arrays above which the vector kernels prefetch ([`prefetch_wanted`]).
pub(crate) const PREFETCH_ABOVE: usize = 24 << 20;

/// Whether a step over `bars` bars and `nodes` nodes is swept with software prefetch: when
/// its streamed arrays ([`STREAM_BYTES`]) exceed [`PREFETCH_ABOVE`], more than the last-level
/// cache keeps from one step to the next on the machines measured, so that they come from
/// memory. Each chunk then prefetches the bar arrays of the chunk [`PREFETCH_CHUNKS`] ahead
/// and the node arrays [`PREFETCH_NODES`] ahead of the node update and of the second ends.
/// The hardware's prefetchers stop at every 4 KiB page, which the bars' ends cross every
/// 512 bars (a chunk); from memory, a step so waited for each stream at each page. In the
/// cache, the prefetches are instructions that the step pays for and does not need
/// (`docs/performance.md`, "Prefetch"). Results do not depend on it.
pub(crate) fn prefetch_wanted(bars: usize, nodes: usize) -> bool {
    bars.saturating_mul(STREAM_BYTES.0)
        .saturating_add(nodes.saturating_mul(STREAM_BYTES.1))
        > PREFETCH_ABOVE
}

/// Chunks ahead of the sweep whose bar arrays a chunk prefetches ([`prefetch_wanted`]).
pub(crate) const PREFETCH_CHUNKS: usize = 4;

/// Nodes ahead of the node update (and of the second ends' front, for the positions) whose
/// arrays a chunk prefetches ([`prefetch_wanted`]).
pub(crate) const PREFETCH_NODES: usize = 256;

/// Entries of the table of bar constants above which its entries are read from memory
/// ([`entries_apart`]): 2^16 entries are 1 MiB of `(l0, EA)` pairs, a core's second-level
/// cache.
const PREFETCH_TABLE_ABOVE: usize = 1 << 16;

/// Whether the table of model `m` is large enough (about one entry per bar: random fields,
/// moved nodes) that its entries come from memory: a prefetching kernel ([`prefetch_wanted`])
/// then prefetches a chunk's `(l0, EA)` pairs too, and a sampled step's fracture terms the
/// damaged bars' entries.
pub(crate) fn entries_apart(m: &Model) -> bool {
    m.table.len() > PREFETCH_TABLE_ABOVE
}

/// Bars per chunk of the vector kernels: the force sums' ring is sized for it
/// ([`ring_window`]). 512 rather than 64: each chunk's three loops and node update then run
/// eight times longer between their set-ups and switches, and a step made 1.14 times the
/// bar-steps per second on one thread, 1.11 on two, at 226 k bars (`docs/performance.md`,
/// "Instructions per bar-step"); the rings (a plane of nodes and a chunk's) kept their power-of-two sizes on the
/// benchmark's boxes, and the chunk's arrays (24 KiB) stay in the L1 cache.
pub(crate) const CHUNK: usize = 512;

/// The vector kernels advance the nodes completed by a chunk in whole groups of this many
/// (four nodes' positions and velocities are three vectors); the rest wait for the next
/// chunk.
pub(crate) const NODE_GROUP: usize = 4;

/// The vector kernels' schedule: after a chunk whose last bar's first end is `last`, with
/// every node below `next` advanced, the nodes below the returned one are (`next..last` are
/// complete, and advance in whole groups of [`NODE_GROUP`]).
#[inline(always)]
pub(crate) fn advanced_after(next: usize, last: usize) -> usize {
    next + (last - next) / NODE_GROUP * NODE_GROUP
}

/// The force sums of a range's nodes while a step sweeps it: a ring of `2^k` sums, node `i`
/// in slot `i mod 2^k`. A node's sum is taken from its first contribution to its advance
/// (which reads it and resets the slot to zero); the nodes pending at once are fewer than
/// the slots ([`ring_window`]), so no two of them share one, and a slot is zero whenever no
/// pending node holds it. The sums are so never written to memory and read back: the ring
/// stays in cache (`docs/performance.md`, "What one step moves through memory").
pub(crate) struct Ring<'a> {
    sums: &'a mut [ForceSum],
    mask: usize,
}

impl<'a> Ring<'a> {
    /// Over `sums`, whose length must be a power of two (all of them zero before a step).
    pub(crate) fn new(sums: &'a mut [ForceSum]) -> Self {
        assert!(sums.len().is_power_of_two(), "ring of {} sums", sums.len());
        let mask = sums.len() - 1;
        Ring { sums, mask }
    }

    /// Checks that the nodes `from..=to`, pending at once, have a slot each: the ring was
    /// made for the kernel's schedule ([`ring_window`]), and this catches a kernel that
    /// departs from it.
    #[inline(always)]
    pub(crate) fn check(&self, from: usize, to: usize) {
        assert!(
            to < from + self.sums.len(),
            "nodes {from}..={to} pending in a ring of {}",
            self.sums.len()
        );
    }

    /// The sum of node `i`.
    #[inline(always)]
    pub(crate) fn get(&self, i: usize) -> &ForceSum {
        // SAFETY: `i & mask < sums.len()` (`mask = len - 1`, `len` a power of two, `new`).
        unsafe { self.sums.get_unchecked(i & self.mask) }
    }

    /// The sum of node `i`, to change.
    #[inline(always)]
    pub(crate) fn get_mut(&mut self, i: usize) -> &mut ForceSum {
        // SAFETY: as in `get`.
        unsafe { self.sums.get_unchecked_mut(i & self.mask) }
    }

    /// The mask of a node's slot, `i & mask`, when every slot's byte offset `(i & mask) 32`
    /// fits in 32 bits (a ring of at most `2^27` slots); else `None`.
    #[inline(always)]
    pub(crate) fn offset_mask(&self) -> Option<u32> {
        (self.sums.len() <= 1 << 27).then_some(self.mask as u32)
    }

    /// The sum at byte offset `off` of the ring: node `i`'s for `off = (i & mask) 32`.
    ///
    /// # Safety
    /// `off` must be `(i & mask) * 32` for some `i` (`mask` that of [`Ring::offset_mask`]).
    #[inline(always)]
    pub(crate) unsafe fn at_offset_mut(&mut self, off: usize) -> &mut ForceSum {
        debug_assert!(
            off.is_multiple_of(size_of::<ForceSum>()) && off / size_of::<ForceSum>() <= self.mask
        );
        // SAFETY: `off / 32 <= mask < sums.len()`, and `off` is a multiple of the element's
        // size (the caller's guarantee).
        unsafe { &mut *self.sums.as_mut_ptr().byte_add(off) }
    }
}

/// The slots a range's ring of force sums needs: the most nodes pending at once while the
/// range's bars (`ends`, sorted by first end; every second end `j` within `reach` of its
/// first end) are taken in chunks of [`CHUNK`], nodes `lo..hi`. Before chunk `c` every node
/// below `n_c` has advanced (`n_0 = lo`; after chunk `c`, whose last bar's first end is
/// `i_c`, the nodes `n_c..i_c` are complete and advanced in whole groups of [`NODE_GROUP`]:
/// `n_{c+1} = n_c + 4 floor((i_c - n_c) / 4)`), and chunk `c` adds to nodes up to
/// `min(i_c + reach, hi - 1)`: the window `n_c..=min(i_c + reach, hi - 1)`. The earlier
/// ranges' bars that reach into this one add, before its first chunk, to nodes below
/// `min(lo + reach, hi)`. A kernel that advances more often (the scalar one, node by node) has
/// fewer pending.
pub(crate) fn ring_window(ends: &[[u32; 2]], lo: usize, hi: usize, reach: usize) -> usize {
    ring_window_in_chunks(ends, lo, hi, reach, CHUNK)
}

/// [`ring_window`] for chunks of `chunk` bars.
fn ring_window_in_chunks(
    ends: &[[u32; 2]],
    lo: usize,
    hi: usize,
    reach: usize,
    chunk: usize,
) -> usize {
    let cap = |i: usize| (i + reach).min(hi.saturating_sub(1));
    let mut need = if hi > lo { cap(lo) + 1 - lo } else { 0 };
    let mut next = lo;
    for chunk in ends.chunks(chunk) {
        let last = chunk[chunk.len() - 1][0] as usize;
        need = need.max(cap(last) + 1 - next);
        next = advanced_after(next, last);
    }
    need
}

/// The mutable data of one node range.
pub(crate) struct Piece<'a> {
    pub(crate) lo: usize,
    pub(crate) hi: usize,
    pub(crate) xn: &'a mut [[f64; 3]],
    pub(crate) v: &'a mut [[f64; 3]],
    /// The force sums of the range's pending nodes.
    pub(crate) f: Ring<'a>,
    pub(crate) se: &'a mut [f64],
    pub(crate) em: &'a mut [f64],
    /// Per bar: 0 while its secant and largest strain are, bit for bit, its entry's undamaged
    /// `EA` and `eps_p` (the vector kernels then take those from the table and do not read
    /// `se` and `em`), 1 once they may differ (`Solver::own_state`).
    pub(crate) own: &'a mut [u8],
    /// The model's index of the range's first bar (`own[0]`).
    pub(crate) bar_lo: usize,
    /// The model's bars in groups of [`OWN_GROUP`] by index: 0 while every bar of the group
    /// has its flag `own` at 0, 1 once one may not (`Solver::own_groups`; shared by the
    /// ranges, whose groups may overlap at their ends). The vector kernels do not read the
    /// flags of a chunk whose groups are all 0.
    pub(crate) groups: &'a [AtomicU8],
}

/// Bars per group of [`Piece::groups`]: a chunk's ([`CHUNK`]) bars lie in at most two.
pub(crate) const OWN_GROUP: usize = 512;

/// Whether every bar of the model's indices `a..b` is known to hold its undamaged state (its
/// flag `own` 0): their groups are all 0.
#[inline(always)]
pub(crate) fn groups_undamaged(groups: &[AtomicU8], a: usize, b: usize) -> bool {
    b <= a
        || groups[a / OWN_GROUP..=(b - 1) / OWN_GROUP]
            .iter()
            .all(|g| g.load(Ordering::Relaxed) == 0)
}

/// Whether a bar's secant `se` and largest strain `em` are, bit for bit, the undamaged state
/// of its entry (`ea`, `eps_p`).
#[inline(always)]
pub(crate) fn is_undamaged_state(se: f64, em: f64, ea: f64, eps_p: f64) -> bool {
    se.to_bits() == ea.to_bits() && em.to_bits() == eps_p.to_bits()
}

/// Marks bar `r` of a piece as holding its own state once it differs from the undamaged one
/// (`ea`, `eps_p`), after its law's softening branch ran.
#[inline(always)]
pub(crate) fn note_own_state(p: &mut Piece, r: usize, ea: f64, eps_p: f64) {
    if !is_undamaged_state(p.se[r], p.em[r], ea, eps_p) {
        p.own[r] = 1;
        p.groups[(p.bar_lo + r) / OWN_GROUP].store(1, Ordering::Relaxed);
    }
}

/// Bars per batch of the fused kernel: the square roots and divisions of a batch are
/// independent, so the compiler issues them as vector instructions (exactly rounded, the same
/// bits as one at a time).
const BATCH: usize = 8;

/// Runs the kernel `ctx.kernel` (resolved: `Auto` is the fastest the CPU supports) on one
/// range, into `out` (emptied first); `SAMPLE`: with the bar sums. A kernel the CPU lacks
/// cannot be chosen ([`crate::solver::Solver::set_kernel`] refuses it); should one get here,
/// the support is checked again and it panics.
pub(crate) fn range_kernel_dispatch<const SAMPLE: bool>(
    ctx: &Ctx,
    p: &mut Piece,
    out: &mut RangeOut,
) {
    out.reset((p.hi - p.lo).div_ceil(NODE_BLOCK), SAMPLE);
    match ctx.kernel.resolve() {
        Kernel::Auto | Kernel::Scalar => range_kernel::<SAMPLE>(ctx, p, out),
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512 => {
            assert!(Kernel::Avx512.is_supported(), "AVX-512 kernel on this CPU");
            // SAFETY: the CPU supports AVX2, AVX-512F and AVX-512VL, checked just above.
            unsafe { simd::range_kernel_avx512::<SAMPLE>(ctx, p, out) }
        }
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2 => {
            assert!(Kernel::Avx2.is_supported(), "AVX2 kernel on this CPU");
            // SAFETY: the CPU supports AVX2, checked just above.
            unsafe { simd::range_kernel_avx2::<SAMPLE>(ctx, p, out) }
        }
        #[cfg(not(target_arch = "x86_64"))]
        k @ (Kernel::Avx2 | Kernel::Avx512) => {
            panic!("the {k} kernel on a CPU that is not x86-64")
        }
    }
}

/// A range's bars whose second end lies in a later range, in bar order: their indices in the
/// model, and copies of their ends and entries side by side (read by the later range, which
/// evaluates them for their second ends: [`crossing`]).
#[derive(Clone, Debug, Default)]
pub(crate) struct CrossingBars {
    pub(crate) bars: Vec<u32>,
    pub(crate) ends: Vec<[u32; 2]>,
    pub(crate) class: Vec<u32>,
}

/// The state before a step of a bar of a list (a range's crossing bars) that holds a state
/// of its own (`Piece::own`): its position in the list, its secant and its largest strain.
#[derive(Clone, Copy, Debug)]
pub(crate) struct HeldState {
    pub(crate) at: u32,
    pub(crate) secant: f64,
    pub(crate) eps_max: f64,
}

/// The forces of the bars `list` (bars of earlier ranges that reach into `p`'s range, in bar
/// order) subtracted from their second ends' sums where those ends are in the range, each
/// bar's law evaluated on a copy of its state before the step (its own range updates the
/// state): `held`'s for the bars listed there (in list order), its entry's undamaged `EA`
/// and `eps_p` for every other. The plain step's operations for each bar. `true` where a
/// vector kernel did it; `false`: the caller evaluates them with the scalar law.
pub(crate) fn crossing(ctx: &Ctx, p: &mut Piece, list: &CrossingBars, held: &[HeldState]) -> bool {
    match ctx.kernel.resolve() {
        #[cfg(target_arch = "x86_64")]
        k @ (Kernel::Avx2 | Kernel::Avx512) if !list.bars.is_empty() => {
            assert!(k.is_supported(), "the {k} kernel on this CPU");
            // SAFETY: the CPU supports AVX2 (AVX-512 implies it), checked just above.
            unsafe { simd::crossing(ctx, p, list, held) };
            true
        }
        _ => false,
    }
}

/// Evaluates the bars of a range in batches, adding their forces to both ends in bar order,
/// and advances every node as soon as its last bar is in; `SAMPLE`: sums each bar's elastic
/// energy per node block ([`BlockEnergy`]).
#[inline(always)]
fn range_kernel<const SAMPLE: bool>(ctx: &Ctx, p: &mut Piece, out: &mut RangeOut) {
    let m = ctx.m;
    let (lo, hi) = (p.lo, p.hi);
    let mut energy = BlockEnergy::new(lo);
    let b_lo = ctx.bar_start[lo] as usize;
    let b_hi = ctx.bar_start[hi] as usize;
    let ends = &m.ends[b_lo..b_hi];
    let cls = &m.class[b_lo..b_hi];
    let table = &m.table;
    let x = ctx.x;
    let mut next_node = lo;
    let mut cur = usize::MAX;
    let mut acc: ForceSum = [0.0; 4];
    let nbars = b_hi - b_lo;
    let mut k0 = 0;
    while k0 < nbars || next_node < hi {
        let n = BATCH.min(nbars - k0);
        let mut d = [[0.0f64; 3]; BATCH];
        let mut l2 = [1.0f64; BATCH];
        let mut l0b = [1.0f64; BATCH];
        for k in 0..n {
            let [i, j] = ends[k0 + k];
            let (xi, xj) = (x[i as usize], x[j as usize]);
            d[k] = [xj[0] - xi[0], xj[1] - xi[1], xj[2] - xi[2]];
            l2[k] = d[k][0] * d[k][0] + d[k][1] * d[k][1] + d[k][2] * d[k][2];
            l0b[k] = table.l0(cls[k0 + k] as usize);
        }
        let mut l = [0.0f64; BATCH];
        let mut eps = [0.0f64; BATCH];
        for k in 0..BATCH {
            l[k] = l2[k].sqrt();
            eps[k] = (l[k] - l0b[k]) / l0b[k];
        }
        // The law's fast path (`eps < eps_max`: elastic, unloading or compression) for the
        // whole batch without branches; the softening branch only where it applies.
        let mut force = [0.0f64; BATCH];
        let mut slow = false;
        if n == BATCH && p.own[k0..k0 + BATCH].iter().all(|&o| o == 0) {
            // Undamaged bars: the secant is EA and eps_max is eps_p, bit for bit.
            let cls = &cls[k0..k0 + BATCH];
            for k in 0..BATCH {
                let e = eps[k];
                let c = cls[k] as usize;
                force[k] = table.ea(c) * e;
                slow |= e >= table.eps_p[c];
            }
        } else if n == BATCH {
            let se = &p.se[k0..k0 + BATCH];
            let em = &p.em[k0..k0 + BATCH];
            let cls = &cls[k0..k0 + BATCH];
            for k in 0..BATCH {
                let e = eps[k];
                let kk = if e < 0.0 {
                    table.ea(cls[k] as usize)
                } else {
                    se[k]
                };
                force[k] = kk * e;
                slow |= e >= em[k];
            }
        } else {
            slow = true;
        }
        if slow {
            for k in 0..n {
                let kb = k0 + k;
                let e = eps[k];
                let c = cls[kb] as usize;
                force[k] = if e < p.em[kb] {
                    let kk = if e < 0.0 { table.ea(c) } else { p.se[kb] };
                    kk * e
                } else {
                    let f = eval_slow(
                        table.ea(c),
                        &mut p.se[kb],
                        &mut p.em[kb],
                        table.eps_p[c],
                        table.eps_r[c],
                        e,
                        b_lo + kb,
                        &mut out.events,
                        m.softening,
                    );
                    note_own_state(p, kb, table.ea(c), table.eps_p[c]);
                    f
                };
            }
        }
        let mut el = [0.0f64; BATCH];
        if SAMPLE {
            for k in 0..n {
                el[k] = law::elastic(force[k], eps[k], l0b[k]);
            }
        }
        let mut t = [0.0f64; BATCH];
        for k in 0..BATCH {
            t[k] = force[k] / l[k];
        }
        for k in 0..n {
            let [i, j] = ends[k0 + k];
            let (i, j) = (i as usize, j as usize);
            let fb = [t[k] * d[k][0], t[k] * d[k][1], t[k] * d[k][2]];
            if i != cur {
                // The bars of `cur` are all in: advance it, then the nodes up to `i`, which
                // have no bars of their own left (their forces are complete).
                if cur != usize::MAX {
                    *p.f.get_mut(cur) = acc;
                    advance(ctx, p, cur, acc, out);
                    next_node = cur + 1;
                }
                while next_node < i {
                    let fi = *p.f.get(next_node);
                    advance(ctx, p, next_node, fi, out);
                    next_node += 1;
                }
                cur = i;
                acc = *p.f.get(i);
            }
            if SAMPLE {
                energy.enter(&mut out.energy, i);
                energy.add((b_lo + k0 + k).wrapping_add(ctx.bar_base), el[k]);
            }
            acc[0] += fb[0];
            acc[1] += fb[1];
            acc[2] += fb[2];
            if j < hi {
                let fj = p.f.get_mut(j);
                fj[0] -= fb[0];
                fj[1] -= fb[1];
                fj[2] -= fb[2];
            }
        }
        k0 += n;
        if k0 >= nbars {
            if cur != usize::MAX {
                *p.f.get_mut(cur) = acc;
                advance(ctx, p, cur, acc, out);
                next_node = cur + 1;
                cur = usize::MAX;
            }
            while next_node < hi {
                let fi = *p.f.get(next_node);
                advance(ctx, p, next_node, fi, out);
                next_node += 1;
            }
        }
    }
    if SAMPLE {
        energy.finish(&mut out.energy);
    }
}

/// Advances node `i` (all of its bar forces are in `p.f`), and resets its force sum to zero
/// (its ring slot's next node starts from it); a constrained node's sum goes to `out.held`
/// for the reactions.
#[inline(always)]
fn advance(ctx: &Ctx, p: &mut Piece, i: usize, fi: ForceSum, out: &mut RangeOut) {
    let k = i - p.lo;
    let (vi, xo, f) = (&mut p.v[k], &mut p.xn[k], p.f.get_mut(i));
    out.kinetic[k / NODE_BLOCK] += advance_node(ctx, i, fi, vi, xo, f, &mut out.held);
}

/// [`advance`] of node `i` with velocity `vi`, new position `xo` and force sum `f` (`fi` its
/// value; `f` reset to zero, and a constrained node's `(constraint, fi)` pushed to `held`):
/// returns the term its block's kinetic-energy sum takes, `m_i ((vm_x^2 + vm_y^2) +
/// vm_z^2)` over its free axes, `vm` the mean of the old and new velocities.
#[inline(always)]
fn advance_node(
    ctx: &Ctx,
    i: usize,
    fi: ForceSum,
    vi: &mut [f64; 3],
    xo: &mut [f64; 3],
    f: &mut ForceSum,
    held: &mut Vec<(u32, ForceSum)>,
) -> f64 {
    let xi = ctx.x[i];
    let h = ctx.dt_over_m[i];
    let ci = ctx.node_constraint[i];
    let (ca, cb, dt) = (ctx.ca, ctx.cb, ctx.dt);
    let mut e = 0.0;
    *f = [0.0; 4];
    if ci == NONE {
        for ax in 0..3 {
            let vo = vi[ax];
            let vn = (ca * vo + h * fi[ax]) * cb;
            let vm = 0.5 * (vo + vn);
            e += vm * vm;
            vi[ax] = vn;
            xo[ax] = xi[ax] + dt * vn;
        }
    } else {
        // Lane 3 of a vector kernel's sum is not a coordinate (`simd::batches`): the
        // reactions' sums carry 0 there.
        held.push((ci, [fi[0], fi[1], fi[2], 0.0]));
        let cons = &ctx.constraints[ci as usize];
        for ax in 0..3 {
            if cons.mask & (1 << ax) == 0 {
                let vo = vi[ax];
                let vn = (ca * vo + h * fi[ax]) * cb;
                let vm = 0.5 * (vo + vn);
                e += vm * vm;
                vi[ax] = vn;
                xo[ax] = xi[ax] + dt * vn;
            } else {
                let u1 = cons.amplitude[ax] * ctx.s1;
                xo[ax] = ctx.m.positions[i][ax] + u1;
                vi[ax] = (u1 - cons.amplitude[ax] * ctx.s0) / dt;
            }
        }
    }
    ctx.m.mass[i] * e
}

/// The explicit AVX2 kernel: the same operations in the same order as [`range_kernel`].
///
/// The bars are taken in chunks of [`CHUNK`], four per batch in vector registers, each
/// chunk in three loops over its batches and then the node update: (A1) the difference
/// vectors and lengths, (A2) strain and law, (B) `t = F / l`, `t d` and the sums into both
/// ends in bar order; (C) the advance of the nodes whose forces are then complete. No loop
/// carries a dependency from one batch to the next except B's sum of the current first end,
/// so the position loads, square roots and divisions of many batches overlap. (One loop doing
/// all of a batch at once has fewer instructions but was slower at 1.8 M bars: its chain of
/// square root and two divisions per batch leaves fewer loads in flight.) A chunk whose
/// second ends are all in the range and below the last node (its last first end more than the
/// model's reach below both) sums without a range test and loads every position with one
/// 32-byte load without testing the ends against the array's end.
///
/// A bar's difference vector `d` lives in one register as `(dx, dy, dz, 0)`; the four of a
/// batch are transposed for the length, strain, law and `t = F / l` (lane-wise, exactly
/// rounded, no fused multiply-add), and the force vector is `t d` with `t` broadcast, which
/// the node sums take as one vector addition (three lane-wise IEEE additions).
#[cfg(target_arch = "x86_64")]
mod simd {
    use super::{
        BarEvent, CHUNK, Ctx, Entry, KIND_BARS, LANES, NODE_GROUP, NodeClasses, NodeKinds,
        PREFETCH_CHUNKS, PREFETCH_NODES, Piece, advanced_after, entries_apart, eval_slow,
        groups_undamaged, lane_total, note_own_state,
    };
    use crate::kinds::CONSTRAINED;
    use crate::solver::{ForceSum, NODE_BLOCK, NONE, RangeOut};
    use std::arch::x86_64::*;
    use std::mem::MaybeUninit;

    /// Bars per batch (one 256-bit register of lengths).
    const B4: usize = 4;
    // [`four_free`] takes a group of nodes as four lanes.
    const _: () = assert!(NODE_GROUP == B4);

    /// `(a\[0\], a\[1\], a\[2\], 0)`.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn load3(a: &[f64; 3]) -> __m256d {
        // SAFETY: `a` is 24 readable bytes: 16 at `a[0]` and 8 at `a[2]`.
        unsafe {
            let lo = _mm_loadu_pd(a.as_ptr());
            let hi = _mm_load_sd(a.as_ptr().add(2));
            _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(lo), hi)
        }
    }

    /// Stores lanes 0..3 of `v` to `a` (as 16 + 8 bytes, like [`load3`], so
    /// loads are forwarded from earlier stores).
    #[inline]
    #[target_feature(enable = "avx2")]
    fn store3(a: &mut [f64; 3], v: __m256d) {
        // SAFETY: `a` is 24 writable bytes: 16 at `a[0]` and 8 at `a[2]`.
        unsafe {
            _mm_storeu_pd(a.as_mut_ptr(), _mm256_castpd256_pd128(v));
            _mm_store_sd(a.as_mut_ptr().add(2), _mm256_extractf128_pd::<1>(v));
        }
    }

    /// A node's force sum as one vector.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn load_sum(a: &ForceSum) -> __m256d {
        // SAFETY: `a` is 32 readable bytes.
        unsafe { _mm256_loadu_pd(a.as_ptr()) }
    }

    #[inline]
    #[target_feature(enable = "avx2")]
    fn store_sum(a: &mut ForceSum, v: __m256d) {
        // SAFETY: `a` is 32 writable bytes.
        unsafe { _mm256_storeu_pd(a.as_mut_ptr(), v) }
    }

    #[inline]
    #[target_feature(enable = "avx2")]
    fn load4(a: &[f64]) -> __m256d {
        let a: &[f64; B4] = a.try_into().unwrap();
        // SAFETY: `a` is 32 readable bytes.
        unsafe { _mm256_loadu_pd(a.as_ptr()) }
    }

    /// `(table[c[0]], .., table[c[3]])` for the classes `c` of four bars.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn gather4<C: Entry>(table: &[f64], c: &[C]) -> __m256d {
        let c: &[C; B4] = c.try_into().unwrap();
        debug_assert!(c.iter().all(|&k| k.at() < table.len()));
        // SAFETY: `c` is 16 readable bytes; every class indexes the table (a model's classes
        // are entries of its table, `Model::classes`), so the four loads are in bounds.
        // Four scalar loads rather than `vgatherdpd`: the same values, and much faster on
        // CPUs where the gather instruction is slow (seen here: 25 cycles per four-element
        // gather against 3 for the loads).
        unsafe {
            let t = table.as_ptr();
            _mm256_set_pd(
                *t.add(c[3].at()),
                *t.add(c[2].at()),
                *t.add(c[1].at()),
                *t.add(c[0].at()),
            )
        }
    }

    /// The squared lengths of four bars from their difference vectors `(x, y, z, *)`, one
    /// lane per bar: `(dx dx + dy dy) + dz dz`, as the plain step sums them.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn squared_lengths(dv: [__m256d; B4]) -> __m256d {
        // Transpose: t0 = (x0 x1 z0 z1), t1 = (y0 y1 * *), t2 and t3 likewise.
        let t0 = _mm256_unpacklo_pd(dv[0], dv[1]);
        let t1 = _mm256_unpackhi_pd(dv[0], dv[1]);
        let t2 = _mm256_unpacklo_pd(dv[2], dv[3]);
        let t3 = _mm256_unpackhi_pd(dv[2], dv[3]);
        let dx = _mm256_permute2f128_pd::<0x20>(t0, t2);
        let dz = _mm256_permute2f128_pd::<0x31>(t0, t2);
        let dy = _mm256_permute2f128_pd::<0x20>(t1, t3);
        _mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
            _mm256_mul_pd(dz, dz),
        )
    }

    /// The 8 bytes of a bar's two ends, as they lie in memory.
    #[inline(always)]
    fn ends_bytes(e: &[u32; 2]) -> [u8; 8] {
        // SAFETY: `[u32; 2]` is 8 initialised bytes.
        unsafe { std::mem::transmute::<[u32; 2], [u8; 8]>(*e) }
    }

    /// `((a[c0], .., a[c3]), (b[c0], .., b[c3]))` for the entries `c` of four bars or nodes,
    /// from the pairs `(a, b)` of a table (a bar entry's `(l0, EA)`, a node class's
    /// `(dt / m, m)`): one 16-byte load per entry.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn gather_pairs<C: Entry>(pairs: &[[f64; 2]], c: &[C]) -> (__m256d, __m256d) {
        let c: &[C; B4] = c.try_into().unwrap();
        debug_assert!(c.iter().all(|&k| k.at() < pairs.len()));
        // SAFETY: `c` is 16 readable bytes; every class indexes the table (a model's classes
        // are entries of its table, `Model::classes`), so the four loads are in bounds.
        unsafe {
            let t = pairs.as_ptr();
            let q = |k: usize| _mm_loadu_pd(t.add(c[k].at()).cast());
            // (l0_0 ea_0 l0_2 ea_2) and (l0_1 ea_1 l0_3 ea_3).
            let a = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(q(0)), q(2));
            let b = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(q(1)), q(3));
            (_mm256_unpacklo_pd(a, b), _mm256_unpackhi_pd(a, b))
        }
    }

    /// Position of node `n` as `(x, y, z, *)` from the flattened positions: one 32-byte load
    /// reaching into the next node where there is one (lane 3 is never used), else three.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn load_pos(flat: &[f64], n: usize) -> __m256d {
        match flat.get(3 * n..3 * n + 4) {
            // SAFETY: the slice has 4 elements, 32 readable bytes.
            Some(s) => unsafe { _mm256_loadu_pd(s.as_ptr()) },
            None => {
                let s = &flat[3 * n..3 * n + 3];
                _mm256_set_pd(0.0, s[2], s[1], s[0])
            }
        }
    }

    /// Advances nodes `from..to`, whose forces are complete in `p.f`: [`advance_range`] with
    /// the nodes' classes where the step reads them (`ctx.nodes`), else without.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn advance_nodes(ctx: &Ctx, p: &mut Piece, out: &mut RangeOut, from: usize, to: usize) {
        match ctx.nodes {
            Some(_) => advance_range::<true>(ctx, p, out, from, to),
            None => advance_range::<false>(ctx, p, out, from, to),
        }
    }

    /// Advances nodes `from..to`, whose forces are complete in `p.f`: [`advance`] with the
    /// same operations lane by lane; with `CLASSES`, the `dt / m`, masses and constraints of
    /// groups of four from the nodes' classes (`ctx.nodes`).
    #[target_feature(enable = "avx2")]
    fn advance_range<const CLASSES: bool>(
        ctx: &Ctx,
        p: &mut Piece,
        out: &mut RangeOut,
        from: usize,
        to: usize,
    ) {
        let n = ctx.x.len();
        // Every node of `from..to` has its entry in each node array: checked once here, so
        // that the loops below (and `four_free`) index without a check per node.
        assert!(
            p.lo <= from
                && to <= p.hi
                && p.hi <= n
                && ctx.dt_over_m.len() == n
                && ctx.node_constraint.len() == n
                && ctx.m.mass.len() == n
                && p.v.len() >= p.hi - p.lo
                && p.xn.len() >= p.hi - p.lo
        );
        // The nodes' classes, where the compact streams hold them: the same `dt / m` and masses
        // from one byte per node.
        let nodes = if CLASSES { ctx.nodes } else { None };
        assert!(nodes.is_none_or(|nc| nc.class.len() == n));
        let lc = UpdateConsts::new(ctx);
        let mut i = from;
        while i < to {
            // The nodes of one kinetic-energy block, summed in a register in node order.
            let block = (i - p.lo) / NODE_BLOCK;
            let end = to.min(p.lo + (block + 1) * NODE_BLOCK);
            let mut kin = out.kinetic[block];
            while i < end {
                let k = i - p.lo;
                // SAFETY: `i + 4 <= end <= to <= n`, the length of `node_constraint` and of
                // the classes (asserted above).
                if i + NODE_GROUP <= end
                    && unsafe {
                        match nodes {
                            Some(nc) => {
                                nc.class
                                    .as_ptr()
                                    .add(i)
                                    .cast::<[u8; NODE_GROUP]>()
                                    .read_unaligned()
                                    .iter()
                                    .fold(0, |a, &c| a | c)
                                    & CONSTRAINED
                                    == 0
                            }
                            None => {
                                ctx.node_constraint
                                    .as_ptr()
                                    .add(i)
                                    .cast::<[u32; NODE_GROUP]>()
                                    .read_unaligned()
                                    == [NONE; NODE_GROUP]
                            }
                        }
                    }
                {
                    // SAFETY: `i + 4 <= to`, and the arrays' lengths asserted above.
                    kin = unsafe { four_free(ctx, &lc, p, i, k, kin, nodes) };
                    i += NODE_GROUP;
                    continue;
                }
                // SAFETY: `i < to <= n` and `k < to - lo <= hi - lo`, within every array
                // (asserted above).
                let (v, xn, c, h, xi, mi) = unsafe {
                    (
                        p.v.get_unchecked_mut(k),
                        p.xn.get_unchecked_mut(k),
                        *ctx.node_constraint.get_unchecked(i),
                        *ctx.dt_over_m.get_unchecked(i),
                        ctx.x.get_unchecked(i),
                        *ctx.m.mass.get_unchecked(i),
                    )
                };
                let f = p.f.get_mut(i);
                if c != NONE {
                    kin += constrained(ctx, i, v, xn, f, &mut out.held);
                    i += 1;
                    continue;
                }
                let fi = load_sum(f);
                store_sum(f, _mm256_setzero_pd());
                let h = _mm256_set1_pd(h);
                let (vn, sq, xo) = update(&lc, load3(xi), load3(v), h, fi);
                store3(v, vn);
                store3(xn, xo);
                // e = ((0 + sq0) + sq1) + sq2, and 0 + sq0 = sq0 exactly (sq0 >= 0 or NaN).
                let lo = _mm256_castpd256_pd128(sq);
                let e01 = _mm_add_sd(lo, _mm_unpackhi_pd(lo, lo));
                let e = _mm_cvtsd_f64(_mm_add_sd(e01, _mm256_extractf128_pd::<1>(sq)));
                kin += mi * e;
                i += 1;
            }
            out.kinetic[block] = kin;
        }
    }

    /// The broadcast constants of the node update.
    struct UpdateConsts {
        ca: __m256d,
        cb: __m256d,
        dt: __m256d,
        half: __m256d,
    }

    impl UpdateConsts {
        #[inline]
        #[target_feature(enable = "avx2")]
        fn new(ctx: &Ctx) -> Self {
            UpdateConsts {
                ca: _mm256_set1_pd(ctx.ca),
                cb: _mm256_set1_pd(ctx.cb),
                dt: _mm256_set1_pd(ctx.dt),
                half: _mm256_set1_pd(0.5),
            }
        }
    }

    /// The node update of [`advance`] lane by lane, for positions `xi`, velocities `vo`,
    /// `dt / m` `h` and force sums `f` in the same lanes: `vn = (ca vo + h f) cb`, the squares
    /// of the mean velocities `vm = 0.5 (vo + vn)` and the new positions `xi + dt vn`.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn update(
        lc: &UpdateConsts,
        xi: __m256d,
        vo: __m256d,
        h: __m256d,
        f: __m256d,
    ) -> (__m256d, __m256d, __m256d) {
        let vn = _mm256_mul_pd(
            _mm256_add_pd(_mm256_mul_pd(lc.ca, vo), _mm256_mul_pd(h, f)),
            lc.cb,
        );
        let vm = _mm256_mul_pd(lc.half, _mm256_add_pd(vo, vn));
        let xo = _mm256_add_pd(xi, _mm256_mul_pd(lc.dt, vn));
        (vn, _mm256_mul_pd(vm, vm), xo)
    }

    /// Advances the four free nodes `i..i + 4` (`k..k + 4` of the range) with the operations
    /// of [`advance`], lane by lane: their positions, velocities and new positions are 12
    /// consecutive values each, three vectors; their force sums are packed to match and their
    /// `dt / m` spread over the lanes. Returns `kin` with their four kinetic terms added in
    /// node order.
    ///
    /// # Safety
    /// Nodes `i..i + 4` must be in `ctx.x`, `ctx.dt_over_m`, `ctx.m.mass` and the classes
    /// `nodes`, and `k..k + 4` in `p.v` and `p.xn` (`advance_range` checks it once for all
    /// its nodes); with `nodes`, none of the four may be constrained.
    #[inline]
    #[target_feature(enable = "avx2")]
    unsafe fn four_free(
        ctx: &Ctx,
        lc: &UpdateConsts,
        p: &mut Piece,
        i: usize,
        k: usize,
        kin: f64,
        nodes: Option<&NodeClasses>,
    ) -> f64 {
        // `dt / m` and the masses of the four, one lane each, from their classes' pairs (the
        // same bits as the solver's arrays, which are read below where there are no classes).
        // SAFETY: in bounds (the caller's contract).
        let pairs =
            nodes.map(|nc| gather_pairs(&nc.table, unsafe { nc.class.get_unchecked(i..i + B4) }));
        // SAFETY: in bounds (the caller's contract); each slice is 4 long.
        let (x, h, m, v, xn) = unsafe {
            (
                ctx.x.get_unchecked(i..i + B4),
                ctx.dt_over_m.get_unchecked(i..i + B4),
                ctx.m.mass.get_unchecked(i..i + B4),
                p.v.get_unchecked_mut(k..k + B4),
                p.xn.get_unchecked_mut(k..k + B4),
            )
        };
        let x: &[[f64; 3]; B4] = x.try_into().unwrap();
        let v: &mut [[f64; 3]; B4] = v.try_into().unwrap();
        let xn: &mut [[f64; 3]; B4] = xn.try_into().unwrap();
        let (x, v, xn) = (
            x.as_flattened(),
            v.as_flattened_mut(),
            xn.as_flattened_mut(),
        );
        let mut f = [_mm256_setzero_pd(); B4];
        for (q, fq) in f.iter_mut().enumerate() {
            let s = p.f.get_mut(i + q);
            *fq = load_sum(s);
            store_sum(s, _mm256_setzero_pd());
        }
        // (f0x f0y f0z f1x), (f1y f1z f2x f2y), (f2z f3x f3y f3z).
        let fv = [
            _mm256_blend_pd::<0b1000>(f[0], _mm256_permute4x64_pd::<0x00>(f[1])),
            _mm256_blend_pd::<0b1100>(
                _mm256_permute4x64_pd::<0x09>(f[1]),
                _mm256_permute4x64_pd::<0x40>(f[2]),
            ),
            _mm256_blend_pd::<0b0001>(
                _mm256_permute4x64_pd::<0x90>(f[3]),
                _mm256_permute4x64_pd::<0x02>(f[2]),
            ),
        ];
        let hv = match pairs {
            Some((h, _)) => h,
            None => load4(h),
        };
        // (h0 h0 h0 h1), (h1 h1 h2 h2), (h2 h3 h3 h3).
        let hs = [
            _mm256_permute4x64_pd::<0x40>(hv),
            _mm256_permute4x64_pd::<0xA5>(hv),
            _mm256_permute4x64_pd::<0xFE>(hv),
        ];
        let mut sq = [_mm256_setzero_pd(); 3];
        for c in 0..3 {
            let xi = load4(&x[4 * c..4 * c + 4]);
            let vo = load4(&v[4 * c..4 * c + 4]);
            let (vn, sqc, xo) = update(lc, xi, vo, hs[c], fv[c]);
            sq[c] = sqc;
            // SAFETY: `4 c + 4 <= 12` elements of each.
            unsafe {
                _mm256_storeu_pd(v.as_mut_ptr().add(4 * c), vn);
                _mm256_storeu_pd(xn.as_mut_ptr().add(4 * c), xo);
            }
        }
        // Per node e = (sq_x + sq_y) + sq_z (as `advance`, `0 + sq_x = sq_x`): the squares
        // gathered per axis, one lane per node. `sq` is (s0x s0y s0z s1x), (s1y s1z s2x s2y),
        // (s2z s3x s3y s3z).
        let ax = _mm256_blend_pd::<0b1000>(
            _mm256_blend_pd::<0b0100>(
                _mm256_permute4x64_pd::<0x0C>(sq[0]),
                _mm256_permute4x64_pd::<0x20>(sq[1]),
            ),
            _mm256_permute4x64_pd::<0x40>(sq[2]),
        );
        let ay = _mm256_blend_pd::<0b1000>(
            _mm256_blend_pd::<0b0110>(
                _mm256_permute4x64_pd::<0x01>(sq[0]),
                _mm256_permute4x64_pd::<0x30>(sq[1]),
            ),
            _mm256_permute4x64_pd::<0x80>(sq[2]),
        );
        let az = _mm256_blend_pd::<0b1100>(
            _mm256_blend_pd::<0b0010>(
                _mm256_permute4x64_pd::<0x02>(sq[0]),
                _mm256_permute4x64_pd::<0x04>(sq[1]),
            ),
            _mm256_permute4x64_pd::<0xC0>(sq[2]),
        );
        let mv = match pairs {
            Some((_, m)) => m,
            None => load4(m),
        };
        let me = lanes(_mm256_mul_pd(mv, _mm256_add_pd(_mm256_add_pd(ax, ay), az)));
        (((kin + me[0]) + me[1]) + me[2]) + me[3]
    }

    /// A constrained node's update ([`super::advance_node`]), out of the hot loop.
    #[cold]
    #[inline(never)]
    fn constrained(
        ctx: &Ctx,
        i: usize,
        v: &mut [f64; 3],
        xn: &mut [f64; 3],
        f: &mut ForceSum,
        held: &mut Vec<(u32, ForceSum)>,
    ) -> f64 {
        let fi = *f;
        super::advance_node(ctx, i, fi, v, xn, f, held)
    }

    /// One bar in scalar arithmetic (a chunk's last bars), as `(fx, fy, fz, 0)`, with its
    /// force and strain.
    #[inline]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    fn bar_scalar(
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
        softening: crate::law::Softening,
    ) -> (__m256d, f64, f64) {
        let d = [xj[0] - xi[0], xj[1] - xi[1], xj[2] - xi[2]];
        let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let eps = (l - l0) / l0;
        let f = if eps < *em {
            let k = if eps < 0.0 { ea } else { *se };
            k * eps
        } else {
            eval_slow(ea, se, em, eps_p, eps_r, eps, bar, events, softening)
        };
        let t = f / l;
        (_mm256_set_pd(0.0, t * d[2], t * d[1], t * d[0]), f, eps)
    }

    /// The lanes of `super::BlockEnergy` in a register: lane `k` holds the bars `g` with
    /// `g - b_lo = k` modulo 4 (`b_lo` the range's first bar, so the lanes of [`LANES`]
    /// rotated by `(b_lo + bar_base) % 4`); the block is known from the bar index and the block's last bar.
    #[derive(Clone, Copy)]
    pub(super) struct LaneEnergy {
        lo: usize,
        hi: usize,
        b_lo: usize,
        /// `Ctx::bar_base`: lane `k` holds the bars of index `b_lo + bar_base + k` modulo 4
        /// in the whole lattice.
        bar_base: usize,
        block: usize,
        /// One past the last bar of `block`.
        end: usize,
        elastic: __m256d,
    }

    impl LaneEnergy {
        #[inline]
        #[target_feature(enable = "avx2")]
        pub(super) fn new(ctx: &Ctx, lo: usize, hi: usize) -> Self {
            LaneEnergy {
                lo,
                hi,
                b_lo: ctx.bar_start[lo] as usize,
                bar_base: ctx.bar_base,
                block: 0,
                end: ctx.bar_start[(lo + NODE_BLOCK).min(hi)] as usize,
                elastic: _mm256_setzero_pd(),
            }
        }

        /// Adds the terms `el` of bars `g..g + 4` (`g - b_lo` a multiple of 4) where they reach
        /// into the next block (within one block, A2 adds them to its lanes held in a
        /// register, [`batches`]).
        #[cold]
        #[inline(never)]
        #[target_feature(enable = "avx2")]
        fn across(&mut self, ctx: &Ctx, g: usize, el: __m256d, sums: &mut [f64]) {
            let e = lanes(el);
            for (k, &e) in e.iter().enumerate() {
                self.add1(ctx, g + k, e, sums);
            }
        }

        /// Adds the terms of bar `g`, moving to its block first.
        #[inline]
        #[target_feature(enable = "avx2")]
        fn add1(&mut self, ctx: &Ctx, g: usize, el: f64, sums: &mut [f64]) {
            while g >= self.end {
                self.store(sums);
                self.block += 1;
                self.end =
                    ctx.bar_start[(self.lo + (self.block + 1) * NODE_BLOCK).min(self.hi)] as usize;
                self.elastic = _mm256_setzero_pd();
            }
            let mut e = lanes(self.elastic);
            e[(g - self.b_lo) % B4] += el;
            self.elastic = load4(&e);
        }

        /// The block's sum into `sums`, the lanes in the order of [`LANES`].
        #[inline]
        #[target_feature(enable = "avx2")]
        pub(super) fn store(&self, sums: &mut [f64]) {
            let e = lanes(self.elastic);
            let mut r = [0.0; LANES];
            for (k, &e) in e.iter().enumerate() {
                r[(self.b_lo.wrapping_add(self.bar_base) + k) % LANES] = e;
            }
            if let Some(s) = sums.get_mut(self.block) {
                *s = lane_total(&r);
            }
        }
    }

    /// The elements of `s`, every one of them written.
    ///
    /// # Safety
    /// Every element of `s` must have been initialised.
    #[inline(always)]
    unsafe fn assume_init<T: Copy>(s: &mut [MaybeUninit<T>]) -> &[T] {
        // SAFETY: `MaybeUninit<T>` has the layout of `T`, and the caller guarantees that every
        // element is initialised.
        unsafe { &*(s as *const [MaybeUninit<T>] as *const [T]) }
    }

    #[inline]
    #[target_feature(enable = "avx2")]
    fn lanes(v: __m256d) -> [f64; B4] {
        let mut a = [0.0; B4];
        // SAFETY: `a` is 32 writable bytes.
        unsafe { _mm256_storeu_pd(a.as_mut_ptr(), v) };
        a
    }

    /// Bars `b0..b0 + n` of the range (`n <= CHUNK`): phase A (their forces, states
    /// updated; `SAMPLE`: their elastic energies added to `energy`, the node blocks' sums in
    /// `out`) and phase B (the sums into both ends), four bars per batch. Returns the first
    /// end of the last bar.
    #[inline]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    fn forces<const SAMPLE: bool, C: Entry>(
        ctx: &Ctx,
        p: &mut Piece,
        out: &mut RangeOut,
        (b_lo, b0): (usize, usize),
        ends: &[[u32; 2]],
        cls: &[C],
        energy: &mut LaneEnergy,
    ) -> usize {
        let m = ctx.m;
        let n = ends.len();
        assert!(cls.len() == n && n > 0);
        let nv = n / B4 * B4;
        let g0 = b_lo + b0;
        // Every second end is in the range, and below the last node, when the last bar's first
        // end is more than the model's reach below the range's end and the last node
        // (`j <= i + reach`, `i` increasing).
        let last = ctx.x.len().saturating_sub(1);
        // (And, for A1's offsets, `3 n` fits in 32 bits for every node: below 1.43 G nodes.)
        // (And, for the second ends' ring offsets, the ring has at most `2^27` slots.)
        let in_range = ends[n - 1][0] as usize + ctx.reach < p.hi.min(last)
            && ctx.x.len() <= (u32::MAX / 3) as usize
            && p.f.offset_mask().is_some();
        let mut sum = EndSum::new(p, ends[0][0] as usize);
        if nv > 0 {
            if in_range {
                batches::<SAMPLE, true, C>(ctx, p, out, (g0, b0), ends, cls, energy, &mut sum);
            } else {
                batches::<SAMPLE, false, C>(ctx, p, out, (g0, b0), ends, cls, energy, &mut sum);
            }
        }
        for k in nv..n {
            let (g, r) = (g0 + k, b0 + k);
            let [i, j] = ends[k];
            let c = cls[k].at();
            let (fv, force, eps) = bar_scalar(
                ctx.x[i as usize],
                ctx.x[j as usize],
                m.table.l0(c),
                m.table.ea(c),
                &mut p.se[r],
                &mut p.em[r],
                m.table.eps_p[c],
                m.table.eps_r[c],
                g,
                &mut out.events,
                m.softening,
            );
            note_own_state(p, r, m.table.ea(c), m.table.eps_p[c]);
            if SAMPLE {
                energy.add1(
                    ctx,
                    g,
                    crate::law::elastic(force, eps, m.table.l0(c)),
                    &mut out.energy,
                );
            }
            // `-fv` exactly (the sign flipped), as the batches' sums take it.
            sum.add_neg::<false>(
                p,
                i as usize,
                j as usize,
                _mm256_xor_pd(fv, _mm256_set1_pd(-0.0)),
            );
        }
        sum.finish(p)
    }

    /// Phases A and B for the `nv` bars (a multiple of 4) from bar `g0` of the model, `b0`
    /// of the range; `IN_RANGE`: every second end is in the range and below the last node,
    /// and `3 n` fits in 32 bits for every node `n`.
    /// Three loops over the batches, each without a dependency from one batch to the next
    /// but B's sum of the current first end (so that the CPU overlaps the batches' loads,
    /// square roots and divisions): (A1) the difference vectors and lengths, (A2) strain and
    /// law, (B) `-t = -(F / l)`, `-t d` and the sums into both ends.
    #[inline]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    fn batches<const SAMPLE: bool, const IN_RANGE: bool, C: Entry>(
        ctx: &Ctx,
        p: &mut Piece,
        out: &mut RangeOut,
        (g0, b0): (usize, usize),
        ends: &[[u32; 2]],
        cls: &[C],
        energy: &mut LaneEnergy,
        sum: &mut EndSum,
    ) {
        let m = ctx.m;
        let nv = ends.len() / B4 * B4;
        let flat = ctx.x.as_flattened();
        let zero = _mm256_setzero_pd();
        let half = _mm256_set1_pd(0.5);
        let sign = _mm256_set1_pd(-0.0);
        // The chunk's difference vectors and lengths (written by A1) and forces (by A2): each
        // of the first `nv` is written before it is read, so they are not zeroed first (24 KiB
        // per chunk of 512; zeroing 3 KiB per chunk of 64 took 3 % of a run's time). Lane 3 of a difference
        // vector (and so of the force vectors and the sums) is not a coordinate: it holds
        // whatever the 32-byte loads of the positions bring, and no update reads it.
        let mut dvs = [MaybeUninit::<__m256d>::uninit(); CHUNK];
        let mut len = [MaybeUninit::<f64>::uninit(); CHUNK];
        let mut frc = [MaybeUninit::<f64>::uninit(); CHUNK];
        // The byte offsets `(n & mask) 32` of both ends' slots in the ring (`IN_RANGE`: B
        // takes the second ends' from here), four bars' with three vector instructions in A1.
        let mut rof = [MaybeUninit::<[u32; 2]>::uninit(); CHUNK];
        let dvs = &mut dvs[..nv];
        let len = &mut len[..nv];
        let frc = &mut frc[..nv];
        let rof = &mut rof[..nv];
        let ring_mask = _mm256_set1_epi32(p.f.offset_mask().unwrap_or(0) as i32);
        let ends = &ends[..nv];
        let cls = &cls[..nv];
        // A1. Nodes `n <= lim` have 4 elements from `3 n` on in `flat` (`3 n + 4 <=
        // flat.len()`).
        let nodes = flat.len() / 3;
        let lim =
            _mm256_set1_epi32(u32::try_from(nodes.saturating_sub(2)).unwrap_or(u32::MAX) as i32);
        let any = nodes >= 2;
        let a1 = ends
            .chunks_exact(B4)
            .zip(dvs.chunks_exact_mut(B4))
            .zip(len.chunks_exact_mut(B4).zip(rof.chunks_exact_mut(B4)));
        for ((e4, dvu), (lq, ro)) in a1 {
            let e4: &[[u32; 2]; B4] = e4.try_into().unwrap();
            let ro: &mut [MaybeUninit<[u32; 2]>; B4] = ro.try_into().unwrap();
            // SAFETY: `e4` is 32 readable bytes, `ro` 32 writable ones.
            unsafe {
                let ev = _mm256_loadu_si256(e4.as_ptr().cast());
                let off = _mm256_slli_epi32::<5>(_mm256_and_si256(ev, ring_mask));
                _mm256_storeu_si256(ro.as_mut_ptr().cast(), off);
            }
            let mut dv = [zero; B4];
            // All eight ends `<= lim` (unsigned)? `IN_RANGE`: yes, every end is below the
            // last node (checked by the caller).
            let inside = IN_RANGE || {
                // SAFETY: `e4` is 32 readable bytes.
                let ev = unsafe { _mm256_loadu_si256(e4.as_ptr().cast()) };
                let m = _mm256_movemask_epi8(_mm256_cmpeq_epi32(_mm256_min_epu32(ev, lim), ev));
                any && m == -1
            };
            if IN_RANGE {
                let base = flat.as_ptr();
                for (d, e) in dv.iter_mut().zip(e4) {
                    // Both ends with one 8-byte load, and both offsets `3 i` and `3 j` into
                    // `flat` with one multiplication: `3 (i + 2^32 j) = 3 i + 2^32 3 j`, with no
                    // carry from the low half (`IN_RANGE`: `3 n` fits in 32 bits, checked by
                    // the caller).
                    let ij3 = u64::from_ne_bytes(ends_bytes(e)).wrapping_mul(3);
                    let (i3, j3) = if cfg!(target_endian = "little") {
                        (ij3 as u32, (ij3 >> 32) as u32)
                    } else {
                        ((ij3 >> 32) as u32, ij3 as u32)
                    };
                    // SAFETY: `i, j <= lim` (checked by the caller), so `flat[3 i..3 i + 4]`
                    // and `flat[3 j..3 j + 4]` are in bounds.
                    *d = unsafe {
                        _mm256_sub_pd(
                            _mm256_loadu_pd(base.add(j3 as usize)),
                            _mm256_loadu_pd(base.add(i3 as usize)),
                        )
                    };
                }
            } else if inside {
                let base = flat.as_ptr();
                for (d, &[i, j]) in dv.iter_mut().zip(e4) {
                    // SAFETY: `i, j <= lim` (checked just above), so `flat[3 i..3 i + 4]` and
                    // `flat[3 j..3 j + 4]` are in bounds.
                    *d = unsafe {
                        _mm256_sub_pd(
                            _mm256_loadu_pd(base.add(3 * j as usize)),
                            _mm256_loadu_pd(base.add(3 * i as usize)),
                        )
                    };
                }
            } else {
                for (d, &[i, j]) in dv.iter_mut().zip(e4) {
                    *d = _mm256_sub_pd(load_pos(flat, j as usize), load_pos(flat, i as usize));
                }
            }
            let l2 = squared_lengths(dv);
            for (u, d) in dvu.iter_mut().zip(dv) {
                u.write(d);
            }
            let lq: &mut [MaybeUninit<f64>; B4] = lq.try_into().unwrap();
            // SAFETY: `lq` is 32 writable bytes.
            unsafe { _mm256_storeu_pd(lq.as_mut_ptr().cast(), _mm256_sqrt_pd(l2)) };
        }
        // SAFETY: A1 wrote every element of `dvs`, `len` and `rof` (`nv` of each, 4 per batch).
        let (dvs, len, rof) = unsafe { (assume_init(dvs), assume_init(len), assume_init(rof)) };
        // A2: strain and law. The table's `eps_p` as a slice of its own, so that its
        // address stays in a register across the loop's stores.
        let tep = &m.table.eps_p[..];
        // And the table's `(l0, EA)` pairs likewise (their address was reloaded from the model
        // at every batch).
        let tpairs = &m.table.l0_ea[..];
        let eps_p_min = _mm256_set1_pd(ctx.eps_p_min);
        // The law's linear softening, which `softening_lanes` evaluates in lanes.
        let linear = matches!(m.softening, crate::law::Softening::Linear);
        // No bar of the chunk holds a state of its own (its groups say so): their flags are
        // not read. (A bar takes one only in its own evaluation, after its flag was read.)
        let undamaged = groups_undamaged(p.groups, g0, g0 + nv);
        assert!(b0 + nv <= p.own.len() && b0 + nv <= p.se.len() && b0 + nv <= p.em.len());
        // `SAMPLE`: the energy lanes of the current node block and where the block ends, held
        // in registers across the loop (in `energy`, they made a chain through memory from
        // one batch to the next, a store and a load per batch), written back where four bars
        // reach into the next block and after the loop.
        let (mut lanes_el, mut block_end) = (energy.elastic, energy.end);
        // One batch of A2: batch `$q`, its entries `$cls`, lengths `$lq` and forces `$tq`;
        // `$check`: whether its bars may reach past the current block's end; `$undamaged`:
        // whether the chunk's bars are known to hold no state of their own (their flags then
        // not read).
        macro_rules! a2_batch {
            ($q:expr, $cls:expr, $lq:expr, $tq:expr, $check:expr, $undamaged:expr) => {{
                let (cls, lq, tq) = ($cls, $lq, $tq);
                let k = $q * B4;
                let (g, r) = (g0 + k, b0 + k);
                let l = load4(lq);
                let (l0, ea) = gather_pairs(tpairs, cls);
                let eps = _mm256_div_pd(_mm256_sub_pd(l, l0), l0);
                // Fast path `eps < eps_max`: (eps < 0 ? EA : secant) * eps; every other lane (NaN
                // too, as in the law) takes the softening branch. Four bars in their undamaged
                // state (`own` all 0): eps_max is their entry's eps_p and the secant its EA, bit
                // for bit, so neither is read.
                // SAFETY: `r + 4 <= b0 + nv <= own.len()` (asserted before the loop).
                let own = if $undamaged {
                    [0; B4]
                } else {
                    unsafe { p.own.as_ptr().add(r).cast::<[u8; B4]>().read_unaligned() }
                };
                // `soft`: the lanes that stay on the linear softening line (below), their
                // forces, new secants and states' vectors.
                let (kk, slow, soft) = if u32::from_ne_bytes(own) == 0 {
                    // Every lane below the table's smallest eps_p is below its own eps_max: the
                    // fast path in every lane, with neither a gather nor a second comparison
                    // (`eps < eps_p_min` is false for NaN, which takes the comparison below).
                    let below = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(eps, eps_p_min));
                    if below == 0b1111 {
                        (ea, 0, None)
                    } else {
                        // The classes read again (`black_box`: the same values): reusing the
                        // indices loaded for `(l0, EA)` kept each class in two registers, an
                        // unscaled copy for this path beside the scaled one, a `mov` per bar
                        // on the fast path (36.7 against 37.7 instructions per bar-step).
                        let em = gather4(tep, std::hint::black_box(cls));
                        (
                            ea,
                            _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_NLT_UQ>(eps, em)),
                            None,
                        )
                    }
                } else {
                    // SAFETY: `r + 4 <= b0 + nv`, within `se` and `em` (asserted before the
                    // loop): 32 readable bytes each.
                    let (se, em) = unsafe {
                        (
                            _mm256_loadu_pd(p.se.as_ptr().add(r)),
                            _mm256_loadu_pd(p.em.as_ptr().add(r)),
                        )
                    };
                    let mut slow = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_NLT_UQ>(eps, em));
                    let mut soft = None;
                    if slow != 0 {
                        // The entries' `eps_r`, for both tests below.
                        let er = gather4(&m.table.eps_r, cls);
                        // A broken bar stretched further keeps its state and takes `+0 eps`.
                        slow &= !broken_lanes(er, se, em, eps);
                        // A damaged bar stretched further along the linear softening line,
                        // without breaking, in its lane.
                        if slow != 0 && linear {
                            let (lanes, f, sec) = softening_lanes(ea, tep, er, cls, em, eps);
                            let mask = _mm256_movemask_pd(lanes);
                            if mask != 0 {
                                slow &= !mask;
                                soft = Some((lanes, f, sec, se, em));
                            }
                        }
                    }
                    (
                        _mm256_blendv_pd(se, ea, _mm256_cmp_pd::<_CMP_LT_OQ>(eps, zero)),
                        slow,
                        soft,
                    )
                };
                let mut force = _mm256_mul_pd(kk, eps);
                if let Some((lanes, f, sec, se, em)) = soft {
                    force = _mm256_blendv_pd(force, f, lanes);
                    // SAFETY: `r + 4 <= b0 + nv`, within `se` and `em` (asserted before the
                    // loop): 32 writable bytes each. The other lanes keep what they held.
                    unsafe {
                        _mm256_storeu_pd(
                            p.se.as_mut_ptr().add(r),
                            _mm256_blendv_pd(se, sec, lanes),
                        );
                        _mm256_storeu_pd(
                            p.em.as_mut_ptr().add(r),
                            _mm256_blendv_pd(em, eps, lanes),
                        );
                    }
                }
                if slow != 0 {
                    force = soften_lanes(ctx, p, out, g, r, slow, eps, force);
                }
                if SAMPLE {
                    // law::elastic: 0.5 f eps l0, from the left.
                    let e = _mm256_mul_pd(_mm256_mul_pd(_mm256_mul_pd(half, force), eps), l0);
                    // Within the block, into the lanes; else lane by lane across the blocks.
                    if !$check || g + B4 <= block_end {
                        lanes_el = _mm256_add_pd(lanes_el, e);
                    } else {
                        energy.elastic = lanes_el;
                        energy.across(ctx, g, e, &mut out.energy);
                        (lanes_el, block_end) = (energy.elastic, energy.end);
                    }
                }
                let tq: &mut [MaybeUninit<f64>; B4] = tq.try_into().unwrap();
                // SAFETY: `tq` is 32 writable bytes.
                unsafe { _mm256_storeu_pd(tq.as_mut_ptr().cast(), force) };
            }};
        }
        // The batches in runs that lie wholly within the current node block (`SAMPLE`: added
        // to the lanes without testing the block's end; a block of 1,024 nodes holds some
        // thousands of bars, a chunk at most 512, so nearly every chunk is one run), each run
        // followed by the batch that reaches past the block's end, tested as before. The same
        // additions in the same order. A step that is not sampled takes them all in one loop.
        let nb = nv / B4;
        if SAMPLE {
            let mut q = 0;
            while q < nb {
                let stop = (q + block_end.saturating_sub(g0 + q * B4) / B4).min(nb);
                let run = cls[q * B4..stop * B4]
                    .chunks_exact(B4)
                    .zip(len[q * B4..stop * B4].chunks_exact(B4))
                    .zip(frc[q * B4..stop * B4].chunks_exact_mut(B4));
                // As below, a loop of its own for a chunk of undamaged bars.
                if undamaged {
                    for (t, ((c4, l4), f4)) in run.enumerate() {
                        a2_batch!(q + t, c4, l4, f4, false, true);
                    }
                } else {
                    for (t, ((c4, l4), f4)) in run.enumerate() {
                        a2_batch!(q + t, c4, l4, f4, false, false);
                    }
                }
                if stop < nb {
                    let k = stop * B4;
                    a2_batch!(
                        stop,
                        &cls[k..k + B4],
                        &len[k..k + B4],
                        &mut frc[k..k + B4],
                        true,
                        undamaged
                    );
                }
                q = stop + 1;
            }
        } else {
            let a2 = cls
                .chunks_exact(B4)
                .zip(len.chunks_exact(B4))
                .zip(frc.chunks_exact_mut(B4));
            // A loop of its own for a chunk of undamaged bars, without the flags' loads and
            // tests.
            if undamaged {
                for (q, ((c4, l4), f4)) in a2.enumerate() {
                    a2_batch!(q, c4, l4, f4, false, true);
                }
            } else {
                for (q, ((c4, l4), f4)) in a2.enumerate() {
                    a2_batch!(q, c4, l4, f4, false, false);
                }
            }
        }
        if SAMPLE {
            energy.elastic = lanes_el;
        }
        // SAFETY: A2 wrote every element of `frc` (4 per batch).
        let frc = unsafe { assume_init(frc) };
        // B: `-f = -t d` per bar, and the sums into both ends in bar order: the first end's
        // sum takes `acc - (-f) = acc + f` and the second end's `(-f) + s_j = s_j - f` (IEEE:
        // `x - (-y)` is `x + y`, and addition commutes), bit for bit the sums `s_i + f` and
        // `s_j - f` of the plain step.
        let b = ends
            .chunks_exact(B4)
            .zip(dvs.chunks_exact(B4).zip(rof.chunks_exact(B4)))
            .zip(len.chunks_exact(B4).zip(frc.chunks_exact(B4)));
        for ((e4, (dv, ro)), (lq, fq)) in b {
            // -t = -(F / l): the sign flipped exactly, so that `-t d = -(t d)` bit for bit.
            // (The division here rather than in A2: A2 has one already, and the divider
            // overlaps better with the sums' loads and stores.)
            let nt = _mm256_xor_pd(_mm256_div_pd(load4(fq), load4(lq)), sign);
            let nf = [
                _mm256_mul_pd(_mm256_permute4x64_pd::<0x00>(nt), dv[0]),
                _mm256_mul_pd(_mm256_permute4x64_pd::<0x55>(nt), dv[1]),
                _mm256_mul_pd(_mm256_permute4x64_pd::<0xAA>(nt), dv[2]),
                _mm256_mul_pd(_mm256_permute4x64_pd::<0xFF>(nt), dv[3]),
            ];
            let i0 = e4[0][0] as usize;
            let one_first = i0 == sum.cur && e4[B4 - 1][0] as usize == i0;
            // The four bars' first end is the one held (the bars are sorted by it): its sum
            // takes them in bar order, each second end (none of them `i0`) its own.
            macro_rules! held {
                ($acc:expr) => {
                    _mm256_sub_pd(
                        _mm256_sub_pd(_mm256_sub_pd(_mm256_sub_pd($acc, nf[0]), nf[1]), nf[2]),
                        nf[3],
                    )
                };
            }
            if IN_RANGE {
                // Each second end's slot from its offset (A1).
                if one_first {
                    for (o, nf) in ro.iter().zip(nf) {
                        // SAFETY: `o[1]` is `(j & mask) 32` (A1, `offset_mask` is `Some`
                        // with `IN_RANGE`).
                        unsafe { EndSum::second_at(p, o[1] as usize, nf) };
                    }
                    // The held sum after the second ends (other slots, so the same bits in
                    // either order): the batch then ends with other instructions than the
                    // path below, which the compiler merged it into (a jump and a copy more
                    // per batch).
                    sum.acc = held!(sum.acc);
                } else {
                    for ((&[i, _], o), nf) in e4.iter().zip(ro).zip(nf) {
                        // SAFETY: as just above.
                        unsafe { sum.add_neg_at(p, i as usize, o[1] as usize, nf) };
                    }
                }
            } else if one_first {
                sum.acc = held!(sum.acc);
                for (&[_, j], nf) in e4.iter().zip(nf) {
                    EndSum::second_neg::<IN_RANGE>(p, j as usize, nf);
                }
            } else {
                for (&[i, j], nf) in e4.iter().zip(nf) {
                    sum.add_neg::<IN_RANGE>(p, i as usize, j as usize, nf);
                }
            }
        }
    }

    /// [`super::crossing`] in four lanes: the bars in chunks of up to [`CHUNK`], each chunk
    /// in three loops over its batches of four as a range's chunk ([`batches`]): the
    /// difference vectors and lengths, then the strains and the law on the copies of the
    /// states, then `-t d` and the sums into the second ends in list order. A lane on its
    /// law's softening branch (`eps >= eps_max`, or NaN) takes the scalar law on its copy.
    /// Every lane's operations are the plain step's for its bar, in the same order.
    #[target_feature(enable = "avx2")]
    pub(super) fn crossing(
        ctx: &Ctx,
        p: &mut Piece,
        list: &super::CrossingBars,
        held: &[super::HeldState],
    ) {
        let m = ctx.m;
        let super::CrossingBars { bars, ends, class } = list;
        assert!(ends.len() == bars.len() && class.len() == bars.len());
        assert!(
            held.windows(2).all(|w| w[0].at < w[1].at)
                && held.last().is_none_or(|h| (h.at as usize) < bars.len()),
            "held states in list order, within the list"
        );
        // The next held state.
        let mut next = 0;
        let flat = ctx.x.as_flattened();
        let zero = _mm256_setzero_pd();
        let sign = _mm256_set1_pd(-0.0);
        // The law's events belong to the range that owns the bars.
        let mut unused = Vec::new();
        let mut dvs = [MaybeUninit::<__m256d>::uninit(); CHUNK];
        let mut len = [MaybeUninit::<__m256d>::uninit(); CHUNK / B4];
        let mut frc = [MaybeUninit::<__m256d>::uninit(); CHUNK / B4];
        let chunks = bars
            .chunks(CHUNK)
            .zip(ends.chunks(CHUNK).zip(class.chunks(CHUNK)));
        for (ci, (lc, (le, lk))) in chunks.enumerate() {
            let n = lc.len();
            let base = ci * CHUNK;
            let nq = n.div_ceil(B4);
            // The last batch's missing lanes repeat the chunk's last bar; B skips them.
            let bar = |k: usize| k.min(n - 1);
            for q in 0..nq {
                let mut dv = [zero; B4];
                for (r, d) in dv.iter_mut().enumerate() {
                    let [i, j] = le[bar(q * B4 + r)];
                    *d = _mm256_sub_pd(load_pos(flat, j as usize), load_pos(flat, i as usize));
                }
                let l2 = squared_lengths(dv);
                for (u, d) in dvs[q * B4..q * B4 + B4].iter_mut().zip(dv) {
                    u.write(d);
                }
                len[q].write(_mm256_sqrt_pd(l2));
            }
            for q in 0..nq {
                // SAFETY: the loop above wrote `len[q]` for every `q < nq`.
                let l = unsafe { len[q].assume_init() };
                let ks: [usize; B4] = std::array::from_fn(|r| bar(q * B4 + r));
                let cs = ks.map(|k| lk[k] as usize);
                // `(l0, EA)` of the four bars' entries and their `(secant, eps_max)` copies,
                // each pair one 16-byte value, unpacked into lanes.
                let pairs = |v: [__m128d; B4]| {
                    let a = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(v[0]), v[2]);
                    let b = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(v[1]), v[3]);
                    (_mm256_unpacklo_pd(a, b), _mm256_unpackhi_pd(a, b))
                };
                let (l0v, eav) = pairs(cs.map(|c| {
                    let [l0, ea] = m.table.l0_ea[c];
                    _mm_set_pd(ea, l0)
                }));
                // An undamaged bar's secant and largest strain are its entry's `EA` and
                // `eps_p`; the held ones replace them lane by lane.
                let tep = &m.table.eps_p;
                let (mut sev, mut emv) = (
                    eav,
                    _mm256_set_pd(tep[cs[3]], tep[cs[2]], tep[cs[1]], tep[cs[0]]),
                );
                if held
                    .get(next)
                    .is_some_and(|h| (h.at as usize) < base + q * B4 + B4)
                {
                    let (mut se, mut em) = (lanes(sev), lanes(emv));
                    while let Some(h) = held.get(next) {
                        let r = (h.at as usize).wrapping_sub(base + q * B4);
                        if r >= B4 {
                            break;
                        }
                        (se[r], em[r]) = (h.secant, h.eps_max);
                        next += 1;
                    }
                    // The repeated lanes of a last batch take its last bar's state.
                    for r in n - q * B4..B4 {
                        (se[r], em[r]) = (se[n - 1 - q * B4], em[n - 1 - q * B4]);
                    }
                    (sev, emv) = (load4(&se), load4(&em));
                }
                let eps = _mm256_div_pd(_mm256_sub_pd(l, l0v), l0v);
                // `eps < eps_max`: `(eps < 0 ? EA : secant) eps`; else (NaN too) the law.
                let kk = _mm256_blendv_pd(sev, eav, _mm256_cmp_pd::<_CMP_LT_OQ>(eps, zero));
                let mut force = _mm256_mul_pd(kk, eps);
                let slow = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_NLT_UQ>(eps, emv));
                if slow != 0 {
                    let (mut fa, ev) = (lanes(force), lanes(eps));
                    let (ea, mut se, mut em) = (lanes(eav), lanes(sev), lanes(emv));
                    for r in 0..B4 {
                        if slow & (1 << r) != 0 {
                            let (b, c) = (lc[ks[r]] as usize, cs[r]);
                            fa[r] = super::eval_slow(
                                ea[r],
                                &mut se[r],
                                &mut em[r],
                                m.table.eps_p[c],
                                m.table.eps_r[c],
                                ev[r],
                                b,
                                &mut unused,
                                m.softening,
                            );
                        }
                    }
                    force = load4(&fa);
                }
                frc[q].write(force);
            }
            for q in 0..nq {
                // SAFETY: the loops above wrote `len[q]`, `frc[q]` and `dvs[4 q..4 q + 4]`.
                let (l, f) = unsafe { (len[q].assume_init(), frc[q].assume_init()) };
                let nt = _mm256_xor_pd(_mm256_div_pd(f, l), sign);
                let nts = [
                    _mm256_permute4x64_pd::<0x00>(nt),
                    _mm256_permute4x64_pd::<0x55>(nt),
                    _mm256_permute4x64_pd::<0xAA>(nt),
                    _mm256_permute4x64_pd::<0xFF>(nt),
                ];
                for (r, t) in nts.into_iter().enumerate() {
                    let k = q * B4 + r;
                    if k >= n {
                        break;
                    }
                    let j = le[k][1] as usize;
                    if j.wrapping_sub(p.lo) < p.hi - p.lo {
                        // SAFETY: as above, `dvs[k]` was written.
                        let d = unsafe { dvs[k].assume_init() };
                        // `(-t) d = -(t d)`, and `(-(t d)) + s_j` is `s_j - t d`.
                        EndSum::take(p.f.get_mut(j), _mm256_mul_pd(t, d));
                    }
                }
            }
        }
    }

    /// The sums into the ends of phase B: the force of each bar, in bar order, added to its
    /// first end (held in a register while the bars of one first end follow one another) and
    /// subtracted from its second end when that is in the range.
    struct EndSum {
        cur: usize,
        acc: __m256d,
    }

    impl EndSum {
        /// Before the chunk's first bar, whose first end is `i`.
        #[inline]
        #[target_feature(enable = "avx2")]
        fn new(p: &Piece, i: usize) -> Self {
            EndSum {
                cur: i,
                acc: load_sum(p.f.get(i)),
            }
        }

        /// Bar `(i, j)` whose force vector is `-nf`: its first end takes it ([`EndSum::first`]),
        /// and the second end `j`, when it is in the range, `(-f) + s_j = s_j - f`
        /// ([`EndSum::second_neg`]). `IN_RANGE`: the caller has checked that `j < p.hi`.
        #[inline]
        #[target_feature(enable = "avx2")]
        fn add_neg<const IN_RANGE: bool>(
            &mut self,
            p: &mut Piece,
            i: usize,
            j: usize,
            nf: __m256d,
        ) {
            self.first(p, i, nf);
            Self::second_neg::<IN_RANGE>(p, j, nf);
        }

        /// [`EndSum::add_neg`] with the second end in the range, its slot at byte offset `off`
        /// of the ring.
        ///
        /// # Safety
        /// As for [`super::Ring::at_offset_mut`].
        #[inline]
        #[target_feature(enable = "avx2")]
        unsafe fn add_neg_at(&mut self, p: &mut Piece, i: usize, off: usize, nf: __m256d) {
            self.first(p, i, nf);
            // SAFETY: the caller's guarantee.
            unsafe { Self::second_at(p, off, nf) };
        }

        /// The first end `i` of a bar whose force vector is `-nf`: the sum held (or, when `i`
        /// is another first end, `i`'s) takes `acc - (-f) = acc + f`.
        #[inline]
        #[target_feature(enable = "avx2")]
        fn first(&mut self, p: &mut Piece, i: usize, nf: __m256d) {
            if i != self.cur {
                store_sum(p.f.get_mut(self.cur), self.acc);
                self.cur = i;
                self.acc = load_sum(p.f.get(i));
            }
            self.acc = _mm256_sub_pd(self.acc, nf);
        }

        /// The force `f = -nf` of a bar subtracted from its second end `j` when `j` is in the
        /// range ([`EndSum::take`]). `IN_RANGE`: the caller has checked that `j < p.hi`.
        #[inline]
        #[target_feature(enable = "avx2")]
        fn second_neg<const IN_RANGE: bool>(p: &mut Piece, j: usize, nf: __m256d) {
            // `j > i >= lo` (`Solver::new`), so `j - lo` does not wrap: one test for
            // `lo <= j < hi`.
            if IN_RANGE || j.wrapping_sub(p.lo) < p.hi - p.lo {
                Self::take(p.f.get_mut(j), nf);
            }
        }

        /// [`EndSum::second_neg`] of a second end in the range whose slot is at byte offset
        /// `off` of the ring.
        ///
        /// # Safety
        /// As for [`super::Ring::at_offset_mut`].
        #[inline]
        #[target_feature(enable = "avx2")]
        unsafe fn second_at(p: &mut Piece, off: usize, nf: __m256d) {
            // SAFETY: the caller's guarantee.
            Self::take(unsafe { p.f.at_offset_mut(off) }, nf);
        }

        /// A second end's sum `s_j` takes the force `f = -nf`: `nf + s_j`, the bits of
        /// `s_j - f`.
        #[inline]
        #[target_feature(enable = "avx2")]
        fn take(fj: &mut ForceSum, nf: __m256d) {
            store_sum(fj, _mm256_add_pd(nf, load_sum(fj)));
        }

        /// Stores the sum held; returns the first end of the last bar.
        #[inline]
        #[target_feature(enable = "avx2")]
        fn finish(self, p: &mut Piece) -> usize {
            store_sum(p.f.get_mut(self.cur), self.acc);
            self.cur
        }
    }

    /// The lanes (a mask as `_mm256_movemask_pd` gives it) of four bars, with their entries'
    /// `eps_r` `er`, secants `se` and largest strains `em`, that are broken and stretched at
    /// least as far as their largest strain: a broken bar's state as the law leaves it (`em` exactly the
    /// entry's `eps_r`, the secant `+0`) and `em <= eps < inf`. The law's softening branch
    /// gives such a bar the force `+0` and leaves its state as it is, with no event
    /// (`law::soften`, `eval_slow`); the fast path's `secant eps = +0 eps` is `+0` too (`eps`
    /// positive and finite), so these lanes need not take the branch. (In a run past the peak
    /// most batches that reach the branch hold a broken bar and nothing else for it: every
    /// broken bar in tension took it again at every step.)
    #[inline]
    #[target_feature(enable = "avx2")]
    pub(super) fn broken_lanes(er: __m256d, se: __m256d, em: __m256d, eps: __m256d) -> i32 {
        let at_r = _mm256_cmp_pd::<_CMP_EQ_OQ>(em, er);
        // The bits of `+0`, not `-0` (which compares equal to it).
        let plus_zero = _mm256_castsi256_pd(_mm256_cmpeq_epi64(
            _mm256_castpd_si256(se),
            _mm256_setzero_si256(),
        ));
        let stretched = _mm256_and_pd(
            _mm256_cmp_pd::<_CMP_GE_OQ>(eps, em),
            _mm256_cmp_pd::<_CMP_LT_OQ>(eps, _mm256_set1_pd(f64::INFINITY)),
        );
        _mm256_movemask_pd(_mm256_and_pd(_mm256_and_pd(at_r, plus_zero), stretched))
    }

    /// The lanes (all ones where it holds) of four bars with entries `c`, `EA` `ea`, `eps_r`
    /// `er` and largest strains `em`, at strains `eps`, that are damaged and not broken
    /// (`eps_p < em < eps_r`) and stay so while stretched further (`em <= eps < eps_r`, so not NaN), with the law's
    /// linear softening: for them `law::soften` gives the force `f = EA eps_p (eps_r - eps) /
    /// (eps_r - eps_p)`, the secant `f / eps` and `eps_max = eps`, and `eval_slow` no event
    /// (the bar was damaged already and does not break). Returns the lanes and, in every
    /// lane, those operations in that order: the force and the secant.
    #[inline]
    #[target_feature(enable = "avx2")]
    pub(super) fn softening_lanes<C: Entry>(
        ea: __m256d,
        eps_p: &[f64],
        er: __m256d,
        c: &[C],
        em: __m256d,
        eps: __m256d,
    ) -> (__m256d, __m256d, __m256d) {
        let ep = gather4(eps_p, c);
        let lanes = _mm256_and_pd(
            _mm256_and_pd(
                _mm256_cmp_pd::<_CMP_GT_OQ>(em, ep),
                _mm256_cmp_pd::<_CMP_LT_OQ>(em, er),
            ),
            _mm256_and_pd(
                _mm256_cmp_pd::<_CMP_GE_OQ>(eps, em),
                _mm256_cmp_pd::<_CMP_LT_OQ>(eps, er),
            ),
        );
        let f = _mm256_div_pd(
            _mm256_mul_pd(_mm256_mul_pd(ea, ep), _mm256_sub_pd(er, eps)),
            _mm256_sub_pd(er, ep),
        );
        (lanes, f, _mm256_div_pd(f, eps))
    }

    /// The softening branch for the lanes of `slow` (bars `g..g + 4` of the model, `r..r + 4`
    /// of the range); the other lanes keep their `force`.
    #[cold]
    #[inline(never)]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    fn soften_lanes(
        ctx: &Ctx,
        p: &mut Piece,
        out: &mut RangeOut,
        g: usize,
        r: usize,
        slow: i32,
        eps: __m256d,
        force: __m256d,
    ) -> __m256d {
        let m = ctx.m;
        let mut fa = [0.0; B4];
        let mut ea = [0.0; B4];
        // SAFETY: both arrays are 32 writable bytes.
        unsafe {
            _mm256_storeu_pd(fa.as_mut_ptr(), force);
            _mm256_storeu_pd(ea.as_mut_ptr(), eps);
        }
        for q in 0..B4 {
            if slow & (1 << q) != 0 {
                let c = m.class[g + q] as usize;
                fa[q] = eval_slow(
                    m.table.ea(c),
                    &mut p.se[r + q],
                    &mut p.em[r + q],
                    m.table.eps_p[c],
                    m.table.eps_r[c],
                    ea[q],
                    g + q,
                    &mut out.events,
                    m.softening,
                );
                note_own_state(p, r + q, m.table.ea(c), m.table.eps_p[c]);
            }
        }
        load4(&fa)
    }

    /// The prefetches of the chunk of bars `b0..` of the range (bars `b_lo..b_lo + nbars` of
    /// the model; `last` the first end of its last bar, `next` the first node not yet
    /// advanced): the bar arrays of the chunk [`PREFETCH_CHUNKS`] ahead, and the node arrays
    /// up to [`PREFETCH_NODES`] beyond the second ends' front (the positions) and beyond
    /// `next` (the others), from where `pf` says the earlier chunks stopped.
    #[inline]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    fn prefetch_ahead(
        ctx: &Ctx,
        p: &Piece,
        b_lo: usize,
        nbars: usize,
        b0: usize,
        last: usize,
        next: usize,
        pf: &mut (usize, usize),
    ) {
        let (a, e) = (
            b0 + PREFETCH_CHUNKS * CHUNK,
            b0 + (PREFETCH_CHUNKS + 1) * CHUNK,
        );
        let m = ctx.m;
        if ctx.kinds.is_none() {
            prefetch_lines(&m.ends[b_lo..b_lo + nbars], a, e);
        }
        let own = ctx.kinds.is_some_and(|k| k.own);
        match ctx.kinds.and_then(|k| k.class.as_deref()) {
            // Each bar's entry its own index: no entries to read.
            None if own => {}
            None => prefetch_lines(&m.class[b_lo..b_lo + nbars], a, e),
            Some(class) => prefetch_lines(&class[b_lo..b_lo + nbars], a, e),
        }
        if entries_apart(m) {
            // A table of about one entry per bar (random fields, moved nodes), its entries
            // in the bars' order: the `(l0, EA)` pairs of the chunk one short of the bars'
            // prefetch (whose classes that prefetch asked for a chunk earlier), where they
            // lie within a few chunks' span of each other. Not `eps_p`, which only bars near
            // their peak read: its lines too made the elastic steps slower
            // (`docs/performance.md`, "Random fields in the compact streams").
            let cls = &m.class[b_lo..b_lo + nbars];
            let (a, e) = (a - CHUNK, (e - CHUNK).min(nbars));
            if a < e {
                let (c0, c1) = if own {
                    (b_lo + a, b_lo + e - 1)
                } else {
                    (cls[a] as usize, cls[e - 1] as usize)
                };
                if c0 <= c1 && c1 - c0 <= 4 * CHUNK {
                    prefetch_lines(&m.table.l0_ea, c0, c1 + 1);
                }
            }
        }
        if !groups_undamaged(p.groups, b_lo + a, (b_lo + e).min(b_lo + nbars)) {
            prefetch_lines(p.own, a, e);
        }
        let tx = (last + ctx.reach + PREFETCH_NODES).min(ctx.x.len());
        if tx > pf.0 {
            prefetch_lines(ctx.x, pf.0, tx);
            if let Some(k) = ctx.kinds {
                prefetch_lines(&k.kind, pf.0, tx);
            }
            pf.0 = tx;
        }
        let tn = (next + PREFETCH_NODES).min(p.hi);
        if tn > pf.1 {
            let (from, to) = (pf.1 - p.lo, tn - p.lo);
            prefetch_lines(p.v, from, to);
            prefetch_lines(p.xn, from, to);
            match ctx.nodes {
                Some(nc) => prefetch_lines(&nc.class, pf.1, tn),
                None => {
                    prefetch_lines(ctx.dt_over_m, pf.1, tn);
                    prefetch_lines(ctx.node_constraint, pf.1, tn);
                    prefetch_lines(&m.mass, pf.1, tn);
                }
            }
            pf.1 = tn;
        }
    }

    /// Prefetches the cache lines of `s[from..to]` (clamped to `s`) into the L1 cache.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn prefetch_lines<T>(s: &[T], from: usize, to: usize) {
        let to = to.min(s.len());
        if from >= to {
            return;
        }
        let r = &s[from..to];
        let mut a = r.as_ptr() as usize & !63;
        let end = r.as_ptr() as usize + size_of_val(r);
        while a < end {
            // A hint: it reads nothing and faults on nothing (any address may be given).
            _mm_prefetch::<_MM_HINT_T0>(a as *const i8);
            a += 64;
        }
    }

    /// [`forces`] as a pointer, for the entries of type `C`.
    type Forces<C> = unsafe fn(
        &Ctx,
        &mut Piece,
        &mut RangeOut,
        (usize, usize),
        &[[u32; 2]],
        &[C],
        &mut LaneEnergy,
    ) -> usize;

    /// A range's bars' ends rebuilt from its nodes' kinds ([`crate::kinds`]), a chunk at a
    /// time: `ends[..have]` are the next bars', from the first bar of node `node` on.
    struct Rebuilt<'a> {
        kinds: &'a NodeKinds,
        /// A chunk and what one node's eight-bar copy writes beyond it.
        ends: [[u32; 2]; CHUNK + KIND_BARS],
        have: usize,
        node: usize,
    }

    impl<'a> Rebuilt<'a> {
        /// Before the first bar of node `lo`.
        fn new(kinds: &'a NodeKinds, lo: usize) -> Self {
            Rebuilt {
                kinds,
                ends: [[0; 2]; CHUNK + KIND_BARS],
                have: 0,
                node: lo,
            }
        }

        /// The ends of the next `n` bars (`n <= CHUNK`, and at most the bars left): whole
        /// nodes' bars are added until there are `n`, each node's with two vector additions of
        /// its index to its kind's offsets.
        #[inline]
        #[target_feature(enable = "avx2")]
        fn next(&mut self, n: usize) -> &[[u32; 2]] {
            assert!(n <= CHUNK);
            let k = self.kinds;
            let (kind, offsets, lens) = (&k.kind[..], &k.offsets[..], &k.len[..]);
            let (mut have, mut node) = (self.have, self.node);
            let buf = self.ends.as_mut_ptr();
            let one = _mm256_set1_epi32(1);
            let mut i = _mm256_set1_epi32(node as i32);
            while have < n {
                // `kind[node] < offsets.len() = lens.len()` (`NodeKinds::new`).
                let kd = kind[node] as usize;
                debug_assert!(kd < offsets.len() && kd < lens.len());
                // SAFETY: `kd` indexes `offsets` and `lens` (just above); `have < n <= CHUNK`,
                // so the 64 bytes from entry `have` are in `ends` (`CHUNK + KIND_BARS` long);
                // the template is 64 readable bytes.
                unsafe {
                    let t = offsets.as_ptr().add(kd).cast::<__m256i>();
                    let d = buf.add(have).cast::<__m256i>();
                    _mm256_storeu_si256(d, _mm256_add_epi32(_mm256_loadu_si256(t), i));
                    _mm256_storeu_si256(
                        d.add(1),
                        _mm256_add_epi32(_mm256_loadu_si256(t.add(1)), i),
                    );
                    have += *lens.get_unchecked(kd) as usize;
                }
                node += 1;
                i = _mm256_add_epi32(i, one);
            }
            (self.have, self.node) = (have, node);
            &self.ends[..n]
        }

        /// The first `n` bars are done: the rest (fewer than a node's) move to the front.
        #[inline]
        fn done(&mut self, n: usize) {
            self.ends.copy_within(n..n + KIND_BARS, 0);
            self.have -= n;
        }
    }

    /// The chunks of a range's bars, their forces ([`forces`]) and then the nodes they
    /// complete ([`advance_range`]); the ends and entries from the model, or (`ctx.kinds`)
    /// rebuilt from the compact streams.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn sweep<const SAMPLE: bool>(ctx: &Ctx, p: &mut Piece, out: &mut RangeOut) {
        let (lo, hi) = (p.lo, p.hi);
        let b_lo = ctx.bar_start[lo] as usize;
        let nbars = ctx.bar_start[hi] as usize - b_lo;
        let mut energy = LaneEnergy::new(ctx, lo, hi);
        let mut rebuilt = ctx.kinds.map(|k| Rebuilt::new(k, lo));
        // Every node before `next_node` has been advanced.
        let mut next_node = lo;
        let mut b0 = 0;
        // Prefetched up to: the positions, and the other node arrays.
        let mut pf = (lo, lo);
        // `forces` through pointers that the compiler cannot see through, so that it is not
        // inlined here: inlined (into a loop with two kinds of streams to read), its code and
        // registers were laid out worse, and a step took 5 % longer at 226 k bars and 15 % in
        // a run at 1.3 M (`docs/performance.md`, "Compact streams").
        let from_model: Forces<u32> = std::hint::black_box(forces::<SAMPLE, u32>);
        let from_kinds: Forces<u8> = std::hint::black_box(forces::<SAMPLE, u8>);
        // Where every bar's entry is its own index ([`NodeKinds::own`]): a chunk's entries,
        // written here rather than read from `Model::class`.
        let own = ctx.kinds.is_some_and(|k| k.own);
        let mut own_entries = [0u32; CHUNK];
        while b0 < nbars {
            let n = CHUNK.min(nbars - b0);
            let g = b_lo + b0;
            let ends = match &mut rebuilt {
                None => &ctx.m.ends[g..g + n],
                Some(r) => r.next(n),
            };
            let last = ends[n - 1][0] as usize;
            p.f.check(next_node, (last + ctx.reach).min(hi - 1));
            if ctx.prefetch {
                prefetch_ahead(ctx, p, b_lo, nbars, b0, last, next_node, &mut pf);
            }
            // SAFETY: the CPU supports AVX2 (this function runs: its caller's contract).
            let cur = unsafe {
                match ctx.kinds.and_then(|k| k.class.as_deref()) {
                    None if own => {
                        let entries = &mut own_entries[..n];
                        for (k, c) in entries.iter_mut().enumerate() {
                            // Below `u32::MAX`: `Model::class` holds every bar's index.
                            *c = (g + k) as u32;
                        }
                        from_model(ctx, p, out, (b_lo, b0), ends, entries, &mut energy)
                    }
                    None => from_model(
                        ctx,
                        p,
                        out,
                        (b_lo, b0),
                        ends,
                        &ctx.m.class[g..g + n],
                        &mut energy,
                    ),
                    Some(class) => {
                        from_kinds(ctx, p, out, (b_lo, b0), ends, &class[g..g + n], &mut energy)
                    }
                }
            };
            if let Some(r) = &mut rebuilt {
                r.done(n);
            }
            b0 += n;
            // The nodes before `cur` are complete (`cur` may have bars in the next chunk):
            // they advance in whole groups of four; after the last chunk, all of them.
            let done = if b0 < nbars {
                advanced_after(next_node, cur)
            } else {
                hi
            };
            advance_nodes(ctx, p, out, next_node, done);
            next_node = done;
        }
        advance_nodes(ctx, p, out, next_node, hi);
        if SAMPLE {
            energy.store(&mut out.energy);
        }
    }

    macro_rules! kernel {
        ($name:ident, $features:literal) => {
            #[target_feature(enable = $features)]
            pub(crate) fn $name<const SAMPLE: bool>(ctx: &Ctx, p: &mut Piece, out: &mut RangeOut) {
                sweep::<SAMPLE>(ctx, p, out)
            }
        };
    }

    kernel!(range_kernel_avx2, "avx2");
    kernel!(range_kernel_avx512, "avx2,avx512f,avx512vl");
}

#[cfg(test)]
mod tests {
    use super::{CHUNK, NODE_GROUP, Ring, ring_window_in_chunks};

    /// The vector kernels' linear softening in lanes (`simd::softening_lanes`) takes only bars
    /// that `eval_slow` moves along the softening line without an event, and gives each the
    /// force, secant and largest strain of `eval_slow`, bit for bit.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_softening_lanes_give_the_laws_bits_where_they_apply() {
        use std::arch::x86_64::*;
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        let (eps_p, eps_r) = ([1.0e-4, 1.3e-4], [5.0e-4, 9.1e-4]);
        let ea = [2.0e6, 3.7e6];
        // (entry, largest strain, strain, whether the lanes take it)
        type Case = (u32, f64, f64, bool);
        let cases: [Case; 12] = [
            (0, 2.0e-4, 2.5e-4, true),
            (0, 2.0e-4, 2.0e-4, true),
            (1, 3.3e-4, 8.9e-4, true),
            (1, 1.31e-4, 1.7e-4, true),
            (0, 1.0e-4, 2.0e-4, false),
            (0, 2.0e-4, 5.0e-4, false),
            (0, 2.0e-4, 6.0e-4, false),
            (0, 5.0e-4, 6.0e-4, false),
            (0, 2.0e-4, 1.5e-4, false),
            (0, 2.0e-4, f64::NAN, false),
            (0, 2.0e-4, f64::INFINITY, false),
            (1, 2.0e-4, -1.0e-4, false),
        ];
        for four in cases.chunks(4) {
            let c: Vec<u32> = four.iter().map(|k| k.0).collect();
            let v = |f: &dyn Fn(&Case) -> f64| {
                let a: Vec<f64> = four.iter().map(f).collect();
                // SAFETY: `a` holds 4 values.
                unsafe { _mm256_loadu_pd(a.as_ptr()) }
            };
            let (eav, em, eps) = (v(&|k| ea[k.0 as usize]), v(&|k| k.1), v(&|k| k.2));
            let er = v(&|k| eps_r[k.0 as usize]);
            let lane = |x: __m256d| {
                let mut a = [0.0; 4];
                // SAFETY: `a` is 32 writable bytes.
                unsafe { _mm256_storeu_pd(a.as_mut_ptr(), x) };
                a
            };
            // SAFETY: AVX2 is supported (checked above).
            let (lanes, f, sec) =
                unsafe { super::simd::softening_lanes(eav, &eps_p, er, &c, em, eps) };
            let (taken, f, sec) = (lane(lanes), lane(f), lane(sec));
            for (q, &(e, em0, eps0, may)) in four.iter().enumerate() {
                assert_eq!(taken[q].to_bits() != 0, may, "lane {q} of {four:?}");
                if !may {
                    continue;
                }
                let e = e as usize;
                // A damaged bar: its secant is what the softening line gave it at `em0`.
                let mut se1 = ea[e] * eps_p[e] * (eps_r[e] - em0) / (eps_r[e] - eps_p[e]) / em0;
                let mut em1 = em0;
                let mut events = Vec::new();
                let f0 = super::eval_slow(
                    ea[e],
                    &mut se1,
                    &mut em1,
                    eps_p[e],
                    eps_r[e],
                    eps0,
                    0,
                    &mut events,
                    crate::law::Softening::Linear,
                );
                assert_eq!(f[q].to_bits(), f0.to_bits(), "{four:?}");
                assert_eq!(sec[q].to_bits(), se1.to_bits());
                assert_eq!(eps0.to_bits(), em1.to_bits());
                assert!(events.is_empty());
            }
        }
    }

    /// The vector kernels' shortcut for broken bars (`simd::broken_lanes`) lets a lane skip the
    /// law's softening branch only where that branch would return `+0` (the bits of the fast
    /// path's `secant eps`) and leave the bar's state and events as they are: checked lane by
    /// lane against `eval_slow` on broken and unbroken states, `-0` secants, infinite and NaN
    /// strains, and strains below the largest.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_broken_lanes_shortcut_skips_only_what_the_law_leaves_unchanged() {
        use std::arch::x86_64::*;
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        let (ea, eps_p, eps_r) = (2.0e6, 1.0e-4, 5.0e-4);
        let table = [eps_r, 2.0 * eps_r];
        // (entry, secant, largest strain, strain, whether the shortcut may take it)
        let cases: [(u32, f64, f64, f64, bool); 12] = [
            (0, 0.0, eps_r, 6.0e-4, true),
            (0, 0.0, eps_r, eps_r, true),
            (1, 0.0, 2.0 * eps_r, 1.0, true),
            (0, -0.0, eps_r, 6.0e-4, false),
            (0, 0.0, eps_r, f64::INFINITY, false),
            (0, 0.0, eps_r, f64::NAN, false),
            (0, 0.0, eps_r, 4.0e-4, false),
            (0, 0.0, 3.0e-4, 4.0e-4, false),
            (0, 1.0e3, eps_r, 6.0e-4, false),
            (1, 0.0, eps_r, 6.0e-4, false),
            (0, 0.0, 6.0e-4, 7.0e-4, false),
            (0, ea, eps_p, 2.0e-4, false),
        ];
        for four in cases.chunks(4) {
            let c: Vec<u32> = four.iter().map(|k| k.0).collect();
            let v = |f: fn(&(u32, f64, f64, f64, bool)) -> f64| {
                let a: Vec<f64> = four.iter().map(f).collect();
                // SAFETY: `a` holds 4 values.
                unsafe { _mm256_loadu_pd(a.as_ptr()) }
            };
            let (se, em, eps) = (v(|k| k.1), v(|k| k.2), v(|k| k.3));
            let er: Vec<f64> = c.iter().map(|&e| table[e as usize]).collect();
            // SAFETY: AVX2 is supported (checked above); `er` holds 4 values.
            let mask =
                unsafe { super::simd::broken_lanes(_mm256_loadu_pd(er.as_ptr()), se, em, eps) };
            for (q, &(e, se0, em0, eps0, may)) in four.iter().enumerate() {
                let taken = mask & (1 << q) != 0;
                assert_eq!(taken, may, "lane {q} of {four:?}");
                let (mut se1, mut em1) = (se0, em0);
                let mut events = Vec::new();
                let f = super::eval_slow(
                    ea,
                    &mut se1,
                    &mut em1,
                    eps_p,
                    table[e as usize],
                    eps0,
                    0,
                    &mut events,
                    crate::law::Softening::Linear,
                );
                if taken {
                    // What the fast path gives and keeps instead (eps > 0: kk is the secant).
                    assert_eq!(f.to_bits(), (se0 * eps0).to_bits(), "{four:?}");
                    assert_eq!(f.to_bits(), 0.0f64.to_bits());
                    assert_eq!(
                        (se1.to_bits(), em1.to_bits()),
                        (se0.to_bits(), em0.to_bits())
                    );
                    assert!(events.is_empty());
                }
            }
        }
    }

    /// A chain of 100 nodes, bars `(i, i + 1)` and `(i, i + 2)` in order (reach 2; 197 bars,
    /// bars `2 i` and `2 i + 1` from node `i`).
    fn chain() -> Vec<[u32; 2]> {
        chain_of(100)
    }

    /// The chain of `chain` on `n` nodes.
    fn chain_of(n: usize) -> Vec<[u32; 2]> {
        let n = n as u32;
        let mut ends = Vec::new();
        for i in 0..n - 1 {
            ends.push([i, i + 1]);
            if i + 2 < n {
                ends.push([i, i + 2]);
            }
        }
        ends
    }

    #[test]
    fn prefetch_is_wanted_where_the_streamed_arrays_outgrow_the_cache() {
        use super::{PREFETCH_ABOVE, STREAM_BYTES, prefetch_wanted};
        // Boxes of a x a x 2a modules: (a + 1)^2 (2 a + 1) + 2 a^3 nodes; the bar counts of
        // `ldem bench` (docs/performance.md): 13 and 116 bytes per bar and node.
        let nodes = |a: usize| (a + 1) * (a + 1) * (2 * a + 1) + 2 * a * a * a;
        assert_eq!(nodes(20), 34_081);
        assert_eq!(STREAM_BYTES, (13, 116));
        // 226,080 bars: 6.9 MB, in the cache; 1,800,160 bars: 53.8 MB, from memory.
        assert!(!prefetch_wanted(226_080, nodes(20)));
        assert!(prefetch_wanted(1_800_160, nodes(40)));
        // The threshold itself, and no overflow at the largest counts.
        let per_bar = PREFETCH_ABOVE / STREAM_BYTES.0;
        assert!(!prefetch_wanted(per_bar, 0));
        assert!(prefetch_wanted(per_bar + 1, 0));
        assert!(prefetch_wanted(usize::MAX, usize::MAX));
        assert!(!prefetch_wanted(0, 0));
    }

    #[test]
    fn ring_window_counts_the_nodes_pending_while_the_chunks_sweep() {
        let ends = chain();
        let ring_window =
            |e: &[[u32; 2]], lo, hi, reach| ring_window_in_chunks(e, lo, hi, reach, 64);
        assert_eq!(ends.len(), 197);
        // Chunks of bars 0..64, 64..128, 128..192, 192..197: last first ends 31, 63, 95, 98;
        // advanced before each: nodes below 0, 28, 60, 92 (whole groups of four). Windows
        // 0..=33, 28..=65, 60..=97, 92..=99: 34, 38, 38, 8 nodes.
        assert_eq!(NODE_GROUP, 4);
        assert_eq!(ring_window(&ends, 0, 100, 2), 38);
        // Nodes 40..100 (bars 80..): chunks 80..144 and 144..197, last first ends 71 and 98;
        // advanced before each: below 40, 68. Windows 40..=73 and 68..=99: 34 and 32.
        assert_eq!(ring_window(&ends[80..], 40, 100, 2), 34);
        // A range without bars: the earlier ranges' bars reach `reach` into it.
        assert_eq!(ring_window(&[], 10, 20, 4), 5);
        assert_eq!(ring_window(&[], 10, 12, 4), 2);
        assert_eq!(ring_window(&[], 10, 10, 4), 0);
        // The kernels' chunks, on a chain of 4 CHUNK nodes (CHUNK a multiple of 8): chunk `c`
        // holds the bars of nodes `c CHUNK / 2..(c + 1) CHUNK / 2`, its last first end
        // `(c + 1) CHUNK / 2 - 1`; after it the nodes below `(c + 1) CHUNK / 2 - 4` have
        // advanced. The window of chunk `c >= 1`: from `c CHUNK / 2 - 4` to `(c + 1) CHUNK / 2
        // + 1`, CHUNK / 2 + 6 nodes (38 for chunks of 64, as above).
        assert!(CHUNK.is_multiple_of(8));
        let n = 4 * CHUNK;
        assert_eq!(super::ring_window(&chain_of(n), 0, n, 2), CHUNK / 2 + 6);
    }

    #[test]
    fn a_ring_maps_nodes_to_slots_modulo_its_length() {
        let mut sums = vec![[0.0; 4]; 8];
        let mut ring = Ring::new(&mut sums);
        ring.get_mut(3)[0] = 1.0;
        ring.get_mut(13)[1] = 2.0;
        assert_eq!(*ring.get(11), [1.0, 0.0, 0.0, 0.0]);
        assert_eq!(*ring.get(5), [0.0, 2.0, 0.0, 0.0]);
        assert_eq!(sums[3][0] + sums[5][1], 3.0);
    }

    #[test]
    fn a_ring_has_a_power_of_two_sums_each_within_one_cache_line() {
        for slots in [0, 1, 2, 3, 1000, 4096] {
            let mut lines = crate::solver::SumLine::ring(slots);
            let sums = crate::solver::SumLine::sums_mut(&mut lines);
            assert!(sums.len() >= slots.max(2) && sums.len().is_power_of_two());
            // 32-byte sums at multiples of 32 bytes: none crosses a 64-byte line.
            for s in sums.iter() {
                assert_eq!(s.as_ptr() as usize % 32, 0, "{slots} slots");
            }
            assert!(sums.iter().all(|s| *s == [0.0; 4]));
        }
    }

    #[test]
    #[should_panic(expected = "ring of 6 sums")]
    fn a_ring_is_a_power_of_two_long() {
        let mut sums = vec![[0.0; 4]; 6];
        let _ = Ring::new(&mut sums);
    }
}
