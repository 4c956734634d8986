//! The time-step functions against the exact largest eigenvalue of `M^-1 K`, computed densely
//! on small lattices (free cube, constrained prism, nu = 0.3, random per-bar E with perturbed
//! coordinates, a body with bars removed and uneven masses).
#![allow(clippy::needless_range_loop)]

mod common;
use common::*;
use ldem_core::lattice::{BoxSpec, Lattice};
use ldem_core::model::{BarFields, Model};
use ldem_core::tension::{Lateral, TensionSetup};
use ldem_core::timestep;

/// Power iterations used against the exact values: 200, as the CLI uses (within 3e-4 of the
/// exact value on every case here; 20 are not enough, 1.9 % low on the random case).
const ITERATIONS: usize = 200;

/// Scaling iterations of the bar-space bound, as the case preparation uses.
const BAR_ITERATIONS: usize = timestep::BAR_ITERATIONS;

/// The dense symmetric `M^-1/2 K M^-1/2` of the degrees of freedom with `free[3 i + a]`, with
/// `K` assembled from the bars: `k_b [n n^T, -n n^T; -n n^T, n n^T]`, `k_b = EA / l0`, `n` the
/// unit direction in the reference configuration (`docs/model.md` §5). Row-major, `n x n`.
fn dense_matrix(model: &Model, free: &[bool]) -> (Vec<f64>, usize) {
    let mut index = vec![usize::MAX; free.len()];
    let mut n = 0;
    for (d, &f) in free.iter().enumerate() {
        if f {
            index[d] = n;
            n += 1;
        }
    }
    let mut a = vec![0.0; n * n];
    for b in 0..model.bar_count() {
        let [i, j] = model.ends[b].map(|e| e as usize);
        let (pi, pj) = (model.positions[i], model.positions[j]);
        let d = [pj[0] - pi[0], pj[1] - pi[1], pj[2] - pi[2]];
        let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let u = d.map(|x| x / l);
        let k = model.ea(b) / model.l0(b);
        let nodes = [i, j];
        for (p, &ni) in nodes.iter().enumerate() {
            for (q, &nj) in nodes.iter().enumerate() {
                let sign = if p == q { 1.0 } else { -1.0 };
                let scale = 1.0 / (model.mass[ni] * model.mass[nj]).sqrt();
                for ax in 0..3 {
                    for bx in 0..3 {
                        let (r, c) = (index[3 * ni + ax], index[3 * nj + bx]);
                        if r != usize::MAX && c != usize::MAX {
                            a[r * n + c] += sign * k * u[ax] * u[bx] * scale;
                        }
                    }
                }
            }
        }
    }
    (a, n)
}

