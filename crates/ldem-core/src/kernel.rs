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
        if std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512vl")
            && std::arch::is_x86_feature_detected!("avx2")
        {
            // SAFETY: the CPU supports AVX2, AVX-512F and AVX-512VL, checked just above.
            return unsafe { simd::range_kernel_avx512(ctx, p) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            return unsafe { simd::range_kernel_avx2(ctx, p) };
        }
    }
    range_kernel(ctx, p)
}

/// Bars per batch of the explicit vector kernel (one 256-bit register of lengths).
#[cfg(target_arch = "x86_64")]
const BATCH4: usize = 4;

/// Bars per chunk of the explicit vector kernel: their force vectors are computed first, then
/// summed into the nodes.
#[cfg(target_arch = "x86_64")]
const CHUNK: usize = 64;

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

/// The explicit AVX2 kernel: the same operations in the same order as [`range_kernel`], four
/// bars per batch in vector registers.
///
/// A bar's difference vector `d` lives in one register as `(dx, dy, dz, 0)`; the four of a
/// batch are transposed for the length, strain, law and `t = F / l` (lane-wise, exactly
/// rounded, no fused multiply-add), and each bar's force vector is `t d` with `t` broadcast,
/// which the node sums then take as one vector addition (three lane-wise IEEE additions).
#[cfg(target_arch = "x86_64")]
mod simd {
    use super::{BATCH4, CHUNK, Ctx, Piece, advance, eval_slow};
    use crate::solver::{NODE_BLOCK, NONE, RangeOut};
    use std::arch::x86_64::*;

    /// `(a[0], a[1], a[2], 0)`.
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

