//! Specimen tests against analytic values: elastic three-point bending against Timoshenko beam
//! theory, the elastic Brazilian disc against the splitting stress `2 P / (pi D t)`,
//! compression between frictionless and fixed platens, the size effect of notched beams, and
//! the energy balance of every kind of test through failure.
//!
//! Elastic runs measure static responses from a dynamic run: after a velocity ramp the
//! prescribed motion goes on at a constant velocity, and once the transients have decayed
//! (mass-proportional damping `Df` damps every underdamped mode at the rate `Df / 2`) the
//! response of the linear system is an affine function of time. Inertia then plays no part,
//! and the drag of the damping adds a constant offset to loads and displacements; increments
//! between two late times are the static response.
#![allow(clippy::needless_range_loop)]

mod common;
use common::*;
use ldem_core::body::{Axis, Body, Notch, Shape};
use ldem_core::experiment::{
    self, Experiment, Lateral, NodeSet, Responses, Sample, Sampling, StopReason, StopRule,
};
use ldem_core::lattice::Lattice;
use ldem_core::material::Material;
use ldem_core::model::{BarFields, Model};
use ldem_core::solver::Solver;
use ldem_core::timestep;
use std::f64::consts::PI;

/// A solver for a test on a lattice, at `safety` times the Gershgorin time-step bound.
fn solver_for(lattice: &Lattice, m: &Material, test: &Experiment, safety: f64) -> Solver {
    let model = Model::new(lattice, m, &BarFields::default());
    let dt = safety * 2.0 / timestep::gershgorin(&model);
    Solver::new(model, test.loading.clone(), dt).unwrap()
}

/// Node positions at a time of a run.
struct Snapshot {
    time: f64,
    x: Vec<[f64; 3]>,
}

/// Runs a test, keeping every `every`-th sample and the positions at the first step at or
/// after each of the (increasing) times `at`.
fn run_test(
    solver: &mut Solver,
    test: &Experiment,
    stop: StopRule,
    every: u64,
    at: &[f64],
) -> (Responses, StopReason, Vec<Sample>, Vec<Snapshot>) {
    let mut rows = Vec::new();
    let mut snaps = Vec::new();
    let (r, reason) = experiment::run(
        solver,
        test,
        &stop,
        Sampling {
            every,
            max_rows: u64::MAX,
        },
        |s| {
            if snaps.len() < at.len() && s.time() >= at[snaps.len()] {
                snaps.push(Snapshot {
                    time: s.time(),
                    x: s.positions().to_vec(),
                });
            }
            true
        },
        |e| match e {
            experiment::Event::Sample(s) => rows.push(s.clone()),
            experiment::Event::Decimate(k) => rows.retain(|s| s.step % k == 0),
        },
    )
    .unwrap();
    (r, reason, rows, snaps)
}

fn stop_at_time(t: f64) -> StopRule {
    StopRule {
        end_time: Some(t),
        end_strain: None,
        at_failure: false,
        failure_fraction: 0.01,
    }
}

/// Force of an undamaged bar at positions `x` (tension positive) and its unit direction from
/// its first end to its second.
fn elastic_bar(model: &Model, x: &[[f64; 3]], b: usize) -> (f64, [f64; 3]) {
    let [i, j] = model.ends[b];
    let (p, q) = (x[i as usize], x[j as usize]);
    let d = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
    let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    let f = model.ea(b) * (l - model.l0(b)) / model.l0(b);
    (f, [d[0] / l, d[1] / l, d[2] / l])
}

/// Sum of the forces of (undamaged) bars on a group of nodes at positions `x` [N]: the
/// reaction of the group as the solver defines it.
fn group_force(model: &Model, x: &[[f64; 3]], nodes: &[u32]) -> [f64; 3] {
    let mut inside = vec![false; model.node_count()];
    for &i in nodes {
        inside[i as usize] = true;
    }
    let mut sum = [0.0; 3];
    for b in 0..model.bar_count() {
        let [i, j] = model.ends[b];
        let (ii, jj) = (inside[i as usize], inside[j as usize]);
        if !(ii || jj) {
            continue;
        }
        let (f, n) = elastic_bar(model, x, b);
        // A bar in tension pulls its first end along n and its second against it.
        for a in 0..3 {
            if ii {
                sum[a] += f * n[a];
            }
            if jj {
                sum[a] -= f * n[a];
            }
        }
    }
    sum
}

/// The nodes whose reference position satisfies `keep`.
fn nodes_where(lattice: &Lattice, keep: impl Fn([f64; 3]) -> bool) -> Vec<u32> {
    (0..lattice.node_count() as u32)
        .filter(|&i| keep(lattice.positions[i as usize]))
        .collect()
}

/// Mean displacement along `axis` of `nodes` at positions `x`.
fn mean_u(lattice: &Lattice, x: &[[f64; 3]], nodes: &[u32], axis: usize) -> f64 {
    assert!(!nodes.is_empty());
    nodes
        .iter()
        .map(|&i| x[i as usize][axis] - lattice.positions[i as usize][axis])
        .sum::<f64>()
        / nodes.len() as f64
}

fn near(a: f64, b: f64, l: f64) -> bool {
    (a - b).abs() < 1e-6 * l
}

/// Material 1 with bars that stay elastic: `Gf = 1e9 N/m` makes `eps_p = 5 sqrt(1e9 / 2e11)
/// = 0.35`, far above the strains of the elastic runs (~1e-5); `kr` does not depend on `Gf`
/// (`kr = 2 c / (phi Rf^2 L)` for a normal bar), so the stable module size stays 0.027 m.
fn elastic_material() -> Material {
    let mut m = material_1();
    m.fracture_energy = 1e9;
    m
}

// --- 1. Elastic three-point bending ----------------------------------------------------------

/// Elastic three-point bending of an unnotched beam of depth `D = 0.08 m` at `n` modules over
/// the depth: span `S = 6 D`, width `b = D / 2`, overhang `D / 4` beyond each support. Returns
/// the mid-span deflection over Timoshenko's `P S^3 / (48 E I) + P S / (4 kappa G A)`.
///
/// The deflection is that of the mid-depth line (the beam axis) at mid-span relative to the
/// mid-depth line above the supports. The load and the supports are single lines of nodes,
/// and the lattice indents under them (a line load on a continuum has a logarithmically
/// infinite displacement; on the lattice it is finite and grows as the lattice is refined):
/// the load-point deflection measured 1.040, 1.046 and 1.049 of Timoshenko's at n = 4, 8, 16,
/// moving away from it. Subtracting the supports' mid-depth motion removes their indentation,
/// and the mid-depth line at mid-span is D/2 from the load line.
fn bending_ratio(n: usize) -> f64 {
    bending_ratio_of(n, false)
}

