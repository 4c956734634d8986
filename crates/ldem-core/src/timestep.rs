//! Stable time steps from the model itself (`docs/model.md` §5).
//!
//! Central differences are stable for `dt <= 2 / omega_max`, `omega_max^2` the largest
//! eigenvalue of `M^-1 K`; mass-proportional damping does not change the limit. With the
//! undamaged stiffness (damage only lowers it), `K` is the sum over bars of
//! `k_b [n n^T, -n n^T; -n n^T, n n^T]`, `k_b = EA / l0`, `n` the bar's unit direction.
//! Constrained degrees of freedom only remove rows and columns, which cannot raise the
//! largest eigenvalue (interlacing), so a bound of the free lattice holds for any loading.
//!
//! - [`bar_gershgorin`]: a rigorous upper bound of `omega_max^2`, Gershgorin's bound of the
//!   bar-space form `C^1/2 B M^-1 B^T C^1/2` (same nonzero eigenvalues), scaled by a positive
//!   vector from a few power iterations on its absolute values ("The bar-space bound").
//! - [`gershgorin`]: a rigorous, looser upper bound, the smaller of the Gershgorin
//!   bounds of `M^-1 K` (row sums `sum_j |K_ij| / m_i`) and of the symmetric
//!   `M^-1/2 K M^-1/2` (`sum_j |K_ij| / sqrt(m_i m_j)`); both have the eigenvalues of `M^-1 K`.
//! - [`lanczos`] and [`power_iteration`]: estimates of `omega_max^2` from below (a Ritz value,
//!   a Rayleigh quotient of `M^-1/2 K M^-1/2`), for reporting how conservative a bound is.
//!
//! For the infinite lattice at `nu = 0.25` the Gershgorin bound is `omega^2 <= 22.4 c^2 / L^2`
//! (a corner node: 4 k_n from its axial normal bars + 16 k_d from its diagonals per row, with
//! `k_n = 0.4 E L`, `k_d = 0.6 E L`, `m = rho L^3 / 2`), i.e. `dt <= 0.4226 L / c`; the
//! bar-space bound tends to `14.87 c^2 / L^2`, `dt <= 0.5187 L / c`; the exact limit is
//! `0.6455 L / c` (`0.557 L / c` on a free body's corners).

use crate::model::Model;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU32, Ordering};

/// Unit direction and stiffness `EA / l0` of a bar in the reference configuration.
fn bar_axis(model: &Model, b: usize) -> ([f64; 3], f64) {
    let [i, j] = model.ends[b];
    let (pi, pj) = (model.positions[i as usize], model.positions[j as usize]);
    let d = [pj[0] - pi[0], pj[1] - pi[1], pj[2] - pi[2]];
    let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    ([d[0] / l, d[1] / l, d[2] / l], model.ea(b) / model.l0(b))
}

/// A rigorous upper bound of `omega_max` \[rad/s\] (Gershgorin, see the module docs).
///
/// On a model whose bars are grouped by their first end (every prepared case), the nodes are
/// summed in parallel, each over its bars in increasing order; otherwise in one pass over the
/// bars. Both add each node's terms in bar order:
/// the same bits.
pub fn gershgorin(model: &Model) -> f64 {
    if grouped_by_first_end(model) {
        gershgorin_on(model, &NodeEnds::new(model))
    } else {
        gershgorin_plain(model)
    }
}

/// Whether the bars are grouped by their first end, as `Model::sort_bars` leaves them.
fn grouped_by_first_end(model: &Model) -> bool {
    model.ends.windows(2).all(|w| w[0][0] <= w[1][0])
}

/// Bar `b`'s Gershgorin terms at its end `node`: `v_a = k |n_a| (|n_x| + |n_y| + |n_z|)` per
/// row `a`, added as `2 v_a` to the row sums of `K` (to be divided by `m_node`) and as
/// `v_a / m_node + v_a / sqrt(m_i m_j)` to those of `M^-1/2 K M^-1/2` (the node's diagonal
/// block and its off-diagonal block with the other end).
#[inline]
fn gershgorin_terms(model: &Model, b: usize, node: usize, rows: &mut [f64; 3], sym: &mut [f64; 3]) {
    let (n, k) = bar_axis(model, b);
    let [i, j] = model.ends[b];
    let s = n[0].abs() + n[1].abs() + n[2].abs();
    let cross = 1.0 / (model.mass[i as usize] * model.mass[j as usize]).sqrt();
    let m = model.mass[node];
    for a in 0..3 {
        let v = k * n[a].abs() * s;
        rows[a] += 2.0 * v;
        sym[a] += v / m + v * cross;
    }
}

/// The larger of two pairs of maxima (`M^-1 K`'s and `M^-1/2 K M^-1/2`'s row sums).
fn max2(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    (a.0.max(b.0), a.1.max(b.1))
}

/// [`gershgorin`] node by node in parallel: each node's row sums over its bars in increasing
/// order, the order of [`gershgorin_plain`]'s additions to it (the same bits).
fn gershgorin_on(model: &Model, ends: &NodeEnds) -> f64 {
    let (left, symmetric) = gershgorin_rows(model, ends, 0, model.node_count());
    left.min(symmetric).sqrt()
}

/// The largest row sums of `M^-1 K` and of `M^-1/2 K M^-1/2` over the nodes `first..last`,
/// each node's over its bars in increasing order: [`gershgorin_on`]'s maxima, which over
/// several node ranges are the maxima of each range's (a maximum has no order).
fn gershgorin_rows(model: &Model, ends: &NodeEnds, first: usize, last: usize) -> (f64, f64) {
    ends.blocks_in(first, last)
        .into_par_iter()
        .map(|(first, last)| {
            let (mut bars, mut is_first) = (Vec::new(), Vec::new());
            let mut top = (0.0f64, 0.0f64);
            for i in first..last {
                let m = model.mass[i];
                if m <= 0.0 {
                    continue;
                }
                ends.node_bars(i, &mut bars, &mut is_first);
                let (mut rows, mut sym) = ([0.0f64; 3], [0.0f64; 3]);
                for &b in &bars {
                    gershgorin_terms(model, b as usize, i, &mut rows, &mut sym);
                }
                for a in 0..3 {
                    top = max2(top, (rows[a] / m, sym[a]));
                }
            }
            top
        })
        .reduce(|| (0.0, 0.0), max2)
}

/// [`gershgorin`] in one pass over the bars, in bar order, for a model in any bar order.
fn gershgorin_plain(model: &Model) -> f64 {
    let nn = model.node_count();
    // Per node and row: the terms of every bar at it (`gershgorin_terms`), in bar order.
    let mut rows = vec![[0.0f64; 3]; nn];
    let mut sym = vec![[0.0f64; 3]; nn];
    for b in 0..model.bar_count() {
        for i in model.ends[b] {
            let i = i as usize;
            gershgorin_terms(model, b, i, &mut rows[i], &mut sym[i]);
        }
    }
    let mut top = (0.0f64, 0.0f64);
    for i in 0..nn {
        let m = model.mass[i];
        if m <= 0.0 {
            continue;
        }
        for a in 0..3 {
            top = max2(top, (rows[i][a] / m, sym[i][a]));
        }
    }
    top.0.min(top.1).sqrt()
}

/// Scaling iterations of [`bar_gershgorin`] the case preparation uses.
pub const BAR_ITERATIONS: usize = 4;

/// The start vector's weight on light nodes, see [`bar_gershgorin`].
const START_EXPONENT: f64 = 0.4;

