//! The scale law on tiny lattices: similar cases have equal groups, and the runs of similar
//! cases give responses in the exact ratios of the units.

use ldem_run::response::Kind;
use ldem_run::scale::{self, TABLE5, VerifyOptions, bar_length, compare, make_similar, verify};
use ldem_run::{Case, Response, RunOptions, StopReason};

fn tiny(modules: [u64; 3]) -> Case {
    let m = format!(
        "geometry.modules=[{},{},{}]",
        modules[0], modules[1], modules[2]
    );
    let mut c = Case::default_with(&[m]).unwrap();
    c.output.samples = 100;
    c
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(f64::MIN_POSITIVE)
}

#[test]
fn make_similar_keeps_every_group() {
    let mut case = tiny([10, 2, 2]);
    case.loading.ramp_time = 1e-5;
    case.run.end_time = Some(1e-2);
    let (lf, tf, mf) = (0.37, 2.5e-3, 41.0);
    let similar = make_similar(&case, lf, tf, mf).unwrap();
    assert_eq!(similar.geometry.modules, case.geometry.modules);
    // Lengths, times and a stress (M L^-1 T^-2) scaled by their own dimension.
    assert!(rel(similar.geometry.module_size, case.geometry.module_size * lf) < 1e-15);
    assert!(rel(similar.run.end_time.unwrap(), 1e-2 * tf) < 1e-15);
    let e = case.material.young_modulus * mf / (lf * tf * tf);
    assert!(rel(similar.material.young_modulus, e) < 1e-15);
    let (a, b) = (
        scale::groups(&case).unwrap(),
        scale::groups(&similar).unwrap(),
    );
    assert!(a.pi.len() >= 8, "{:?}", a.pi);
    assert_eq!(a.pi.len(), b.pi.len());
    for (x, y) in a.pi.iter().zip(&b.pi) {
        assert_eq!(x.name, y.name);
        // Round-off of a product of a few powers.
        assert!(
            rel(x.value, y.value) < 1e-12,
            "{}: {} vs {}",
            x.name,
            x.value,
            y.value
        );
    }
    for (x, y) in a.paper.iter().zip(&b.paper) {
        assert!(
            rel(x.value, y.value) < 1e-12,
            "{}: {} vs {}",
            x.name,
            x.value,
            y.value
        );
    }
    assert!(rel(a.eps_p, b.eps_p) < 1e-12);
    // The characteristic lengths are lengths: they scale by lf.
    assert!(rel(b.characteristic[1].value, a.characteristic[1].value * lf) < 1e-12);
    let (l, t, m) = scale::factors_between(&case, &similar);
    assert!(rel(l, lf) < 1e-14 && rel(t, tf) < 1e-14 && rel(m, mf) < 1e-12);
}

#[test]
fn compare_finds_a_changed_young_modulus() {
    let case = tiny([10, 2, 2]);
    let same = compare(&case, &case, 1e-12).unwrap();
    assert!(same.is_similar());
    assert!(same.settings.is_empty());
    assert!(same.groups.differing(1e-12).is_empty());
    assert!(
        same.groups
            .groups
            .iter()
            .all(|g| g.relative_difference == 0.0)
    );

    let mut stiffer = case.clone();
    stiffer.material.young_modulus *= 1.5;
    let c = compare(&case, &stiffer, 1e-9).unwrap();
    assert!(!c.is_similar());
    assert!(c.settings.is_empty(), "{:?}", c.settings);
    let differing = c.groups.differing(1e-9);
    assert!(!differing.is_empty());
    // Every differing group holds E, and E alone restores them all, to its old value.
    assert!(differing.iter().all(|g| g.group.to_string().contains('E')));
    let fix = c
        .groups
        .single_input_fixes
        .iter()
        .find(|x| x.variable == "E")
        .expect("E restores every group");
    assert!(
        rel(fix.restoring, case.material.young_modulus) < 1e-9,
        "{fix:?}"
    );
    assert!(scale::broken_summary(&c).contains("E"));
}