/// [`bending_ratio`] of three-point bending, or of four-point bending with the load lines at
/// the third points (`S_l = S / 3`, `D` from mid-span): then Timoshenko's mid-span deflection
/// under two loads `P / 2` at `a = S / 3` from the supports is
/// `(P/2) a (3 S^2 - 4 a^2) / (24 E I) + (P/2) a / (kappa G A)`
/// `= 23 P S^3 / (1296 E I) + P S / (6 kappa G A)`.
fn bending_ratio_of(n: usize, four_point: bool) -> f64 {
    let mut m = elastic_material();
    let d = 0.08;
    let l = d / n as f64;
    let (s, b, over) = (6.0 * d, 0.5 * d, 0.25 * d);
    // Even counts along x: mid-span is a corner plane, loaded along one line of nodes.
    let modules = [(6.5 * n as f64) as usize, n / 2, n];
    let lattice = Body::full(modules, l).unwrap().generate();
    let xc = 0.5 * (s + 2.0 * over);
    // First bending mode of the simply supported beam: omega_1 = (pi / S)^2 sqrt(E I / rho A)
    // = (pi / S)^2 c D / sqrt(12); damping critical for it.
    let omega1 = (PI / s).powi(2) * m.wave_speed() * d / 12f64.sqrt();
    m.damping = 2.0 * omega1;
    // Nominal strain 1e-5 at the end (geometric nonlinearity ~1e-5 relative).
    let end = 14.0 / omega1;
    let rate = 1e-5 / end;
    let test = if four_point {
        Experiment::four_point_bending(
            &lattice,
            s,
            s / 3.0,
            0.5 * l,
            0.5 * s,
            rate,
            None,
            2.0 / omega1,
        )
    } else {
        Experiment::three_point_bending(&lattice, s, 0.5 * l, 0.5 * s, rate, None, 2.0 / omega1)
    }
    .unwrap();
    let mut solver = solver_for(&lattice, &m, &test, 0.9);
    // Transients decay as exp(-omega_1 t): e^-8 at the first snapshot.
    let (_, _, rows, snaps) = run_test(
        &mut solver,
        &test,
        stop_at_time(end),
        1000,
        &[8.0 / omega1, 11.0 / omega1, end],
    );
    assert_eq!(snaps.len(), 3);
    let model = solver.model();
    let load = &test.sets[0].nodes;
    // The load lines are the top lines across the width at mid-span, or at the third points.
    let lines: Vec<f64> = if four_point {
        vec![xc - s / 6.0, xc + s / 6.0]
    } else {
        vec![xc]
    };
    assert_eq!(load.len(), lines.len() * (modules[1] + 1));
    assert!(load.iter().all(|&i| {
        let p = lattice.positions[i as usize];
        lines.iter().any(|&x| near(p[0], x, l)) && near(p[2], d, l)
    }));
    let line = |x: f64, z: f64| nodes_where(&lattice, |p| near(p[0], x, l) && near(p[2], z, l));
    let (mid, left, right) = (
        line(xc, 0.5 * d),
        line(xc - 0.5 * s, 0.5 * d),
        line(xc + 0.5 * s, 0.5 * d),
    );
    let measure = |x: &[[f64; 3]]| {
        let p = group_force(model, x, load)[2];
        let w = mean_u(&lattice, x, &mid, 2)
            - 0.5 * (mean_u(&lattice, x, &left, 2) + mean_u(&lattice, x, &right, 2));
        (p, -w)
    };
    let v: Vec<(f64, f64)> = snaps.iter().map(|s| measure(&s.x)).collect();
    // The load computed here from the positions is the test's load (its last row was computed
    // on the last snapshot's positions, to round-off).
    let last = rows.last().unwrap();
    assert!(
        ((last.extra[0] - v[2].0) / v[2].0).abs() < 1e-9,
        "{} vs {}",
        last.extra[0],
        v[2].0
    );
    let e = m.young_modulus;
    let ei = e * b * d.powi(3) / 12.0;
    let g = e / (2.0 * (1.0 + m.poisson_ratio));
    let flexibility = if four_point {
        23.0 * s.powi(3) / (1296.0 * ei) + s / (6.0 * 5.0 / 6.0 * g * b * d)
    } else {
        s.powi(3) / (48.0 * ei) + s / (4.0 * 5.0 / 6.0 * g * b * d)
    };
    let ratio = |k: usize| (v[k].1 - v[0].1) / (v[k].0 - v[0].0) / flexibility;
    let (early, late) = (ratio(1), ratio(2));
    eprintln!(
        "bending (four-point: {four_point}), D = {n} L: lattice / Timoshenko = {late:.5} \
         ({early:.5} over the shorter interval, t = {:.3e} .. {:.3e} s)",
        snaps[0].time, snaps[2].time
    );
    // Static: the two intervals agree (transients have decayed).
    assert!((early - late).abs() < 1e-3, "{early} vs {late}");
    late
}

#[test]
fn elastic_bending_deflection_matches_timoshenko_beam_theory() {
    // Timoshenko: delta = P S^3 / (48 E I) + P S / (4 kappa G A), I = b D^3 / 12, A = b D,
    // kappa = 5/6, G = E / (2 (1 + nu)) with nu = 0.25, where the cubic lattice (Cauchy
    // relation C12 = C44) is isotropic. At S = 6 D the shear term is 12 E I / (kappa G A S^2)
    // = 3 (D/S)^2 = 8.3 % of the bending term. Beam theory leaves out the local stress fields
    // under the load and at the supports, which change the deflection by a fraction of the
    // shear term, so ~1 % is what the comparison can resolve.
    // Measured: 1.0110 at D = 4 L, 1.0071 at D = 8 L (and 0.9997 at 16 L, in the ignored
    // test below).
    let r4 = bending_ratio(4);
    let r8 = bending_ratio(8);
    assert!((r4 - 1.0).abs() < 0.02, "D = 4 L: {r4}");
    assert!((r8 - 1.0).abs() < 0.015, "D = 8 L: {r8}");
    // Converging: the finer lattice is closer.
    assert!((r8 - 1.0).abs() < (r4 - 1.0).abs(), "{r4} then {r8}");
}