/// The starts of compressed rows over `nn` nodes, one entry per node in `nodes`: row `i` is
/// `start[i]..start[i + 1]`.
fn row_starts<'a, T>(nn: usize, nodes: impl Iterator<Item = &'a u32>) -> Vec<T>
where
    T: Copy + Default + std::ops::AddAssign + From<u8>,
{
    let mut start = vec![T::default(); nn + 1];
    for &i in nodes {
        start[i as usize + 1] += T::from(1);
    }
    for i in 0..nn {
        let s = start[i];
        start[i + 1] += s;
    }
    start
}

/// The nodes' bars as compressed rows: the bars of node `i` are
/// `bars[start[i]..start[i + 1]]`, in increasing bar order (deterministic).
struct Incidence {
    start: Vec<usize>,
    bars: Vec<u32>,
}

impl Incidence {
    fn new(model: &Model) -> Incidence {
        let nn = model.node_count();
        let start: Vec<usize> = row_starts(nn, model.ends.iter().flatten());
        let mut fill = start.clone();
        let mut bars = vec![0u32; start[nn]];
        for (b, e) in model.ends.iter().enumerate() {
            for &i in e {
                bars[fill[i as usize]] = b as u32;
                fill[i as usize] += 1;
            }
        }
        Incidence { start, bars }
    }
}

/// A rigorous upper bound of `omega_max` \[rad/s\], tighter than [`gershgorin`]: the
/// Gershgorin bound of the bar-space form of the same eigenproblem, scaled by a positive
/// vector from `iterations` steps of a power iteration on its absolute values
/// (`docs/model.md` §5, "The bar-space bound").
///
/// With `K = B^T C B` (`B` the bars' elongations per displacement, `C = diag(EA / l0)`),
/// `M^-1 K` has the nonzero eigenvalues of `G = C^1/2 B M^-1 B^T C^1/2`, whose entries are
/// `G_ab = sqrt(k_a k_b) sum_(i shared) (+-) (n_a . n_b) / m_i`. For every positive `u`,
/// `lambda_max <= rho(|G|) <= max_a (|G| u)_a / u_a` (Gershgorin on `D^-1 G D`, `D = diag(u)`);
/// starting from `u_a = sqrt(k_a) (m_i m_j)^-0.4`, each `u <- |G| u` can only lower that
/// maximum. The smallest maximum met is returned, raised by `1e-12` relative for round-off.
/// Every node's bars are summed in a fixed order: the same bytes on any number of threads.
pub fn bar_gershgorin(model: &Model, iterations: usize) -> f64 {
    bar_gershgorin_with(model, iterations, None).0
}

/// [`bar_gershgorin`] and the model's [`gershgorin`] bound `g` (given, or computed here on
/// the bars' incidence this bound builds anyway), whose square scales the rows (every stored
/// value is then of order one, within the range of an f32 in any units).
fn bar_gershgorin_with(model: &Model, iterations: usize, g: Option<f64>) -> (f64, f64) {
    let nb = model.bar_count();
    if nb == 0 {
        // Without bars every row sum is 0, Gershgorin's too.
        return (0.0, g.unwrap_or(0.0));
    }
    for e in &model.ends {
        if e.iter().any(|&i| model.mass[i as usize] <= 0.0) {
            // A bar on a node without mass: no step is stable.
            return (f64::INFINITY, g.unwrap_or_else(|| gershgorin(model)));
        }
    }
    if !grouped_by_first_end(model) {
        // The lean layout below wants the bars grouped by their first end, as
        // `Model::sort_bars` leaves them (every prepared case is); the bound of the same
        // matrix with its bars renumbered, scaled by this model's own Gershgorin bound.
        let g = g.unwrap_or_else(|| gershgorin_plain(model));
        let mut sorted = model.clone();
        sorted.sort_bars();
        return (bar_gershgorin_with(&sorted, iterations, Some(g)).0, g);
    }
    let ends = NodeEnds::new(model);
    let g = g.unwrap_or_else(|| gershgorin_on(model, &ends));
    (
        bar_gershgorin_grouped(
            model,
            &ends,
            iterations,
            g,
            &mut Whole {
                nodes: model.node_count(),
                one_pass: true,
                vector: true,
                direct: true,
            },
        ),
        g,
    )
}

/// Where the rows of [`bar_gershgorin`] are summed: over every node of one model
/// ([`Whole`]), or over the own nodes of one part of a lattice in parts
/// (`part::bounds_in_parts`), which exchanges with the other parts the values of the bars
/// they share and takes the maxima over all parts. Every bar's values are computed from the
/// same inputs in the same order either way: the same bits.
pub(crate) trait Spread {
    /// The nodes `first..last` of the model whose rows this part sums: each node of the
    /// whole lattice is summed by exactly one part.
    fn nodes(&self) -> (usize, usize);
    /// Each of `v`'s values, the largest over every part (exact: a maximum has no order).
    fn max(&mut self, v: Vec<f64>) -> Vec<f64>;
    /// After the rows of the first ends: `w` of the bars whose second end another part owns
    /// go to it, and those of this part's halo bars (whose first end another part owns) come
    /// in.
    fn forward(&mut self, w: &[AtomicU32]);
    /// After the rows of the second ends: `w` of the halo bars go back to the parts that own
    /// their first end, and those of the own bars whose second end another part owns come in.
    fn backward(&mut self, w: &[AtomicU32]);
    /// Whether an iteration's two passes may be one ([`rows`] with `BOTH`): only where
    /// nothing is exchanged between them.
    fn one_pass(&self) -> bool {
        false
    }
    /// Whether the rows may take the CPU's vector build (`false` only to compare it with the
    /// plain one: the same bits).
    fn vector(&self) -> bool {
        true
    }
    /// Whether a node's bars may be gathered into the fixed arrays of [`rows`]'s direct route
    /// (`false` only to compare it with the general one: the same bits).
    fn direct(&self) -> bool {
        true
    }
}

/// One model, all its nodes: nothing to exchange, so its iterations take one pass
/// (`one_pass`; `false` only to compare the routes).
struct Whole {
    nodes: usize,
    one_pass: bool,
    vector: bool,
    direct: bool,
}

impl Spread for Whole {
    fn nodes(&self) -> (usize, usize) {
        (0, self.nodes)
    }
    fn max(&mut self, v: Vec<f64>) -> Vec<f64> {
        v
    }
    fn forward(&mut self, _: &[AtomicU32]) {}
    fn backward(&mut self, _: &[AtomicU32]) {}
    fn one_pass(&self) -> bool {
        self.one_pass
    }
    fn vector(&self) -> bool {
        self.vector
    }
    fn direct(&self) -> bool {
        self.direct
    }
}

