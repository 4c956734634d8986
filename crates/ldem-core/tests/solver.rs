//! The solver against its plain reference, across thread counts, and its stability.
#![allow(clippy::needless_range_loop)]

mod common;
use common::*;
use ldem_core::lattice::BoxSpec;
use ldem_core::model::{BarFields, Model};
use ldem_core::solver::{Loading, NODE_BLOCK, Ramp, Solver};
use ldem_core::tension::{Lateral, StopRule, TensionSetup};
use ldem_core::timestep;
use ldem_core::{Kernel, KernelError};

/// Where two solvers' states differ (positions, velocities, every bar's state), if they do:
/// the contract of every kernel against [`Solver::step_plain`] is that they never do.
fn state_difference(a: &Solver, b: &Solver) -> Option<String> {
    let n = a.steps();
    if n != b.steps() {
        return Some(format!("{n} steps against {}", b.steps()));
    }
    let bits = |v: &[f64; 3]| v.map(f64::to_bits);
    let (xa, xb) = (a.positions(), b.positions());
    if let Some(i) = (0..xa.len()).find(|&i| bits(&xa[i]) != bits(&xb[i])) {
        return Some(format!(
            "position of node {i} after {n} steps: {:?} vs {:?}",
            xa[i], xb[i]
        ));
    }
    let (va, vb) = (a.velocities(), b.velocities());
    if let Some(i) = (0..va.len()).find(|&i| bits(&va[i]) != bits(&vb[i])) {
        return Some(format!(
            "velocity of node {i} after {n} steps: {:?} vs {:?}",
            va[i], vb[i]
        ));
    }
    (0..a.model().bar_count()).find_map(|bar| {
        let (sa, sb) = (a.bar_state(bar), b.bar_state(bar));
        (sa.secant.to_bits() != sb.secant.to_bits() || sa.eps_max.to_bits() != sb.eps_max.to_bits())
            .then(|| format!("state of bar {bar} after {n} steps: {sa:?} vs {sb:?}"))
    })
}

/// Asserts that every solver of `runs` (each with a label for the message) is in the state of
/// `plain`, listing all those that are not.
fn assert_like_plain<'a>(plain: &Solver, runs: impl IntoIterator<Item = (String, &'a Solver)>) {
    let differ: Vec<String> = (runs.into_iter())
        .filter_map(|(label, s)| state_difference(s, plain).map(|d| format!("{label}: {d}")))
        .collect();
    assert!(
        differ.is_empty(),
        "unlike the plain step:\n{}",
        differ.join("\n")
    );
}

/// A step report's kinetic energy and reactions, as bits.
fn kinetic_and_reactions(r: &ldem_core::solver::StepReport) -> (u64, Vec<[u64; 3]>) {
    (
        r.kinetic.to_bits(),
        r.reactions.iter().map(|f| f.map(f64::to_bits)).collect(),
    )
}

/// Every kernel the CPU runs, on each thread pool of `pools` (an index into
/// `thread_pools`), reading the model's arrays and (the vector kernels) the compact streams:
/// `(kernel, pool, compact)`.
fn kernel_variants(pools: std::ops::Range<usize>) -> impl Iterator<Item = (Kernel, usize, bool)> {
    Kernel::supported().into_iter().flat_map(move |k| {
        pools.clone().flat_map(move |t| {
            [false, true]
                .into_iter()
                .filter(move |&compact| !(compact && k.resolve() == Kernel::Scalar))
                .map(move |compact| (k, t, compact))
        })
    })
}

/// `s` set to step with kernel `k`, compact streams or not.
fn kernel_solver(mut s: Solver, k: Kernel, compact: bool) -> Solver {
    s.set_kernel(k).unwrap();
    s.set_compact(Some(compact));
    s
}

/// The module size of [`pulled_box`] \[m\].
const PULLED_BOX_MODULE: f64 = 0.02;

/// A homogeneous 24 x 8 x 8 box of material `m` (four node blocks, so 2 and 3 threads split
/// it, with crossing bars), pulled fast enough to break bars within 1500 steps and slowly
/// enough that its ends' bars do not break before the body moves (at 50 / s they broke within
/// two steps, and the free nodes stayed at rest).
fn pulled_box(m: &ldem_core::material::Material) -> Run {
    build(
        [24, 8, 8],
        PULLED_BOX_MODULE,
        m,
        &BarFields::default(),
        5.0,
        Lateral::Free,
        0.9,
    )
}