#[test]
fn elastic_four_point_bending_deflection_matches_timoshenko_beam_theory() {
    // As above with the load lines at the third points (S_l = S / 3): Timoshenko's mid-span
    // deflection 23 P S^3 / (1296 E I) + P S / (6 kappa G A); the shear term is 6.5 % of the
    // bending term at S = 6 D. The load lines' indentation does not enter the mid-span
    // deflection, so within 2 % at D = 4 L and 1.5 % at 8 L, converging.
    let r4 = bending_ratio_of(4, true);
    let r8 = bending_ratio_of(8, true);
    assert!((r4 - 1.0).abs() < 0.02, "D = 4 L: {r4}");
    assert!((r8 - 1.0).abs() < 0.015, "D = 8 L: {r8}");
    assert!((r8 - 1.0).abs() < (r4 - 1.0).abs(), "{r4} then {r8}");
}

#[test]
#[ignore = "about 15 s in release: cargo test -p ldem-core --release --test specimens -- --ignored elastic_bending"]
fn elastic_bending_deflection_converges_at_a_finer_lattice() {
    // As above with D = 16 L (190 000 bars). Measured: 1.0110, 1.0071, 0.9997 at 4, 8, 16 L.
    let r8 = bending_ratio(8);
    let r16 = bending_ratio(16);
    assert!((r16 - 1.0).abs() < 0.005, "D = 16 L: {r16}");
    assert!((r16 - 1.0).abs() < (r8 - 1.0).abs(), "{r8} then {r16}");
}

// --- 2. Elastic Brazilian disc -----------------------------------------------------------------

#[test]
fn elastic_brazilian_disc_centre_stress_is_the_splitting_stress() {
    // A disc of D = 32 L (L = 0.01 m), thickness t = 4 L, loaded over strips of D/12.
    // Plane elasticity (stresses independent of the elastic constants): for point loads
    // sigma_xx = 2 P / (pi D t) (tension) all along the loaded diameter. Over strips (uniform
    // pressure on an arc 2 alpha, sin alpha = w / D) Hondros's solution multiplies the centre
    // value by (sin 2 alpha - alpha) / alpha = 0.991, and the value at a quarter of the
    // radius by 0.987.
    // sigma_xx in the lattice: the x-components of the forces of the bars crossing the planes
    // x = xc -/+ L/4 (between the corner plane x = xc and the centre planes; no node on them),
    // where the crossing point is within h = 2 L of zc, over the area 2 h t, the two planes
    // averaged. Per L^2 such a plane is crossed by one corner normal (boundary factors
    // included), one centre normal and four diagonals, so in a uniform strain the sum is the
    // stress times the area exactly. Corner normals on the window's edges count half.
    let n = 32usize;
    let nt = 4usize;
    let mut m = elastic_material();
    let l = 0.01;
    let (d, t) = (n as f64 * l, nt as f64 * l);
    let body = Body::shaped(
        [n, nt, n],
        l,
        &Shape::Cylinder {
            axis: Axis::Y,
            diameter: d,
        },
        &[],
        &[],
    )
    .unwrap();
    let lattice = body.generate();
    // The disc touches its bounding box, so the builder's D and t are the disc's.
    let (lo, hi) = lattice.bounds();
    assert!(near(hi[0] - lo[0], d, l) && near(hi[2] - lo[2], d, l) && near(hi[1] - lo[1], t, l));
    // Time scale: omega ~ 2 c / D for the disc's lowest modes; damping twice that.
    let omega = 2.0 * m.wave_speed() / d;
    m.damping = 2.0 * omega;
    let end = 14.0 / omega;
    let test = Experiment::brazilian(&lattice, d / 12.0, 1e-5 / end, 2.0 / omega).unwrap();
    let mut solver = solver_for(&lattice, &m, &test, 0.9);
    let (_, _, rows, snaps) = run_test(
        &mut solver,
        &test,
        stop_at_time(end),
        1000,
        &[8.0 / omega, 11.0 / omega, end],
    );
    assert_eq!(snaps.len(), 3);
    let model = solver.model();
    let (xc, zc) = (0.5 * d, 0.5 * d);
    let h = 2.0 * l;
    let tol = 1e-9 * l;
    let sigma_xx = |x: &[[f64; 3]]| {
        let mut sum = 0.0;
        for cut in [xc - 0.25 * l, xc + 0.25 * l] {
            for b in 0..model.bar_count() {
                let [i, j] = model.ends[b];
                let (p, q) = (model.positions[i as usize], model.positions[j as usize]);
                if (p[0] - cut) * (q[0] - cut) >= 0.0 {
                    continue;
                }
                let z = p[2] + (cut - p[0]) / (q[0] - p[0]) * (q[2] - p[2]);
                let weight = match (z - zc).abs() {
                    a if a < h - tol => 1.0,
                    a if a < h + tol => 0.5,
                    _ => continue,
                };
                let (f, dir) = elastic_bar(model, x, b);
                sum += weight * f * dir[0].abs();
            }
        }
        0.5 * sum / (2.0 * h * t)
    };
    let (top, bottom) = (&test.sets[0].nodes, &test.sets[1].nodes);
    // P: the mean of the strips' reactions, positive in compression, as the builder defines it.
    let load =
        |x: &[[f64; 3]]| 0.5 * (group_force(model, x, top)[2] - group_force(model, x, bottom)[2]);
    let v: Vec<(f64, f64)> = snaps.iter().map(|s| (load(&s.x), sigma_xx(&s.x))).collect();
    let last = rows.last().unwrap();
    assert!(v[2].0 > 0.0);
    assert!(((last.extra[0] - v[2].0) / v[2].0).abs() < 1e-9);
    // The test's stress is 2 P / (pi D t).
    assert!(((last.stress - 2.0 * last.extra[0] / (PI * d * t)) / last.stress).abs() < 1e-12);
    let ratio = |k: usize| {
        let nominal = 2.0 * (v[k].0 - v[0].0) / (PI * d * t);
        (v[k].1 - v[0].1) / nominal
    };
    let (early, late) = (ratio(1), ratio(2));
    eprintln!("Brazilian: sigma_xx / (2 P / (pi D t)) = {late:.5} ({early:.5})");
    assert!((early - late).abs() < 1e-3, "{early} vs {late}");
    // Measured 0.9769: tension, 2.3 % under 2 P / (pi D t) and 1.4 % under Hondros's centre
    // value. The rest is the voxel disc's (its stepped outline, the flats the strips sit
    // on), as far as can be told: it changes with D without a trend (0.962, 0.977, 0.974 at
    // D = 24 L with t = 3 L, 32 L, 48 L with t = 4 L) and hardly with t (0.976 to 0.978 for t
    // = 2 .. 8 L at D = 32 L).
    assert!(late > 0.0 && (late - 1.0).abs() < 0.03, "{late}");
}

