//! The studies through the library: independent of the thread count, seeded, and with
//! statistics and fits that are those of their realizations. Tiny lattices (10 x 2 x 2
//! modules of 0.02 m) with a random fracture energy (Weibull CV 0.3).

use ldem_run::study::{self, StudyOptions};
use ldem_run::{Case, Response, Stats, StopReason};

fn case(seed: u64) -> Case {
    Case::default_with(&[
        "name=\"lib\"".into(),
        "geometry.modules=[10,2,2]".into(),
        format!("random.seed={seed}"),
        "random.fracture_energy={cv=0.3, correlation_length=0.04}".into(),
        "output.samples=100".into(),
    ])
    .unwrap()
}

fn on(threads: usize) -> StudyOptions {
    StudyOptions {
        threads: Some(threads),
        ..Default::default()
    }
}

#[test]
fn monte_carlo_is_the_same_on_one_and_two_threads_and_seeded() {
    let a = study::monte_carlo(&case(5), 3, &on(1)).unwrap();
    let b = study::monte_carlo(&case(5), 3, &on(2)).unwrap();
    let c = study::monte_carlo(&case(6), 3, &on(2)).unwrap();
    assert_eq!(a.seed, 5);
    let key = |m: &study::MonteCarlo| -> Vec<(u64, Vec<f64>, usize)> {
        m.realizations()
            .iter()
            .map(|d| {
                let v = Response::ALL.iter().map(|&r| d.value(r)).collect();
                (d.seed, v, d.rows.len())
            })
            .collect()
    };
    // Bit for bit: the same realizations in the same order.
    assert_eq!(key(&a), key(&b));
    assert_eq!(a.mean_curve, b.mean_curve);
    assert_ne!(key(&a), key(&c), "another seed gives other realizations");
    for (k, d) in a.realizations().iter().enumerate() {
        assert_eq!(d.k, k);
        assert_eq!(d.stop_reason, StopReason::SpecimenFailed);
        // The seed derivation of the module documentation.
        assert_eq!(
            d.seed,
            ldem_field::Streams::new(5).realization_seed(k as u32)
        );
    }
    // The statistics are those of the per-realization values, response by response.
    for r in Response::ALL {
        let v: Vec<f64> = a.realizations().iter().map(|d| d.value(r)).collect();
        assert_eq!(*a.stats(r), Stats::of(&v), "{}", r.key());
    }
    let s = a.stats(Response::SigmaR);
    assert!(s.sd.unwrap() > 0.0, "the field makes the strengths differ");
    assert!(s.ci_low.unwrap() < s.mean && s.mean < s.ci_high.unwrap());
    assert_eq!(a.mean_curve.len(), study::MEAN_CURVE_POINTS);
    assert_eq!(a.mean_curve[0].realizations, 3);
}

#[test]
fn one_realization_has_no_spread() {
    let m = study::monte_carlo(&case(5), 1, &on(1)).unwrap();
    let s = m.stats(Response::SigmaR);
    assert_eq!((s.n, s.sd, s.ci_low, s.ci_high), (1, None, None, None));
    assert_eq!(s.mean, m.realizations()[0].value(Response::SigmaR));
    assert!(study::monte_carlo(&case(5), 0, &on(1)).is_err());
}

#[test]
fn size_effect_groups_draw_their_own_seeds_and_fit_their_realizations() {
    let se = study::size_effect(&case(5), &[0.4, 0.2], false, 2, &on(2)).unwrap();
    assert_eq!(se.sizes.len(), 2);
    assert_eq!((se.sizes[0].d, se.sizes[1].d), (0.2, 0.4));
    assert_eq!(se.sizes[1].modules, [20, 4, 4]);
    let streams = ldem_field::Streams::new(5);
    let mut lx = Vec::new();
    let mut ly = Vec::new();
    for (i, z) in se.sizes.iter().enumerate() {
        for (k, d) in z.group.realizations.iter().enumerate() {
            assert_eq!(
                d.seed,
                streams.realization(i as u32).realization_seed(k as u32)
            );
            lx.push(z.d / 0.2);
            ly.push(d.value(Response::SigmaR));
        }
        let v = z.group.values(Response::SigmaR);
        assert_eq!(*z.group.stats(Response::SigmaR), Stats::of(&v));
    }
    // The power law of sigma_r over every realization, lambda = D / D1.
    let p = se.power_laws[0];
    assert_eq!(p.key, "sigma_r");
    assert_eq!(p.fit, ldem_run::stats::power_law_fit(&lx, &ly));
    assert_eq!(p.fit.unwrap().n, 4);
    // Bazant's law through the two means passes through both: no standard errors.
    if let Some(b) = se.bazant {
        assert_eq!((b.b_se, b.d0_se), (None, None));
    }
    let again = study::size_effect(&case(5), &[0.2, 0.4], false, 2, &on(1)).unwrap();
    assert_eq!(
        again.sizes[1].group.values(Response::SigmaR),
        se.sizes[1].group.values(Response::SigmaR)
    );
}