/// Largest eigenvalue of a dense symmetric matrix: Householder reduction to tridiagonal form
/// (orthogonal similarity, so the eigenvalues are kept), then bisection on the Sturm count of
/// the tridiagonal matrix to 1e-14 relative.
fn largest_eigenvalue(mut a: Vec<f64>, n: usize) -> f64 {
    for k in 0..n.saturating_sub(2) {
        let m = n - k - 1;
        let x: Vec<f64> = (0..m).map(|r| a[(k + 1 + r) * n + k]).collect();
        let norm = x.iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm == 0.0 {
            continue;
        }
        let alpha = if x[0] > 0.0 { -norm } else { norm };
        let mut v = x;
        v[0] -= alpha;
        let vn = v.iter().map(|t| t * t).sum::<f64>().sqrt();
        if vn == 0.0 {
            continue;
        }
        v.iter_mut().for_each(|t| *t /= vn);
        // A' = H A H with H = I - 2 v v^T on the trailing block: p = A v, w = p - (v.p) v,
        // A' = A - 2 v w^T - 2 w v^T.
        let p: Vec<f64> = (0..m)
            .map(|r| (0..m).map(|c| a[(k + 1 + r) * n + k + 1 + c] * v[c]).sum())
            .collect();
        let vp: f64 = v.iter().zip(&p).map(|(s, t)| s * t).sum();
        let w: Vec<f64> = (0..m).map(|r| p[r] - vp * v[r]).collect();
        for r in 0..m {
            for c in 0..m {
                a[(k + 1 + r) * n + k + 1 + c] -= 2.0 * (v[r] * w[c] + w[r] * v[c]);
            }
        }
        for r in 0..m {
            let val = if r == 0 { alpha } else { 0.0 };
            a[(k + 1 + r) * n + k] = val;
            a[k * n + k + 1 + r] = val;
        }
    }
    let d: Vec<f64> = (0..n).map(|i| a[i * n + i]).collect();
    let e: Vec<f64> = (0..n.saturating_sub(1))
        .map(|i| a[(i + 1) * n + i])
        .collect();
    // Eigenvalues below x: the negative pivots of the LDL^T factorisation of T - x I.
    let below = |x: f64| {
        let mut count = 0;
        let mut q = 1.0;
        for i in 0..n {
            let off = if i == 0 { 0.0 } else { e[i - 1] * e[i - 1] };
            q = d[i] - x - if i == 0 { 0.0 } else { off / q };
            if q == 0.0 {
                q = -1e-300;
            }
            if q < 0.0 {
                count += 1;
            }
        }
        count
    };
    let radius = |i: usize| {
        (if i > 0 { e[i - 1].abs() } else { 0.0 }) + (if i + 1 < n { e[i].abs() } else { 0.0 })
    };
    let mut lo = (0..n)
        .map(|i| d[i] - radius(i))
        .fold(f64::INFINITY, f64::min);
    let mut hi = (0..n)
        .map(|i| d[i] + radius(i))
        .fold(f64::NEG_INFINITY, f64::max);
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
    hi
}

/// The exact `omega_max` of `M^-1 K` over the degrees of freedom with `free`.
fn exact_omega(model: &Model, free: &[bool]) -> f64 {
    let (a, n) = dense_matrix(model, free);
    largest_eigenvalue(a, n).max(0.0).sqrt()
}

#[test]
fn the_dense_eigenvalue_routine_finds_known_eigenvalues() {
    // A = H D H with the Householder reflector H = I - 2 v v^T / (v.v) (orthogonal and dense),
    // D = diag(1, 2, ..., n) scaled: the largest eigenvalue is exactly the largest of D.
    let n = 40;
    let v: Vec<f64> = (0..n).map(|i| 1.0 + ((i * 7 + 3) % 11) as f64).collect();
    let vv: f64 = v.iter().map(|t| t * t).sum();
    let dvals: Vec<f64> = (0..n).map(|i| 3.0 * ((i * 17) % n) as f64 + 0.5).collect();
    let h = |r: usize, c: usize| f64::from(u8::from(r == c)) - 2.0 * v[r] * v[c] / vv;
    let mut a = vec![0.0; n * n];
    for r in 0..n {
        for c in 0..n {
            a[r * n + c] = (0..n).map(|k| h(r, k) * dvals[k] * h(k, c)).sum();
        }
    }
    let top = largest_eigenvalue(a, n);
    let expected = dvals.iter().copied().fold(f64::MIN, f64::max);
    // Round-off of the reflection and reduction: a few ulps of the matrix norm (~1e-13).
    assert!(
        (top - expected).abs() < 1e-10 * expected,
        "{top} vs {expected}"
    );
    // The chain 2, -1: eigenvalues 2 - 2 cos(k pi / (n + 1)), the largest 2 + 2 cos(pi / 41).
    let mut t = vec![0.0; n * n];
    for i in 0..n {
        t[i * n + i] = 2.0;
        if i + 1 < n {
            t[i * n + i + 1] = -1.0;
            t[(i + 1) * n + i] = -1.0;
        }
    }
    let top = largest_eigenvalue(t, n);
    let expected = 2.0 + 2.0 * (std::f64::consts::PI / (n as f64 + 1.0)).cos();
    assert!((top - expected).abs() < 1e-12, "{top} vs {expected}");
}