#[test]

fn brazilian_accepts_a_strip_narrower_than_the_flat() {
    // A disc of D = 40 L: the top row of modules spans x = 16 L .. 24 L, a flat 8 L wide.
    // A strip of D/12 = 3.33 L holds the corner nodes within 1.67 L of mid-span, x = 19, 20,
    // 21 L, 2 L apart. The builder requires that span to be at least strip_width - L = 2.33 L
    // and reports "the disc's flat top face at this module size is 0.02 m wide, narrower than
    // the strip". Nodes L apart inside a window of width w span as little as w - 2L (plus a
    // hair), so the check turns down every strip whose width lies in ((2k+1) L, (2k+2) L)
    // when mid-span is a corner plane (D = 64 L, w = 5.33 L: likewise), and the message
    // reports the span of the strip's nodes as the width of the face.
    for n in [40usize, 64] {
        let l = 0.01;
        let d = n as f64 * l;
        let body = Body::shaped(
            [n, 2, n],
            l,
            &Shape::Cylinder {
                axis: Axis::Y,
                diameter: d,
            },
            &[],
            &[],
        )
        .unwrap();
        let lattice = body.generate();
        let (_, hi) = lattice.bounds();
        let flat: Vec<f64> = nodes_where(&lattice, |p| near(p[2], hi[2], l))
            .iter()
            .map(|&i| lattice.positions[i as usize][0])
            .collect();
        let width = flat.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
            - flat.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(width > 2.0 * d / 12.0, "flat {width} m");
        let test = Experiment::brazilian(&lattice, d / 12.0, 1.0, 0.0);
        assert!(test.is_ok(), "D = {n} L: {:?}", test.err());
    }
}

// --- 3. Compression ------------------------------------------------------------------------------

/// Apparent modulus over `E` and Poisson ratio of the central half of an `n x n x 4n` prism in
/// quasi-static elastic compression (or tension), measured as `physics.rs` measures tension,
/// and the Poisson ratio from the compression test's `lateral_expansion` gauge.
fn prism_constants(n: usize, compression: bool) -> (f64, f64, f64) {
    let mut m = material_1();
    let l = 0.02;
    let len = 4.0 * n as f64 * l;
    let c = m.wave_speed();
    let transit = len / c;
    m.damping = 2.0 * PI * c / len;
    let strain_end = 0.2 * m.eps_p();
    let ramp = 20.0 * transit;
    let rate = strain_end / (60.0 * transit);
    let body = Body::full([4 * n, n, n], l).unwrap();
    let lattice = body.generate();
    let test = if compression {
        Experiment::compression(&lattice, Some(&body), rate, ramp, Lateral::Free).unwrap()
    } else {
        Experiment::tension(&lattice, Some(&body), rate, ramp, Lateral::Free).unwrap()
    };
    let mut solver = solver_for(&lattice, &m, &test, 0.9);
    let stop = StopRule {
        end_time: None,
        end_strain: Some(strain_end),
        at_failure: false,
        failure_fraction: 0.01,
    };
    let (_, _, rows, _) = run_test(&mut solver, &test, stop, 50, &[]);
    let last = rows.last().unwrap();
    // The last row belongs to the positions before the last step.
    let x = solver.previous_positions();
    let p0 = &lattice.positions;
    let plane = |xp: f64| {
        nodes_where(&lattice, |p| {
            near(p[0], xp, l) && ((p[1] / l).fract()).abs() < 1e-9
        })
    };
    let (a, b) = (plane(len / 4.0), plane(3.0 * len / 4.0));
    let strain_x = (mean_u(&lattice, x, &b, 0) - mean_u(&lattice, x, &a, 0)) / (len / 2.0);
    let mid = plane(len / 2.0);
    let w = n as f64 * l;
    let side = |y: f64| {
        let s: Vec<u32> = mid
            .iter()
            .copied()
            .filter(|&i| near(p0[i as usize][1], y, l))
            .collect();
        mean_u(&lattice, x, &s, 1)
    };
    let strain_y = (side(w) - side(0.0)) / w;
    // Compression: a positive stress with a negative strain.
    let (sign, gauge_nu) = if compression {
        (-1.0, -last.extra[2] / w / strain_x)
    } else {
        (1.0, f64::NAN)
    };
    (
        sign * last.stress / strain_x / m.young_modulus,
        -strain_y / strain_x,
        gauge_nu,
    )
}

#[test]
fn frictionless_compression_gives_the_apparent_constants_of_tension() {
    // physics.rs, apparent_modulus_and_poisson_ratio_tend_to_the_input: at a 6 x 6 section
    // (24 modules long) the central half's apparent constants are within 3 % of E and 0.02 of
    // nu. The elastic lattice is linear (up to its geometric nonlinearity, ~strain = 2e-5), so
    // frictionless compression must give the same constants.
    // Measured: E_app / E = 0.99697 and nu_app = 0.26507 in both, agreeing to 1.3e-5.
    let (ec, nuc, nu_gauge) = prism_constants(6, true);
    let (et, nut, _) = prism_constants(6, false);
    eprintln!(
        "compression: E_app / E = {ec:.5}, nu_app = {nuc:.5} (gauge {nu_gauge:.5}); \
         tension: {et:.5}, {nut:.5}"
    );
    assert!((ec - 1.0).abs() < 0.03, "E_app / E = {ec}");
    assert!((nuc - 0.25).abs() < 0.02, "nu_app = {nuc}");
    assert!(((ec - et) / et).abs() < 1e-3, "{ec} vs {et}");
    assert!((nuc - nut).abs() < 1e-3, "{nuc} vs {nut}");
    // The builder's lateral_expansion gauge is the width change at mid-length along y: the
    // same nodes, so the same Poisson ratio.
    assert!((nu_gauge - nuc).abs() < 1e-9, "{nu_gauge} vs {nuc}");
}