/// [`bar_gershgorin`] of a model whose bars are grouped by their first end, every bar's ends
/// with a positive mass and at least one bar in the lattice, given its Gershgorin bound `g`
/// (of the whole lattice), summed over `spread`'s nodes.
fn bar_gershgorin_grouped(
    model: &Model,
    ends: &NodeEnds,
    iterations: usize,
    g: f64,
    spread: &mut dyn Spread,
) -> f64 {
    let nb = model.bar_count();
    let scale = if g.is_finite() && g > 0.0 { g * g } else { 1.0 };
    let t = model.table();
    let sqrt_k: Vec<f64> = (0..t.len()).map(|c| (t.ea(c) / t.l0(c)).sqrt()).collect();
    // The start: u_a = sqrt(k_a) (m_i m_j)^-0.4, heavier on bars between light nodes (the
    // body's edges and corners, where the highest modes live), scaled to a largest entry of
    // 1 and stored as f32: any positive u is rigorous, and the rows are summed in f64 from
    // the stored values (`docs/model.md` §5, "Its memory").
    // A body has a few distinct masses, so the power of the last product of masses is kept
    // (`memo`): the same value, without a `powf` per bar.
    let start = |memo: &mut Option<(u64, f64)>, b: usize| {
        let [i, j] = model.ends[b];
        let p = model.mass[i as usize] * model.mass[j as usize];
        let power = match *memo {
            Some((bits, power)) if bits == p.to_bits() => power,
            _ => {
                let power = p.powf(-START_EXPONENT);
                *memo = Some((p.to_bits(), power));
                power
            }
        };
        sqrt_k[model.class[b] as usize] * power
    };
    let top = (0..nb)
        .into_par_iter()
        .map_init(|| None, start)
        .reduce(|| 0.0, f64::max);
    // Over every part's bars: the whole lattice's largest (each part's bars are some of the
    // whole's, and together they are all of them).
    let top = spread.max(vec![top])[0];
    let mut u: Vec<f32> = (0..nb)
        .into_par_iter()
        .map_init(|| None, |memo, b| to_positive_f32(start(memo, b) / top))
        .collect();
    // Per bar: the row sum of its first end (rounded up), then `(|G| u)_a` (rounded).
    let w: Vec<AtomicU32> = (0..nb).map(|_| AtomicU32::new(0)).collect();
    let (first, last) = spread.nodes();
    // The one-pass route's blocks (a whole lattice): at least eight times the bars' reach (the
    // largest `j - i`, about a plane of nodes), so that few bars reach from one block into an
    // earlier one (those wait in a list, 16 bytes each, until every block is done: about one
    // in twenty; blocks of 2,048 nodes listed most of them at 4.5 M bars and more).
    let one_pass = spread.one_pass();
    let blocks = if one_pass {
        let reach = model
            .ends
            .par_iter()
            .map(|e| e[1].saturating_sub(e[0]) as usize)
            .max()
            .unwrap_or(0);
        NodeEnds::blocks_of(first, last, reach.saturating_mul(8).max(2048))
    } else {
        ends.blocks_in(first, last)
    };
    let mut best = f64::INFINITY;
    for it in 0..=iterations {
        let rows = Rows {
            model,
            ends,
            u: &u,
            w: &w,
            inv_scale: 1.0 / scale,
            sqrt_k: &sqrt_k,
            vector: spread.vector(),
            direct: spread.direct(),
        };
        let (ratio, top) = if one_pass {
            // One pass: each node's rows of both kinds from one gathering of its bars; a
            // bar's `(|G| u)_a` where its second end is summed if its first end's row is
            // already in `w` (the same block, summed before in node order), else once every
            // block is done. The same values from the same inputs as the two passes below.
            let done: Vec<_> = blocks
                .par_iter()
                .map(|&(first, last)| {
                    let mut late = Vec::new();
                    let found = rows_dispatch::<false, true>(&rows, first, last, &mut late);
                    (found, late)
                })
                .collect();
            done.par_iter()
                .map(|((r, t), late)| {
                    let (r2, t2) = rows.second_end_all(late);
                    (r.max(r2), t.max(t2))
                })
                .reduce(|| (0.0, 0.0), |a, b| (a.0.max(b.0), a.1.max(b.1)))
        } else {
            blocks.par_iter().for_each(|&(first, last)| {
                rows_dispatch::<true, false>(&rows, first, last, &mut Vec::new());
            });
            spread.forward(&w);
            // (|G| u)_a = sqrt(k_a) (both ends' sums); the bound is the largest ratio to u_a.
            // Each bar's is computed at its second end, by one part.
            blocks
                .par_iter()
                .map(|&(first, last)| {
                    rows_dispatch::<false, false>(&rows, first, last, &mut Vec::new())
                })
                .reduce(|| (0.0, 0.0), |a, b| (a.0.max(b.0), a.1.max(b.1)))
        };
        let (ratio, top) = match spread.max(vec![ratio, top])[..] {
            [r, t] => (r, t),
            _ => (ratio, top),
        };
        best = best.min(ratio);
        if it == iterations {
            break;
        }
        spread.backward(&w);
        // u <- |G| u, scaled to a largest entry of 1 (ratios do not change).
        u.par_iter_mut().zip(w.par_iter()).for_each(|(u, w)| {
            *u = to_positive_f32(f32::from_bits(w.load(Ordering::Relaxed)) as f64 / top);
        });
    }
    (best * scale * (1.0 + 1e-12)).sqrt()
}

/// `x > 0` to the nearest f32, kept positive (an entry of a scaling vector).
#[inline]
fn to_positive_f32(x: f64) -> f32 {
    (x as f32).max(f32::MIN_POSITIVE)
}

/// `x >= 0` to an f32 at least `x` (a row sum kept as an upper bound).
#[inline]
fn up_f32(x: f64) -> f32 {
    let y = x as f32;
    if (y as f64) < x { y.next_up() } else { y }
}

/// Steps of the grid of [`bar_space_bound`]'s ratio: 1/4096.
pub const RATIO_GRID: f64 = 4096.0;

/// The bar-space bound as the time-step bound of a case: [`gershgorin`] times the ratio
/// [`bar_gershgorin`] / [`gershgorin`] rounded up to a multiple of `1 / RATIO_GRID` (and at
/// most 1). It is rigorous (never below [`bar_gershgorin`], never above [`gershgorin`]) and
/// loses at most 1/4096 of the step. The rounding makes it as exactly similar as Gershgorin's:
/// the ratio is dimensionless, so two similar cases (the same lattice in other units) give it
/// to round-off, hence the same rounded ratio (unless it falls within round-off of a grid
/// point), and their bounds scale as [`gershgorin`]'s, which is a plain sum of `EA / (l0 m)`
/// terms; [`bar_gershgorin`]'s square roots and powers do not scale exactly (`docs/model.md`
/// §5).
pub fn bar_space_bound(model: &Model, iterations: usize) -> f64 {
    bar_space_and_gershgorin(model, iterations).0
}

/// [`bar_space_bound`] and [`gershgorin`] (which it is computed from) in one call.
pub fn bar_space_and_gershgorin(model: &Model, iterations: usize) -> (f64, f64) {
    let (b, g) = bar_gershgorin_with(model, iterations, None);
    (bar_space_of(b, g), g)
}

/// [`bar_space_bound`] from [`bar_gershgorin`] `b` and [`gershgorin`] `g`.
fn bar_space_of(b: f64, g: f64) -> f64 {
    if !(g.is_finite() && g > 0.0 && b.is_finite()) {
        // No bars (0), or a bar on a node without mass (no step is stable).
        return if b.is_finite() { g } else { f64::INFINITY };
    }
    let ratio = ((b / g) * RATIO_GRID).ceil() / RATIO_GRID;
    g * ratio.min(1.0)
}

/// The whole lattice's [`bar_space_and_gershgorin`] (`iterations` given) or [`gershgorin`]
/// (twice), summed by one part of it over `spread`'s nodes (`part::bounds_in_parts`): every
/// part calls it at once and gets the same two numbers, those of the whole lattice's model,
/// bit for bit. `model`'s bars are grouped by their first end, and it holds every bar at the
/// nodes `spread` sums.
pub(crate) fn bounds_spread(
    model: &Model,
    iterations: Option<usize>,
    spread: &mut dyn Spread,
) -> (f64, f64) {
    let ends = NodeEnds::new(model);
    let (first, last) = spread.nodes();
    let (left, symmetric) = gershgorin_rows(model, &ends, first, last);
    let massless = model
        .ends
        .iter()
        .any(|e| e.iter().any(|&i| model.mass[i as usize] <= 0.0));
    let flags = [model.bar_count() > 0, massless].map(|f| f64::from(u8::from(f)));
    let (left, symmetric, has_bars, massless) =
        match spread.max(vec![left, symmetric, flags[0], flags[1]])[..] {
            [l, s, b, m] => (l, s, b > 0.0, m > 0.0),
            _ => (left, symmetric, flags[0] > 0.0, flags[1] > 0.0),
        };
    let g = left.min(symmetric).sqrt();
    let Some(iterations) = iterations else {
        return (g, g);
    };
    let b = if !has_bars {
        0.0
    } else if massless {
        f64::INFINITY
    } else {
        bar_gershgorin_grouped(model, &ends, iterations, g, spread)
    };
    (bar_space_of(b, g), g)
}