#[test]
fn kernel_names_parse_and_unsupported_kernels_are_refused() {
    for k in Kernel::ALL {
        assert_eq!(k.name().parse::<Kernel>(), Ok(k));
        assert_eq!(k.name().to_uppercase().parse::<Kernel>(), Ok(k));
        assert_eq!(k.to_string(), k.name());
    }
    assert!(matches!(
        "avx1024".parse::<Kernel>(),
        Err(KernelError::Unknown(_))
    ));
    assert_eq!(Kernel::default(), Kernel::Auto);
    // Auto runs the fastest supported kernel: AVX-512, else AVX2, else scalar.
    let best = Kernel::Auto.resolve();
    assert!(best != Kernel::Auto && best.is_supported());
    let expected = [Kernel::Avx512, Kernel::Avx2, Kernel::Scalar]
        .into_iter()
        .find(|k| k.is_supported())
        .unwrap();
    assert_eq!(best, expected);
    assert!(Kernel::Scalar.is_supported());
    let supported = Kernel::supported();
    assert_eq!(supported[..2], [Kernel::Auto, Kernel::Scalar]);
    eprintln!(
        "kernels this CPU runs: {:?}",
        supported.iter().map(|k| k.name()).collect::<Vec<_>>()
    );
    let m = material_1();
    let mut r = build(
        [2, 1, 1],
        0.02,
        &m,
        &BarFields::default(),
        1.0,
        Lateral::Free,
        0.9,
    );
    assert_eq!(r.solver.kernel(), Kernel::Auto);
    for k in Kernel::ALL {
        let before = r.solver.kernel();
        match r.solver.set_kernel(k) {
            Ok(()) => {
                assert!(k.is_supported());
                assert_eq!(r.solver.kernel(), k);
            }
            Err(e) => {
                assert_eq!(e, KernelError::Unsupported(k));
                assert!(!k.is_supported());
                assert_eq!(
                    r.solver.kernel(),
                    before,
                    "a refused kernel changes nothing"
                );
            }
        }
    }
}

#[test]
fn every_kernel_equals_plain_kernel_bit_for_bit() {
    // Run past the peak so every branch of the law is exercised, then compare every state
    // array: every kernel the CPU runs (Auto, the default, included) does the same operations
    // in the same order per bar and per node as the plain step. (At 50 / s the bars at the
    // ends broke within two steps and the free nodes never moved: 5 / s loads the body.)
    let m = material_1();
    let make = || {
        build(
            [8, 3, 3],
            0.02,
            &m,
            &BarFields::default(),
            5.0,
            Lateral::Free,
            0.9,
        )
    };
    let mut plain = make();
    let mut runs: Vec<(Kernel, Run, usize)> = Kernel::supported()
        .into_iter()
        .map(|k| {
            let mut r = make();
            r.solver.set_kernel(k).unwrap();
            (k, r, 0)
        })
        .collect();
    let mut largest_kinetic = 0.0f64;
    for n in 0..1500 {
        largest_kinetic = largest_kinetic.max(plain.solver.step_plain());
        for (_, r, damaged) in runs.iter_mut() {
            *damaged += r.solver.step(n % 100 == 0).newly_damaged;
        }
    }
    assert!(largest_kinetic > 0.0, "the free nodes must move");
    assert!(
        plain.solver.broken().iter().any(|&x| x),
        "some bar must have broken"
    );
    for (k, _, damaged) in &runs {
        assert!(*damaged > 0, "{k}: the run must reach the softening branch");
    }
    assert_like_plain(
        &plain.solver,
        runs.iter().map(|(k, r, _)| (k.to_string(), &r.solver)),
    );
}