/// Compression of a cube of 6 modules (L = 0.02 m, material 1) to failure: the run stops once
/// the load has fallen to half its peak (or at 60 eps_p).
fn cube_compression(platens: Lateral) -> (Responses, StopReason, f64) {
    let mut m = material_1();
    let n = 6usize;
    let l = 0.02;
    let len = n as f64 * l;
    let c = m.wave_speed();
    let transit = len / c;
    m.damping = 2.0 * PI * c / len;
    // 4 eps_p (the strain at which nu eps reaches eps_p in the lateral bars) in 100 transits.
    let rate = 4.0 * m.eps_p() / (100.0 * transit);
    let body = Body::full([n, n, n], l).unwrap();
    let lattice = body.generate();
    let test =
        Experiment::compression(&lattice, Some(&body), rate, 10.0 * transit, platens).unwrap();
    let mut solver = solver_for(&lattice, &m, &test, 0.9);
    let stop = StopRule {
        end_time: None,
        end_strain: Some(60.0 * m.eps_p()),
        at_failure: true,
        failure_fraction: 0.5,
    };
    let (r, reason, rows, _) = run_test(&mut solver, &test, stop, 10, &[]);
    let last = rows.last().unwrap();
    eprintln!(
        "compression, {platens:?} platens: first bar at its peak at {:.3} E eps_p, peak load \
         {:.4e} N (sigma_r = {:.3} E eps_p at {:.2} eps_p), kinetic / work at the peak {:.2e}, \
         residual {:.2e}, {} bars broken, {reason:?}, {} steps",
        r.stress_first_damage / (m.young_modulus * m.eps_p()),
        r.peak_load,
        r.peak_stress / (m.young_modulus * m.eps_p()),
        r.strain_at_peak / m.eps_p(),
        r.kinetic_ratio_at_peak,
        r.energy_residual_max,
        r.broken_bars,
        r.steps
    );
    (r, reason, last.stress)
}

#[test]
fn fixed_platens_carry_a_higher_peak_load_than_frictionless_ones() {
    // The bars soften in tension only: in compression the lateral (y, z) bars stretch and
    // break, splitting the cube into columns parallel to the load, which carry the load until
    // they lose their lateral support. Platens that hold the end faces laterally restrain the
    // lateral expansion, and so delay the splitting and raise the peak.
    // Measured (kinetic / work at the peaks ~1.5e-4): the first bar reaches its peak at 1.52
    // (free) and 3.12 (fixed) E eps_p; with free platens all 112 bars broken at 3 eps_p are y
    // and z normals, and by the peak 860 lateral normals, 620 diagonals and 92 axial normals
    // have broken (the columns bend). Peak loads 4.09e6 N (12.7 E eps_p A at 35 eps_p, free)
    // and 1.12e7 N (34.7 E eps_p A at 42 eps_p, fixed), 2.7 times as much.
    // The peaks after the splitting depend on the loading rate, because the mass-proportional
    // damping (on absolute velocities) also resists the columns' lateral motion: with 50,
    // 100, 200, 400 transits to 4 eps_p the peaks were 16.7, 12.7, 9.96, 7.52 (free) and 40.4,
    // 34.7, 32.1, 27.3 (fixed) E eps_p A, a ratio of 2.4 to 3.6 that grows as the loading
    // slows. The onset of damage does not (free: 1.521 and 1.515 E eps_p with 50 and 200
    // transits).
    let (free, free_reason, free_last) = cube_compression(Lateral::Free);
    let (fixed, fixed_reason, fixed_last) = cube_compression(Lateral::Fixed);
    // Both ran past their peak: the load fell to half of it.
    assert_eq!(free_reason, StopReason::Failed);
    assert_eq!(fixed_reason, StopReason::Failed);
    assert!(free_last < 0.5 * free.peak_stress && fixed_last < 0.5 * fixed.peak_stress);
    assert!(free.broken_bars > 0 && fixed.broken_bars > 0);
    // Quasi-static at the peaks.
    assert!(free.kinetic_ratio_at_peak < 1e-2 && fixed.kinetic_ratio_at_peak < 1e-2);
    // Damage starts later with friction (by the restraint of the elastic lateral expansion).
    assert!(
        fixed.stress_first_damage > 1.5 * free.stress_first_damage,
        "{} vs {}",
        fixed.stress_first_damage,
        free.stress_first_damage
    );
    // A higher peak with friction; the margin (1.5 against the 2.4 to 3.6 measured) covers the
    // rate dependence of the post-split peak.
    assert!(
        fixed.peak_load > 1.5 * free.peak_load,
        "fixed {} N, free {} N",
        fixed.peak_load,
        free.peak_load
    );
}

// --- 4. Size effect of notched beams ----------------------------------------------------------