/// Whether a part's model can be bounded by [`bounds_spread`] (its bars grouped by their
/// first end).
pub(crate) fn spreadable(model: &Model) -> bool {
    grouped_by_first_end(model)
}

/// The bars at each node of a model whose bars are grouped by their first end: those whose
/// first end is node `i` are `first[i]..first[i + 1]` (a range of bar numbers, no list), those
/// whose second end it is `second_bars[second[i]..second[i + 1]]`, in increasing order.
/// 4 bytes per bar and 8 per node (`docs/model.md` §5, "Its memory").
struct NodeEnds {
    first: Vec<u32>,
    second: Vec<u32>,
    second_bars: Vec<u32>,
}

impl NodeEnds {
    fn new(model: &Model) -> NodeEnds {
        let nn = model.node_count();
        let first: Vec<u32> = row_starts(nn, model.ends.iter().map(|e| &e[0]));
        let second: Vec<u32> = row_starts(nn, model.ends.iter().map(|e| &e[1]));
        let mut fill = second.clone();
        let mut second_bars = vec![0u32; model.bar_count()];
        for (b, e) in model.ends.iter().enumerate() {
            let f = &mut fill[e[1] as usize];
            second_bars[*f as usize] = b as u32;
            *f += 1;
        }
        NodeEnds {
            first,
            second,
            second_bars,
        }
    }

    /// The nodes `first..last` in ranges of `BLOCK` nodes: the unit of parallel work. Every
    /// value depends only on its node, so the result is the same for any number of threads.
    fn blocks_in(&self, first: usize, last: usize) -> Vec<(usize, usize)> {
        Self::blocks_of(first, last, 2048)
    }

    /// The nodes `first..last` in ranges of `size` nodes.
    fn blocks_of(first: usize, last: usize, size: usize) -> Vec<(usize, usize)> {
        (first..last)
            .step_by(size)
            .map(|c| (c, (c + size).min(last)))
            .collect()
    }

    /// The bars of node `i` in increasing order into `bars`, with `true` in `is_first` where
    /// `i` is the bar's first end (a bar with both ends at `i` comes twice, as in the matrix).
    fn node_bars(&self, i: usize, bars: &mut Vec<u32>, is_first: &mut Vec<bool>) {
        bars.clear();
        is_first.clear();
        let mut f = self.first[i]..self.first[i + 1];
        let sec = &self.second_bars[self.second[i] as usize..self.second[i + 1] as usize];
        // The bars are grouped by their first end, so those whose second end is `i` (first
        // end below `i`) all come before those whose first end it is: the two lists one after
        // the other, unless a bar has both ends at `i`.
        if sec.last().is_none_or(|&b| b < f.start) {
            bars.extend_from_slice(sec);
            bars.extend(f.clone());
            is_first.resize(sec.len(), false);
            is_first.resize(bars.len(), true);
            return;
        }
        let mut s = sec.iter().copied().peekable();
        loop {
            let take_first = match (f.start < f.end, s.peek()) {
                (true, Some(&b)) => f.start <= b,
                (true, None) => true,
                (false, Some(_)) => false,
                (false, None) => break,
            };
            if take_first {
                bars.push(f.start);
                f.start += 1;
            } else {
                bars.push(s.next().unwrap());
            }
            is_first.push(take_first);
        }
    }
}

/// What the rows of `|G| u` are made from: the model, its bars at each node, the scaling
/// vector `u` and, per bar, `w`: the row sum of its first end after the first pass (rounded
/// up), `(|G| u)_a` after the second (f32 bits).
struct Rows<'a> {
    model: &'a Model,
    ends: &'a NodeEnds,
    u: &'a [f32],
    w: &'a [AtomicU32],
    /// `1 / gershgorin^2`: the rows of `|G| / gershgorin^2`, of order one.
    inv_scale: f64,
    /// `sqrt(EA / l0)` per entry of the model's table.
    sqrt_k: &'a [f64],
    /// Whether the rows may take the CPU's vector build ([`Spread::vector`]).
    vector: bool,
    /// Whether a node's bars may be gathered directly ([`Spread::direct`]).
    direct: bool,
}

/// Rows of [`rows`] summed side by side.
const ROW_LANES: usize = 8;

/// One pass over the nodes `first..last` ([`rows`]); the AVX2 build of the same loop where the
/// CPU has it: each row's sum runs over the node's bars in the same order in every lane, with
/// no fused multiply-add, so the bits are those of the plain build.
fn rows_dispatch<const FIRST: bool, const BOTH: bool>(
    r: &Rows,
    first: usize,
    last: usize,
    late: &mut Vec<(u32, f64)>,
) -> (f64, f64) {
    #[cfg(target_arch = "x86_64")]
    if r.vector && std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        return unsafe { rows_avx2::<FIRST, BOTH>(r, first, last, late) };
    }
    rows::<FIRST, BOTH, false>(r, first, last, late)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn rows_avx2<const FIRST: bool, const BOTH: bool>(
    r: &Rows,
    first: usize,
    last: usize,
    late: &mut Vec<(u32, f64)>,
) -> (f64, f64) {
    rows::<FIRST, BOTH, true>(r, first, last, late)
}

/// The [`ROW_LANES`] rows of [`rows`] over a node's columns (its bars' unit directions `nx`,
/// `ny`, `nz` and `v_b` in `vb`): per lane and column `row += |n_a . n_b| v_b`, the rows of
/// the lanes' bars `a` (directions `xs`, `ys`, `zs`), each over the columns in their order.
#[inline(always)]
fn lane_rows(
    xs: &[f64; ROW_LANES],
    ys: &[f64; ROW_LANES],
    zs: &[f64; ROW_LANES],
    columns: (&[f64], &[f64], &[f64], &[f64]),
) -> [f64; ROW_LANES] {
    let (nx, ny, nz, vb) = columns;
    let mut row = [0.0f64; ROW_LANES];
    for (((&a, &b), &c), &v) in nx.iter().zip(ny).zip(nz).zip(vb) {
        for l in 0..ROW_LANES {
            row[l] += (xs[l] * a + ys[l] * b + zs[l] * c).abs() * v;
        }
    }
    row
}

/// [`lane_rows_avx2`] where `VECTOR` (inside [`rows_avx2`]), else [`lane_rows`].
#[inline(always)]
fn lanes<const VECTOR: bool>(
    xs: &[f64; ROW_LANES],
    ys: &[f64; ROW_LANES],
    zs: &[f64; ROW_LANES],
    columns: (&[f64], &[f64], &[f64], &[f64]),
) -> [f64; ROW_LANES] {
    #[cfg(target_arch = "x86_64")]
    if VECTOR {
        // SAFETY: `VECTOR` only in `rows_avx2`, called where the CPU has AVX2.
        return unsafe { lane_rows_avx2(xs, ys, zs, columns) };
    }
    lane_rows(xs, ys, zs, columns)
}

