//! The paper's test (its section 5 and Fig. 2): a prism pulled in tension by prescribed
//! displacement of its end faces, the nominal stress-strain curve, energies, and the response
//! measures of its Table 5 (`docs/model.md` §8).
//!
//! The tension test is one [`Experiment`] among the others ([`Experiment::tension`]); this
//! module keeps the names under which it was first published: [`TensionSetup::new`] is
//! [`Experiment::new`], and the run loop is [`crate::experiment::run`].

pub use crate::experiment::{
    Event, Experiment, Lateral, NumericalError, Responses, RunState, Sample, Sampling, StopReason,
    StopRule, run, run_from,
};

/// The tension test on a lattice: [`Experiment::new`].
pub type TensionSetup = Experiment;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lattice::BoxSpec;
    use crate::material::Material;
    use crate::model::{BarFields, Model};
    use crate::solver::{Solver, StepReport};

    /// The paper's material 1 (its Table 4, first row) with nu = 0.25.
    fn material() -> Material {
        crate::material::paper_material_1()
    }

    /// A small prism with its tension setup and a solver at 0.9 of the Gershgorin limit.
    fn prism(
        modules: [usize; 3],
        rate: f64,
        ramp: f64,
        lateral: Lateral,
    ) -> (Solver, TensionSetup) {
        prism_with(modules, rate, ramp, lateral, |_| 1.0)
    }

    /// [`prism`] with bar `b`'s fracture energy scaled by `gf_factor(b)`.
    fn prism_with(
        modules: [usize; 3],
        rate: f64,
        ramp: f64,
        lateral: Lateral,
        gf_factor: impl Fn(usize) -> f64,
    ) -> (Solver, TensionSetup) {
        let lattice = BoxSpec {
            modules,
            module_size: 0.02,
        }
        .generate();
        let m = material();
        let fields = BarFields {
            young_modulus: None,
            fracture_energy: Some(
                (0..lattice.bar_count())
                    .map(|b| m.fracture_energy * gf_factor(b))
                    .collect(),
            ),
        };
        let model = Model::new(&lattice, &m, &fields);
        let dt = 0.9 * 2.0 / crate::timestep::gershgorin(&model);
        let setup = TensionSetup::new(&lattice, rate, ramp, lateral);
        let solver = Solver::new(model, setup.loading.clone(), dt).unwrap();
        (solver, setup)
    }

    /// Runs with `every`-step sampling and no row budget; returns the responses, the reason
    /// and the rows.
    fn run_rows(
        solver: &mut Solver,
        setup: &TensionSetup,
        stop: StopRule,
        every: u64,
    ) -> (Responses, StopReason, Vec<Sample>) {
        let mut rows = Vec::new();
        let (r, reason) = run(
            solver,
            setup,
            &stop,
            Sampling {
                every,
                max_rows: u64::MAX,
            },
            |_| true,
            |e| {
                if let Event::Sample(s) = e {
                    rows.push(s.clone());
                }
            },
        )
        .unwrap();
        (r, reason, rows)
    }

    fn stop_rule(end_time: Option<f64>, end_strain: Option<f64>, at_failure: bool) -> StopRule {
        StopRule {
            end_time,
            end_strain,
            at_failure,
            failure_fraction: 0.01,
        }
    }

    #[test]
    fn the_setup_holds_the_end_faces_and_the_stress_is_their_mean_force_over_the_section() {
        // A 4 x 2 x 3 box of L = 0.02 m: length 0.08 m, section 0.04 x 0.06 m; each end face
        // has the (2 + 1)(3 + 1) = 12 corner nodes of its plane.
        let (_, setup) = prism([4, 2, 3], 2.5, 1e-5, Lateral::Free);
        assert!((setup.gauge_length - 0.08).abs() < 1e-15);
        assert!((setup.stress_divisor - 0.04 * 0.06).abs() < 1e-17);
        // Velocity = strain rate * length: 2.5 * 0.08 = 0.2 m/s, split +-0.1 m/s.
        assert!((setup.velocity - 0.2).abs() < 1e-15);
        let g = &setup.loading.groups;
        assert_eq!((g[0].len(), g[1].len()), (12, 12));
        for c in &setup.loading.constraints {
            assert_eq!(c.mask & 1, 1, "every face node is held along x");
            let sign = if g[0].contains(&c.node) { -1.0 } else { 1.0 };
            assert_eq!(c.amplitude, [sign * 0.1, 0.0, 0.0]);
        }
        // Lateral::Free: one node held in y and z, one more in z: three transverse masks in
        // all (the rigid modes translation y, z and rotation about x).
        let transverse: u32 = setup
            .loading
            .constraints
            .iter()
            .map(|c| (c.mask >> 1).count_ones())
            .sum();
        assert_eq!(transverse, 3);
        // Strain = velocity * s(t) / length: during the ramp s = t^2 / (2 t_r), after it
        // s = t - t_r / 2 (exact in binary for these t: 2.5 * t^2 / 2e-5 and 2.5 (t - 5e-6)).
        assert_eq!(setup.strain(0.0), 0.0);
        assert!((setup.strain(5e-6) - 2.5 * 25e-12 / 2e-5).abs() < 1e-18);
        assert!((setup.strain(3e-5) - 2.5 * 2.5e-5).abs() < 1e-18);
        // Nominal stress: the mean of the near face's x force and minus the far face's, over
        // the section; the transverse components do not count. (3 + 5) / 2 / 2.4e-3 N/m^2.
        let report = StepReport {
            reactions: vec![[3.0, 100.0, -7.0], [-5.0, 1e6, 2.0]],
            ..StepReport::default()
        };
        let expected = 0.5 * (3.0 + 5.0) / (0.04 * 0.06);
        assert!(
            (setup.stress(&report) - expected).abs() < 1e-12 * expected,
            "{}",
            setup.stress(&report)
        );
        // Equal and opposite end forces in compression give a negative stress.
        let report = StepReport {
            reactions: vec![[-2.0, 0.0, 0.0], [2.0, 0.0, 0.0]],
            ..StepReport::default()
        };
        assert!((setup.stress(&report) + 2.0 / 2.4e-3).abs() < 1e-9);
    }

    #[test]
    fn the_run_stops_on_the_step_after_the_stress_falls_below_the_fraction_of_the_peak() {
        // A fast pull breaks a short prism. With every step sampled, the failure rule says:
        // after the first step n with some bar damaged and stress_n < fraction * max(stress
        // up to n), step n + 1 is taken, sampled, and the run stops (Failed); at no earlier
        // step does the condition hold.
        for fraction in [0.01, 0.5] {
            let (mut solver, setup) = prism([6, 2, 2], 20.0, 0.0, Lateral::Free);
            let mut stop = stop_rule(None, None, true);
            stop.failure_fraction = fraction;
            let (resp, reason, rows) = run_rows(&mut solver, &setup, stop, 1);
            assert_eq!(reason, StopReason::Failed);
            let mut peak = 0.0f64;
            let mut hit = None;
            for (k, s) in rows.iter().enumerate() {
                peak = peak.max(s.stress);
                if s.bars.damaged > 0 && s.stress < fraction * peak {
                    hit = Some(k);
                    break;
                }
            }
            let hit = hit.expect("the condition holds at some row");
            assert_eq!(
                hit + 2,
                rows.len(),
                "fraction {fraction}: stops one step later"
            );
            assert_eq!(rows[hit + 1].step, rows[hit].step + 1);
            assert_eq!(resp.peak_stress, peak);
            assert_eq!(resp.steps, rows.last().unwrap().step + 1);
        }
        // Compression never damages a bar (transverse bars stretch by nu eps, far below
        // eps_p here): the stress is negative, so below 1 % of the peak (0) from the first
        // step on, and yet the run does not fail: it runs to its end time (strain -0.2 eps_p).
        let (mut solver, setup) = prism([6, 2, 2], -1.0, 0.0, Lateral::Free);
        let end = 0.2 * material().eps_p();
        let (resp, reason, rows) =
            run_rows(&mut solver, &setup, stop_rule(Some(end), None, true), 1);
        assert_eq!(reason, StopReason::EndTime);
        assert!(rows.len() > 30, "{} rows", rows.len());
        assert!(rows.iter().skip(1).all(|s| s.stress < 0.0));
        assert!(
            resp.damaged_bars == 0 && resp.stress_first_damage == 0.0 && resp.peak_stress == 0.0
        );
    }

    #[test]
    fn sigma_f_is_the_stress_of_the_first_step_that_damages_a_bar() {
        // One bar with 0.3 Gf (0.55 eps_p) peaks alone, first: the corner-lattice x bar from (3 L, L, L)
        // to (4 L, L, L), in the middle of the prism.
        let lattice = BoxSpec {
            modules: [6, 2, 2],
            module_size: 0.02,
        }
        .generate();
        let at = |i: u32, p: [f64; 3]| {
            let q = lattice.positions[i as usize];
            (0..3).all(|a| (q[a] - p[a]).abs() < 1e-12)
        };
        let weak = (0..lattice.bar_count())
            .find(|&b| {
                let [i, j] = lattice.ends[b];
                at(i, [0.06, 0.02, 0.02]) && at(j, [0.08, 0.02, 0.02])
            })
            .unwrap();
        let (mut solver, setup) = prism_with([6, 2, 2], 5.0, 0.0, Lateral::Free, |b| {
            if b == weak { 0.3 } else { 1.0 }
        });
        let (resp, _, rows) = run_rows(&mut solver, &setup, stop_rule(None, None, true), 1);
        // `bars.damaged` of a row counts the bars damaged up to and including its step.
        let k = rows.iter().position(|s| s.bars.damaged > 0).unwrap();
        assert_eq!(rows[k].bars.damaged, 1, "one bar peaks first");
        assert_eq!(resp.stress_first_damage, rows[k].stress);
        assert!(rows[k - 1].bars.damaged == 0);
        // sigma_r and eps_r: the largest stress over the steps and the strain of its step.
        let top = rows
            .iter()
            .max_by(|a, b| a.stress.total_cmp(&b.stress))
            .unwrap();
        assert_eq!(
            (resp.peak_stress, resp.strain_at_peak),
            (top.stress, top.strain)
        );
        // eps_max: the strain of the last sample; the fracture energy its value there.
        let last = rows.last().unwrap();
        assert_eq!(resp.strain_at_end, last.strain);
        assert_eq!(resp.energy_fracture_final, last.energies.fracture);
        assert_eq!(
            resp.energy_fracture_max,
            rows.iter().map(|s| s.energies.fracture).fold(0.0, f64::max)
        );
        assert_eq!(
            resp.energy_elastic_max,
            rows.iter().map(|s| s.energies.elastic).fold(0.0, f64::max)
        );
    }

    #[test]
    fn sampling_starts_at_zero_keeps_the_last_step_and_decimates_by_doubling() {
        // Every 3 steps, at most 7 rows (odd, so that halving rounds), a run of 200 steps (end
        // time 199.5 dt: the step at t_200 is the first at or past it, and the last, sampled
        // whatever the interval).
        let (mut solver, setup) = prism([4, 2, 2], 1.0, 0.0, Lateral::Free);
        let dt = solver.dt();
        let mut kept: Vec<Sample> = Vec::new();
        let mut all = Vec::new();
        let mut intervals = Vec::new();
        let mut held = Vec::new();
        let stop = stop_rule(Some(199.5 * dt), None, false);
        let (resp, reason) = run(
            &mut solver,
            &setup,
            &stop,
            Sampling {
                every: 3,
                max_rows: 7,
            },
            |_| true,
            |e| match e {
                Event::Sample(s) => {
                    kept.push(s.clone());
                    all.push(s.step);
                }
                Event::Decimate(k) => {
                    intervals.push(k);
                    held.push(kept.len());
                    kept.retain(|s| s.step % k == 0);
                }
            },
        )
        .unwrap();
        assert_eq!(reason, StopReason::EndTime);
        assert_eq!(resp.steps, 201);
        // The intervals double from 3: 6, 12, 24, 48 (7 rows of 48 reach step 288 > 200),
        // each time the history holds exactly max_rows rows (the kept half is rounded up:
        // rows 0, 2, 4, 6 of 7).
        assert_eq!(intervals, vec![6, 12, 24, 48]);
        assert_eq!(held, vec![7; 4]);
        // Rows were taken at the multiples of the interval then in force, and at the end.
        assert_eq!(all[0], 0);
        assert_eq!(*all.last().unwrap(), 200);
        // What is kept: every multiple of the last interval up to the end, and the end.
        let every = *intervals.last().unwrap();
        let mut expected: Vec<u64> = (0..=200).step_by(every as usize).collect();
        expected.push(200);
        let steps: Vec<u64> = kept.iter().map(|s| s.step).collect();
        assert_eq!(steps, expected);
        // Between half and all of max_rows (the last row, forced, may be one over).
        assert!((4..=8).contains(&kept.len()), "{}", kept.len());
        // Each row's time and strain belong to its step.
        for s in &kept {
            assert_eq!(s.time, s.step as f64 * dt);
            assert_eq!(s.strain, setup.strain(s.time));
        }
    }

    #[test]
    fn the_end_time_stop_takes_the_first_step_at_or_past_it() {
        let (mut solver, setup) = prism([4, 2, 2], 1.0, 0.0, Lateral::Free);
        let dt = solver.dt();
        // 37.5 dt: step 38 is the first at or past it; it is taken and sampled.
        let (resp, reason, rows) = run_rows(
            &mut solver,
            &setup,
            stop_rule(Some(37.5 * dt), None, false),
            10,
        );
        assert_eq!(reason, StopReason::EndTime);
        assert_eq!(rows.last().unwrap().step, 38);
        assert_eq!(resp.steps, 39);
        // Exactly 40 dt: the step at t_40 stops the run (the 1e-12 slack covers 40 * dt
        // rounding either way).
        let (mut solver, setup) = prism([4, 2, 2], 1.0, 0.0, Lateral::Free);
        let (_, reason, rows) = run_rows(
            &mut solver,
            &setup,
            stop_rule(Some(40.0 * dt), None, false),
            7,
        );
        assert_eq!(reason, StopReason::EndTime);
        assert_eq!(rows.last().unwrap().step, 40);
        let steps: Vec<u64> = rows.iter().map(|s| s.step).collect();
        assert_eq!(steps, vec![0, 7, 14, 21, 28, 35, 40]);
    }

    #[test]
    fn the_end_strain_stop_takes_the_first_step_at_or_past_it() {
        // No ramp: strain = rate t. 2.0/s and 25.5 dt: step 26 first reaches it.
        let (mut solver, setup) = prism([4, 2, 2], 2.0, 0.0, Lateral::Fixed);
        let dt = solver.dt();
        let (resp, reason, rows) = run_rows(
            &mut solver,
            &setup,
            stop_rule(None, Some(2.0 * 25.5 * dt), false),
            5,
        );
        assert_eq!(reason, StopReason::EndStrain);
        let last = rows.last().unwrap();
        assert_eq!(last.step, 26);
        assert_eq!(resp.steps, 27);
        assert!(last.strain >= 2.0 * 25.5 * dt && rows[rows.len() - 2].strain < 2.0 * 25.5 * dt);
        // Within a ramp of 100 dt: s = t^2 / (2 t_r), so the strain at step 50 is
        // rate * 12.5 dt; asking for exactly that stops at step 50, whatever the rounding.
        let (mut solver, setup) = prism([4, 2, 2], 2.0, 100.0 * dt, Lateral::Fixed);
        let target = setup.strain(50.0 * dt);
        assert!((target - 2.0 * 12.5 * dt).abs() < 1e-12 * target);
        let (_, reason, rows) =
            run_rows(&mut solver, &setup, stop_rule(None, Some(target), false), 1);
        assert_eq!(reason, StopReason::EndStrain);
        assert_eq!(rows.last().unwrap().step, 50);
        // The end time wins when it comes first.
        let (mut solver, setup) = prism([4, 2, 2], 2.0, 0.0, Lateral::Fixed);
        let (_, reason, rows) = run_rows(
            &mut solver,
            &setup,
            stop_rule(Some(10.0 * dt), Some(2.0 * 25.5 * dt), false),
            1,
        );
        assert_eq!(reason, StopReason::EndTime);
        assert_eq!(rows.last().unwrap().step, 10);
    }
}