/// A notched beam in three-point bending at `n` modules over the depth (L = 0.02 m, D = n L):
/// span S = 4 D + L, notch depth D / 4 (a slot one module wide in the module-centre plane at
/// mid-span), width two modules, one module of overhang beyond each support, sampled every
/// `every` steps. Returns the depth, the responses and the quasi-static peak stress: the
/// largest sampled stress among the samples whose kinetic energy is at most 0.5 % of the work.
fn notched_beam(n: usize, m0: &Material, every: u64) -> (f64, Responses, f64) {
    assert_eq!(n % 4, 0);
    let l = 0.02;
    let d = n as f64 * l;
    // An odd module count along x puts mid-span at a module centre; the supports then fall on
    // corner planes only for an odd span in modules, hence S = (4 n + 1) L.
    let s = (4 * n + 1) as f64 * l;
    let nx = 4 * n + 3;
    let xc = 0.5 * nx as f64 * l;
    let notch = Notch {
        normal: Axis::X,
        position: xc,
        from_axis: Axis::Z,
        from_high: false,
        depth: 0.25 * d,
        width: l,
        extent: None,
    };
    let nb = 2usize;
    let body = Body::shaped([nx, nb, n], l, &Shape::Box, &[notch], &[]).unwrap();
    assert_eq!(body.present_count(), nx * nb * n - nb * n / 4);
    let lattice = body.generate();
    let mut m = *m0;
    // Time scale: the unnotched beam's first bending period T1 = 2 pi / omega_1, omega_1 =
    // (pi / S)^2 c D / sqrt(12), proportional to D. Damping half of critical for it; the
    // nominal (extreme-fibre) strain reaches eps_p in 8 T1 after a ramp of T1. So every size
    // is loaded alike in units of its own period.
    let omega1 = (PI / s).powi(2) * m.wave_speed() * d / 12f64.sqrt();
    let t1 = 2.0 * PI / omega1;
    m.damping = omega1;
    let rate = m.eps_p() / (8.0 * t1);
    // cmod over the notch's faces, the corner planes xc -/+ L/2.
    let test = Experiment::three_point_bending(&lattice, s, l, l, rate, None, t1).unwrap();
    // The load lines straddle the notch; the supports are the bottom lines at xc -/+ S/2.
    assert_eq!(test.sets[0].nodes.len(), 2 * (nb + 1));
    for (set, x) in [(1, xc - 0.5 * s), (2, xc + 0.5 * s)] {
        assert_eq!(test.sets[set].nodes.len(), nb + 1);
        assert!(test.sets[set].nodes.iter().all(|&i| {
            let p = lattice.positions[i as usize];
            near(p[0], x, l) && near(p[2], 0.0, l)
        }));
    }
    let g = &test.gauges[0];
    assert!(
        g.a.iter()
            .all(|&i| near(lattice.positions[i as usize][0], xc - 0.5 * l, l))
    );
    assert!(
        g.b.iter()
            .all(|&i| near(lattice.positions[i as usize][0], xc + 0.5 * l, l))
    );
    assert_eq!(test.columns()[2], "cmod");
    let mut solver = solver_for(&lattice, &m, &test, 0.9);
    let stop = StopRule {
        end_time: None,
        end_strain: Some(6.0 * m.eps_p()),
        at_failure: true,
        failure_fraction: 0.3,
    };
    let (r, reason, rows, _) = run_test(&mut solver, &test, stop, every, &[]);
    assert_eq!(reason, StopReason::Failed, "D = {n} L");
    // The crack has opened: the cmod at the end is positive, larger than its elastic value at
    // the peak would be.
    let cmod_end = rows.last().unwrap().extra[2];
    let cmod_peak = rows
        .iter()
        .max_by(|a, b| a.stress.total_cmp(&b.stress))
        .unwrap()
        .extra[2];
    assert!(
        cmod_peak > 0.0 && cmod_end > cmod_peak,
        "{cmod_peak} then {cmod_end}"
    );
    let quasi_static = rows
        .iter()
        .filter(|r| r.energies.kinetic <= 5e-3 * r.energies.work)
        .map(|r| r.stress)
        .fold(0.0, f64::max);
    // sigma_n = 3 P S / (2 b D^2).
    let b = nb as f64 * l;
    let sigma = 3.0 * r.peak_load * s / (2.0 * b * d * d);
    assert!(((r.peak_stress - sigma) / sigma).abs() < 1e-12);
    eprintln!(
        "notched beam D = {n} L = {d:.2} m: sigma_n = {:.4e} Pa = {:.4} ft, kinetic / work at \
         the peak {:.2e}, residual {:.2e}, {} steps",
        r.peak_stress,
        r.peak_stress / (m.young_modulus * m.eps_p()),
        r.kinetic_ratio_at_peak,
        r.energy_residual_max,
        r.steps
    );
    (d, r, quasi_static)
}

/// Material 1 with Rf = 2.5: the material length E Gf / ft^2 with ft = E eps_p (the stress
/// at which the axial bars of a uniformly stretched lattice reach their peak) is 1 / Rf^2 =
/// 0.16 m = 8 modules; kr = 5.5 for the normal bars at L = 0.02 m.
fn size_effect_material() -> Material {
    let mut m = material_1();
    m.failure_factor = 2.5;
    m
}

/// The nominal strengths of notched beams at these module counts, checked quasi-static, and
/// the log-log slopes between consecutive sizes.
fn size_effect(sizes: &[usize]) -> (Vec<(f64, f64)>, Vec<f64>) {
    let m = size_effect_material();
    let lch = m.young_modulus * m.fracture_energy / (m.young_modulus * m.eps_p()).powi(2);
    assert!((lch - 0.16).abs() < 1e-12);
    let points: Vec<(f64, f64)> = sizes
        .iter()
        .map(|&n| {
            let (d, r, _) = notched_beam(n, &m, 100);
            assert!(
                r.kinetic_ratio_at_peak < 1e-2,
                "D = {n} L: {}",
                r.kinetic_ratio_at_peak
            );
            (d, r.peak_stress)
        })
        .collect();
    let slopes: Vec<f64> = points
        .windows(2)
        .map(|w| (w[1].1 / w[0].1).ln() / (w[1].0 / w[0].0).ln())
        .collect();
    for (w, s) in points.windows(2).zip(&slopes) {
        eprintln!(
            "D = {:.2} .. {:.2} m ({:.1} .. {:.1} l_ch): slope {s:.4}",
            w[0].0,
            w[1].0,
            w[0].0 / lch,
            w[1].0 / lch
        );
    }
    (points, slopes)
}