/// [`lane_rows`] in two 256-bit vectors of four lanes; the columns as there
/// (`row += ((x a + y b) + z c).abs() v` per lane and column): the plain loop's operations in
/// its order (no fused multiply-add), so the same bits. The compiler had built the plain loop
/// with four lanes in a vector and four in scalar instructions, packed into a vector per
/// column.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn lane_rows_avx2(
    xs: &[f64; ROW_LANES],
    ys: &[f64; ROW_LANES],
    zs: &[f64; ROW_LANES],
    columns: (&[f64], &[f64], &[f64], &[f64]),
) -> [f64; ROW_LANES] {
    use std::arch::x86_64::*;
    const _: () = assert!(ROW_LANES == 8, "two vectors of four lanes");
    let (nx, ny, nz, vb) = columns;
    // SAFETY: each array is 8 readable f64s: 4 at its start and 4 after them.
    let load = |a: &[f64; ROW_LANES]| unsafe {
        (
            _mm256_loadu_pd(a.as_ptr()),
            _mm256_loadu_pd(a.as_ptr().add(4)),
        )
    };
    let (x0, x1) = load(xs);
    let (y0, y1) = load(ys);
    let (z0, z1) = load(zs);
    let sign = _mm256_set1_pd(-0.0);
    let (mut r0, mut r1) = (_mm256_setzero_pd(), _mm256_setzero_pd());
    for (((&a, &b), &c), &v) in nx.iter().zip(ny).zip(nz).zip(vb) {
        let (a, b, c, v) = (
            _mm256_set1_pd(a),
            _mm256_set1_pd(b),
            _mm256_set1_pd(c),
            _mm256_set1_pd(v),
        );
        let d0 = _mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(x0, a), _mm256_mul_pd(y0, b)),
            _mm256_mul_pd(z0, c),
        );
        let d1 = _mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(x1, a), _mm256_mul_pd(y1, b)),
            _mm256_mul_pd(z1, c),
        );
        r0 = _mm256_add_pd(r0, _mm256_mul_pd(_mm256_andnot_pd(sign, d0), v));
        r1 = _mm256_add_pd(r1, _mm256_mul_pd(_mm256_andnot_pd(sign, d1), v));
    }
    let mut row = [0.0f64; ROW_LANES];
    // SAFETY: `row` is 8 writable f64s: 4 at its start and 4 after them.
    unsafe {
        _mm256_storeu_pd(row.as_mut_ptr(), r0);
        _mm256_storeu_pd(row.as_mut_ptr().add(4), r1);
    }
    row
}

impl Rows<'_> {
    /// `v_b = sqrt(k_b) u_b` of bar `b`.
    #[inline(always)]
    fn v(&self, b: usize) -> f64 {
        self.u[b] as f64 * self.sqrt_k[self.model.class[b] as usize]
    }

    /// `(|G| u)_a = sqrt(k_a) (w[a] + row)` of bar `a` from its second end's `row`, stored in
    /// `w[a]`; returns it with its ratio to `u_a`.
    #[inline(always)]
    fn second_end(&self, a: usize, row: f64) -> (f64, f64) {
        let w0 = f32::from_bits(self.w[a].load(Ordering::Relaxed)) as f64;
        let g = self.sqrt_k[self.model.class[a] as usize] * (w0 + row);
        self.w[a].store((g as f32).to_bits(), Ordering::Relaxed);
        (g / self.u[a] as f64, g)
    }

    /// [`Rows::second_end`] of each `(a, row)`; the largest ratio and `(|G| u)_a`.
    fn second_end_all(&self, late: &[(u32, f64)]) -> (f64, f64) {
        let (mut ratio, mut top) = (0.0f64, 0.0f64);
        for &(a, row) in late {
            let (r, g) = self.second_end(a as usize, row);
            ratio = ratio.max(r);
            top = top.max(g);
        }
        (ratio, top)
    }
}

/// For each node `i` of `first..last` and each bar `a` at it whose first end (`FIRST`) or
/// second end (not `FIRST`) is `i`: the row `sum_b |n_a . n_b| v_b / m_i` over the node's bars
/// `b` in increasing order, `v_b = sqrt(k_b) u_b`. `FIRST`: stored in `w[a]` rounded up.
/// Otherwise `(|G| u)_a = sqrt(k_a) (w[a] + row)` is stored in `w[a]` (each bar has one second
/// end, so one node writes it) and the largest `(|G| u)_a / u_a` and `(|G| u)_a` returned.
/// `BOTH` (one whole model): both at each node, the first ends' rows first; a bar whose first
/// end lies before `first` (its row perhaps not yet in `w`) goes to `late` with its second
/// end's row instead, for [`Rows::second_end_all`] once every block's pass is done.
/// `VECTOR`: built inside [`rows_avx2`], whose rows' lanes take [`lane_rows_avx2`] ([`lanes`]).
///
/// A node of at most [`DIRECT_BARS`] bars, those whose second end it is all below those whose
/// first end it is (every node but one with a bar from itself to itself), takes the direct
/// route: its bars' columns written straight into fixed arrays, those of the bars whose second
/// end it is first (the bars' order), each row's lanes read from them in place. Otherwise the
/// general route gathers the node's bars into lists ([`NodeEnds::node_bars`]) and each row's
/// lanes from them. Both compute the same values in the same order (the same bits; the
/// general route took about 2,700 instructions per node and pass on a box, most of them
/// moving the lists, `docs/performance.md`, "Preparing a case").
#[inline(always)]
fn rows<const FIRST: bool, const BOTH: bool, const VECTOR: bool>(
    r: &Rows,
    first: usize,
    last: usize,
    late: &mut Vec<(u32, f64)>,
) -> (f64, f64) {
    let mut out = RowsOut {
        ratio: 0.0,
        top: 0.0,
        late,
    };
    let mut general = General::default();
    // Written once and reused: a lane past a node's bars reads what an earlier node left (any
    // finite value; its row is not used).
    let mut direct = Direct {
        x: [0.0; DIRECT_COLUMNS],
        y: [0.0; DIRECT_COLUMNS],
        z: [0.0; DIRECT_COLUMNS],
        v: [0.0; DIRECT_COLUMNS],
        bar: [0; DIRECT_COLUMNS],
        from: [0; DIRECT_COLUMNS],
    };
    for i in first..last {
        if !(r.direct && direct_node::<FIRST, BOTH, VECTOR>(r, i, first, &mut direct, &mut out)) {
            general_node::<FIRST, BOTH, VECTOR>(r, i, first, &mut general, &mut out);
        }
    }
    (out.ratio, out.top)
}

/// What [`rows`] finds: the largest ratio and `(|G| u)_a`, and the bars left for later.
struct RowsOut<'l> {
    ratio: f64,
    top: f64,
    late: &'l mut Vec<(u32, f64)>,
}

/// The most bars of a node on [`rows`]'s direct route (14 on the Nayfeh-Hefzy lattice).
const DIRECT_BARS: usize = 24;
/// Its arrays' length: room for a last group of [`ROW_LANES`] lanes read in place.
const DIRECT_COLUMNS: usize = DIRECT_BARS + ROW_LANES;

/// A node's columns on [`rows`]'s direct route: unit directions, `v_b`, the bar and its
/// first end.
struct Direct {
    x: [f64; DIRECT_COLUMNS],
    y: [f64; DIRECT_COLUMNS],
    z: [f64; DIRECT_COLUMNS],
    v: [f64; DIRECT_COLUMNS],
    bar: [u32; DIRECT_COLUMNS],
    from: [u32; DIRECT_COLUMNS],
}

/// The general route's lists, reused from node to node.
#[derive(Default)]
struct General {
    nx: Vec<f64>,
    ny: Vec<f64>,
    nz: Vec<f64>,
    vb: Vec<f64>,
    bars: Vec<u32>,
    is_first: Vec<bool>,
    sel: Vec<usize>,
}

/// The row of bar `a` at node `i` (`row`, divided by `m_i` already): kept in `w[a]` where `i`
/// is its first end (`first_end`), else its `(|G| u)_a` made (or, `BOTH`, left in `late`
/// where its first end `from` lies before the block's first node `first`).
#[inline(always)]
fn take_row<const BOTH: bool>(
    r: &Rows,
    out: &mut RowsOut,
    first_end: bool,
    (a, from, first): (usize, usize, usize),
    row: f64,
) {
    if first_end {
        r.w[a].store(up_f32(row).to_bits(), Ordering::Relaxed);
    } else if BOTH && from < first {
        out.late.push((a as u32, row));
    } else {
        let (ra, g) = r.second_end(a, row);
        out.ratio = out.ratio.max(ra);
        out.top = out.top.max(g);
    }
}