#[test]
fn every_kernel_on_1_2_3_threads_equals_plain_on_a_varied_multi_block_lattice() {
    // A 24 x 8 x 8 box has 3561 nodes: four node blocks of the partition (1024 nodes each), so
    // 2 and 3 threads split it into 2 and 3 ranges, and the bars from one range into a later
    // one take the crossing-bar path (evaluated by both ranges). E and Gf vary per bar by
    // +-30 % and +-40 %, and the reference coordinates by +-5 % of L, so that no two bars are
    // alike and damage is spread along the prism, across the range boundaries.
    let (model, setup, dt) = varied();
    let nn = model.node_count();
    let nb = model.bar_count();
    assert!(nn > 3 * NODE_BLOCK, "{nn} nodes");
    assert_eq!(model.unstable_bars().0, 0);
    let make = || Solver::new(model.clone(), setup.loading.clone(), dt).unwrap();
    let mut plain = make();
    let pools = thread_pools(3);
    // Each kernel and thread count with and without prefetch (the lattice is small enough
    // that a step would not prefetch by itself), and the vector kernels with and without the
    // compact streams (the ends rebuilt from the nodes' kinds, the entries, one per bar or
    // nearly, from the model).
    let mut runs: Vec<(Kernel, usize, Solver)> = Vec::new();
    for k in Kernel::supported() {
        for t in 0..pools.len() {
            for (prefetch, compact) in [(false, false), (true, false), (false, true), (true, true)]
            {
                if compact && k.resolve() == Kernel::Scalar {
                    continue;
                }
                let mut s = make();
                s.set_kernel(k).unwrap();
                assert!(!s.prefetches(), "{nb} bars prefetch by default");
                s.set_prefetch(Some(prefetch));
                s.set_compact(Some(compact));
                s.prepare_steps();
                assert_eq!(s.prefetches(), prefetch);
                assert_eq!(s.compacts(), compact, "{k}: the varied lattice has kinds");
                assert!(
                    !s.compact_entries(),
                    "{} entries in one byte",
                    model.table().len()
                );
                assert_eq!(s.own_entries(), compact, "an entry per bar, in bar order");
                runs.push((k, t, s));
            }
        }
    }
    let steps = 1200;
    for n in 0..steps {
        plain.step_plain();
        for (_, t, s) in runs.iter_mut() {
            pools[*t].install(|| s.step(n % 50 == 0));
        }
        if (n + 1) % 100 == 0 || n + 1 == steps {
            assert_like_plain(
                &plain,
                runs.iter().map(|(k, t, s)| {
                    let pf = if s.prefetches() { ", prefetch" } else { "" };
                    let c = if s.compacts() { ", compact" } else { "" };
                    (format!("{k}, {} threads{pf}{c}", t + 1), s)
                }),
            );
        }
    }
    // Damage and breaking across every block boundary (so across any split between ranges).
    let broken = plain.broken();
    let damage = plain.damage();
    for c in 1..nn.div_ceil(NODE_BLOCK) {
        let cut = c * NODE_BLOCK;
        let crossing: Vec<usize> = (0..nb)
            .filter(|&b| {
                let [i, j] = model.ends[b];
                (i as usize) < cut && j as usize >= cut
            })
            .collect();
        let d = crossing.iter().filter(|&&b| damage[b] > 0.0).count();
        let k = crossing.iter().filter(|&&b| broken[b]).count();
        eprintln!(
            "node {cut}: {} bars cross, {d} damaged, {k} broken",
            crossing.len()
        );
        assert!(d > 0 && k > 0, "node {cut}: {d} damaged, {k} broken");
    }
}