#[test]
fn a_set_stop_flag_interrupts_the_study() {
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
    let options = StudyOptions {
        threads: Some(1),
        stop: Some(stop),
        ..Default::default()
    };
    let e = study::monte_carlo(&case(5), 2, &options).unwrap_err();
    assert!(matches!(e, ldem_run::Error::Interrupted { .. }), "{e}");
}

#[test]
fn each_realization_carries_the_b_value_of_its_own_run() {
    // A larger bar than the others, so that its realizations have enough AE events.
    let case = Case::default_with(&[
        "name=\"ae\"".into(),
        "geometry.modules=[40,8,8]".into(),
        "random.seed=9".into(),
        "random.fracture_energy={cv=0.4, correlation_length=0.03}".into(),
        "ae.b_window=10".into(),
    ])
    .unwrap();
    let m = study::monte_carlo(&case, 2, &on(2)).unwrap();
    let mut with_b = 0;
    for d in m.realizations() {
        // The realization's case run on its own, its catalogue read as AE.
        let mut one = case.clone();
        one.random.seed = Some(d.seed);
        let mut cat = ldem_run::catalogue::Catalogue::default();
        ldem_run::run(&one, &ldem_run::RunOptions::default(), &mut cat).unwrap();
        let ae = ldem_run::ae::analyse(&cat.records, &ldem_run::ae::AeOptions::of(&one));
        assert_eq!(ae.ruptures, d.responses.broken_bars);
        assert_eq!(d.b_value, ae.b, "realization {}", d.k);
        with_b += usize::from(d.b_value.is_some());
    }
    assert!(
        with_b > 0,
        "no realization has a b-value: the test would prove nothing"
    );
    let b = m.group.b_value_stats();
    assert_eq!(b.n, with_b);
    assert_eq!(b, Stats::of(&m.group.b_values()));
}

/// Collects each realization's result as a study's `done` list takes it.
struct Collect {
    group: usize,
    k: usize,
    seed: u64,
    into: std::sync::Arc<std::sync::Mutex<Vec<(usize, study::RealizationResult)>>>,
}

impl ldem_run::Observer for Collect {}

impl ldem_run::Recorder for Collect {
    fn finish(
        &mut self,
        r: &ldem_run::RunResult,
        b: Option<&ldem_run::ae::BValue>,
    ) -> Result<(), ldem_run::Error> {
        self.into.lock().unwrap().push((
            self.group,
            study::RealizationResult {
                k: self.k,
                seed: self.seed,
                stop_reason: r.stop_reason,
                responses: r.responses,
                rows: r.rows.clone(),
                b_value: b.cloned(),
            },
        ));
        Ok(())
    }
}

#[test]
fn a_study_in_shares_gives_the_study_from_their_realizations() {
    // Two shares (as two MPI ranks run them) of a size effect of 2 sizes x 3 realizations:
    // each runs every other realization and ends saying so; the study over what they ran
    // (`done`) runs nothing and is the study on threads.
    let want = study::size_effect(&case(5), &[0.2, 0.4], false, 3, &on(2)).unwrap();
    let got = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    for part in 0..2 {
        let into = got.clone();
        let factory: std::sync::Arc<study::RecorderFactory> =
            std::sync::Arc::new(move |j: &study::Realization| {
                Ok(Box::new(Collect {
                    group: j.group,
                    k: j.k,
                    seed: j.seed,
                    into: into.clone(),
                }) as Box<dyn ldem_run::Recorder>)
            });
        let options = StudyOptions {
            threads: Some(1),
            recorder: Some(factory),
            share: Some((part, 2)),
            ..Default::default()
        };
        let e = study::size_effect(&case(5), &[0.2, 0.4], false, 3, &options).unwrap_err();
        match e {
            ldem_run::Error::Interrupted { signal: 0, message } => {
                assert!(message.starts_with(study::SHARE_DONE), "{message}");
                assert!(message.contains(&format!("{} of 6", 3)), "{message}");
            }
            e => panic!("{e}"),
        }
    }
    let done = got.lock().unwrap().clone();
    assert_eq!(done.len(), 6, "every realization ran once");
    // A recorder that fails if any realization were run again.
    let refuse: std::sync::Arc<study::RecorderFactory> =
        std::sync::Arc::new(|j: &study::Realization| {
            Err(ldem_run::Error::Usage(format!("{} ran again", j.label)))
        });
    let options = StudyOptions {
        threads: Some(1),
        recorder: Some(refuse),
        done,
        ..Default::default()
    };
    let again = study::size_effect(&case(5), &[0.2, 0.4], false, 3, &options).unwrap();
    for (a, b) in again.sizes.iter().zip(&want.sizes) {
        for r in Response::ALL {
            let (x, y) = (a.group.values(r), b.group.values(r));
            assert!(
                x.iter().zip(&y).all(|(p, q)| p.to_bits() == q.to_bits()),
                "{}",
                r.key()
            );
        }
        assert_eq!(a.group.mean_curve(50), b.group.mean_curve(50));
    }
}
