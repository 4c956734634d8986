//! System tests of the model against analytic values: elastic constants of the lattice, the
//! energy balance, and the fracture energy of a plane crack.
#![allow(clippy::needless_range_loop)]

mod common;
use common::*;
use ldem_core::model::BarFields;
use ldem_core::tension::{Lateral, StopRule};

/// Quasi-static elastic tension of a prism of `n x n` modules in section and `4n` long (slow
/// ramp, strong damping): the apparent modulus of the central half and the Poisson ratio at
/// mid-length, from node displacements and the nominal stress.
fn apparent_constants(n: usize) -> (f64, f64) {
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
    let stress = rows.last().unwrap().stress;
    let x = r.solver.positions();
    let p0 = &r.lattice.positions;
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
    let w = n as f64 * l;
    let side = |y: f64| -> f64 {
        let s: Vec<usize> = mid
            .iter()
            .copied()
            .filter(|&i| (p0[i][1] - y).abs() < 1e-9)
            .collect();
        s.iter().map(|&i| x[i][1] - p0[i][1]).sum::<f64>() / s.len() as f64
    };
    let strain_y = (side(w) - side(0.0)) / w;
    (stress / strain_x / m.young_modulus, -strain_y / strain_x)
}

#[test]
fn apparent_modulus_and_poisson_ratio_tend_to_the_input() {
    // Model reference §2: in the infinite lattice the uniaxial modulus along an axis is E and
    // the Poisson ratio is nu. A finite prism has a boundary layer; as the section grows the
    // central part's apparent values approach E and nu.
    let results: Vec<(usize, f64, f64)> = [2, 4, 6]
        .into_iter()
        .map(|n| {
            let (e, nu) = apparent_constants(n);
            (n, e, nu)
        })
        .collect();
    for &(n, e, nu) in &results {
        eprintln!("section {n} x {n}: E_app / E = {e:.5}, nu_app = {nu:.5}");
    }
    let (_, e_last, nu_last) = results[2];
    // The largest section: within 3 % of E and 0.02 of nu (quasi-static to within the
    // residual dynamics of the slow ramp, ~1 %).
    assert!((e_last - 1.0).abs() < 0.03, "E_app/E = {e_last}");
    assert!((nu_last - 0.25).abs() < 0.02, "nu_app = {nu_last}");
    // Poisson ratio: measured 0.292, 0.272, 0.265 for sections 2, 4, 6: falling towards 0.25.
    assert!(
        results[0].2 > results[1].2 && results[1].2 > results[2].2,
        "{results:?}"
    );
    // The trend: the error in E shrinks (or stays within 0.5 %) as the section grows.
    let err: Vec<f64> = results.iter().map(|r| (r.1 - 1.0).abs()).collect();
    assert!(err[2] <= err[0] + 0.005, "errors {err:?}");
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
    // Issue criterion: residual under 0.5 % of the largest energy term over the run.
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
        last.stress < 0.01 * resp.sigma_r,
        "{} vs {}",
        last.stress,
        resp.sigma_r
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
/// coefficients (model reference §4): per module of the section, the bars crossing a plane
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
    // Model reference §4: one coefficient c_A = 3/22 for all bars, A_f proportional to EA:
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
    let mut r = build_ramped(
        [nx, ny, nz],
        l,
        &mm,
        &fields,
        eps_weak / (100.0 * transit),
        20.0 * transit,
        Lateral::Free,
        0.9,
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
        let weak = model.eps_p[b] < 0.5 * m.eps_p();
        assert!(
            broken[b] == weak && (weak || damage[b] == 0.0),
            "bar {b} of {:?}: weakened {weak}, broken {}, damage {}",
            model.family[b],
            broken[b],
            damage[b]
        );
    }
    ratio
}