/// The paper's section 5 on tiny lattices: 1 and 1a of one material (10 and 15 modules long,
/// strain rates in the ratio 1 : 2), 2 and 2a the same cases in other units. The discrete
/// model is exactly similar: stresses of 2 are those of 1 times the ratio of `E`, strains are
/// equal, energies scale as `E L^3`.
#[test]
fn verification_gives_the_exact_ratios() {
    let mut c1 = tiny([10, 2, 2]);
    c1.loading.ramp_time = 5e-4;
    let mut c1a = tiny([15, 3, 3]);
    c1a.loading.strain_rate *= 2.0;
    c1a.loading.ramp_time = 2.5e-4;
    // The Gershgorin step, on which the round-off tolerances below were set: the similarity
    // holds for any step, but how far the round-off of the unit change grows at the peak,
    // where bars start to break, depends on where the steps fall (with the default
    // bar-space step the peak stresses of 1 and 2 differ by 6e-8, the histories before it
    // by 3e-11).
    for c in [&mut c1, &mut c1a] {
        c.run.time_step_bound = ldem_case::case::TimeStepBound::Gershgorin;
    }
    let (lf, tf, mf) = (0.25, 0.01, 1.0);
    let mut c2 = make_similar(&c1, lf, tf, mf).unwrap();
    c2.name = "2".into();
    let mut c2a = make_similar(&c1a, lf, tf, mf).unwrap();
    c2a.name = "2a".into();
    let run_options = RunOptions {
        threads: Some(1),
        ..Default::default()
    };
    let cases = [c1.clone(), c1a, c2.clone(), c2a];
    let v = verify(&cases, &VerifyOptions::default(), &run_options, &mut ()).unwrap();
    assert!(v.conditions.iter().all(|c| c.ok), "{:?}", v.conditions);
    assert_eq!(v.runs.len(), 5);
    assert!(
        v.runs
            .iter()
            .all(|r| r.stop_reason == StopReason::SpecimenFailed)
    );

    let e_ratio = c2.material.young_modulus / c1.material.young_modulus;
    let length_ratio = bar_length(&c2) / bar_length(&c1);
    assert!(rel(length_ratio, lf) < 1e-14);
    assert!(rel(e_ratio, mf / (lf * tf * tf)) < 1e-14);
    // Up to the peak the similar runs are one computation in other units: round-off only.
    // Sums of energies over the bars carry a little more; the largest kinetic energy is reached
    // in the collapse, where the round-off grows step by step.
    let tolerance = |r: Response| match r {
        Response::EnergyKineticMax => 1e-4,
        Response::EnergyElasticMax | Response::EnergyFractureMax => 1e-7,
        _ => 1e-9,
    };
    for (a, b) in [("1", "2"), ("1a", "2a")] {
        let (ra, rb) = (v.run(a).unwrap(), v.run(b).unwrap());
        for r in TABLE5 {
            let theory = match r.kind() {
                Kind::Stress => e_ratio,
                Kind::Strain => 1.0,
                Kind::Energy => e_ratio * length_ratio.powi(3),
                k => panic!("{r:?} is a {k:?}, not in Table 5"),
            };
            let ratio = r.of(&rb.responses) / r.of(&ra.responses);
            let tol = tolerance(r);
            assert!(
                rel(ratio, theory) < tol,
                "{b}/{a} {r:?}: {ratio:e} vs {theory:e}"
            );
        }
    }
    // Table 5: Y1/Y1a = Y2/Y2a (eq. 17).
    assert_eq!(v.table5.len(), TABLE5.len());
    for row in &v.table5 {
        assert!(row.ratio1.is_finite() && row.ratio1 > 0.0, "{row:?}");
        let tol = tolerance(row.response);
        assert!(row.difference < tol, "{row:?}");
    }
    // The similar pairs' dimensionless histories agree to round-off before the collapse, at
    // the same steps.
    for e in &v.exactness[..2] {
        assert!(e.diff.before < 1e-9, "{e:?}");
        assert!(e.diff.rows_before > 10 && e.same_steps, "{e:?}");
        assert!(e.dt_difference < 1e-14, "{e:?}");
    }
    // E x (1 + 1e-12) on case 1 moves its history by far less than a group broken would.
    let s = &v.exactness[2];
    assert_eq!((s.a, s.b), ("1", "1-perturbed"));
    assert!(s.diff.before < 1e-9, "{s:?}");
}