/// The figures of one case: Gershgorin bound, exact values, power estimate, in units of c / L.
struct Figures {
    bound: f64,
    bar_bound: f64,
    lanczos: timestep::Estimate,
    exact_free: f64,
    exact_constrained: f64,
    power: f64,
}

/// The exact `omega_max` of `M^-1 K` of a model with every degree of freedom free.
fn exact_free(model: &Model) -> f64 {
    exact_omega(model, &vec![true; 3 * model.node_count()])
}

/// Checks the time-step functions on a model whose degrees of freedom `free` are not
/// prescribed: the Gershgorin bound is at least the exact `omega_max` of the free lattice,
/// which is at least that of the constrained one (interlacing: removing rows and columns of
/// a symmetric matrix cannot raise its largest eigenvalue); the power iteration, which
/// ignores constraints (it runs on every node), is within 1 % below the free lattice's exact
/// value after [`ITERATIONS`] iterations.
fn check(what: &str, model: &Model, free: &[bool], unit: f64) -> Figures {
    let all = vec![true; free.len()];
    let f = Figures {
        bound: timestep::gershgorin(model) / unit,
        bar_bound: timestep::bar_gershgorin(model, BAR_ITERATIONS) / unit,
        exact_free: exact_omega(model, &all) / unit,
        exact_constrained: exact_omega(model, free) / unit,
        power: timestep::power_iteration(model, ITERATIONS) / unit,
        lanczos: timestep::lanczos(model, timestep::LANCZOS_STEPS, timestep::LANCZOS_TOLERANCE),
    };
    eprintln!(
        "{what}: omega L/c: Gershgorin {:.5}, bar space {:.5}, exact {:.5} (free) {:.5} (constrained), power {:.5} \
         ({:+.3e} of exact); 2/omega: {:.4} {:.4} {:.4} {:.4} L/c",
        f.bound,
        f.bar_bound,
        f.exact_free,
        f.exact_constrained,
        f.power,
        f.power / f.exact_free - 1.0,
        2.0 / f.bound,
        2.0 / f.bar_bound,
        2.0 / f.exact_free,
        2.0 / f.exact_constrained,
    );
    // The bound is rigorous: no tolerance but round-off (1e-12 relative, the dense sums).
    assert!(
        f.bound >= f.exact_free * (1.0 - 1e-12),
        "{what}: bound {} below exact {}",
        f.bound,
        f.exact_free
    );
    assert!(
        f.exact_constrained <= f.exact_free * (1.0 + 1e-12),
        "{what}: constrained {} above free {}",
        f.exact_constrained,
        f.exact_free
    );
    // The bar-space bound is rigorous too (round-off 1e-12), and tighter than Gershgorin's.
    assert!(
        f.bar_bound >= f.exact_free * (1.0 - 1e-12),
        "{what}: bar-space bound {} below exact {}",
        f.bar_bound,
        f.exact_free
    );
    assert!(f.bar_bound < f.bound, "{what}: bar-space bound not tighter");
    // The Lanczos estimate: a Ritz value, never above the largest eigenvalue (round-off
    // 1e-12); its Krylov space holds the power iterates, so it is at least the power estimate
    // of as many steps; and it stopped on its residual rule.
    let lz = f.lanczos.omega / unit;
    eprintln!(
        "  Lanczos {lz:.6} ({:+.3e} of exact) in {} steps, residual {:.1e}",
        lz / f.exact_free - 1.0,
        f.lanczos.steps,
        f.lanczos.residual
    );
    assert!(
        lz <= f.exact_free * (1.0 + 1e-12),
        "{what}: Lanczos {lz} above exact"
    );
    let power_k = timestep::power_iteration(model, f.lanczos.steps) / unit;
    assert!(
        lz >= power_k * (1.0 - 1e-12),
        "{what}: Lanczos {lz} below power {power_k}"
    );
    assert!(f.lanczos.residual <= timestep::LANCZOS_TOLERANCE, "{what}");
    assert!(
        lz >= 0.99 * f.exact_free,
        "{what}: Lanczos {lz} more than 1 % below exact"
    );
    // The Rayleigh quotient is never above the largest eigenvalue (round-off 1e-12), and the
    // README promises within 1 % of it.
    assert!(
        f.power <= f.exact_free * (1.0 + 1e-12),
        "{what}: power {} above exact {}",
        f.power,
        f.exact_free
    );
    assert!(
        f.power >= 0.99 * f.exact_free,
        "{what}: power {} more than 1 % below exact {}",
        f.power,
        f.exact_free
    );
    f
}

