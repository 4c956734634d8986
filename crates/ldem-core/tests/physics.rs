//! System tests of the model against analytic values and linear statics: elastic constants of
//! the lattice (statics, and a damped run against statics with the damping drag), the energy
//! balance, the fracture energy of a plane crack, and the stresses of the first bar peak and of
//! the peak against the quasi-static state.
#![allow(clippy::needless_range_loop)]

mod common;
use common::*;
use ldem_core::model::BarFields;
use ldem_core::tension::{Lateral, StopRule};

/// A box of module 0.02 m (the `4n x n x n` prisms of the apparent-constant tests, among
/// others) with the tension test's constraints (`Lateral::Free`), and its linear statics: `K`
/// from the bars (`k n n^T` blocks, `k = EA / l0`, reference directions), solved on the free
/// degrees of freedom.
struct Prism {
    modules: [usize; 3],
    lattice: ldem_core::lattice::Lattice,
    model: ldem_core::model::Model,
    setup: ldem_core::tension::TensionSetup,
    /// Per degree of freedom `3 i + a`: not prescribed.
    free: Vec<bool>,
    /// Per bar: unit direction and `EA / l0`.
    axes: Vec<([f64; 3], f64)>,
}

impl Prism {
    fn new(n: usize, m: &ldem_core::material::Material, rate: f64, ramp: f64) -> Prism {
        Prism::build([4 * n, n, n], m, &BarFields::default(), rate, ramp)
    }

    fn build(
        modules: [usize; 3],
        m: &ldem_core::material::Material,
        fields: &BarFields,
        rate: f64,
        ramp: f64,
    ) -> Prism {
        let lattice = ldem_core::lattice::BoxSpec {
            modules,
            module_size: 0.02,
        }
        .generate();
        let model = ldem_core::model::Model::new(&lattice, m, fields);
        let setup = ldem_core::tension::TensionSetup::new(&lattice, rate, ramp, Lateral::Free);
        let mut free = vec![true; 3 * model.node_count()];
        for c in &setup.loading.constraints {
            for a in 0..3 {
                if c.mask & (1 << a) != 0 {
                    free[3 * c.node as usize + a] = false;
                }
            }
        }
        let axes = (0..model.bar_count())
            .map(|b| {
                let [i, j] = model.ends[b].map(|e| e as usize);
                let (pi, pj) = (model.positions[i], model.positions[j]);
                let d = [pj[0] - pi[0], pj[1] - pi[1], pj[2] - pi[2]];
                let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                (d.map(|v| v / len), model.ea(b) / model.l0(b))
            })
            .collect();
        Prism {
            modules,
            lattice,
            model,
            setup,
            free,
            axes,
        }
    }

    /// The prescribed displacements at `s(t) = 1` (the constraints' amplitudes), zero
    /// elsewhere.
    fn prescribed(&self) -> Vec<f64> {
        let mut u = vec![0.0; self.free.len()];
        for c in &self.setup.loading.constraints {
            for a in 0..3 {
                if c.mask & (1 << a) != 0 {
                    u[3 * c.node as usize + a] = c.amplitude[a];
                }
            }
        }
        u
    }

    /// Bar forces on the nodes for displacements `u`: `-K u`.
    fn forces(&self, u: &[f64], y: &mut [f64]) {
        y.iter_mut().for_each(|v| *v = 0.0);
        for b in 0..self.model.bar_count() {
            let [i, j] = self.model.ends[b].map(|e| e as usize);
            let (nv, k) = self.axes[b];
            let du: f64 = (0..3).map(|a| nv[a] * (u[3 * j + a] - u[3 * i + a])).sum();
            for a in 0..3 {
                y[3 * i + a] += k * du * nv[a];
                y[3 * j + a] -= k * du * nv[a];
            }
        }
    }

    /// Equilibrium `-K u + body = 0` on the free degrees of freedom, the prescribed ones kept
    /// as they are in `u`: conjugate gradients on `K_ff` (symmetric positive definite: the
    /// constraints remove the rigid modes) to a true residual below 1e-12 of the load.
    fn solve(&self, u: &mut [f64], body: &[f64]) {
        let nd = u.len();
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        let residual = |u: &[f64], r: &mut [f64]| {
            self.forces(u, r);
            for d in 0..nd {
                r[d] = if self.free[d] { r[d] + body[d] } else { 0.0 };
            }
        };
        let mut r = vec![0.0; nd];
        residual(u, &mut r);
        let load = dot(&r, &r).sqrt();
        let mut p = r.clone();
        let mut ap = vec![0.0; nd];
        let mut rr = dot(&r, &r);
        for _ in 0..100_000 {
            if rr.sqrt() <= 1e-14 * load {
                break;
            }
            self.forces(&p, &mut ap);
            for d in 0..nd {
                ap[d] = if self.free[d] { -ap[d] } else { 0.0 };
            }
            let alpha = rr / dot(&p, &ap);
            for d in 0..nd {
                u[d] += alpha * p[d];
                r[d] -= alpha * ap[d];
            }
            let rr1 = dot(&r, &r);
            for d in 0..nd {
                p[d] = r[d] + rr1 / rr * p[d];
            }
            rr = rr1;
        }
        residual(u, &mut r);
        let res = dot(&r, &r).sqrt();
        assert!(res <= 1e-12 * load, "CG: residual {res} of {load}");
    }