/// The difference vectors `(x, y, z)` made unit directions, with one division each (any
/// rounding of n is far below the bound's 1e-12 margin), in a loop of their own so that the
/// square roots and divisions of several bars overlap (each exactly rounded: the same bits on
/// both routes of [`rows`]).
#[inline(always)]
fn unit_directions(xs: &mut [f64], ys: &mut [f64], zs: &mut [f64]) {
    for ((x, y), z) in xs.iter_mut().zip(ys.iter_mut()).zip(zs.iter_mut()) {
        let inv = 1.0 / (*x * *x + *y * *y + *z * *z).sqrt();
        *x *= inv;
        *y *= inv;
        *z *= inv;
    }
}

/// [`rows`] of node `i` on the direct route; `false` (nothing done) where the node does not
/// take it.
#[inline(always)]
fn direct_node<const FIRST: bool, const BOTH: bool, const VECTOR: bool>(
    r: &Rows,
    i: usize,
    first: usize,
    d: &mut Direct,
    out: &mut RowsOut,
) -> bool {
    let Rows {
        model,
        ends,
        inv_scale,
        ..
    } = *r;
    let own = ends.first[i] as usize..ends.first[i + 1] as usize;
    let sec = &ends.second_bars[ends.second[i] as usize..ends.second[i + 1] as usize];
    let (ns, n) = (sec.len(), sec.len() + own.len());
    if n > DIRECT_BARS || sec.last().is_some_and(|&b| b as usize >= own.start) {
        return false;
    }
    let pi = model.positions[i];
    // The bars whose second end is `i` (`p_i - p_from`), then those whose first end it is
    // (`p_to - p_i`): the differences `p1 - p0` of the general route.
    for (k, &b) in sec.iter().enumerate() {
        let e0 = model.ends[b as usize][0];
        let p0 = model.positions[e0 as usize];
        (d.x[k], d.y[k], d.z[k]) = (pi[0] - p0[0], pi[1] - p0[1], pi[2] - p0[2]);
        d.v[k] = r.v(b as usize);
        (d.bar[k], d.from[k]) = (b, e0);
    }
    for (k, b) in (ns..n).zip(own) {
        let p1 = model.positions[model.ends[b][1] as usize];
        (d.x[k], d.y[k], d.z[k]) = (p1[0] - pi[0], p1[1] - pi[1], p1[2] - pi[2]);
        d.v[k] = r.v(b);
        (d.bar[k], d.from[k]) = (b as u32, i as u32);
    }
    unit_directions(&mut d.x[..n], &mut d.y[..n], &mut d.z[..n]);
    let inv_m = inv_scale / model.mass[i];
    // The first ends' rows (columns `ns..n`), then the second ends' (`0..ns`), as the
    // general route takes them.
    let kinds: &[(bool, usize, usize)] = if BOTH {
        &[(true, ns, n), (false, 0, ns)]
    } else if FIRST {
        &[(true, ns, n)]
    } else {
        &[(false, 0, ns)]
    };
    for &(kind, from, to) in kinds {
        for at in (from..to).step_by(ROW_LANES) {
            let columns = (&d.x[..n], &d.y[..n], &d.z[..n], &d.v[..n]);
            let (xs, ys, zs) = (lane_at(&d.x, at), lane_at(&d.y, at), lane_at(&d.z, at));
            let row = lanes::<VECTOR>(xs, ys, zs, columns);
            for (l, k) in (at..to.min(at + ROW_LANES)).enumerate() {
                let place = (d.bar[k] as usize, d.from[k] as usize, first);
                take_row::<BOTH>(r, out, kind, place, row[l] * inv_m);
            }
        }
    }
    true
}

/// The [`ROW_LANES`] values of `a` from `at` (`at < DIRECT_BARS`, so within its length).
#[inline(always)]
fn lane_at(a: &[f64; DIRECT_COLUMNS], at: usize) -> &[f64; ROW_LANES] {
    a[at..at + ROW_LANES].try_into().expect("ROW_LANES values")
}

/// [`rows`] of node `i` on the general route: its bars gathered into lists.
#[inline(always)]
fn general_node<const FIRST: bool, const BOTH: bool, const VECTOR: bool>(
    r: &Rows,
    i: usize,
    first: usize,
    g: &mut General,
    out: &mut RowsOut,
) {
    let Rows {
        model,
        ends,
        inv_scale,
        ..
    } = *r;
    let General {
        nx,
        ny,
        nz,
        vb,
        bars,
        is_first,
        sel,
    } = g;
    // The node's bars side by side (directions and v), so that the inner loop runs over
    // contiguous arrays.
    ends.node_bars(i, bars, is_first);
    let nbars = bars.len();
    nx.resize(nbars, 0.0);
    ny.resize(nbars, 0.0);
    nz.resize(nbars, 0.0);
    vb.resize(nbars, 0.0);
    let each = bars
        .iter()
        .zip(nx.iter_mut())
        .zip(ny.iter_mut().zip(nz.iter_mut()))
        .zip(vb.iter_mut());
    for (((&b, x), (y, z)), v) in each {
        let [e0, e1] = model.ends[b as usize];
        let (p0, p1) = (model.positions[e0 as usize], model.positions[e1 as usize]);
        (*x, *y, *z) = (p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]);
        *v = r.v(b as usize);
    }
    unit_directions(nx, ny, nz);
    let inv_m = inv_scale / model.mass[i];
    // The rows of this pass, `ROW_LANES` at a time: each lane sums its row over the
    // node's bars in increasing order, as one row alone would (the same bits), and the
    // lanes' chains of additions overlap.
    // `BOTH`: the first ends' rows, then the second ends' (which may read the first
    // ends' of a bar with both ends here).
    let kinds: &[bool] = if BOTH {
        &[true, false]
    } else if FIRST {
        &[true]
    } else {
        &[false]
    };
    for &kind in kinds {
        sel.clear();
        sel.extend((0..bars.len()).filter(|&p| is_first[p] == kind));
        for rows in sel.chunks(ROW_LANES) {
            let mut xs = [0.0f64; ROW_LANES];
            let mut ys = [0.0f64; ROW_LANES];
            let mut zs = [0.0f64; ROW_LANES];
            for (l, &p) in rows.iter().enumerate() {
                (xs[l], ys[l], zs[l]) = (nx[p], ny[p], nz[p]);
            }
            let row = lanes::<VECTOR>(&xs, &ys, &zs, (nx, ny, nz, vb));
            for (l, &p) in rows.iter().enumerate() {
                let a = bars[p] as usize;
                let place = (a, model.ends[a][0] as usize, first);
                take_row::<BOTH>(r, out, kind, place, row[l] * inv_m);
            }
        }
    }
}

/// `y = M^-1/2 K M^-1/2 x` for the undamaged reference stiffness.
fn apply(model: &Model, axes: &[([f64; 3], f64)], x: &[[f64; 3]], y: &mut [[f64; 3]]) {
    y.iter_mut().for_each(|v| *v = [0.0; 3]);
    for b in 0..model.bar_count() {
        let (n, k) = axes[b];
        let [i, j] = model.ends[b];
        let (i, j) = (i as usize, j as usize);
        let (si, sj) = (1.0 / model.mass[i].sqrt(), 1.0 / model.mass[j].sqrt());
        let du: f64 = (0..3).map(|a| n[a] * (x[j][a] * sj - x[i][a] * si)).sum();
        for a in 0..3 {
            let f = k * du * n[a];
            y[i][a] -= f * si;
            y[j][a] += f * sj;
        }
    }
}