fn lattice(modules: [usize; 3], l: f64) -> Lattice {
    BoxSpec {
        modules,
        module_size: l,
    }
    .generate()
}

#[test]
fn free_cube_exact_omega_is_below_the_bound_and_matches_the_reference() {
    let m = material_1();
    let l = 0.01;
    let unit = m.wave_speed() / l;
    let lat = lattice([4, 4, 4], l);
    let model = Model::new(&lat, &m, &BarFields::default());
    let free = vec![true; 3 * model.node_count()];
    let f = check("free 4x4x4 cube, nu = 0.25", &model, &free, unit);
    assert!((m.constants().phi * 2.0 * (4.0 + 24.0) - 22.4).abs() < 1e-12);
    assert_interior_row_bound(&m, &f);
    // docs/model.md §5: a free finite cube's limit is 2 / omega_max = 0.557 L/c (printed
    // to 3 digits: within 0.0005 L/c).
    assert!(
        (2.0 / f.exact_free - 0.557).abs() < 5e-4,
        "2/omega = {} L/c",
        2.0 / f.exact_free
    );
}

#[test]
fn fixed_end_prism_exact_omega_with_constrained_dofs_removed() {
    let m = material_1();
    let l = 0.01;
    let unit = m.wave_speed() / l;
    let lat = lattice([5, 2, 2], l);
    let model = Model::new(&lat, &m, &BarFields::default());
    for lateral in [Lateral::Fixed, Lateral::Free] {
        let setup = TensionSetup::new(&lat, 1.0, 0.0, lateral);
        let mut free = vec![true; 3 * model.node_count()];
        for c in &setup.loading.constraints {
            for a in 0..3 {
                if c.mask & (1 << a) != 0 {
                    free[3 * c.node as usize + a] = false;
                }
            }
        }
        let f = check(
            &format!("5x2x2 prism, ends held ({lateral:?} laterally)"),
            &model,
            &free,
            unit,
        );
        // The constraints do remove modes here: the constrained value is strictly lower.
        assert!(f.exact_constrained < f.exact_free, "{lateral:?}");
        assert_interior_row_bound(&m, &f);
    }
}

#[test]
fn cube_at_nu_0_3_exact_omega() {
    let mut m = material_1();
    m.poisson_ratio = 0.3;
    let l = 0.01;
    let unit = m.wave_speed() / l;
    let model = Model::new(&lattice([3, 3, 3], l), &m, &BarFields::default());
    let free = vec![true; 3 * model.node_count()];
    let f = check("free 3x3x3 cube, nu = 0.3", &model, &free, unit);
    assert_interior_row_bound(&m, &f);
}

/// The Gershgorin bound of a homogeneous box is the row of an interior node (module docs of
/// `timestep`): a corner node has 2 normal bars along each axis (`k_n = phi E L`) and 8
/// diagonals (`k_d = EA_d / l_d = (2 delta / sqrt 3) phi E L^2 / (sqrt 3 L / 2) =
/// 4 delta phi E L / 3`); the absolute row sum of axis x is `sum 2 k |n_x| (|n_x| + |n_y| +
/// |n_z|)` = `2 * 2 k_n + 8 * 2 k_d` = `4 k_n + 16 k_d` (a centre node the same), over
/// `m = rho L^3 / 2`: `omega^2 <= 2 phi (4 + 64 delta / 3) c^2 / L^2`, 22.4 c^2/L^2 at
/// nu = 0.25. Boundary rows (halved bars and masses) are no larger. Round-off: 1e-12.
fn assert_interior_row_bound(m: &ldem_core::material::Material, f: &Figures) {
    let c = m.constants();
    let expected = (2.0 * c.phi * (4.0 + 64.0 * c.delta / 3.0)).sqrt();
    assert!(
        (f.bound - expected).abs() < 1e-12 * expected,
        "Gershgorin {} c/L, interior row {expected} c/L",
        f.bound
    );
}