    /// Nominal stress as [`ldem_core::tension::TensionSetup::stress`] takes it (the mean of
    /// the bar forces on the two end faces over the section), for displacements `u`.
    fn stress(&self, u: &[f64]) -> f64 {
        let mut f = vec![0.0; u.len()];
        self.forces(u, &mut f);
        let fx = |g: &[u32]| g.iter().map(|&i| f[3 * i as usize]).sum::<f64>();
        let g = &self.setup.loading.groups;
        0.5 * (fx(&g[0]) - fx(&g[1])) / self.setup.stress_divisor
    }

    /// The quasi-static state of a slow, damped run long after its ramp: every point moves at
    /// the static velocity `u1 ds/dt` with `ds/dt = 1` (`u1` the static displacements at
    /// `s = 1`), and mass-proportional damping pulls on every free node with `-Df m u1` (the
    /// inertia of a constant velocity is nil), so `u(s) = s u1 + u_d`, `K_ff u_d = -Df M u1`.
    /// Returns `(u1, u_d)`.
    fn quasi_static(&self, damping: f64) -> (Vec<f64>, Vec<f64>) {
        let mut u1 = self.prescribed();
        let zero = vec![0.0; u1.len()];
        self.solve(&mut u1, &zero);
        let body: Vec<f64> = (0..u1.len())
            .map(|d| -damping * self.model.mass[d / 3] * u1[d])
            .collect();
        let mut ud = zero;
        self.solve(&mut ud, &body);
        (u1, ud)
    }

    /// Engineering strain of bar `b` for small displacements `u`: `n . (u_j - u_i) / l0`.
    fn bar_strain(&self, u: &[f64], b: usize) -> f64 {
        let [i, j] = self.model.ends[b].map(|e| e as usize);
        let (nv, _) = self.axes[b];
        (0..3)
            .map(|a| nv[a] * (u[3 * j + a] - u[3 * i + a]))
            .sum::<f64>()
            / self.model.l0(b)
    }

