//! A part of a lattice prepared from its own slabs (`prepare_part`) is, bit for bit, the part
//! that `part::part_of` cuts from the whole lattice's preparation: the same nodes, masses,
//! bars, bar constants, halo and place in the whole, for boxes and masked bodies, with random
//! fields, perturbed coordinates and clipped bars, on every split.

use ldem_case::{Case, Prepared, prepare, prepare_part, time_step_in_parts};
use ldem_core::part;

/// Every part's time step from its own share, the parts on threads: what `prepare` computes
/// from the whole lattice, bit for bit (the bar-space bound and the Gershgorin bound).
fn time_steps_match(case: &Case, whole: &Prepared, count: usize) {
    let parts: Vec<_> = (0..count)
        .map(|k| prepare_part(case, k, count).unwrap())
        .collect();
    let got: Vec<_> = std::thread::scope(|s| {
        let runs: Vec<_> = parts
            .iter()
            .zip(part::channels(count))
            .map(|(p, mut t)| {
                s.spawn(move || {
                    time_step_in_parts(case, &p.model, &p.part, &p.ranges, &mut t).unwrap()
                })
            })
            .collect();
        runs.into_iter().map(|r| r.join().unwrap()).collect()
    });
    for (k, t) in got.iter().enumerate() {
        let at = format!("{} on {count} parts, part {k}", case.name);
        assert_eq!(
            t.omega_bound.to_bits(),
            whole.omega_bound.to_bits(),
            "{at}: the bound"
        );
        assert_eq!(
            t.omega_gershgorin.map(f64::to_bits),
            whole.omega_gershgorin.map(f64::to_bits),
            "{at}: the Gershgorin bound"
        );
        assert_eq!(t.dt.to_bits(), whole.dt.to_bits(), "{at}: the time step");
        assert_eq!(t.dt_source, whole.dt_source, "{at}");
    }
}

fn bits3(v: &[[f64; 3]]) -> Vec<[u64; 3]> {
    v.iter().map(|p| p.map(f64::to_bits)).collect()
}

/// Every part of `case` on `count` parts against the whole's.
fn parts_match(case: &Case, counts: &[usize]) -> Prepared {
    let whole = prepare(case).unwrap();
    let m = &whole.model;
    for &count in counts {
        let ranges = part::split(m, count).unwrap();
        for k in 0..count {
            let (lo, hi) = ranges[k];
            let (pm, p) = part::part_of(m, &whole.setup.loading, k, lo, hi);
            let got = prepare_part(case, k, count).unwrap();
            let at = format!("{} on {count} parts, part {k}", case.name);
            assert_eq!(got.ranges, ranges, "{at}: the split");
            assert_eq!(got.nodes, m.node_count(), "{at}");
            assert_eq!(got.bars, m.bar_count(), "{at}");
            assert_eq!(got.part, p, "{at}: the part's place in the whole");
            let g = &got.model;
            assert_eq!(bits3(&g.positions), bits3(&pm.positions), "{at}: positions");
            let mass = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(mass(&g.mass), mass(&pm.mass), "{at}: masses");
            assert_eq!(g.ends, pm.ends, "{at}: bars");
            assert_eq!(g.bar_count(), pm.bar_count(), "{at}");
            for b in 0..g.bar_count() {
                assert_eq!(g.constants(b), pm.constants(b), "{at}: bar {b}'s constants");
            }
            assert_eq!(g.damping.to_bits(), pm.damping.to_bits(), "{at}");
            assert_eq!(g.softening, pm.softening, "{at}");
            assert_eq!(got.setup.loading, whole.setup.loading, "{at}: the loading");
        }
        time_steps_match(case, &whole, count);
    }
    // The Gershgorin bound alone, in parts, too.
    let mut g = case.clone();
    g.run.time_step_bound = ldem_case::case::TimeStepBound::Gershgorin;
    let gw = prepare(&g).unwrap();
    assert!(
        gw.omega_bound > whole.omega_bound,
        "the bar-space bound is the tighter"
    );
    time_steps_match(&g, &gw, *counts.last().unwrap());
    whole
}

#[test]
fn a_box_with_a_field_of_fracture_energy() {
    // 30 x 8 x 8 modules: 4,431 nodes, five node blocks.
    let case = Case::default_with(&[
        "geometry.modules=[30,8,8]".into(),
        "random.seed=5".into(),
        "random.fracture_energy.cv=0.3".into(),
        "random.fracture_energy.correlation_length=0.05".into(),
    ])
    .unwrap();
    parts_match(&case, &[1, 2, 3, 5]);
}

#[test]
fn a_notched_beam() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples/gallery/notched-beam.toml");
    let case = ldem_case::load_case(Some(&path), &[]).unwrap();
    let whole = parts_match(&case, &[2, 3, 4]);
    assert!(!whole.body.is_full(), "the notch removes modules");
}

#[test]
fn perturbed_coordinates_a_spectral_field_of_e_and_clipped_bars() {
    // Modules just below the largest stable size (2.73 cm for this material) and wide fields:
    // 460 bars have kr < 1 and are clipped; a cylinder removes the box's edges.
    let case = Case::default_with(&[
        "geometry.shape=\"cylinder\"".into(),
        "geometry.module_size=0.026".into(),
        "geometry.modules=[24,9,9]".into(),
        "random.seed=11".into(),
        "random.coordinate_cv=0.02".into(),
        "random.young_modulus.cv=0.4".into(),
        "random.young_modulus.correlation_length=0.04".into(),
        "random.young_modulus.generator=\"spectral\"".into(),
        "random.fracture_energy.cv=0.5".into(),
        "random.fracture_energy.correlation_length=0.02".into(),
        "random.unstable_bars=\"clip\"".into(),
    ])
    .unwrap();
    let whole = parts_match(&case, &[2, 3]);
    assert!(
        whole.report.iter().any(|l| l.contains("perturbed"))
            && whole.report.iter().any(|l| l.contains("clipped")),
        "{:?}",
        whole.report
    );
}

#[test]
fn more_parts_than_blocks_is_refused() {
    let case = Case::default_with(&["geometry.modules=[10,4,4]".into()]).unwrap();
    let e = prepare_part(&case, 0, 3).err().unwrap();
    assert!(e.to_string().contains("at most"), "{e}");
}