/// A box of `modules` of side `l`, material 1, its nodes moved by up to 0.05 L and each bar's
/// E drawn in [0.5, 1.5] E, from the hash streams `seed` (positions) and `seed + 1` (E).
fn moved_and_uneven(modules: [usize; 3], l: f64, seed: u64) -> Model {
    let m = material_1();
    let mut lat = lattice(modules, l);
    for (i, p) in lat.positions.iter_mut().enumerate() {
        for a in 0..3 {
            p[a] += 0.1 * l * (uniform(seed, (3 * i + a) as u64) - 0.5);
        }
    }
    let fields = BarFields {
        young_modulus: Some(
            (0..lat.bar_count())
                .map(|b| m.young_modulus * (0.5 + uniform(seed + 1, b as u64)))
                .collect(),
        ),
        fracture_energy: None,
    };
    Model::new(&lat, &m, &fields)
}

#[test]
fn random_bar_moduli_and_perturbed_coordinates_exact_omega() {
    let m = material_1();
    let l = 0.01;
    let unit = m.wave_speed() / l;
    let model = moved_and_uneven([4, 3, 2], l, 11);
    let free = vec![true; 3 * model.node_count()];
    check(
        "4x3x2 box, E per bar in [0.5, 1.5] E, nodes moved by up to 0.05 L",
        &model,
        &free,
        unit,
    );
}

#[test]
fn body_with_bars_removed_and_uneven_masses_exact_omega() {
    let m = material_1();
    let l = 0.01;
    let unit = m.wave_speed() / l;
    let full = lattice([4, 3, 3], l);
    // Drop a fifth of the bars and scale every node's mass by a factor in [0.5, 1.5].
    let keep: Vec<usize> = (0..full.bar_count())
        .filter(|&b| uniform(21, b as u64) >= 0.2)
        .collect();
    let lat = Lattice {
        positions: full.positions.clone(),
        mass_factor: (0..full.node_count())
            .map(|i| full.mass_factor[i] * (0.5 + uniform(22, i as u64)))
            .collect(),
        ends: keep.iter().map(|&b| full.ends[b]).collect(),
        family: keep.iter().map(|&b| full.family[b]).collect(),
        boundary_factor: keep.iter().map(|&b| full.boundary_factor[b]).collect(),
        module_size: l,
    };
    assert!(lat.bar_count() < full.bar_count() * 85 / 100);
    let model = Model::new(&lat, &m, &BarFields::default());
    let free = vec![true; 3 * model.node_count()];
    check(
        "4x3x3 box, 20 % of bars removed, masses x [0.5, 1.5]",
        &model,
        &free,
        unit,
    );
}

/// A body with `remove` modules taken out of a `modules` box (module centres given in
/// metres) and `notches` cut, with E per bar drawn in `[0.5, 1.5] E` and nodes moved by up to
/// `jitter * L` when `random = Some((seed, jitter))`.
fn body_model(
    modules: [usize; 3],
    remove: impl FnMut([f64; 3]) -> bool,
    notches: &[ldem_core::body::Notch],
    random: Option<(u64, f64)>,
) -> (Model, f64) {
    let m = material_1();
    let l = 0.01;
    let mut body = ldem_core::body::Body::full(modules, l).unwrap();
    body.remove_where(remove);
    body.cut(notches, &[]);
    let mut lat = body.generate();
    let mut fields = BarFields::default();
    if let Some((seed, jitter)) = random {
        for (i, p) in lat.positions.iter_mut().enumerate() {
            for a in 0..3 {
                p[a] += 2.0 * jitter * l * (uniform(seed, (3 * i + a) as u64) - 0.5);
            }
        }
        fields.young_modulus = Some(
            (0..lat.bar_count())
                .map(|b| m.young_modulus * (0.5 + uniform(seed + 1, b as u64)))
                .collect(),
        );
    }
    (Model::new(&lat, &m, &fields), m.wave_speed() / l)
}