    /// Stores lanes 0..3 of `v` to `a`.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn store3(a: &mut [f64; 3], v: __m256d) {
        // SAFETY: `a` is 24 writable bytes: 16 at `a[0]` and 8 at `a[2]`.
        unsafe {
            _mm_storeu_pd(a.as_mut_ptr(), _mm256_castpd256_pd128(v));
            _mm_store_sd(a.as_mut_ptr().add(2), _mm256_extractf128_pd::<1>(v));
        }
    }

    /// `a -= v` on lanes 0..3.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn sub3(a: &mut [f64; 3], v: __m256d) {
        // SAFETY: `a` is 24 readable and writable bytes: 16 at `a[0]` and 8 at `a[2]`.
        unsafe {
            let p = a.as_mut_ptr();
            let lo = _mm_sub_pd(_mm_loadu_pd(p), _mm256_castpd256_pd128(v));
            _mm_storeu_pd(p, lo);
            let hi = _mm_sub_sd(_mm_load_sd(p.add(2)), _mm256_extractf128_pd::<1>(v));
            _mm_store_sd(p.add(2), hi);
        }
    }

    #[inline]
    #[target_feature(enable = "avx2")]
    fn load4(a: &[f64; 4]) -> __m256d {
        // SAFETY: `a` is 32 readable bytes.
        unsafe { _mm256_loadu_pd(a.as_ptr()) }
    }

    /// Position of node `n` as `(x, y, z, *)`: one 32-byte load reaching into the next node
    /// where there is one (lane 3 is never used), else three.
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

    /// Advances nodes `from..to` (their forces are complete in `p.f`): [`advance`] with the
    /// same operations lane by lane.
    #[target_feature(enable = "avx2")]
    fn advance_range(ctx: &Ctx, p: &mut Piece, out: &mut RangeOut, from: usize, to: usize) {
        let ca = _mm256_set1_pd(ctx.ca);
        let cb = _mm256_set1_pd(ctx.cb);
        let dt = _mm256_set1_pd(ctx.dt);
        let half = _mm256_set1_pd(0.5);
        for i in from..to {
            let k = i - p.lo;
            let fi = load3(&p.f[k]);
            if ctx.node_constraint[i] != NONE {
                let f = p.f[k];
                advance(ctx, p, i, f, out);
                continue;
            }
            let xi = load3(&ctx.x[i]);
            let h = _mm256_set1_pd(ctx.dt_over_m[i]);
            let vo = load3(&p.v[k]);
            // vn = (ca * vo + h * f) * cb; vm = 0.5 * (vo + vn); x = xi + dt * vn.
            let vn = _mm256_mul_pd(
                _mm256_add_pd(_mm256_mul_pd(ca, vo), _mm256_mul_pd(h, fi)),
                cb,
            );
            let vm = _mm256_mul_pd(half, _mm256_add_pd(vo, vn));
            let sq = _mm256_mul_pd(vm, vm);
            let xo = _mm256_add_pd(xi, _mm256_mul_pd(dt, vn));
            store3(&mut p.v[k], vn);
            store3(&mut p.xn[k], xo);
            // e = ((0 + sq0) + sq1) + sq2, and 0 + sq0 = sq0 exactly (sq0 >= 0 or NaN).
            let lo = _mm256_castpd256_pd128(sq);
            let e01 = _mm_add_sd(lo, _mm_unpackhi_pd(lo, lo));
            let e = _mm_cvtsd_f64(_mm_add_sd(e01, _mm256_extractf128_pd::<1>(sq)));
            out.kinetic[k / NODE_BLOCK] += ctx.m.mass[i] * e;
        }
    }

    /// One bar in scalar arithmetic (the batch tail), as `(fx, fy, fz, 0)`.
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
        first_damage: &mut usize,
    ) -> __m256d {
        let d = [xj[0] - xi[0], xj[1] - xi[1], xj[2] - xi[2]];
        let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let eps = (l - l0) / l0;
        let f = if eps < *em {
            let k = if eps < 0.0 { ea } else { *se };
            k * eps
        } else {
            eval_slow(ea, se, em, eps_p, eps_r, eps, first_damage)
        };
        let t = f / l;
        _mm256_set_pd(0.0, t * d[2], t * d[1], t * d[0])
    }

    macro_rules! kernel {
        ($name:ident, $features:literal) => {
            #[target_feature(enable = $features)]
            pub(crate) fn $name(ctx: &Ctx, p: &mut Piece) -> RangeOut {
                let m = ctx.m;
                let (lo, hi) = (p.lo, p.hi);
                let mut out = RangeOut {
                    kinetic: vec![0.0; (hi - lo).div_ceil(NODE_BLOCK)],
                    newly_damaged: 0,
                };
                let b_lo = ctx.bar_start[lo] as usize;
                let b_hi = ctx.bar_start[hi] as usize;
                let nbars = b_hi - b_lo;
                let ends = &m.ends[b_lo..b_hi];
                let l0 = &m.l0[b_lo..b_hi];
                let ea = &m.ea[b_lo..b_hi];
                let eps_p = &m.eps_p[b_lo..b_hi];
                let eps_r = &m.eps_r[b_lo..b_hi];
                assert!(p.se.len() == nbars && p.em.len() == nbars);
                let flat = ctx.x.as_flattened();
                // The next node to advance: every node before it is done.
                let mut next_node = lo;
                let zero = _mm256_setzero_pd();
                let mut buf = [zero; CHUNK];
                let mut c0 = 0;
                loop {
                    // Nodes before `done` have all their forces once this chunk is in.
                    let mut done = hi;
                    if c0 < nbars {
                        let n = CHUNK.min(nbars - c0);
                        // Phase A: the force vectors of the chunk's bars, with no dependency
                        // between batches (so the square roots and divisions overlap).
                        let mut k = 0;
                        while k + BATCH4 <= n {
                            let k0 = c0 + k;
                            let e4: &[[u32; 2]; BATCH4] = ends[k0..k0 + BATCH4].try_into().unwrap();
                            let mut dv = [zero; BATCH4];
                            for q in 0..BATCH4 {
                                let [i, j] = e4[q];
                                let (i, j) = (i as usize, j as usize);
                                let dj = _mm256_sub_pd(load_pos(flat, j), load_pos(flat, i));
                                dv[q] = _mm256_blend_pd::<0b1000>(dj, zero);
                            }
                            // Transpose: t0 = (x0 x1 z0 z1), t1 = (y0 y1 0 0), t2, t3 likewise.
                            let t0 = _mm256_unpacklo_pd(dv[0], dv[1]);
                            let t1 = _mm256_unpackhi_pd(dv[0], dv[1]);
                            let t2 = _mm256_unpacklo_pd(dv[2], dv[3]);
                            let t3 = _mm256_unpackhi_pd(dv[2], dv[3]);
                            let dx = _mm256_permute2f128_pd::<0x20>(t0, t2);
                            let dz = _mm256_permute2f128_pd::<0x31>(t0, t2);
                            let dy = _mm256_permute2f128_pd::<0x20>(t1, t3);
                            let l2 = _mm256_add_pd(
                                _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
                                _mm256_mul_pd(dz, dz),
                            );
                            let l = _mm256_sqrt_pd(l2);
                            let l0v = load4(l0[k0..k0 + BATCH4].try_into().unwrap());
                            let eps = _mm256_div_pd(_mm256_sub_pd(l, l0v), l0v);
                            let se4: &[f64; BATCH4] = p.se[k0..k0 + BATCH4].try_into().unwrap();
                            let em4: &[f64; BATCH4] = p.em[k0..k0 + BATCH4].try_into().unwrap();
                            let ea4: &[f64; BATCH4] = ea[k0..k0 + BATCH4].try_into().unwrap();
                            // Fast path `eps < eps_max`: (eps < 0 ? EA : secant) * eps; every
                            // other lane (NaN too, as in the law) takes the softening branch.
                            let slow =
                                _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_NLT_UQ>(eps, load4(em4)));
                            let kk = _mm256_blendv_pd(
                                load4(se4),
                                load4(ea4),
                                _mm256_cmp_pd::<_CMP_LT_OQ>(eps, zero),
                            );
                            let mut force = _mm256_mul_pd(kk, eps);
                            if slow != 0 {
                                let mut fa = [0.0; BATCH4];
                                let mut ea_ = [0.0; BATCH4];
                                // SAFETY: both arrays are 32 writable bytes.
                                unsafe {
                                    _mm256_storeu_pd(fa.as_mut_ptr(), force);
                                    _mm256_storeu_pd(ea_.as_mut_ptr(), eps);
                                }
                                for q in 0..BATCH4 {
                                    if slow & (1 << q) != 0 {
                                        let kb = k0 + q;
                                        fa[q] = eval_slow(
                                            ea[kb],
                                            &mut p.se[kb],
                                            &mut p.em[kb],
                                            eps_p[kb],
                                            eps_r[kb],
                                            ea_[q],
                                            &mut out.newly_damaged,
                                        );
                                    }
                                }
                                force = load4(&fa);
                            }
                            let t = _mm256_div_pd(force, l);
                            let b4: &mut [__m256d; BATCH4] =
                                (&mut buf[k..k + BATCH4]).try_into().unwrap();
                            b4[0] = _mm256_mul_pd(_mm256_permute4x64_pd::<0x00>(t), dv[0]);
                            b4[1] = _mm256_mul_pd(_mm256_permute4x64_pd::<0x55>(t), dv[1]);
                            b4[2] = _mm256_mul_pd(_mm256_permute4x64_pd::<0xAA>(t), dv[2]);
                            b4[3] = _mm256_mul_pd(_mm256_permute4x64_pd::<0xFF>(t), dv[3]);
                            k += BATCH4;
                        }
                        while k < n {
                            let kb = c0 + k;
                            let [i, j] = ends[kb];
                            buf[k] = bar_scalar(
                                ctx.x[i as usize],
                                ctx.x[j as usize],
                                l0[kb],
                                ea[kb],
                                &mut p.se[kb],
                                &mut p.em[kb],
                                eps_p[kb],
                                eps_r[kb],
                                &mut out.newly_damaged,
                            );
                            k += 1;
                        }
                        // Phase B: the sums, in bar order, of the chunk's bars into both ends.
                        let mut cur = ends[c0][0] as usize;
                        let mut acc = load3(&p.f[cur - lo]);
                        for (&[i, j], &fb) in ends[c0..c0 + n].iter().zip(&buf[..n]) {
                            let (i, j) = (i as usize, j as usize);
                            if i != cur {
                                store3(&mut p.f[cur - lo], acc);
                                cur = i;
                                acc = load3(&p.f[i - lo]);
                            }
                            acc = _mm256_add_pd(acc, fb);
                            if j < hi {
                                sub3(&mut p.f[j - lo], fb);
                            }
                        }
                        store3(&mut p.f[cur - lo], acc);
                        c0 += n;
                        if c0 < nbars {
                            // `cur` may have bars in the next chunk.
                            done = cur;
                        }
                    }
                    // Phase C: advance the nodes whose forces are complete.
                    if next_node < done {
                        advance_range(ctx, p, &mut out, next_node, done);
                        next_node = done;
                    }
                    if c0 >= nbars {
                        break;
                    }
                }
                out
            }
        };
    }

    kernel!(range_kernel_avx2, "avx2");
    kernel!(range_kernel_avx512, "avx2,avx512f,avx512vl");
}
