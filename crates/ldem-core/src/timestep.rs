//! Stable time steps from the model itself (`docs/model.md` §5).
//!
//! Central differences are stable for `dt <= 2 / omega_max`, `omega_max^2` the largest
//! eigenvalue of `M^-1 K`; mass-proportional damping does not change the limit. With the
//! undamaged stiffness (damage only lowers it), `K` is the sum over bars of
//! `k_b [n n^T, -n n^T; -n n^T, n n^T]`, `k_b = EA / l0`, `n` the bar's unit direction.
//!
//! - [`gershgorin`]: a rigorous upper bound of `omega_max^2`, the smaller of the Gershgorin
//!   bounds of `M^-1 K` (row sums `sum_j |K_ij| / m_i`) and of the symmetric
//!   `M^-1/2 K M^-1/2` (`sum_j |K_ij| / sqrt(m_i m_j)`); both have the eigenvalues of `M^-1 K`.
//!   Constrained degrees of freedom only remove rows and columns, which cannot raise the
//!   largest eigenvalue (interlacing), so the bound of the free lattice holds for any loading.
//! - [`power_iteration`]: an estimate of `omega_max^2` from below (the Rayleigh quotient of a
//!   power iteration on `M^-1/2 K M^-1/2`), for reporting how conservative the bound is.
//!
//! For the infinite lattice at `nu = 0.25` the Gershgorin bound is `omega^2 <= 22.4 c^2 / L^2`
//! (a corner node: 4 k_n from its axial normal bars + 16 k_d from its diagonals per row, with
//! `k_n = 0.4 E L`, `k_d = 0.6 E L`, `m = rho L^3 / 2`), i.e. `dt <= 0.4226 L / c`, against the
//! exact `0.6455 L / c`.

use crate::model::Model;

/// Unit direction and stiffness `EA / l0` of a bar in the reference configuration.
fn bar_axis(model: &Model, b: usize) -> ([f64; 3], f64) {
    let [i, j] = model.ends[b];
    let (pi, pj) = (model.positions[i as usize], model.positions[j as usize]);
    let d = [pj[0] - pi[0], pj[1] - pi[1], pj[2] - pi[2]];
    let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    ([d[0] / l, d[1] / l, d[2] / l], model.ea[b] / model.l0[b])
}

/// A rigorous upper bound of `omega_max` \[rad/s\] (Gershgorin, see the module docs).
pub fn gershgorin(model: &Model) -> f64 {
    let nn = model.node_count();
    // Per node and row: sum over bars of k |n_a| (|n_x| + |n_y| + |n_z|), which appears once in
    // the diagonal block of the node and once in the off-diagonal block of the other end.
    let mut rows = vec![[0.0f64; 3]; nn];
    // For the symmetric form the off-diagonal part is divided by sqrt(m_i m_j).
    let mut sym = vec![[0.0f64; 3]; nn];
    for b in 0..model.bar_count() {
        let (n, k) = bar_axis(model, b);
        let [i, j] = model.ends[b];
        let (i, j) = (i as usize, j as usize);
        let s = n[0].abs() + n[1].abs() + n[2].abs();
        let (mi, mj) = (model.mass[i], model.mass[j]);
        let cross = 1.0 / (mi * mj).sqrt();
        for a in 0..3 {
            let v = k * n[a].abs() * s;
            rows[i][a] += 2.0 * v;
            rows[j][a] += 2.0 * v;
            sym[i][a] += v / mi + v * cross;
            sym[j][a] += v / mj + v * cross;
        }
    }
    let mut left = 0.0f64;
    let mut symmetric = 0.0f64;
    for i in 0..nn {
        let m = model.mass[i];
        if m <= 0.0 {
            continue;
        }
        for a in 0..3 {
            left = left.max(rows[i][a] / m);
            symmetric = symmetric.max(sym[i][a]);
        }
    }
    left.min(symmetric).sqrt()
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