/// A slot one module wide at mid-length of a 9-module beam, 2 modules deep from the bottom.
fn mid_notch(l: f64) -> ldem_core::body::Notch {
    use ldem_core::body::{Axis, Notch};
    Notch {
        normal: Axis::X,
        position: 4.5 * l,
        from_axis: Axis::Z,
        from_high: false,
        depth: 2.0 * l,
        width: l,
        extent: None,
    }
}

#[test]
fn notched_beam_and_a_body_with_a_re_entrant_corner_exact_omega() {
    let l = 0.01;
    // An L: a 6 x 3 x 4 box without the modules at x > 3 L and z > 2 L.
    let ell = |p: [f64; 3]| p[0] > 3.0 * l && p[2] > 2.0 * l;
    for (what, random) in [
        ("", None),
        (", random E, nodes moved by 0.05 L", Some((31, 0.05))),
    ] {
        let (model, unit) = body_model([9, 3, 3], |_| false, &[mid_notch(l)], random);
        let (full, _) = body_model([9, 3, 3], |_| false, &[], None);
        assert!(
            model.bar_count() < full.bar_count(),
            "the notch removes bars"
        );
        let free = vec![true; 3 * model.node_count()];
        check(&format!("notched 9x3x3 beam{what}"), &model, &free, unit);
        let (model, unit) = body_model([6, 3, 4], ell, &[], random);
        let free = vec![true; 3 * model.node_count()];
        check(&format!("L-shaped 6x3x4 body{what}"), &model, &free, unit);
    }
}

/// The energy of a free, undamped, elastic model after `steps` steps of `dt` from a small
/// displacement of alternate nodes in opposite directions, over the initial energy.
fn energy_growth(model: &Model, dt: f64, steps: usize) -> f64 {
    use ldem_core::solver::{Loading, Ramp, Solver};
    let loading = Loading {
        constraints: vec![],
        ramp: Ramp { ramp_time: 0.0 },
        groups: vec![],
    };
    let x: Vec<[f64; 3]> = model
        .positions
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let d = if i % 2 == 0 { 1e-9 } else { -1e-9 };
            [p[0] + d, p[1] - d, p[2] + d]
        })
        .collect();
    let mut s = Solver::new(model.clone(), loading, dt).unwrap();
    s.set_positions(x);
    let e0: f64 = (0..s.model().bar_count())
        .map(|b| 0.5 * s.bar_force(b) * s.bar_strain(b) * s.model().l0(b))
        .sum();
    let mut last = 0.0;
    for n in 0..steps {
        let r = s.step(n + 1 == steps);
        if let Some(bars) = r.bars {
            last = bars.elastic + r.kinetic;
        }
    }
    last / e0
}

