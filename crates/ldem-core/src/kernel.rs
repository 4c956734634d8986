//! The fused bar-and-node kernel of [`crate::solver::Solver::step`] for one node range.
//!
//! Contract (tested against [`crate::solver::Solver::step_plain`] bit for bit): for each node
//! `i` of the range in increasing order, the bars whose first end is `i` are evaluated with the
//! law of [`crate::law`] at the positions `x_n`; each bar's force vector `t d` (`d = x_j - x_i`,
//! `t = F / l`) is added to node `i` and subtracted from node `j` (when `j` is in the range),
//! every node summing its contributions in increasing bar order; as soon as a node has all its
//! forces it is advanced by the central-difference update. Only IEEE-exact operations in a fixed
//! order: no fused multiply-add, no reassociation.

use crate::law::{self, BarParams, BarState};
use crate::model::Model;
use crate::solver::{Constraint, NODE_BLOCK, NONE, RangeOut};

#[inline(never)]
pub(crate) fn eval_slow(
    ea: f64,
    se: &mut f64,
    em: &mut f64,
    eps_p: f64,
    eps_r: f64,
    eps: f64,
    first_damage: &mut usize,
) -> f64 {
    let p = BarParams { ea, eps_p, eps_r };
    let mut s = BarState {
        secant: *se,
        eps_max: *em,
    };
    let first = s.eps_max == p.eps_p;
    let f = law::soften(&p, &mut s, eps);
    *se = s.secant;
    *em = s.eps_max;
    *first_damage += usize::from(first && s.eps_max > p.eps_p);
    f
}

/// Read-only data of a fused pass.
pub(crate) struct Ctx<'a> {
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
}

/// The mutable data of one node range.
pub(crate) struct Piece<'a> {
    pub(crate) lo: usize,
    pub(crate) hi: usize,
    pub(crate) xn: &'a mut [[f64; 3]],
    pub(crate) v: &'a mut [[f64; 3]],
    pub(crate) f: &'a mut [[f64; 3]],
    pub(crate) se: &'a mut [f64],
    pub(crate) em: &'a mut [f64],
}

/// Bars per batch of the fused kernel: the square roots and divisions of a batch are
/// independent, so the compiler issues them as vector instructions (exactly rounded, the same
/// bits as one at a time).
const BATCH: usize = 8;

pub(crate) fn range_kernel_dispatch(ctx: &Ctx, p: &mut Piece) -> RangeOut {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            return unsafe { range_kernel_avx2(ctx, p) };
        }
    }
    range_kernel(ctx, p)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn range_kernel_avx2(ctx: &Ctx, p: &mut Piece) -> RangeOut {
    range_kernel(ctx, p)
}

/// Evaluates the bars of a range in batches, adding their forces to both ends in bar order,
/// and advances every node as soon as its last bar is in.
#[inline(always)]
fn range_kernel(ctx: &Ctx, p: &mut Piece) -> RangeOut {
    let m = ctx.m;
    let (lo, hi) = (p.lo, p.hi);
    let mut out = RangeOut {
        kinetic: vec![0.0; (hi - lo).div_ceil(NODE_BLOCK)],
        newly_damaged: 0,
    };
    let b_lo = ctx.bar_start[lo] as usize;
    let b_hi = ctx.bar_start[hi] as usize;
    let ends = &m.ends[b_lo..b_hi];
    let l0 = &m.l0[b_lo..b_hi];
    let ea = &m.ea[b_lo..b_hi];
    let eps_p = &m.eps_p[b_lo..b_hi];
    let eps_r = &m.eps_r[b_lo..b_hi];
    let x = ctx.x;
    let mut next_node = lo;
    let mut cur = usize::MAX;
    let mut acc = [0.0f64; 3];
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
            l0b[k] = l0[k0 + k];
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
        if n == BATCH {
            let se = &p.se[k0..k0 + BATCH];
            let em = &p.em[k0..k0 + BATCH];
            let ea = &ea[k0..k0 + BATCH];
            for k in 0..BATCH {
                let e = eps[k];
                let kk = if e < 0.0 { ea[k] } else { se[k] };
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
                force[k] = if e < p.em[kb] {
                    let kk = if e < 0.0 { ea[kb] } else { p.se[kb] };
                    kk * e
                } else {
                    eval_slow(
                        ea[kb],
                        &mut p.se[kb],
                        &mut p.em[kb],
                        eps_p[kb],
                        eps_r[kb],
                        e,
                        &mut out.newly_damaged,
                    )
                };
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
                    p.f[cur - lo] = acc;
                    advance(ctx, p, cur, acc, &mut out);
                    next_node = cur + 1;
                }
                while next_node < i {
                    let fi = p.f[next_node - lo];
                    advance(ctx, p, next_node, fi, &mut out);
                    next_node += 1;
                }
                cur = i;
                acc = p.f[i - lo];
            }
            acc[0] += fb[0];
            acc[1] += fb[1];
            acc[2] += fb[2];
            if j < hi {
                let fj = &mut p.f[j - lo];
                fj[0] -= fb[0];
                fj[1] -= fb[1];
                fj[2] -= fb[2];
            }
        }
        k0 += n;
        if k0 >= nbars {
            if cur != usize::MAX {
                p.f[cur - lo] = acc;
                advance(ctx, p, cur, acc, &mut out);
                next_node = cur + 1;
                cur = usize::MAX;
            }
            while next_node < hi {
                let fi = p.f[next_node - lo];
                advance(ctx, p, next_node, fi, &mut out);
                next_node += 1;
            }
        }
    }
    out
}

/// Advances node `i` (all of its bar forces are in `p.f`).
#[inline(always)]
fn advance(ctx: &Ctx, p: &mut Piece, i: usize, fi: [f64; 3], out: &mut RangeOut) {
    let k = i - p.lo;
    let xi = ctx.x[i];
    let h = ctx.dt_over_m[i];
    let ci = ctx.node_constraint[i];
    let vi = &mut p.v[k];
    let xo = &mut p.xn[k];
    let (ca, cb, dt) = (ctx.ca, ctx.cb, ctx.dt);
    let mut e = 0.0;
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
    out.kinetic[k / NODE_BLOCK] += ctx.m.mass[i] * e;
}