#[test]
fn every_kernel_equals_plain_where_bars_share_the_entries_of_a_large_table() {
    // The varied lattice's E and Gf on 12 levels each, its nodes unmoved: bars share the
    // entries of a table of more than 256 (not in one byte, and not each bar its own), which
    // the compact streams read from `Model::class`.
    let (model, setup, dt) = varied_with(false, Some(12.0));
    assert!(model.table().len() > 256, "{} entries", model.table().len());
    assert!(model.table().len() < model.bar_count() / 4);
    let make = || Solver::new(model.clone(), setup.loading.clone(), dt).unwrap();
    let mut plain = make();
    let pools = thread_pools(3);
    let mut runs: Vec<(Kernel, usize, Solver)> = Vec::new();
    for k in Kernel::supported() {
        if k.resolve() == Kernel::Scalar {
            continue;
        }
        for t in 0..pools.len() {
            for compact in [false, true] {
                let mut s = make();
                s.set_kernel(k).unwrap();
                s.set_prefetch(Some(true));
                s.set_compact(Some(compact));
                s.prepare_steps();
                assert_eq!(s.compacts(), compact);
                assert!(!s.compact_entries() && !s.own_entries());
                runs.push((k, t, s));
            }
        }
    }
    let steps = 900;
    for n in 0..steps {
        plain.step_plain();
        for (_, t, s) in runs.iter_mut() {
            pools[*t].install(|| s.step(n % 50 == 0));
        }
    }
    assert!(
        plain.broken().iter().any(|&b| b),
        "some bar must have broken"
    );
    assert_like_plain(
        &plain,
        runs.iter().map(|(k, t, s)| {
            let c = if s.compacts() { ", compact" } else { "" };
            (format!("{k}, {} threads{c}", t + 1), s)
        }),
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
        // The default step of a case: the bar-space bound at safety 0.9 (the Gershgorin step
        // is shorter still, hence stable whenever this one is: both are below 2 / omega_max).
        None => 0.9 * 2.0 / timestep::bar_space_bound(&model, timestep::BAR_ITERATIONS),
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
            e += 0.5 * s.bar_force(b) * s.bar_strain(b) * s.model().l0(b);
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
    // docs/model.md §5: a free finite cube at nu = 0.25 has 2/omega_max = 0.557 L/c, so the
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
    // At nu = 0.3 even the infinite lattice's limit is 0.570 L/c (docs/model.md §5).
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
    // A free cube's exact limit is 0.557 L/c (docs/model.md §5; 0.5572 L/c for the 4x4x4
    // cube by a dense eigenvalue computation in tests/timestep.rs): omega_max = 3.59 c/L.
    // The power estimate is a lower bound of omega_max; after 400 iterations it is within
    // 1 % of it (the README's claim), plus 0.09 %, the rounding of the 3-digit 0.557.
    let exact = 2.0 / 0.557 * c / l;
    eprintln!(
        "power estimate: 2/omega = {:.5} L/c",
        2.0 / estimate * c / l
    );
    assert!(
        estimate <= exact * 1.01,
        "{} vs {}",
        estimate * l / c,
        exact * l / c
    );
    assert!(
        estimate >= exact * (1.0 - 0.01 - 0.0009),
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

#[test]
fn every_kernel_equals_plain_kernel_with_bilinear_softening() {
    // As above with the bilinear law (knee at 1/3 of the peak force, 15 % of the softening
    // range): the kernels take the law's slow branch for both of its lines, and must still
    // give the plain step's bits; the broken bars have dissipated their Gf A_f.
    let m = material_1();
    let make = || {
        let lattice = BoxSpec {
            modules: [8, 3, 3],
            module_size: 0.02,
        }
        .generate();
        let mut model = Model::new(&lattice, &m, &BarFields::default());
        model.set_softening(ldem_core::law::Softening::Bilinear {
            knee_force: 1.0 / 3.0,
            knee_strain: 0.15,
        });
        let dt = 0.9 * 2.0 / timestep::gershgorin(&model);
        let setup = TensionSetup::new(&lattice, 50.0, 0.0, Lateral::Free);
        Solver::new(model, setup.loading.clone(), dt).unwrap()
    };
    let mut plain = make();
    let mut runs: Vec<(Kernel, Solver)> = Kernel::supported()
        .into_iter()
        .map(|k| {
            let mut s = make();
            s.set_kernel(k).unwrap();
            (k, s)
        })
        .collect();
    for n in 0..2500 {
        plain.step_plain();
        for (_, s) in runs.iter_mut() {
            s.step(n % 100 == 0);
        }
    }
    let broken = plain.broken();
    let model = plain.model();
    // Bars on each line of the law: past the knee and not broken, before it and damaged.
    let (mut first, mut tail) = (0, 0);
    for b in 0..model.bar_count() {
        let p = model.params(b);
        let st = plain.bar_state(b);
        let knee = p.eps_p + 0.15 * (p.eps_r - p.eps_p);
        if st.eps_max > p.eps_p && st.eps_max < knee {
            first += 1;
        } else if st.eps_max >= knee && !broken[b] {
            tail += 1;
        }
    }
    assert!(broken.iter().any(|&x| x), "some bar must have broken");
    assert!(
        first + tail > 0,
        "bars on the softening lines: {first}, {tail}"
    );
    for (k, s) in &runs {
        if let Some(d) = state_difference(s, &plain) {
            panic!("{k} with bilinear softening: {d}");
        }
    }
}

#[test]
fn sampled_sums_of_the_fused_pass_equal_a_plain_second_pass_on_every_kernel_and_thread_count() {
    // A perforated 24 x 8 x 8 box (a hole through its thickness at mid-length) with E and Gf
    // varying per bar and perturbed coordinates, pulled apart until bars break, under the
    // linear and the bilinear law. Every step is sampled: the elastic and fracture energies and
    // the bar counts that the fused pass sums must be those of a plain second pass over the
    // bars (`Solver::bar_sums_plain` at the positions the forces were computed on): the counts
    // exactly, the energies to 1e-13 relative (the same terms per bar, summed in another order:
    // per node block instead of all bars in one sum; some 2e4 positive terms each rounded to
    // half an ulp give far less). Every kernel on 1, 2 and 3 threads gives the same bits.
    let m = material_1();
    let l = 0.02;
    let modules = [24, 8, 8];
    let mut body = ldem_core::body::Body::full(modules, l).unwrap();
    let (xc, yc) = (12.0 * l, 4.0 * l);
    body.remove_where(|c| (c[0] - xc).powi(2) + (c[1] - yc).powi(2) < (2.2 * l).powi(2));
    assert!(!body.is_full());
    let mut lattice = body.generate();
    let nn = lattice.node_count();
    assert!(nn > 3 * NODE_BLOCK, "{nn} nodes");
    let setup = TensionSetup::new(&lattice, 4.0, 0.0, Lateral::Free);
    for (i, p) in lattice.positions.iter_mut().enumerate() {
        for a in 0..3 {
            p[a] += 0.05 * l * (uniform(11, (3 * i + a) as u64) - 0.5) * 2.0;
        }
    }
    let nb = lattice.bar_count();
    let fields = BarFields {
        young_modulus: Some(
            (0..nb)
                .map(|b| m.young_modulus * (1.0 + 0.6 * (uniform(12, b as u64) - 0.5)))
                .collect(),
        ),
        fracture_energy: Some(
            (0..nb)
                .map(|b| m.fracture_energy * (1.0 + 0.8 * (uniform(13, b as u64) - 0.5)))
                .collect(),
        ),
    };
    let pools = thread_pools(3);
    let laws = [
        ldem_core::law::Softening::Linear,
        ldem_core::law::Softening::Bilinear {
            knee_force: 1.0 / 3.0,
            knee_strain: 0.15,
        },
    ];
    for law in laws {
        let mut model = Model::new(&lattice, &m, &fields);
        model.set_softening(law);
        let dt = 0.9 * 2.0 / timestep::gershgorin(&model);
        let mut runs: Vec<(Kernel, usize, Solver)> = Vec::new();
        for k in Kernel::supported() {
            for t in 0..pools.len() {
                let mut s = Solver::new(model.clone(), setup.loading.clone(), dt).unwrap();
                s.set_kernel(k).unwrap();
                runs.push((k, t, s));
            }
        }
        let (mut worst_elastic, mut worst_fracture) = (0.0f64, 0.0f64);
        let mut last = ldem_core::solver::BarSums::default();
        let mut checked = 0;
        for n in 0..1200 {
            let sums: Vec<_> = runs
                .iter_mut()
                .map(|(_, t, s)| pools[*t].install(|| s.step(true)).bars.unwrap())
                .collect();
            let bits = |b: &ldem_core::solver::BarSums| {
                (
                    b.elastic.to_bits(),
                    b.fracture.to_bits(),
                    b.damaged,
                    b.broken,
                )
            };
            for ((k, t, _), b) in runs.iter().zip(&sums) {
                assert_eq!(
                    bits(b),
                    bits(&sums[0]),
                    "{law:?}, step {n}: {k} on {} threads {b:?} against {:?} on {} threads {:?}",
                    t + 1,
                    runs[0].0,
                    runs[0].1 + 1,
                    sums[0]
                );
            }
            if n % 8 == 0 || n >= 1190 {
                let s = &runs[0].2;
                let plain = s.bar_sums_plain(s.previous_positions());
                let fused = sums[0];
                assert_eq!(
                    (fused.damaged, fused.broken),
                    (plain.damaged, plain.broken),
                    "{law:?}, step {n}"
                );
                let rel = |a: f64, b: f64| {
                    if a == b { 0.0 } else { (a - b).abs() / b.abs() }
                };
                let (re, rf) = (
                    rel(fused.elastic, plain.elastic),
                    rel(fused.fracture, plain.fracture),
                );
                assert!(
                    re <= 1e-13 && rf <= 1e-13,
                    "{law:?}, step {n}: fused {fused:?}, plain {plain:?}"
                );
                worst_elastic = worst_elastic.max(re);
                worst_fracture = worst_fracture.max(rf);
                checked += 1;
            }
            last = sums[0];
        }
        eprintln!(
            "{law:?}: {checked} samples, worst relative differences {worst_elastic:e} (elastic), \
             {worst_fracture:e} (fracture); at the end {last:?}"
        );
        assert!(
            last.broken > 0 && last.damaged > last.broken && last.fracture > 0.0,
            "{law:?}: the run must soften and break bars: {last:?}"
        );
        assert!(last.elastic > 0.0);
    }
}

#[test]
fn compact_streams_on_1_2_3_threads_equal_plain_on_a_homogeneous_multi_block_box() {
    // A homogeneous 24 x 8 x 8 box (four node blocks, so 2 and 3 threads split it, with
    // crossing bars) pulled past its peak: every vector kernel, on 1 to 3 threads, reading
    // the bars' ends from the nodes' kinds, their entries from the 1-byte copy and the nodes'
    // `dt / m`, masses and constraints from their classes, and reading them from the model
    // and the solver's arrays, gives the plain step's bits and every step the same kinetic
    // energy and reactions.
    let m = material_1();
    let make = || pulled_box(&m);
    let mut plain = make();
    let nn = plain.solver.model().node_count();
    assert!(nn > 3 * NODE_BLOCK, "{nn} nodes");
    let pools = thread_pools(3);
    let mut runs: Vec<(Kernel, usize, Solver, usize)> = Vec::new();
    for k in Kernel::supported() {
        if k.resolve() == Kernel::Scalar {
            continue;
        }
        for t in 0..pools.len() {
            for compact in [false, true] {
                let mut s = make().solver;
                s.set_kernel(k).unwrap();
                s.set_compact(Some(compact));
                runs.push((k, t, s, 0));
            }
        }
    }
    assert!(!runs.is_empty() || !Kernel::Avx2.is_supported());
    let steps = 1500;
    let mut largest_kinetic = 0.0f64;
    for n in 0..steps {
        largest_kinetic = largest_kinetic.max(plain.solver.step_plain());
        let mut first = None;
        for (k, t, s, damaged) in runs.iter_mut() {
            let r = pools[*t].install(|| s.step(n % 50 == 0));
            *damaged += r.newly_damaged;
            let e = kinetic_and_reactions(&r);
            let f = first.get_or_insert_with(|| e.clone());
            assert_eq!(
                &e,
                f,
                "step {n}, {k} on {} threads: the kinetic energy and the reactions",
                *t + 1
            );
        }
    }
    assert!(largest_kinetic > 0.0, "the free nodes must move");
    assert!(
        plain.solver.broken().iter().any(|&x| x),
        "some bar must break"
    );
    for (k, _, _, damaged) in &runs {
        assert!(*damaged > 0, "{k}: the run must reach the softening branch");
    }
    // The box has few kinds and entries: a step asked for the compact streams reads them.
    assert_eq!(
        runs.iter().filter(|r| r.2.compacts()).count() * 2,
        runs.len(),
        "half the runs read the compact streams"
    );
    assert_like_plain(
        &plain.solver,
        runs.iter().map(|(k, t, s, _)| {
            let c = if s.compacts() { ", compact" } else { "" };
            (format!("{k}, {} threads{c}", t + 1), s)
        }),
    );
}

#[test]
fn compact_streams_equal_plain_on_a_notched_body() {
    // A 24 x 6 x 8 box with a notch two modules deep across its middle, pulled past its
    // peak: the nodes at the notch's faces have kinds of their own. Every vector kernel on 1
    // and 2 threads, from the compact streams, gives the plain step's bits.
    use ldem_core::body::{Axis, Body, Notch, Shape};
    use ldem_core::experiment::Experiment;
    let m = material_1();
    let l = 0.02;
    let notch = Notch {
        normal: Axis::X,
        position: 12.5 * l,
        from_axis: Axis::Z,
        from_high: false,
        depth: 2.0 * l,
        width: l,
        extent: None,
    };
    let body = Body::shaped([24, 6, 8], l, &Shape::Box, &[notch], &[]).unwrap();
    assert!(body.present_count() < 24 * 6 * 8);
    let lattice = body.generate();
    let test = Experiment::tension(&lattice, Some(&body), 50.0, 0.0, Lateral::Free).unwrap();
    let model = Model::new(&lattice, &m, &BarFields::default());
    let dt = 0.9 * 2.0 / timestep::gershgorin(&model);
    let make = || Solver::new(model.clone(), test.loading.clone(), dt).unwrap();
    let mut plain = make();
    let pools = thread_pools(2);
    let mut runs: Vec<(Kernel, usize, Solver, usize)> = Vec::new();
    for k in Kernel::supported() {
        if k.resolve() == Kernel::Scalar {
            continue;
        }
        for t in 0..pools.len() {
            let mut s = make();
            s.set_kernel(k).unwrap();
            s.set_compact(Some(true));
            runs.push((k, t, s, 0));
        }
    }
    for n in 0..1500 {
        plain.step_plain();
        for (_, t, s, damaged) in runs.iter_mut() {
            *damaged += pools[*t].install(|| s.step(n % 50 == 0)).newly_damaged;
        }
    }
    for (k, _, s, damaged) in &runs {
        assert!(*damaged > 0, "{k}: the run must reach the softening branch");
        assert!(s.compacts(), "{k}: the notched body has kinds");
    }
    assert_like_plain(
        &plain,
        runs.iter()
            .map(|(k, t, s, _)| (format!("{k}, {} threads", t + 1), s)),
    );
}

#[test]
fn every_kernel_equals_plain_from_an_asymmetric_state_on_1_2_3_threads() {
    // A pulled box is symmetric, and mirror-image bars bring equal terms to a node's sum, so
    // that many sums come out the same whichever order they are taken in: a kernel that took
    // some terms out of bar order could pass the tests above. From positions moved off the
    // reference by up to 1e-3 L at random, no two terms are alike. A homogeneous 24 x 8 x 8
    // box (four node blocks: ranges and crossing bars on 2 and 3 threads), pulled past its
    // peak: every kernel on 1 to 3 threads, reading the model's arrays or the compact streams
    // (with the nodes' `dt / m`, masses and constraints from their classes), gives the plain
    // step's bits, every step the same kinetic energy and reactions (and the plain step's
    // kinetic energy to round-off), and on sampled steps the same elastic energy.
    let m = material_1();
    let make = || {
        let mut r = pulled_box(&m);
        let l = PULLED_BOX_MODULE;
        let x: Vec<[f64; 3]> = (r.solver.positions().iter().enumerate())
            .map(|(i, p)| {
                let mut p = *p;
                for a in 0..3 {
                    p[a] += 1e-3 * l * (uniform(21, (3 * i + a) as u64) - 0.5) * 2.0;
                }
                p
            })
            .collect();
        r.solver.set_positions(x);
        r.solver
    };
    let mut plain = make();
    let pools = thread_pools(3);
    let mut runs: Vec<(Kernel, usize, bool, Solver, usize)> = (kernel_variants(0..pools.len()))
        .map(|(k, t, compact)| (k, t, compact, kernel_solver(make(), k, compact), 0))
        .collect();
    let (mut worst_kinetic, mut largest_kinetic) = (0.0f64, 0.0f64);
    for n in 0..1500 {
        let sample = n % 7 == 0;
        // `sum m v_mean^2`, node by node in one chain.
        let kinetic = 0.5 * plain.step_plain();
        let mut first = None;
        for (k, t, _, s, damaged) in runs.iter_mut() {
            let r = pools[*t].install(|| s.step(sample));
            *damaged += r.newly_damaged;
            let e = (
                r.bars.map(|b| b.elastic.to_bits()),
                kinetic_and_reactions(&r),
            );
            let f = first.get_or_insert_with(|| e.clone());
            assert_eq!(
                &e,
                f,
                "step {n}, {k} on {} threads: the elastic and kinetic energies and the reactions",
                *t + 1
            );
            // The fused pass sums the kinetic terms by node blocks, in a fixed order: the
            // plain chain's to round-off (at most 1e-13 relative seen; 1e-11 allowed).
            let rel = (r.kinetic - kinetic).abs() / kinetic.abs().max(f64::MIN_POSITIVE);
            assert!(
                rel <= 1e-11,
                "step {n}, {k} on {} threads: kinetic energy {} against the plain step's {kinetic}",
                *t + 1,
                r.kinetic
            );
            worst_kinetic = worst_kinetic.max(rel);
        }
        largest_kinetic = largest_kinetic.max(kinetic);
    }
    eprintln!("kinetic energy, worst relative difference from the plain step's: {worst_kinetic:e}");
    assert!(largest_kinetic > 0.0, "the free nodes must move");
    assert!(plain.broken().iter().any(|&x| x), "some bar must break");
    for (k, _, compact, s, damaged) in &runs {
        assert!(*damaged > 0, "{k}: the run must reach the softening branch");
        assert_eq!(s.compacts(), *compact, "{k}: the box has kinds");
    }
    assert_like_plain(
        &plain,
        runs.iter()
            .map(|(k, t, compact, s, _)| (format!("{k}, {} threads, compact {compact}", t + 1), s)),
    );
}

#[test]
fn crossing_bars_with_states_of_their_own_in_every_chunk_equal_plain_on_2_and_3_threads() {
    // On 2 and 3 threads every range after the first evaluates the bars that reach into it
    // from the range before (the vector kernels in chunks of 512 bars, four lanes at a time,
    // a damaged bar's state from its copy, an undamaged one's from the table). A 12 x 16 x 16
    // box has 545 nodes per plane and seven node blocks: about 1,900 bars cross each range
    // boundary, four chunks of them. Every seventh bar is given a damaged state (its law run
    // from the undamaged state to a strain between eps_p and eps_r), and the nodes are moved
    // at random by up to 2e-4 L, so that in every chunk crossing bars are damaged and not, on
    // the fast path and on the softening branch. Every kernel, compact or not, gives the plain
    // step's bits.
    let m = material_1();
    let make = || {
        let mut r = build(
            [12, 16, 16],
            PULLED_BOX_MODULE,
            &m,
            &BarFields::default(),
            50.0,
            Lateral::Free,
            0.9,
        );
        let s = &mut r.solver;
        let mut damaged = 0;
        for b in (0..s.model().bar_count()).step_by(7) {
            let p = s.model().params(b);
            let mut st = s.bar_state(b);
            let eps = p.eps_p + (p.eps_r - p.eps_p) * uniform(31, b as u64);
            ldem_core::law::force(&p, &mut st, eps);
            damaged += usize::from(st.is_damaged(&p));
            s.set_bar_state(b, st);
        }
        assert!(
            damaged * 8 > s.model().bar_count(),
            "{damaged} damaged bars"
        );
        let l = PULLED_BOX_MODULE;
        let x: Vec<[f64; 3]> = (s.positions().iter().enumerate())
            .map(|(i, p)| {
                let mut p = *p;
                for a in 0..3 {
                    p[a] += 2e-4 * l * (uniform(32, (3 * i + a) as u64) - 0.5) * 2.0;
                }
                p
            })
            .collect();
        s.set_positions(x);
        r.solver
    };
    let mut plain = make();
    assert!(
        plain.model().node_count() > 6 * NODE_BLOCK,
        "seven node blocks"
    );
    let pools = thread_pools(3);
    let mut runs: Vec<(String, Solver, usize)> = (kernel_variants(1..3))
        .map(|(k, t, compact)| {
            let label = format!("{k}, {} threads, compact {compact}", t + 1);
            (label, kernel_solver(make(), k, compact), t)
        })
        .collect();
    for n in 0..30 {
        plain.step_plain();
        for (_, s, t) in runs.iter_mut() {
            pools[*t].install(|| s.step(n % 3 == 0));
        }
    }
    assert!(
        plain.broken().iter().any(|&x| x),
        "some bar must reach the end of its softening branch"
    );
    assert_like_plain(&plain, runs.iter().map(|(label, s, _)| (label.clone(), s)));
}