/// An estimate of `omega_max` \[rad/s\] from below: the square root of the Rayleigh quotient
/// after `iterations` power iterations from a fixed alternating start vector (deterministic).
pub fn power_iteration(model: &Model, iterations: usize) -> f64 {
    let nn = model.node_count();
    if nn == 0 || model.bar_count() == 0 {
        return 0.0;
    }
    let axes: Vec<_> = (0..model.bar_count()).map(|b| bar_axis(model, b)).collect();
    // Start with a pattern that excites the highest modes: signs alternating with the node
    // index and axis, plus a small deterministic variation.
    let mut x: Vec<[f64; 3]> = (0..nn)
        .map(|i| {
            let s = if i % 2 == 0 { 1.0 } else { -1.0 };
            [s, -s * 0.9, s * 0.8 + 1e-3 * (i % 7) as f64]
        })
        .collect();
    let mut y = vec![[0.0; 3]; nn];
    let mut rq = 0.0;
    for _ in 0..iterations.max(1) {
        let norm = x.iter().flatten().map(|v| v * v).sum::<f64>().sqrt();
        if norm == 0.0 {
            return 0.0;
        }
        x.iter_mut().flatten().for_each(|v| *v /= norm);
        apply(model, &axes, &x, &mut y);
        rq = x
            .iter()
            .flatten()
            .zip(y.iter().flatten())
            .map(|(a, b)| a * b)
            .sum();
        std::mem::swap(&mut x, &mut y);
    }
    rq.max(0.0).sqrt()
}

/// The bars of `M^-1/2 K M^-1/2` as a node-by-node product, for the Krylov estimate.
struct Operator<'a> {
    model: &'a Model,
    inc: Incidence,
    /// Unit direction times `sqrt(k)` per bar: `k n n^T = a a^T`.
    scaled: Vec<[f64; 3]>,
    inv_sqrt_m: Vec<f64>,
}