    /// The first bar to reach its peak strain along `u(s) = s u1 + u_d`: `(s, bar)`, the
    /// smallest `s` with `s e1_b + ed_b = eps_p_b`.
    fn first_peak(&self, u1: &[f64], ud: &[f64]) -> (f64, usize) {
        (0..self.model.bar_count())
            .filter_map(|b| {
                let (e1, ed) = (self.bar_strain(u1, b), self.bar_strain(ud, b));
                (e1 > 0.0).then(|| ((self.model.eps_p(b) - ed) / e1, b))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .unwrap()
    }

    /// `(E_app, nu_app)` for displacements `u`.
    fn constants(&self, u: &[f64]) -> (f64, f64) {
        let x: Vec<[f64; 3]> = (0..self.model.node_count())
            .map(|i| [0, 1, 2].map(|a| self.lattice.positions[i][a] + u[3 * i + a]))
            .collect();
        central_constants(&self.lattice, &x, self.stress(u), self.modules)
    }
}

/// The apparent modulus of the central half (mean axial displacements of the corner nodes of
/// the planes x = len/4 and 3 len/4) and the Poisson ratio at mid-length (mean transverse
/// displacements of the two side faces' corner nodes) of a `4n x n x n` prism from its node
/// positions `x`, over the nominal stress.
fn central_constants(
    lattice: &ldem_core::lattice::Lattice,
    x: &[[f64; 3]],
    stress: f64,
    modules: [usize; 3],
) -> (f64, f64) {
    let l = lattice.module_size;
    let len = modules[0] as f64 * l;
    let p0 = &lattice.positions;
    // Corner nodes in the planes x = len/4, 3 len/4 and len/2.
    let plane = |xp: f64| -> Vec<usize> {
        (0..p0.len())
            .filter(|&i| (p0[i][0] - xp).abs() < 1e-9 && (p0[i][1] / l).fract().abs() < 1e-9)
            .collect()
    };
    let mean_ux = |nodes: &[usize]| {
        nodes.iter().map(|&i| x[i][0] - p0[i][0]).sum::<f64>() / nodes.len() as f64
    };
    let (a, b) = (plane(len / 4.0), plane(3.0 * len / 4.0));
    let strain_x = (mean_ux(&b) - mean_ux(&a)) / (len / 2.0);
    let mid = plane(len / 2.0);
    let w = modules[1] as f64 * l;
    let side = |y: f64| -> f64 {
        let s: Vec<usize> = mid
            .iter()
            .copied()
            .filter(|&i| (p0[i][1] - y).abs() < 1e-9)
            .collect();
        s.iter().map(|&i| x[i][1] - p0[i][1]).sum::<f64>() / s.len() as f64
    };
    let strain_y = (side(w) - side(0.0)) / w;
    (stress / strain_x, -strain_y / strain_x)
}

/// `(E_app / E, nu_app)` of the `4n x n x n` prism in linear statics (no dynamics at all).
fn static_constants(n: usize) -> (f64, f64) {
    let m = material_1();
    let p = Prism::new(n, &m, 1.0, 0.0);
    let mut u = p.prescribed();
    let zero = vec![0.0; u.len()];
    p.solve(&mut u, &zero);
    let (e, nu) = p.constants(&u);
    (e / m.young_modulus, nu)
}

#[test]
fn static_apparent_modulus_and_poisson_ratio_tend_to_the_input_as_one_over_the_section() {
    // docs/model.md §2: in the infinite lattice the uniaxial modulus along an axis is E and
    // the Poisson ratio is nu. A finite prism has a boundary layer at its lateral faces, a
    // share ~ 1/n of the n x n section: the central part's E_app and nu_app approach E and nu
    // as 1/n. Linear statics gives the lattice's own values, free of any dynamics.
    // Measured: 1 - E_app/E = 0.04257, 0.02178, 0.01455, 0.01090 for n = 2, 4, 6, 8, i.e.
    // n (1 - E_app/E) = 0.0851, 0.0871, 0.0873, 0.0873; nu_app - nu = 0.0429, 0.0224, 0.0155,
    // 0.0119 (n times: 0.086 to 0.095).
    let sections = [2usize, 4, 6, 8];
    let results: Vec<(f64, f64)> = sections.iter().map(|&n| static_constants(n)).collect();
    for (&n, &(e, nu)) in sections.iter().zip(&results) {
        eprintln!(
            "statics, section {n} x {n}: E_app / E = {e:.6}, nu_app = {nu:.6}, n (1 - E_app/E) = {:.5}, n (nu_app - nu) = {:.5}",
            n as f64 * (1.0 - e),
            n as f64 * (nu - 0.25)
        );
    }
    for k in 0..sections.len() {
        let (n, (e, nu)) = (sections[k] as f64, results[k]);
        // The 1/n law, with a 5 % margin on its coefficient 0.0873 (the measured value at
        // n = 4 to 8; n = 2 is 2.5 % below it): both errors positive, E_app 0.0873 / n below E
        // (1.46 % at n = 6), nu_app within 0.1 / n above nu.
        let (de, dnu) = (1.0 - e, nu - 0.25);
        assert!(
            de > 0.0 && n * de < 0.0873 * 1.05 && n * de > 0.0873 * 0.95,
            "n = {n}: E_app/E = {e}"
        );
        assert!(dnu > 0.0 && n * dnu < 0.1, "n = {n}: nu_app = {nu}");
        if k > 0 {
            // Strictly decreasing errors, each at most (n_prev / n) * 1.05 of the previous one
            // (measured ratios 0.51, 0.67, 0.75 for 1/n ratios 0.5, 0.67, 0.75).
            let (np, (ep, nup)) = (sections[k - 1] as f64, results[k - 1]);
            assert!(de < (1.0 - ep) * np / n * 1.05, "E errors {results:?}");
            assert!(dnu < (nup - 0.25) * np / n * 1.05, "nu errors {results:?}");
        }
    }
}

/// Quasi-static elastic tension of a prism of `n x n` modules in section and `4n` long (slow
/// ramp, strong damping): `(E_app / E, nu_app)` measured in the run, and the same predicted
/// by linear statics with the damping drag.
fn apparent_constants(n: usize) -> ((f64, f64), (f64, f64)) {
    let mut m = material_1();
    let l = 0.02;
    let len = 4.0 * n as f64 * l;
    let c = m.wave_speed();
    let transit = len / c;
    // Damping near critical for the first axial mode (omega_1 = pi c / len).
    m.damping = 2.0 * std::f64::consts::PI * c / len;
    let strain_end = 0.2 * m.eps_p();
    let ramp = 20.0 * transit;
    let rate = strain_end / (60.0 * transit);
    let mut r = build_ramped(
        [4 * n, n, n],
        l,
        &m,
        &BarFields::default(),
        rate,
        ramp,
        Lateral::Free,
        0.9,
    );
    let stop = StopRule {
        end_time: None,
        end_strain: Some(strain_end),
        at_failure: false,
        failure_fraction: 0.01,
    };
    let (_, _, rows) = run_to(&mut r, stop, 50);
    let last = rows.last().unwrap();
    // The stress of the last row is at t_n, the positions x_n of that step.
    let (e, nu) = central_constants(
        &r.lattice,
        r.solver.previous_positions(),
        last.stress,
        [4 * n, n, n],
    );
    // The quasi-static state with the drag at s = strain / rate of the last row.
    let p = Prism::new(n, &m, rate, ramp);
    let (u1, ud) = p.quasi_static(m.damping);
    let s = last.strain / rate;
    let u: Vec<f64> = (0..u1.len()).map(|d| s * u1[d] + ud[d]).collect();
    let (ep, nup) = p.constants(&u);
    ((e / m.young_modulus, nu), (ep / m.young_modulus, nup))
}

#[test]
fn apparent_modulus_and_poisson_ratio_of_a_damped_run_are_the_statics_with_the_drag() {
    // The slow, damped run is quasi-static but for the damping drag: Df = 2 pi c / len pulls
    // every node back against its velocity, so the end faces carry more than the central
    // section (for a uniform stretch, sigma_end - sigma_mid = Df rho rate len^2 / 8, which at
    // strain = rate * 60 len / c is 2 pi / 480 = 1.3 % of sigma), and the nominal stress reads
    // high by ~1.2 %: about as much as the boundary layer takes away at n = 6, so the run's
    // E_app / E (0.967, 0.989, 0.997) is no measure of the lattice's own (0.957, 0.978,
    // 0.985, see the static test). The drag is a static load, `-Df M v`: statics with it
    // predict the run's values; what is left is geometric nonlinearity (strains ~2e-5), the
    // decayed transient of the ramp and the second-order lag.
    // Measured: E_run / E_pred - 1 = 5.5e-6, 6.1e-6, 6.4e-6 and nu_run - nu_pred = 2.5e-6,
    // 2.2e-6, 2.1e-6 for n = 2, 4, 6.
    let drag_estimate = (1.0 + 2.0 * std::f64::consts::PI / 480.0)
        / (1.0 + 2.0 * std::f64::consts::PI / (480.0 * 12.0));
    for n in [2, 4, 6] {
        let ((e, nu), (ep, nup)) = apparent_constants(n);
        let (es, _) = static_constants(n);
        eprintln!(
            "run, section {n} x {n}: E_app / E = {e:.6} (statics with drag {ep:.6}, {:+.2e}; drag factor {:.5}), nu_app = {nu:.6} (statics with drag {nup:.6}, {:+.2e})",
            e / ep - 1.0,
            ep / es,
            nu - nup
        );
        // Tolerances: 5e-5 in E (8 times the largest measured), 2e-5 in nu (8 times).
        assert!(
            (e / ep - 1.0).abs() < 5e-5,
            "n = {n}: run {e}, predicted {ep}"
        );
        assert!(
            (nu - nup).abs() < 2e-5,
            "n = {n}: run {nu}, predicted {nup}"
        );
        // The drag raises the nominal stress over the central strain by
        // (1 + 2 pi / 480) / (1 + 2 pi / 5760) = 1.01199 for a uniform stretch: the excess at
        // the ends over the excess averaged on the central half, len^2/8 against len^2/96.
        // Measured 1.01085, 1.01150, 1.01170: the prism's stretch is not quite uniform near
        // its ends; within 0.15 %.
        assert!(
            (ep / es - drag_estimate).abs() < 1.5e-3,
            "n = {n}: drag factor {} against {drag_estimate}",
            ep / es
        );
    }
}

#[test]
fn energy_balance_holds_through_a_run_to_failure() {
    let m = material_1();
    let mut r = build(
        [40, 8, 8],
        0.02,
        &m,
        &BarFields::default(),
        1.0,
        Lateral::Free,
        0.9,
    );
    let (resp, reason, rows) = run_to(&mut r, to_failure(), 5);
    assert_eq!(reason, ldem_core::tension::StopReason::Failed);
    assert!(resp.broken_bars > 0);
    // Criterion: a residual under 0.5 % of the largest energy term over the run.
    assert!(
        resp.energy_residual_max < 5e-3,
        "{}",
        resp.energy_residual_max
    );
    let last = rows.last().unwrap();
    assert!(last.energies.fracture > 0.0 && last.energies.damping > 0.0);
    // The run stopped on the failure criterion: the stress is below 1 % of the peak (the
    // broken halves ring, so it may be compressive).
    assert!(
        last.stress < 0.01 * resp.peak_stress,
        "{} vs {}",
        last.stress,
        resp.peak_stress
    );
}

#[test]
fn the_energy_residual_is_a_time_step_error() {
    // In the rapid fracture of a small bar, bars pass their whole softening branch within a
    // step or two; the force they exert over that last step is not the law's, and the
    // residual shows it. It must shrink as the step shrinks.
    let m = material_1();
    let residual = |safety: f64| {
        let mut r = build(
            [20, 4, 4],
            0.02,
            &m,
            &BarFields::default(),
            1.0,
            Lateral::Free,
            safety,
        );
        run_to(&mut r, to_failure(), 5).0.energy_residual_max
    };
    let (coarse, fine) = (residual(0.9), residual(0.45));
    eprintln!("residual: {coarse:.3e} at 0.9, {fine:.3e} at 0.45 of the limit");
    // Halving dt at least halves the residual (first order or better).
    assert!(fine < 0.5 * coarse, "{fine} vs {coarse}");
    assert!(fine < 5e-3, "{fine}");
}

/// Fracture area per unit section area of a plane crack normal to x, from the rule's
/// coefficients (`docs/model.md` §4): per module of the section, the bars crossing a plane
/// between two corner planes are 1 corner-lattice x-bar (the (ny+1)(nz+1) grid lines have
/// boundary factors 1 inside, 1/2 on a face and 1/4 on an edge, which sum to
/// (ny - 1 + 2/2)(nz - 1 + 2/2) = ny nz), 1 centre x-bar and 4 diagonals: `2 c_n + 4 c_d`.
fn plane_fracture_area_per_unit_area(m: &ldem_core::material::Material) -> f64 {
    2.0 * m.fracture_area_coefficient(false) + 4.0 * m.fracture_area_coefficient(true)
}

#[test]
fn a_weakened_plane_breaks_and_dissipates_its_fracture_energy_times_the_section() {
    // Balanced rule: 2 * 3/22 + 4 * 4/22 = 1, so exactly (Gf / 16) A. Every weakened bar
    // breaks and no other is damaged (asserted inside), so the dissipation is the sum of
    // Gf A_f of the broken bars: exact but for round-off (61 terms: 1e-12 relative).
    let m = material_1();
    assert_eq!(plane_fracture_area_per_unit_area(&m), 1.0);
    let ratio = weakened_plane_ratio(ldem_core::material::FractureArea::Balanced, [3, 3]);
    assert!((ratio - 1.0).abs() < 1e-12, "ratio {ratio}");
}

#[test]
fn with_the_proportional_rule_a_plane_crack_dissipates_0_981_gf() {
    // docs/model.md §4: one coefficient c_A = 3/22 for all bars, A_f proportional to EA:
    // 2 c_A + 4 c_A (2 delta / sqrt 3) = 3/22 (2 + 9 / sqrt 3) = 0.981294 per unit area at
    // nu = 0.25 (delta = 9/8). Exact but for round-off (1e-12 relative): the balanced rule's
    // 1 is 1.9 % away, 1.6e10 times the tolerance.
    let rule = ldem_core::material::FractureArea::Proportional {
        coefficient: 3.0 / 22.0,
    };
    let expected = 3.0 / 22.0 * (2.0 + 9.0 / 3f64.sqrt());
    let mut m = material_1();
    m.fracture_area = rule;
    assert!((plane_fracture_area_per_unit_area(&m) - expected).abs() < 1e-15);
    assert!((expected - 0.981294).abs() < 5e-7, "{expected}");
    let ratio = weakened_plane_ratio(rule, [3, 3]);
    assert!(
        (ratio - expected).abs() < 1e-12 * expected,
        "ratio {ratio}, expected {expected}"
    );
}

#[test]
fn a_plane_crack_through_one_module_counts_its_edge_bars_at_a_quarter() {
    // A 1 x 1 module section: the 4 corner-lattice x-bars crossing the plane are all edge
    // bars (boundary factor 1/4 each, one bar in all), with 1 centre x-bar and 4 diagonals:
    // (3/22 + 3/22 + 4 * 4/22) L^2 = L^2 with the balanced rule. Edge bars with 1/2 would
    // give (2 * 3/22 + 3/22 + 16/22) = 25/22 = 1.136; faces with 1 instead of 1/2 do not
    // appear here. Exact but for round-off (9 terms: 1e-12 relative).
    let ratio = weakened_plane_ratio(ldem_core::material::FractureArea::Balanced, [1, 1]);
    assert!((ratio - 1.0).abs() < 1e-12, "ratio {ratio}");
    // A 2 x 1 section: 6 corner x-bars, 4 on edges (1/4) and 2 on faces (1/2): 2 modules.
    let ratio = weakened_plane_ratio(ldem_core::material::FractureArea::Balanced, [2, 1]);
    assert!((ratio - 1.0).abs() < 1e-12, "ratio {ratio}");
}

/// Energy dissipated when the bars crossing the plane x = 5.25 L of a 10 x ny x nz box have
/// Gf / 16, over (Gf / 16) W_y W_z. Asserts that every weakened bar broke and that no other
/// bar was damaged, so that the dissipation is exactly the sum of their Gf A_f.
fn weakened_plane_ratio(rule: ldem_core::material::FractureArea, section: [usize; 2]) -> f64 {
    weakened_plane_ratio_with(rule, section, ldem_core::law::Softening::Linear)
}

fn weakened_plane_ratio_with(
    rule: ldem_core::material::FractureArea,
    section: [usize; 2],
    softening: ldem_core::law::Softening,
) -> f64 {
    // Bars crossing the plane x = 5.25 L get Gf / 16: their peak strain is a quarter of the
    // others' (eps_p ~ sqrt(Gf)), kr is unchanged. The crack forms there; the dissipated
    // energy is (Gf / 16) times the fracture areas of the bars crossing the plane, which is
    // `plane_fracture_area_per_unit_area` times W_y W_z.
    let mut m = material_1();
    m.fracture_area = rule;
    let [ny, nz] = section;
    let (nx, l) = (10usize, 0.02);
    let lattice = ldem_core::lattice::BoxSpec {
        modules: [nx, ny, nz],
        module_size: l,
    }
    .generate();
    let cut = 5.25 * l;
    let gf: Vec<f64> = (0..lattice.bar_count())
        .map(|b| {
            let [i, j] = lattice.ends[b];
            let (a, c) = (
                lattice.positions[i as usize][0],
                lattice.positions[j as usize][0],
            );
            if (a - cut) * (c - cut) < 0.0 {
                m.fracture_energy / 16.0
            } else {
                m.fracture_energy
            }
        })
        .collect();
    let weakened = gf.iter().filter(|&&g| g < m.fracture_energy).count();
    // 1 corner x-bar line per (ny+1)(nz+1) grid point, 1 centre x-bar and 4 diagonals per module.
    assert_eq!(weakened, (ny + 1) * (nz + 1) + ny * nz + 4 * ny * nz);
    let fields = BarFields {
        young_modulus: None,
        fracture_energy: Some(gf),
    };
    let len = nx as f64 * l;
    let transit = len / m.wave_speed();
    let mut mm = m;
    // A tenth of critical damping for the first axial mode: enough to keep the loading
    // quasi-static, little enough that dragging the two separated halves at the end velocity
    // (mass-proportional damping acts on absolute velocity) costs well under 1 % of the peak
    // stress, so the failure criterion can see the failure.
    mm.damping = 0.1 * 2.0 * std::f64::consts::PI * m.wave_speed() / len;
    let eps_weak = m.eps_p() / 4.0;
    let mut r = build_softening(
        [nx, ny, nz],
        l,
        &mm,
        &fields,
        eps_weak / (100.0 * transit),
        20.0 * transit,
        Lateral::Free,
        0.9,
        softening,
    );
    let mut stop = to_failure();
    stop.end_time = Some(400.0 * transit);
    let (resp, reason, rows) = run_to(&mut r, stop, 50);
    assert!(rows.len() > 10);
    assert_eq!(reason, ldem_core::tension::StopReason::Failed);
    let area = ny as f64 * nz as f64 * l * l;
    let expected = m.fracture_energy / 16.0 * area;
    let ratio = resp.energy_fracture_final / expected;
    eprintln!(
        "section {ny} x {nz}: dissipated / (Gf/16 A) = {ratio:.15}, broken bars {}",
        resp.broken_bars
    );
    // Every weakened bar broke, and no other bar reached its peak.
    let model = r.solver.model();
    let broken = r.solver.broken();
    let damage = r.solver.damage();
    for b in 0..model.bar_count() {
        let weak = model.eps_p(b) < 0.5 * m.eps_p();
        assert!(
            broken[b] == weak && (weak || damage[b] == 0.0),
            "bar {b} of {:?}: weakened {weak}, broken {}, damage {}",
            model.family(b),
            broken[b],
            damage[b]
        );
    }
    ratio
}

/// `u(s) = s u1 + u_d`.
fn along(u1: &[f64], ud: &[f64], s: f64) -> Vec<f64> {
    (0..u1.len()).map(|d| s * u1[d] + ud[d]).collect()
}

#[test]
fn the_first_bar_peaks_in_an_end_module_at_the_quasi_static_stress() {
    // Slow, damped tension of a homogeneous 4n x n x n prism (ramp 20 transits, then eps_p in
    // 60 transits; Df = 2 pi c / len). Which bar peaks first: all bars have the same eps_p,
    // and under uniaxial stress the bars along x have the strain eps_x, the diagonals
    // (eps_x + eps_y + eps_z) / 3 = eps_x (1 - 2 nu) / 3 ~ eps_x / 6 and the transverse
    // bars -nu eps_x: the x bars peak first. Away from the ends every x bar, of either
    // lattice, has the central strain eps_c exactly (the prism is invariant under a shift by
    // L along x there), and sigma = E_app eps_c: without the ends the first peak would be at
    // E_app eps_p. The boundary effect is at the loaded faces: only corner nodes lie on them,
    // the centre lattice's x bars start half a module inside (the end module's centre node
    // hangs on the face by diagonals), so the end module's corner-lattice x bars carry more,
    // kappa eps_c with kappa = 1.495 (n = 2) and 1.423 (n = 4) by statics, and one of them
    // peaks first: at sigma_f = E_app eps_p / kappa, 0.67 E_app eps_p, plus the damping drag
    // (which loads the end modules more: +0.08 % and +0.06 %). The quasi-static state with the
    // drag (`Prism::quasi_static`) gives that bar and that stress without these words.
    for n in [2usize, 4] {
        let mut m = material_1();
        let l = 0.02;
        let len = 4.0 * n as f64 * l;
        let c = m.wave_speed();
        let transit = len / c;
        m.damping = 2.0 * std::f64::consts::PI * c / len;
        let ramp = 20.0 * transit;
        let rate = m.eps_p() / (60.0 * transit);
        let p = Prism::new(n, &m, rate, ramp);
        let (u1, ud) = p.quasi_static(m.damping);
        let (s, bar) = p.first_peak(&u1, &ud);
        let sigma_pred = p.stress(&along(&u1, &ud, s));
        let (e_app, _) = p.constants(&u1);
        let kappa = p.bar_strain(&u1, bar) / (p.stress(&u1) / e_app);
        let pos = |b: usize| p.model.ends[b].map(|e| p.model.positions[e as usize]);
        let is_end_corner_x_bar = |b: usize| {
            let [a, z] = pos(b);
            p.model.family(b) == ldem_core::lattice::Family::CornerNormal
                && (z[0] - a[0] - l).abs() < 1e-12
                && (a[0].abs() < 1e-12 || (z[0] - len).abs() < 1e-12)
        };
        assert!(
            is_end_corner_x_bar(bar),
            "n = {n}: bar {bar} at {:?}",
            pos(bar)
        );
        // sigma_pred against E_app eps_p / kappa: the drag's share, measured 8.1e-4 and
        // 5.6e-4; within 1.5e-3.
        let simple = e_app * m.eps_p() / kappa;
        assert!(
            (sigma_pred / simple - 1.0).abs() < 1.5e-3,
            "n = {n}: {sigma_pred} vs E_app eps_p / kappa = {simple}"
        );
        let mut r = build_ramped(
            [4 * n, n, n],
            l,
            &m,
            &BarFields::default(),
            rate,
            ramp,
            Lateral::Free,
            0.9,
        );
        // The bars damaged by the first damaging step: the solver as `keep_going` sees it
        // before the next step.
        let mut first_damaged: Option<Vec<usize>> = None;
        let mut rows = Vec::new();
        let stop = StopRule {
            end_time: None,
            end_strain: Some(1.02 * rate * s),
            at_failure: false,
            failure_fraction: 0.01,
        };
        let (resp, _) = ldem_core::tension::run(
            &mut r.solver,
            &r.setup,
            &stop,
            ldem_core::tension::Sampling {
                every: 1,
                max_rows: u64::MAX,
            },
            |solver| {
                if first_damaged.is_none() {
                    let d = solver.damage();
                    if d.iter().any(|&x| x > 0.0) {
                        first_damaged = Some((0..d.len()).filter(|&b| d[b] > 0.0).collect());
                    }
                }
                true
            },
            |e| {
                if let ldem_core::tension::Event::Sample(s) = e {
                    rows.push(s.clone())
                }
            },
        )
        .unwrap();
        let first_damaged = first_damaged.expect("a bar must peak");
        let k = rows.iter().position(|s| s.bars.damaged > 0).unwrap();
        eprintln!(
            "section {n} x {n}: first bar {bar} (kappa {kappa:.4}, with {} bars in the run's first damaging step), sigma_f = {:.6e} Pa, predicted {sigma_pred:.6e} = {:.5} E_app eps_p ({:+.2e}; the step before {:.6e}); strain {:.6e}, predicted {:.6e}",
            first_damaged.len(),
            resp.stress_first_damage,
            sigma_pred / (e_app * m.eps_p()),
            resp.stress_first_damage / sigma_pred - 1.0,
            rows[k - 1].stress,
            rows[k].strain,
            rate * s
        );
        // The run damages the predicted bar first, with perhaps others like it (ties by
        // symmetry, or within the last step).
        assert!(first_damaged.contains(&bar), "{first_damaged:?}");
        assert!(first_damaged.iter().all(|&b| is_end_corner_x_bar(b)));
        // sigma_f is the stress of the first damaging step: the prediction lies between the
        // stresses of that step and of the one before (one step apart, ~8e-4 of the stress),
        // to 5e-5, 8 times the quasi-static model's error on E_app (see the drag test).
        assert_eq!(resp.stress_first_damage, rows[k].stress);
        assert!(
            rows[k - 1].stress <= sigma_pred * (1.0 + 5e-5)
                && sigma_pred <= resp.stress_first_damage * (1.0 + 5e-5),
            "n = {n}: sigma_f {} (before {}), predicted {sigma_pred}",
            resp.stress_first_damage,
            rows[k - 1].stress
        );
        assert!(
            rows[k - 1].strain <= rate * s * (1.0 + 5e-5)
                && rate * s <= rows[k].strain * (1.0 + 5e-5),
            "n = {n}: strain at first damage {} (before {}), predicted {}",
            rows[k].strain,
            rows[k - 1].strain,
            rate * s
        );
    }
}

#[test]
fn a_weakened_plane_peaks_between_its_first_and_last_x_bar_peaks() {
    // The plane-crack specimen (10 x 3 x 3, the bars crossing x = 5.25 L with Gf / 16, so
    // eps_p / 4). In the middle of the prism the x bars crossing the plane have the central
    // strain, so the weakened x bars peak first (at E_app eps_p / 4, the ends' concentration
    // of 1.5 being far from the 4 of the weakening), one after another as the small transverse
    // variation of their strain says (0.12 % in s here); sigma_f is the quasi-static stress
    // at the first. Once all of them soften the plane's tangent is negative (they carry 0.8 E
    // of the section's E: -0.8 E / (kr - 1) with kr = 1.364, against +0.2 E from the
    // diagonals): the section unloads. The end faces, where the stress is measured, learn of
    // it only when the unloading wave gets there: from the bars' nodes at x = 5 L and 6 L, 5 L
    // and 4 L away, at a speed between 0.9 c (the bar speed sqrt(E_app / rho) less dispersion)
    // and 1.1 c (the P-wave speed sqrt(C11 / rho) = 1.095 c at nu = 0.25, the front). Until
    // then both end forces follow the quasi-static rise. So the peak sigma_r and its strain
    // eps_r lie between the quasi-static states at s_first + 4 L / (1.1 c) and
    // s_last + 5 L / (0.9 c), a band of 0.3 % here.
    let mut m = material_1();
    let (nx, ny, nz, l) = (10usize, 3usize, 3usize, 0.02);
    let lattice = ldem_core::lattice::BoxSpec {
        modules: [nx, ny, nz],
        module_size: l,
    }
    .generate();
    let cut = 5.25 * l;
    let crosses = |b: usize| {
        let [i, j] = lattice.ends[b];
        let (a, c) = (
            lattice.positions[i as usize][0],
            lattice.positions[j as usize][0],
        );
        (a - cut) * (c - cut) < 0.0
    };
    let gf: Vec<f64> = (0..lattice.bar_count())
        .map(|b| m.fracture_energy / if crosses(b) { 16.0 } else { 1.0 })
        .collect();
    let fields = BarFields {
        young_modulus: None,
        fracture_energy: Some(gf),
    };
    let len = nx as f64 * l;
    let transit = len / m.wave_speed();
    m.damping = 0.1 * 2.0 * std::f64::consts::PI * m.wave_speed() / len;
    let rate = m.eps_p() / 4.0 / (100.0 * transit);
    let ramp = 20.0 * transit;
    let p = Prism::build([nx, ny, nz], &m, &fields, rate, ramp);
    let (u1, ud) = p.quasi_static(m.damping);
    let peak_s = |b: usize| (p.model.eps_p(b) - p.bar_strain(&ud, b)) / p.bar_strain(&u1, b);
    let (s_first, first) = p.first_peak(&u1, &ud);
    let weak_x: Vec<usize> = (0..p.model.bar_count())
        .filter(|&b| crosses(b) && !p.model.family(b).is_diagonal())
        .collect();
    assert!(weak_x.contains(&first));
    let s_last = weak_x.iter().map(|&b| peak_s(b)).fold(f64::MIN, f64::max);
    let c = m.wave_speed();
    let (s_lo, s_hi) = (s_first + 4.0 * l / (1.1 * c), s_last + 5.0 * l / (0.9 * c));
    let sig_first = p.stress(&along(&u1, &ud, s_first));
    let (sig_lo, sig_hi) = (
        p.stress(&along(&u1, &ud, s_lo)),
        p.stress(&along(&u1, &ud, s_hi)),
    );
    let mut r = build_ramped([nx, ny, nz], l, &m, &fields, rate, ramp, Lateral::Free, 0.9);
    let mut stop = to_failure();
    stop.end_time = Some(400.0 * transit);
    let (resp, reason, rows) = run_to(&mut r, stop, 1);
    assert_eq!(reason, ldem_core::tension::StopReason::Failed);
    let k = rows.iter().position(|s| s.bars.damaged > 0).unwrap();
    eprintln!(
        "weakened plane: first x bar peaks at {sig_first:.6e} Pa, strain {:.6e}; last at strain {:.6e}; peak band [{sig_lo:.6e}, {sig_hi:.6e}] Pa, strain [{:.6e}, {:.6e}]; run: sigma_f {:.6e} (step before {:.6e}), sigma_r {:.6e}, eps_r {:.6e}",
        rate * s_first,
        rate * s_last,
        rate * s_lo,
        rate * s_hi,
        resp.stress_first_damage,
        rows[k - 1].stress,
        resp.peak_stress,
        resp.strain_at_peak
    );
    // Tolerance 5e-5 as in the homogeneous test (the quasi-static model's error, 8 times);
    // the strain of a row is exact (prescribed).
    let tol = 1.0 + 5e-5;
    assert!(
        rows[k - 1].stress <= sig_first * tol && sig_first <= resp.stress_first_damage * tol,
        "sigma_f {} (before {}), predicted {sig_first}",
        resp.stress_first_damage,
        rows[k - 1].stress
    );
    assert!(
        sig_lo <= resp.peak_stress * tol && resp.peak_stress <= sig_hi * tol,
        "sigma_r {} not in [{sig_lo}, {sig_hi}]",
        resp.peak_stress
    );
    assert!(
        rate * s_lo <= resp.strain_at_peak * tol && resp.strain_at_peak <= rate * s_hi * tol,
        "eps_r {} not in [{}, {}]",
        resp.strain_at_peak,
        rate * s_lo,
        rate * s_hi
    );
}

#[test]
fn with_bilinear_softening_a_plane_crack_still_dissipates_gf() {
    // The bilinear law keeps each bar's Gf A_f (its eps_r is set for that), so the plane
    // crack of the balanced rule dissipates exactly (Gf / 16) A as with the linear law, to
    // round-off (1e-12 relative); a bilinear law whose tail were not lengthened (eps_r of the
    // linear law) would dissipate (alpha + psi) = 0.48 of it.
    let ratio = weakened_plane_ratio_with(
        ldem_core::material::FractureArea::Balanced,
        [2, 2],
        ldem_core::law::Softening::Bilinear {
            knee_force: 1.0 / 3.0,
            knee_strain: 0.15,
        },
    );
    assert!((ratio - 1.0).abs() < 1e-12, "ratio {ratio}");
}