#[test]
fn notched_beam_strength_falls_with_size_towards_the_lefm_slope() {
    // Sizes D = 4, 8, 16 modules = 0.08, 0.16, 0.32 m = 0.5, 1, 2 l_ch, geometrically similar
    // (S / D = 4 + L / D: 4.25, 4.125, 4.06, a0 = D/4), module size fixed. Measured: sigma_n =
    // 14.42, 11.66, 8.83 MPa (1.29, 1.04, 0.79 ft); slopes -0.307 (0.5 -> 1 l_ch) and -0.401
    // (1 -> 2 l_ch); kinetic / work at the peaks 1e-4 .. 5e-4.
    // What theory allows: a softening (cohesive) material has a slope between 0 (strength
    // criterion, small sizes) and -1/2 (LEFM, sizes large against l_ch), steepening with
    // size (Bazant's law sigma_n ~ (1 + D / D0)^(-1/2) has the slope -(D/D0) / (2 (1 + D /
    // D0))). The slopes measured fit it: 1 / sigma_n^2 grows by 2.55e-3 and 2 x 2.74e-3
    // (MPa^-2) over the two intervals, linear in D to 7 %, D0 ~ 0.065 m (0.4 l_ch).
    // Asserted: the strength falls; the largest pair's slope is negative, steeper than the
    // smallest pair's by more than the rate effect (halving the loading rate changed the
    // slopes by 0.01), and not steeper than LEFM's -1/2 beyond a margin of 0.05 for the
    // discrete crack growth.
    let (points, slopes) = size_effect(&[4, 8, 16]);
    assert!(points.windows(2).all(|w| w[1].1 < w[0].1), "{points:?}");
    let (small, large) = (slopes[0], slopes[slopes.len() - 1]);
    assert!(large < 0.0 && small < 0.0, "{slopes:?}");
    assert!(large < small - 0.05, "{slopes:?}");
    assert!(large > -0.55, "{slopes:?}");
    // Bazant's law fits the series: its linear form 1 / sigma_n^2 = a + b D by least squares
    // has a > 0 and b > 0 (so D0 = a / b > 0) and leaves residuals under 3 % of each point
    // (measured: 1.1 %, 1.1 %, 0.2 %, D0 = 0.062 m).
    let y: Vec<f64> = points.iter().map(|p| 1.0 / (p.1 * p.1)).collect();
    let x: Vec<f64> = points.iter().map(|p| p.0).collect();
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxx: f64 = x.iter().map(|v| (v - mx) * (v - mx)).sum();
    let sxy: f64 = x.iter().zip(&y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let b = sxy / sxx;
    let a = my - b * mx;
    assert!(a > 0.0 && b > 0.0, "a {a}, b {b}");
    for (xi, yi) in x.iter().zip(&y) {
        let r = (a + b * xi - yi) / yi;
        assert!(r.abs() < 0.03, "D = {xi}: residual {r}");
    }
    eprintln!("Bazant fit: D0 = {:.4} m", a / b);
}

#[test]
#[ignore = "about 40 s in release: cargo test -p ldem-core --release --test specimens -- --ignored notched_beam_size"]
fn notched_beam_size_effect_up_to_four_material_lengths() {
    // As above with D = 32 modules (0.64 m = 4 l_ch). Measured slopes -0.307, -0.401, -0.401:
    // steepening from the smallest pair and within the bounds, but no steeper from 2 -> 4
    // l_ch than from 1 -> 2 l_ch (Bazant's law fitted to the first three sizes predicts
    // -0.43 to -0.44 there): -1/2 is approached slowly. Kinetic / work at the peak 2.3e-3 at
    // D = 32 L.
    let (points, slopes) = size_effect(&[4, 8, 16, 32]);
    assert!(points.windows(2).all(|w| w[1].1 < w[0].1), "{points:?}");
    let (small, large) = (slopes[0], slopes[slopes.len() - 1]);
    assert!(large < small - 0.05, "{slopes:?}");
    assert!(slopes.iter().all(|&s| s < 0.0 && s > -0.55), "{slopes:?}");
}

#[test]
fn three_point_bending_lines_midway_between_planes_are_placed_symmetrically() {
    // With an odd module count along x, mid-span xc is a module centre, and a span of an even
    // number of modules puts both supports midway between two corner planes (likewise the
    // cmod lines for an even gauge). Taking "the nearest" plane leaves the choice to the
    // rounding of xc -/+ S/2: on 4n + 3 modules with S = 4 n L (L = 0.02 m) that gave
    // supports at x = 1 L and 17 L for n = 4 (8.5 L and 7.5 L from mid-span at 9.5 L), 2 L
    // and 33 L for n = 8 (a span of 31 L, not 32 L), 2 L and 65 L for n = 16, and cmod lines
    // 9 L, 10 L (n = 4: a gauge of L for 2 L asked), with the nominal stress and strain of
    // the span asked for. Expected: the two supports (and the two gauge lines) at equal
    // distances from mid-span, and the nominal stress from the span between the supports
    // chosen.
    let l = 0.02;
    for n in [4usize, 8, 16] {
        let nx = 4 * n + 3;
        let lattice = Body::full([nx, 2, n], l).unwrap().generate();
        let xc = 0.5 * nx as f64 * l;
        let s = (4 * n) as f64 * l;
        let Ok(test) = Experiment::three_point_bending(&lattice, s, l, 2.0 * l, 1.0, None, 0.0)
        else {
            continue;
        };
        let x = |nodes: &[u32]| lattice.positions[nodes[0] as usize][0];
        let (a, b) = (x(&test.sets[1].nodes), x(&test.sets[2].nodes));
        assert!(
            near(xc - a, b - xc, l),
            "n = {n}: supports at {} L and {} L about {} L",
            a / l,
            b / l,
            xc / l
        );
        let span = b - a;
        assert!(
            near(
                test.stress_divisor,
                2.0 * 2.0 * l * (n as f64 * l).powi(2) / (3.0 * span),
                l
            ),
            "n = {n}: sigma_n for a span of {} L, the supports are {} L apart",
            s / l,
            span / l
        );
        let g = &test.gauges[0];
        let (ga, gb) = (x(&g.a), x(&g.b));
        assert!(
            near(xc - ga, gb - xc, l),
            "n = {n}: cmod lines at {} L and {} L about {} L",
            ga / l,
            gb / l,
            xc / l
        );
    }
}

// --- 5. Energy balance through failure in every kind of test ----------------------------------

/// The residual of a run that went through failure: bars broke and the load at the end is
/// well under the peak, under 60 % of it (`last` the last row's stress).
fn residual_of(name: &str, r: &Responses, reason: StopReason, last: f64) -> f64 {
    eprintln!(
        "{name}: residual {:.3e}, {} bars broken, peak {:.4e} N, final / peak stress {:.3}, \
         {reason:?}, {} steps",
        r.energy_residual_max,
        r.broken_bars,
        r.peak_load,
        last / r.peak_stress,
        r.steps
    );
    assert!(r.broken_bars > 0, "{name}: nothing broke");
    assert!(
        last < 0.6 * r.peak_stress,
        "{name}: {last} vs {}",
        r.peak_stress
    );
    r.energy_residual_max
}

#[test]
fn energy_balance_holds_through_failure_in_every_kind_of_test() {
    // W - (K + U + F + D) over the largest energy term, the largest over the samples, under
    // 0.5 % (the criterion physics.rs applies to tension) through failure of small specimens.
    let l = 0.02;
    let mut results = Vec::new();

    // Three-point bending: the notched beam of D = 4 L until the load is back under 1 % of
    // the peak (or 12 eps_p).
    {
        let m0 = size_effect_material();
        let n = 4usize;
        let d = n as f64 * l;
        let (s, nx) = ((4 * n + 1) as f64 * l, 4 * n + 3);
        let xc = 0.5 * nx as f64 * l;
        let notch = Notch {
            normal: Axis::X,
            position: xc,
            from_axis: Axis::Z,
            from_high: false,
            depth: 0.25 * d,
            width: l,
            extent: None,
        };
        let lattice = Body::shaped([nx, 2, n], l, &Shape::Box, &[notch], &[])
            .unwrap()
            .generate();
        let mut m = m0;
        let omega1 = (PI / s).powi(2) * m.wave_speed() * d / 12f64.sqrt();
        let t1 = 2.0 * PI / omega1;
        m.damping = omega1;
        let test =
            Experiment::three_point_bending(&lattice, s, l, l, m.eps_p() / (4.0 * t1), None, t1)
                .unwrap();
        let mut solver = solver_for(&lattice, &m, &test, 0.9);
        let mut stop = to_failure();
        stop.end_strain = Some(12.0 * m.eps_p());
        let (r, reason, rows, _) = run_test(&mut solver, &test, stop, 10, &[]);
        let last = rows.last().unwrap().stress;
        results.push(residual_of("three-point bending", &r, reason, last));
    }

    // Compression: the frictionless cube of test 3 until the load has halved.
    {
        let (r, reason, last) = cube_compression(Lateral::Free);
        results.push(residual_of("compression", &r, reason, last));
    }

    // Brazilian: a disc of D = 16 L, t = 2 L, strips D/8, until the load is under 1 % of the
    // peak (or 25 eps_p).
    {
        let mut m = material_1();
        let n = 16usize;
        let d = n as f64 * l;
        let lattice = Body::shaped(
            [n, 2, n],
            l,
            &Shape::Cylinder {
                axis: Axis::Y,
                diameter: d,
            },
            &[],
            &[],
        )
        .unwrap()
        .generate();
        let transit = d / m.wave_speed();
        m.damping = 2.0 / transit;
        let test = Experiment::brazilian(
            &lattice,
            d / 8.0,
            m.eps_p() / (10.0 * transit),
            5.0 * transit,
        )
        .unwrap();
        let mut solver = solver_for(&lattice, &m, &test, 0.9);
        let mut stop = to_failure();
        stop.end_strain = Some(25.0 * m.eps_p());
        let (r, reason, rows, _) = run_test(&mut solver, &test, stop, 10, &[]);
        let last = rows.last().unwrap().stress;
        results.push(residual_of("Brazilian", &r, reason, last));
    }

    // Custom: direct tension along z of a 4 x 4 x 8 prism (bottom face held, top face pulled
    // up, free laterally) until the load is under 1 % of the peak.
    {
        let mut m = material_1();
        let (nxy, nz) = (4usize, 8usize);
        let lattice = Body::full([nxy, nxy, nz], l).unwrap().generate();
        let h = nz as f64 * l;
        let transit = h / m.wave_speed();
        m.damping = 2.0 * PI / transit;
        let v = m.eps_p() * h / (20.0 * transit);
        let sets = vec![
            NodeSet {
                name: "bottom".into(),
                nodes: nodes_where(&lattice, |p| near(p[2], 0.0, l)),
                velocity: [Some(0.0), Some(0.0), Some(0.0)],
                report: true,
            },
            NodeSet {
                name: "top".into(),
                nodes: nodes_where(&lattice, |p| near(p[2], h, l)),
                velocity: [None, None, Some(v)],
                report: true,
            },
        ];
        let area = (nxy as f64 * l).powi(2);
        let test =
            Experiment::custom(sets, 1, Axis::Z, area, h, 5.0 * transit, Vec::new()).unwrap();
        let mut solver = solver_for(&lattice, &m, &test, 0.9);
        let mut stop = to_failure();
        stop.end_strain = Some(10.0 * m.eps_p());
        let (r, reason, rows, _) = run_test(&mut solver, &test, stop, 10, &[]);
        let last = rows.last().unwrap().stress;
        // The load is positive in tension (against the prescribed motion).
        assert!(r.peak_load > 0.0);
        results.push(residual_of("custom", &r, reason, last));
    }

    for (name, res) in ["three-point bending", "compression", "Brazilian", "custom"]
        .iter()
        .zip(&results)
    {
        assert!(*res < 5e-3, "{name}: residual {res}");
    }
}

#[test]
#[ignore = "about 25 s in release: cargo test -p ldem-core --release --test specimens -- --ignored brittle"]
fn brittle_notched_beams_follow_lefm_on_average_with_a_dynamic_peak() {
    // Material 1 itself (Rf = 5): l_ch = 1 / Rf^2 = 0.04 m = 2 modules, kr = 1.36 for the
    // normal bars, so D = 4 .. 24 modules is 2 .. 12 l_ch, large against the material length.
    // The bars nearly snap: the crack grows by a few bars and then runs unstably, and while it
    // runs the load on the load lines rises for a few steps (the waves sent out by the bars
    // that snap); Responses::sigma_r takes that, with kinetic / work ~3 % at it. The peak
    // of the quasi-static branch is the largest sampled stress while the kinetic energy is
    // under 0.5 % of the work.
    // Measured quasi-static sigma_n: 23.82, 17.86, 15.12, 11.82, 11.00 MPa at D = 4, 8, 12,
    // 16, 24 L; recorded sigma_r 21 %, 8 %, 1.4 %, 2.3 %, 1.2 % above them. (The energy
    // residual of these runs reaches 0.62 % at D = 12 and 16 L: the snapping bars pass their
    // softening branch within a step or two, the time-step error physics.rs describes.) Slopes between
    // consecutive sizes -0.42, -0.41, -0.86, -0.18 (which bars fail first, and the path of the
    // crack through the lattice, move each strength by several per cent), the least-squares
    // slope over all five -0.45: near LEFM's -1/2 on average, but with no monotone trend a
    // test could assert.
    let m = material_1();
    let sizes = [4usize, 8, 12, 16, 24];
    let mut points = Vec::new();
    for &n in &sizes {
        let (d, r, qs) = notched_beam(n, &m, 5);
        eprintln!(
            "brittle D = {n} L: quasi-static sigma_n {qs:.4e} Pa, recorded {:.4e} ({:.3})",
            r.peak_stress,
            r.peak_stress / qs
        );
        // The recorded peak is never below the quasi-static one.
        assert!(r.peak_stress >= qs);
        points.push((d.ln(), qs.ln()));
    }
    let k = points.len() as f64;
    let (mx, my) = (
        points.iter().map(|p| p.0).sum::<f64>() / k,
        points.iter().map(|p| p.1).sum::<f64>() / k,
    );
    let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = points.iter().map(|p| (p.0 - mx) * (p.0 - mx)).sum();
    let slope = sxy / sxx;
    eprintln!("brittle: least-squares slope {slope:.4}");
    assert!(points.windows(2).all(|w| w[1].1 < w[0].1), "{points:?}");
    assert!(slope < -0.35 && slope > -0.55, "{slope}");
}
