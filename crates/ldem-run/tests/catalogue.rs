//! The catalogue of bar events is complete: it accounts for every damaged and broken bar and
//! for the run's fracture energy, and it is the same on any number of threads.

use ldem_core::law;
use ldem_core::solver::BarEventKind;
use ldem_run::catalogue::{BarRecord, Catalogue};
use ldem_run::{Case, RunOptions, StopReason, run};

fn catalogue(settings: &[&str], threads: usize) -> (ldem_run::RunResult, Vec<BarRecord>) {
    let set: Vec<String> = settings.iter().map(|s| s.to_string()).collect();
    let case = Case::default_with(&set).unwrap();
    let mut cat = Catalogue::default();
    let options = RunOptions {
        threads: Some(threads),
        ..Default::default()
    };
    let r = run(&case, &options, &mut cat).unwrap();
    (r, cat.records)
}

/// Checks the catalogue of a finished run against its final state.
fn check_complete(r: &ldem_run::RunResult, records: &[BarRecord]) {
    let s = r.summary();
    let peaks: Vec<&BarRecord> = records
        .iter()
        .filter(|e| e.kind == BarEventKind::Peak)
        .collect();
    let breaks: Vec<&BarRecord> = records
        .iter()
        .filter(|e| e.kind == BarEventKind::Break)
        .collect();
    assert_eq!(
        breaks.len(),
        s.broken_bars,
        "one break record per broken bar"
    );
    assert_eq!(
        peaks.len(),
        s.damaged_bars,
        "one peak record per damaged bar"
    );
    // Each bar at most once per kind; a break after (or in the step of) its peak.
    let mut peak_step = std::collections::HashMap::new();
    for p in &peaks {
        assert!(
            peak_step.insert(p.bar, p.step).is_none(),
            "bar {} peaks twice",
            p.bar
        );
    }
    let mut seen = std::collections::HashSet::new();
    for b in &breaks {
        assert!(seen.insert(b.bar), "bar {} breaks twice", b.bar);
        assert!(
            peak_step[&b.bar] <= b.step,
            "bar {} breaks before its peak",
            b.bar
        );
    }
    // Records in step order, and in bar order within a step.
    for w in records.windows(2) {
        assert!((w[0].step, w[0].bar) <= (w[1].step, w[1].bar), "{w:?}");
    }
    // Energy: the breaks' dissipation plus the partial dissipation of the bars still
    // softening equals the run's final fracture energy, to round-off (sums in other orders:
    // 1e-12 relative).
    let solver = r
        .solver
        .as_ref()
        .expect("a run in one process keeps its solver");
    let m = solver.model();
    let partial: f64 = (0..m.bar_count())
        .filter(|&b| {
            let (p, st) = (m.params(b), solver.bar_state(b));
            st.is_damaged(&p) && !st.is_broken(&p)
        })
        .map(|b| law::dissipated(&m.params(b), &solver.bar_state(b), m.l0(b)))
        .sum();
    let at_breaks: f64 = breaks.iter().map(|b| b.dissipated).sum();
    let total = s.energy_fracture_final;
    assert!(total > 0.0);
    assert!(
        ((at_breaks + partial) - total).abs() <= 1e-12 * total,
        "breaks {at_breaks} + softening {partial} vs fracture energy {total}"
    );
    // A break dissipates its bar's whole fracture energy: more than the elastic energy it
    // held at its peak (the linear law: eps_r / eps_p times more).
    for b in &breaks {
        assert!(b.dissipated > b.released && b.released > 0.0, "{b:?}");
    }
}

#[test]
fn the_catalogue_accounts_for_every_bar_and_the_fracture_energy() {
    let (r, records) = catalogue(&["geometry.modules=[16,3,3]"], 1);
    assert_eq!(r.stop_reason, StopReason::SpecimenFailed);
    assert!(r.summary().broken_bars > 0);
    check_complete(&r, &records);
}

#[test]
fn the_catalogue_of_a_random_bilinear_beam_is_complete_and_the_same_on_two_threads() {
    let settings = [
        "geometry.modules=[40,8,8]",
        "random.seed=7",
        "random.fracture_energy.cv=0.3",
        "random.fracture_energy.correlation_length=0.02",
        "material.softening=\"bilinear\"",
    ];
    let (r1, c1) = catalogue(&settings, 1);
    let (r2, c2) = catalogue(&settings, 2);
    check_complete(&r1, &c1);
    assert!(!c1.is_empty());
    // Two threads split the nodes into two ranges (1,024 nodes per block): the split is real.
    assert!(
        r1.nodes > 2 * ldem_core::solver::NODE_BLOCK,
        "{} nodes",
        r1.nodes
    );
    // Bit for bit, not to a tolerance.
    let bits = |c: &[BarRecord]| -> Vec<(u64, u32, u64, u64)> {
        c.iter()
            .map(|e| (e.step, e.bar, e.dissipated.to_bits(), e.time.to_bits()))
            .collect()
    };
    assert_eq!(bits(&c1), bits(&c2));
    assert_eq!(r1.summary().broken_bars, r2.summary().broken_bars);
}