#[test]
fn the_bar_space_step_is_stable_and_a_step_just_above_the_exact_limit_is_not() {
    // Elastic (Gf huge) and undamped: a stable step keeps the energy, an unstable one makes it
    // grow geometrically. The free 4x4x4 cube and the notched beam, whose highest modes sit
    // on the body's corners.
    let mut m = material_1();
    m.damping = 0.0;
    m.fracture_energy = 1e12;
    let l = 0.01;
    let unit = m.wave_speed() / l;
    let cube = Model::new(&lattice([4, 4, 4], l), &m, &BarFields::default());
    let mut body = ldem_core::body::Body::full([9, 3, 3], l).unwrap();
    body.cut(&[mid_notch(l)], &[]);
    let beam = Model::new(&body.generate(), &m, &BarFields::default());
    for (what, model) in [("cube", &cube), ("notched beam", &beam)] {
        let exact = exact_free(model);
        let bound = timestep::bar_gershgorin(model, timestep::BAR_ITERATIONS);
        eprintln!(
            "{what}: 2/omega: bar-space {:.4} L/c, exact {:.4} L/c",
            2.0 / bound * unit,
            2.0 / exact * unit
        );
        // At the bound's own limit (safety 1) and at the default 0.9 of it, bounded: a stable
        // step keeps a modified energy within a few per cent of the true one here; 2 leaves
        // room and is far below the growth of an unstable step.
        for safety in [1.0, 0.9] {
            let g = energy_growth(model, safety * 2.0 / bound, 3000);
            assert!(g < 2.0, "{what}: safety {safety}: energy ratio {g}");
        }
        // 5 % above the exact limit: omega dt = 2.1, the highest mode grows by a factor of
        // 1.88 per step, so the energy ratio passes 1e6 well within 3000 steps.
        let g = energy_growth(model, 1.05 * 2.0 / exact, 3000);
        assert!(
            g > 1e6,
            "{what}: 1.05 x the exact limit: energy ratio {g:e}"
        );
    }
}

#[test]
fn the_bar_space_bound_and_the_estimate_are_the_same_on_any_number_of_threads() {
    let l = 0.01;
    let (model, _) = body_model(
        [6, 3, 4],
        |p| p[0] > 3.0 * l && p[2] > 2.0 * l,
        &[],
        Some((41, 0.05)),
    );
    let on = |n: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
            .install(|| {
                (
                    timestep::bar_gershgorin(&model, timestep::BAR_ITERATIONS).to_bits(),
                    timestep::lanczos(&model, 40, 1e-6).omega.to_bits(),
                )
            })
    };
    assert_eq!(on(1), on(2));
    assert_eq!(on(1), on(3));
}

#[test]
fn the_case_bar_space_bound_lies_between_the_two_bounds_on_its_grid_and_is_similar() {
    // A free box and the same box in other units (E x 2.5, rho x 0.7, L x 3): the ratio of
    // the bar-space bound to Gershgorin's is dimensionless, so after rounding up to 1/4096
    // both give the same one, while each bound lies between bar_gershgorin and gershgorin.
    let m1 = material_1();
    let mut m2 = m1;
    m2.young_modulus *= 2.5;
    m2.density *= 0.7;
    let a = Model::new(&lattice([5, 3, 4], 0.01), &m1, &BarFields::default());
    let b = Model::new(&lattice([5, 3, 4], 0.03), &m2, &BarFields::default());
    let grid = |m: &Model| {
        let bound = timestep::bar_space_bound(m, timestep::BAR_ITERATIONS);
        let raw = timestep::bar_gershgorin(m, timestep::BAR_ITERATIONS);
        let g = timestep::gershgorin(m);
        assert!(raw <= bound && bound <= g, "{raw} <= {bound} <= {g}");
        // Within one step of the grid (Gershgorin's bound / 4096) above the raw bound, and on
        // the grid to round-off (1e-9 of a step).
        assert!(bound <= (raw + g / timestep::RATIO_GRID) * (1.0 + 1e-12));
        let k = bound / g * timestep::RATIO_GRID;
        assert!((k - k.round()).abs() < 1e-9, "{k}");
        k.round()
    };
    let (ka, kb) = (grid(&a), grid(&b));
    assert_eq!(ka, kb, "the rounded ratios of similar models");
    assert!(
        ka < timestep::RATIO_GRID,
        "tighter than Gershgorin: {ka}/4096"
    );
}

/// The homogeneous model of a box of `modules` of 0.01 m, material 1.
fn box_model(modules: [usize; 3]) -> Model {
    Model::new(
        &lattice(modules, 0.01),
        &material_1(),
        &BarFields::default(),
    )
}