impl<'a> Operator<'a> {
    fn new(model: &'a Model) -> Operator<'a> {
        let scaled = (0..model.bar_count())
            .into_par_iter()
            .map(|b| {
                let (n, k) = bar_axis(model, b);
                let s = k.sqrt();
                [n[0] * s, n[1] * s, n[2] * s]
            })
            .collect();
        Operator {
            model,
            inc: Incidence::new(model),
            scaled,
            inv_sqrt_m: model
                .mass
                .iter()
                .map(|&m| if m > 0.0 { 1.0 / m.sqrt() } else { 0.0 })
                .collect(),
        }
    }

    /// `y = M^-1/2 K M^-1/2 x`, `x` and `y` flat (3 per node). Each node gathers its bars
    /// in a fixed order: the same bytes on any number of threads.
    fn apply(&self, x: &[f64], y: &mut [f64]) {
        const BLOCK: usize = 2048;
        y.par_chunks_mut(3 * BLOCK)
            .enumerate()
            .for_each(|(c, out)| {
                let first = c * BLOCK;
                for (r, yi) in out.chunks_exact_mut(3).enumerate() {
                    let i = first + r;
                    let si = self.inv_sqrt_m[i];
                    let xi = [x[3 * i] * si, x[3 * i + 1] * si, x[3 * i + 2] * si];
                    let mut acc = [0.0f64; 3];
                    for &b in &self.inc.bars[self.inc.start[i]..self.inc.start[i + 1]] {
                        let [e0, e1] = self.model.ends[b as usize];
                        let o = (if e0 as usize == i { e1 } else { e0 }) as usize;
                        let so = self.inv_sqrt_m[o];
                        let a = self.scaled[b as usize];
                        let du = a[0] * (xi[0] - x[3 * o] * so)
                            + a[1] * (xi[1] - x[3 * o + 1] * so)
                            + a[2] * (xi[2] - x[3 * o + 2] * so);
                        acc[0] += a[0] * du;
                        acc[1] += a[1] * du;
                        acc[2] += a[2] * du;
                    }
                    yi[0] = acc[0] * si;
                    yi[1] = acc[1] * si;
                    yi[2] = acc[2] * si;
                }
            });
    }
}

/// `x . y` summed in fixed chunks, the chunks' sums added in order (deterministic).
fn dot(x: &[f64], y: &[f64]) -> f64 {
    const CHUNK: usize = 8192;
    let parts: Vec<f64> = x
        .par_chunks(CHUNK)
        .zip(y.par_chunks(CHUNK))
        .map(|(a, b)| a.iter().zip(b).map(|(p, q)| p * q).sum::<f64>())
        .collect();
    parts.iter().sum()
}

/// The largest eigenvalue of the symmetric tridiagonal matrix with diagonal `d` and
/// off-diagonal `e` (Sturm-count bisection to 1e-14 relative).
fn tridiagonal_top(d: &[f64], e: &[f64]) -> f64 {
    let n = d.len();
    let radius = |i: usize| {
        (if i > 0 { e[i - 1].abs() } else { 0.0 }) + (if i + 1 < n { e[i].abs() } else { 0.0 })
    };
    let mut lo = (0..n)
        .map(|i| d[i] - radius(i))
        .fold(f64::INFINITY, f64::min);
    let mut hi = (0..n)
        .map(|i| d[i] + radius(i))
        .fold(f64::NEG_INFINITY, f64::max);
    // Eigenvalues below x: the negative pivots of T - x I.
    let below = |x: f64| {
        let mut count = 0;
        let mut q = 1.0;
        for i in 0..n {
            q = d[i] - x - if i == 0 { 0.0 } else { e[i - 1] * e[i - 1] / q };
            if q == 0.0 {
                q = -1e-300;
            }
            if q < 0.0 {
                count += 1;
            }
        }
        count
    };
    while hi - lo > 1e-14 * hi.abs().max(lo.abs()) {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if below(mid) == n {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    lo
}

/// The last component of the unit eigenvector of the tridiagonal `(d, e)` for its eigenvalue
/// `theta` (two steps of inverse iteration with `T - sigma I`, `sigma` just above `theta`,
/// which is negative definite when `theta` is the largest eigenvalue).
fn last_component(d: &[f64], e: &[f64], theta: f64) -> f64 {
    let n = d.len();
    let sigma = theta + 1e-10 * theta.abs().max(f64::MIN_POSITIVE);
    let mut z = vec![1.0f64; n];
    for _ in 0..2 {
        // Thomas algorithm on (T - sigma I) y = z.
        let mut c = vec![0.0f64; n];
        let mut g = vec![0.0f64; n];
        let mut piv = d[0] - sigma;
        c[0] = if n > 1 { e[0] / piv } else { 0.0 };
        g[0] = z[0] / piv;
        for i in 1..n {
            piv = d[i] - sigma - e[i - 1] * c[i - 1];
            c[i] = if i + 1 < n { e[i] / piv } else { 0.0 };
            g[i] = (z[i] - e[i - 1] * g[i - 1]) / piv;
        }
        for i in (0..n.saturating_sub(1)).rev() {
            g[i] -= c[i] * g[i + 1];
        }
        let norm = g.iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm.is_nan() || norm <= 0.0 || norm.is_infinite() {
            return 1.0;
        }
        z = g.iter().map(|v| v / norm).collect();
    }
    z[n - 1].abs()
}

/// A Krylov estimate of `omega_max` (see [`lanczos`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// `omega` \[rad/s\]: the square root of the largest Ritz value, from below.
    pub omega: f64,
    /// Lanczos steps taken.
    pub steps: usize,
    /// The Ritz pair's residual `||A y - theta y||` over `theta`: some eigenvalue of
    /// `M^-1 K` lies within this fraction of `theta`.
    pub residual: f64,
}

/// Lanczos steps [`lanczos`] stops after at the latest, as `ldem check` uses.
pub const LANCZOS_STEPS: usize = 60;

/// The relative Ritz residual at which [`lanczos`] stops.
pub const LANCZOS_TOLERANCE: f64 = 1e-3;

/// An estimate of `omega_max` from below: the square root of the largest Ritz value of at
/// most `steps` Lanczos steps on `M^-1/2 K M^-1/2` from the fixed start vector of
/// [`power_iteration`] (`docs/model.md` §5). Ritz values lie inside the spectrum, so the
/// estimate is never above `omega_max` (up to round-off); the Krylov space of `k` steps holds
/// the power iterate of `k - 1` steps, so it is never below [`power_iteration`] with `k`
/// iterations either. It stops once the Ritz residual is below `tolerance` times the Ritz
/// value (it is then that close to an eigenvalue), or when the Krylov space is exhausted.
pub fn lanczos(model: &Model, steps: usize, tolerance: f64) -> Estimate {
    let nn = model.node_count();
    let mut est = Estimate {
        omega: 0.0,
        steps: 0,
        residual: 0.0,
    };
    if nn == 0 || model.bar_count() == 0 {
        return est;
    }
    let op = Operator::new(model);
    let mut v: Vec<f64> = (0..nn)
        .flat_map(|i| {
            let s = if i % 2 == 0 { 1.0 } else { -1.0 };
            [s, -s * 0.9, s * 0.8 + 1e-3 * (i % 7) as f64]
        })
        .collect();
    let norm = dot(&v, &v).sqrt();
    v.par_iter_mut().for_each(|x| *x /= norm);
    let mut prev = vec![0.0f64; 3 * nn];
    let mut w = vec![0.0f64; 3 * nn];
    let (mut alpha, mut beta) = (Vec::new(), Vec::new());
    for k in 0..steps.max(1) {
        op.apply(&v, &mut w);
        let a = dot(&w, &v);
        let b_prev = beta.last().copied().unwrap_or(0.0);
        w.par_iter_mut()
            .zip(v.par_iter().zip(prev.par_iter()))
            .for_each(|(w, (v, p))| *w -= a * v + b_prev * p);
        alpha.push(a);
        let top = tridiagonal_top(&alpha, &beta);
        let b = dot(&w, &w).sqrt();
        est = Estimate {
            omega: top.max(0.0).sqrt(),
            steps: k + 1,
            residual: if top > 0.0 {
                b * last_component(&alpha, &beta, top) / top
            } else {
                f64::INFINITY
            },
        };
        if est.residual <= tolerance || b.is_nan() || b <= 1e-12 * top.abs() {
            break;
        }
        beta.push(b);
        std::mem::swap(&mut prev, &mut v);
        v.par_iter_mut()
            .zip(w.par_iter())
            .for_each(|(v, w)| *v = w / b);
    }
    est
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lattice::BoxSpec;
    use crate::material::paper_material_1;
    use crate::model::BarFields;

    /// A box of `modules` of 0.01 m, material 1, its nodes moved by up to 0.05 L and each
    /// bar's `E` in [0.5, 1.5] E (a hash of the index): every bar's values its own.
    fn moved_and_uneven(modules: [usize; 3]) -> Model {
        let hash = |i: u64| {
            let mut z = i.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xD1B5_4A32_D192_ED03;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        };
        let l = 0.01;
        let m = paper_material_1();
        let mut lat = BoxSpec {
            modules,
            module_size: l,
        }
        .generate();
        for (i, p) in lat.positions.iter_mut().enumerate() {
            for (a, x) in p.iter_mut().enumerate() {
                *x += 0.1 * l * (hash((3 * i + a) as u64) - 0.5);
            }
        }
        let e = (0..lat.bar_count())
            .map(|b| m.young_modulus * (0.5 + hash((1 << 40) + b as u64)))
            .collect();
        let fields = BarFields {
            young_modulus: Some(e),
            fracture_energy: None,
        };
        Model::new(&lat, &m, &fields)
    }

    #[test]
    fn the_vector_rows_have_the_bits_of_the_plain_ones() {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            let mut z: u64 = 0x853c_49e6_748f_ea9b;
            let mut next = || {
                z ^= z << 13;
                z ^= z >> 7;
                z ^= z << 17;
                (z >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            };
            let mut differ = 0;
            for columns in 0..=20 {
                let lanes = |next: &mut dyn FnMut() -> f64| [(); ROW_LANES].map(|_| next());
                let (xs, ys, zs) = (lanes(&mut next), lanes(&mut next), lanes(&mut next));
                let column = |next: &mut dyn FnMut() -> f64| {
                    (0..columns).map(|_| next()).collect::<Vec<f64>>()
                };
                let (nx, ny, nz) = (column(&mut next), column(&mut next), column(&mut next));
                let vb: Vec<f64> = column(&mut next).iter().map(|v| v + 0.5).collect();
                let plain = lane_rows(&xs, &ys, &zs, (&nx, &ny, &nz, &vb));
                // SAFETY: the CPU has AVX2, checked above.
                let vector = unsafe { lane_rows_avx2(&xs, &ys, &zs, (&nx, &ny, &nz, &vb)) };
                assert_eq!(
                    plain.map(f64::to_bits),
                    vector.map(f64::to_bits),
                    "{columns}"
                );
                // The other order of the three products (which the vector build must not
                // take) gives other bits somewhere: the comparison can see an order.
                let other: Vec<f64> = (0..ROW_LANES)
                    .map(|l| {
                        (0..columns).fold(0.0, |r, k| {
                            r + (zs[l] * nz[k] + ys[l] * ny[k] + xs[l] * nx[k]).abs() * vb[k]
                        })
                    })
                    .collect();
                differ += (0..ROW_LANES).filter(|&l| other[l] != plain[l]).count();
            }
            assert!(differ > 0, "no order of the sums told apart");
        }
    }

    #[test]
    fn one_pass_and_vector_rows_have_the_bits_of_the_plain_two_passes_on_any_thread_count() {
        // 24 x 10 x 10 modules: 5,441 nodes, three blocks of the passes, and bars whose first
        // end lies in the block before their second end's (finished after the pass).
        let model = moved_and_uneven([24, 10, 10]);
        assert!(model.node_count() > 2 * 2048, "{}", model.node_count());
        assert!(grouped_by_first_end(&model));
        let ends = NodeEnds::new(&model);
        let g = gershgorin_on(&model, &ends);
        let on = |threads: usize, one_pass: bool, vector: bool, direct: bool| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| {
                    let mut spread = Whole {
                        nodes: model.node_count(),
                        one_pass,
                        vector,
                        direct,
                    };
                    bar_gershgorin_grouped(&model, &ends, BAR_ITERATIONS, g, &mut spread).to_bits()
                })
        };
        // The plain build's two passes on the general route, against both passes in the
        // vector build (AVX2, where the CPU has it) and the plain one, on the direct route
        // and the general one.
        let two = on(1, false, false, false);
        for threads in 1..=3 {
            for vector in [true, false] {
                for direct in [true, false] {
                    let build = if vector { "vector" } else { "plain" };
                    let route = if direct { "direct" } else { "general" };
                    assert_eq!(
                        on(threads, true, vector, direct),
                        two,
                        "one pass, {build}, {route}, {threads} threads"
                    );
                    assert_eq!(
                        on(threads, false, vector, direct),
                        two,
                        "two passes, {build}, {route}, {threads} threads"
                    );
                }
            }
        }
        // A bound, not a number that cannot be wrong: above the exact limit's neighbourhood
        // and below Gershgorin's (relative to it, as in the tests of the bound).
        let b = f64::from_bits(two);
        assert!(
            b > 0.6 * g && b < g,
            "bar-space bound {b} against Gershgorin's {g}"
        );
    }
}
