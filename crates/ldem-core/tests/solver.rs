//! The solver against its plain reference, across thread counts, and its stability.
#![allow(clippy::needless_range_loop)]

mod common;
use common::*;
use ldem_core::lattice::BoxSpec;
use ldem_core::model::{BarFields, Model};
use ldem_core::solver::{Loading, Ramp, Solver};
use ldem_core::tension::{Lateral, StopRule};
use ldem_core::timestep;

#[test]
fn optimised_kernel_equals_plain_kernel_bit_for_bit() {
    // Run past the peak so every branch of the law is exercised, then compare every state
    // array: both kernels do the same operations in the same order per bar and per node.
    let m = material_1();
    let mut a = build(
        [8, 3, 3],
        0.02,
        &m,
        &BarFields::default(),
        50.0,
        Lateral::Free,
        0.9,
    );
    let mut b = build(
        [8, 3, 3],
        0.02,
        &m,
        &BarFields::default(),
        50.0,
        Lateral::Free,
        0.9,
    );
    let mut damaged = 0;
    for n in 0..1500 {
        let rep = a.solver.step(n % 100 == 0);
        b.solver.step_plain();
        damaged += rep.newly_damaged;
    }
    assert!(damaged > 0, "the run must reach the softening branch");
    assert_eq!(a.solver.positions(), b.solver.positions());
    assert_eq!(a.solver.velocities(), b.solver.velocities());
    for bar in 0..a.solver.model().bar_count() {
        assert_eq!(
            a.solver.bar_state(bar),
            b.solver.bar_state(bar),
            "bar {bar}"
        );
    }
    assert!(
        a.solver.broken().iter().any(|&x| x),
        "some bar must have broken"
    );
}

#[test]
fn one_and_two_threads_give_identical_histories() {
    let m = material_1();
    let go = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            // Enough bars for several chunks per pass.
            let mut r = build(
                [24, 8, 8],
                0.02,
                &m,
                &BarFields::default(),
                1.0,
                Lateral::Free,
                0.9,
            );
            let (resp, _, rows) = run_to(&mut r, to_failure(), 20);
            (resp, rows, r.solver.positions().to_vec())
        })
    };
    let (r1, h1, x1) = go(1);
    let (r2, h2, x2) = go(2);
    assert!(h1.len() > 10, "{} rows, {:?}", h1.len(), r1);
    assert_eq!(h1, h2);
    assert_eq!(x1, x2);
    assert_eq!(r1, r2);
}

/// Energy of a free, undamped cube after `steps` steps from a small perturbation of the
/// highest-frequency pattern (alternate nodes displaced in opposite directions).
fn free_cube_energy_growth(dt_factor_of_l_over_c: Option<f64>, steps: usize) -> f64 {
    free_cube_energy_growth_at(0.25, dt_factor_of_l_over_c, steps)
}

fn free_cube_energy_growth_at(nu: f64, dt_factor_of_l_over_c: Option<f64>, steps: usize) -> f64 {
    let mut m = material_1();
    m.poisson_ratio = nu;
    m.damping = 0.0;
    m.fracture_energy = 1e12; // keep every bar elastic
    let l = 0.01;
    let lattice = BoxSpec {
        modules: [4, 4, 4],
        module_size: l,
    }
    .generate();
    let model = Model::new(&lattice, &m, &BarFields::default());
    let dt = match dt_factor_of_l_over_c {
        Some(f) => f * l / m.wave_speed(),
        None => 0.9 * 2.0 / timestep::gershgorin(&model),
    };
    let loading = Loading {
        constraints: vec![],
        ramp: Ramp { ramp_time: 0.0 },
        groups: vec![],
    };
    let mut s = Solver::new(model, loading, dt).unwrap();
    let x: Vec<[f64; 3]> = lattice
        .positions
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let d = if i % 2 == 0 { 1e-9 } else { -1e-9 };
            [p[0] + d, p[1] - d, p[2] + d]
        })
        .collect();
    s.set_positions(x);
    let e0 = {
        let mut e = 0.0;
        for b in 0..s.model().bar_count() {
            e += 0.5 * s.bar_force(b) * s.bar_strain(b) * s.model().l0[b];
        }
        e
    };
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
fn chosen_step_is_stable_where_the_fixed_rule_is_not() {
    // Model reference §5: a free finite cube at nu = 0.25 has 2/omega_max = 0.557 L/c, so the
    // fixed 0.6 L/c rule of the codes of the field is unstable on the body's corners.
    let fixed = free_cube_energy_growth(Some(0.6), 3000);
    let chosen = free_cube_energy_growth(None, 3000);
    assert!(
        fixed > 1e6,
        "0.6 L/c should blow up, energy ratio {fixed:e}"
    );
    assert!(
        chosen < 2.0,
        "the chosen step must stay bounded, energy ratio {chosen}"
    );
    // At nu = 0.3 even the infinite lattice's limit is 0.570 L/c (model reference §5).
    let fixed = free_cube_energy_growth_at(0.3, Some(0.6), 3000);
    let chosen = free_cube_energy_growth_at(0.3, None, 3000);
    assert!(
        fixed > 1e6,
        "nu = 0.3: 0.6 L/c should blow up, energy ratio {fixed:e}"
    );
    assert!(
        chosen < 2.0,
        "nu = 0.3: the chosen step must stay bounded, ratio {chosen}"
    );
}

#[test]
fn gershgorin_bounds_the_power_iteration_and_the_known_limits() {
    let m = material_1();
    let l = 0.01;
    let c = m.wave_speed();
    let lattice = BoxSpec {
        modules: [6, 6, 6],
        module_size: l,
    }
    .generate();
    let model = Model::new(&lattice, &m, &BarFields::default());
    let bound = timestep::gershgorin(&model);
    let estimate = timestep::power_iteration(&model, 400);
    assert!(estimate <= bound, "{estimate} > {bound}");
    // A free cube's exact limit is 0.557 L/c (model reference §5): omega_max = 3.59 c/L.
    // The power estimate is a lower bound of omega_max; after 400 iterations it is within a
    // few per cent of it.
    let exact = 2.0 / 0.557 * c / l;
    assert!(
        estimate <= exact * 1.01,
        "{} vs {}",
        estimate * l / c,
        exact * l / c
    );
    assert!(
        estimate >= exact * 0.90,
        "{} vs {}",
        estimate * l / c,
        exact * l / c
    );
    // The bound must give a stable step: 2/bound below the exact limit.
    assert!(2.0 / bound <= 0.557 * l / c);
    // Infinite-lattice Gershgorin value 0.4226 L/c is the interior row; boundary rows with
    // halved masses are no worse than it in this lattice.
    assert!(
        ((2.0 / bound) * c / l - 0.4226).abs() < 0.02,
        "{}",
        2.0 / bound * c / l
    );
}

#[test]
fn end_time_and_end_strain_stop_rules() {
    let m = material_1();
    let mut r = build(
        [6, 2, 2],
        0.02,
        &m,
        &BarFields::default(),
        1.0,
        Lateral::Fixed,
        0.9,
    );
    let stop = StopRule {
        end_time: None,
        end_strain: Some(2e-5),
        at_failure: true,
        failure_fraction: 0.01,
    };
    let (resp, reason, rows) = run_to(&mut r, stop, 10);
    assert_eq!(reason, ldem_core::tension::StopReason::EndStrain);
    let last = rows.last().unwrap();
    assert!(last.strain >= 2e-5 && last.strain < 2e-5 + 1.0 * r.solver.dt() * 1.0001);
    assert_eq!(resp.steps, r.solver.steps());
}