#[test]
fn the_bar_space_bound_is_the_same_on_any_number_of_threads_over_several_node_blocks() {
    // 20 x 10 x 10 modules: 4,541 nodes, three blocks of 2,048 of the bound's passes, so the
    // first-end rows of one block feed the second-end rows of another.
    let model = box_model([20, 10, 10]);
    assert!(
        model.node_count() > 2 * 2048,
        "{} nodes",
        model.node_count()
    );
    let on = |n: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
            .install(|| timestep::bar_gershgorin(&model, BAR_ITERATIONS).to_bits())
    };
    let one = on(1);
    assert_eq!(one, on(2));
    assert_eq!(one, on(3));
    // Between the exact limit's neighbourhood and Gershgorin's: the interior value of the
    // bound is 3.856 c / L, Gershgorin's 4.733 c / L (docs/model.md §5).
    let c_over_l = material_1().wave_speed() / 0.01;
    let b = f64::from_bits(one) / c_over_l;
    assert!(b > 3.5 && b < 4.733, "bar-space bound {b} c/L");
}

#[test]
fn bars_not_grouped_by_their_first_end_give_the_bound_of_the_sorted_model() {
    // The bound's lean layout needs the bars grouped by their first end; a model with every
    // bar's ends swapped (the same matrix) is sorted first, which restores the box's order,
    // so the bound has the same bits.
    let sorted = box_model([8, 4, 4]);
    let mut swapped = sorted.clone();
    swapped.ends.iter_mut().for_each(|e| e.swap(0, 1));
    assert!(
        !swapped.ends.windows(2).all(|w| w[0][0] <= w[1][0]),
        "the swapped ends must not be grouped by their first end"
    );
    let a = timestep::bar_gershgorin(&sorted, BAR_ITERATIONS);
    let b = timestep::bar_gershgorin(&swapped, BAR_ITERATIONS);
    assert_eq!(a.to_bits(), b.to_bits(), "{a} vs {b}");
}

#[test]
fn the_gershgorin_bound_node_by_node_has_the_bits_of_the_pass_in_bar_order() {
    // A prepared model's bars are grouped by their first end, and `gershgorin` sums its nodes
    // in parallel, each over its bars in increasing order; with every bar's ends swapped (the
    // same matrix, terms of the same bits) it takes the one pass over the bars in bar order.
    // Both add each node's terms in bar order, so the bits agree, on any number of threads.
    // Values that differ from bar to bar: E per bar in [0.5, 1.5] E, nodes moved by up to
    // 0.05 L, over several node blocks of the parallel sum.
    let m = material_1();
    let l = 0.01;
    let grouped = moved_and_uneven([20, 10, 10], l, 21);
    assert!(
        grouped.node_count() > 2 * 2048,
        "{} nodes",
        grouped.node_count()
    );
    let mut swapped = grouped.clone();
    swapped.ends.iter_mut().for_each(|e| e.swap(0, 1));
    let on = |n: usize, model: &Model| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
            .install(|| timestep::gershgorin(model).to_bits())
    };
    let plain = on(1, &swapped);
    for n in [1, 2, 3] {
        assert_eq!(on(n, &grouped), plain, "{n} threads");
    }
    // And the pair of bounds of one call is that of the two calls.
    let (b, g) = timestep::bar_space_and_gershgorin(&grouped, BAR_ITERATIONS);
    assert_eq!(g.to_bits(), plain);
    assert_eq!(
        b.to_bits(),
        timestep::bar_space_bound(&grouped, BAR_ITERATIONS).to_bits()
    );
    // A rigorous bound lies above the exact value: Gershgorin's interior value for this
    // material is 4.733 c / L (docs/model.md §5); moved nodes and weaker bars change it by
    // less than a half.
    let g = f64::from_bits(plain) / (m.wave_speed() / l);
    assert!(g > 3.0 && g < 7.0, "Gershgorin bound {g} c/L");
}
