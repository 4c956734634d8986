//! A lattice stepped in parts (`ldem_core::part`), each part on its own thread talking to the
//! others through channels, gives the step reports of the whole lattice bit for bit, and its
//! parts' states are the whole's.

mod common;

use common::*;
use ldem_core::body::{Axis, Body, Notch, Shape};
use ldem_core::experiment::{
    self, Event, Experiment, Monitor, RunState, Sampling, Stepping, StopRule,
};
use ldem_core::model::BarFields;
use ldem_core::model::Model;
use ldem_core::part::{self, Channels, Distributed, HaloPlan, PartError, PartStep};
use ldem_core::solver::{BarEvent, BarEventKind, EventPlace, NODE_BLOCK, Solver, StepReport};
use ldem_core::tension::TensionSetup;
use ldem_core::timestep;
use std::f64::consts::PI;

/// Every report of a step, as bits.
fn bits(r: &StepReport) -> String {
    format!("{r:?}")
}

/// Steps `model` in the parts `ranges` on threads (each part's steps on `threads` worker
/// threads, its solver reading the compact streams as `compact` asks, `Solver::set_compact`),
/// sampling every `every` steps: every part's reports, and the parts' solvers.
#[allow(clippy::too_many_arguments)]
fn in_parts(
    model: &Model,
    setup: &TensionSetup,
    dt: f64,
    ranges: &[(usize, usize)],
    threads: usize,
    steps: usize,
    every: usize,
    compact: Option<bool>,
) -> Vec<(Vec<StepReport>, Distributed<Channels>)> {
    let handles: Vec<_> = part::channels(ranges.len())
        .into_iter()
        .enumerate()
        .map(|(k, ch)| {
            let (model, loading, ranges) = (model.clone(), setup.loading.clone(), ranges.to_vec());
            std::thread::spawn(move || {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                pool.install(|| {
                    let mut d = Distributed::new(&model, &loading, dt, &ranges, k, ch).unwrap();
                    d.solver.set_compact(compact);
                    let reports = (0..steps)
                        .map(|n| Stepping::step(&mut d, n % every == 0 || n + 1 == steps))
                        .collect();
                    (reports, d)
                })
            })
        })
        .collect();
    handles.into_iter().map(|h| h.join().unwrap()).collect()
}

#[test]
fn a_lattice_in_parts_steps_as_the_whole_bit_for_bit() {
    let (model, setup, dt) = varied();
    let nn = model.node_count();
    assert!(nn > 3 * NODE_BLOCK, "{nn} nodes");
    let steps = 1200;
    let every = 50;
    let mut whole = Solver::new(model.clone(), setup.loading.clone(), dt).unwrap();
    let want: Vec<StepReport> = (0..steps)
        .map(|n| whole.step(n % every == 0 || n + 1 == steps))
        .collect();
    // The run damages and breaks bars (so the halo bars follow their owners through
    // softening), in the last report's counts.
    let last = want.last().unwrap().bars.unwrap();
    assert!(last.damaged > 100 && last.broken > 10, "{last:?}");
    // Splits by bar count (2, 3 and 4 parts) and an uneven one by hand (blocks 1 / 2 / 1).
    let mut splits: Vec<Vec<(usize, usize)>> =
        (2..=4).map(|p| part::split(&model, p).unwrap()).collect();
    splits.push(vec![
        (0, NODE_BLOCK),
        (NODE_BLOCK, 3 * NODE_BLOCK),
        (3 * NODE_BLOCK, nn),
    ]);
    for (s, ranges) in splits.iter().enumerate() {
        let threads = 1 + s % 2;
        let got = in_parts(&model, &setup, dt, ranges, threads, steps, every, None);
        for (k, (reports, d)) in got.iter().enumerate() {
            for (n, (a, b)) in reports.iter().zip(&want).enumerate() {
                assert_eq!(
                    bits(a),
                    bits(b),
                    "parts {ranges:?} ({threads} threads each), part {k}, step {n}"
                );
            }
            // The part's own nodes and bars hold the whole's state.
            let p = &d.parts[k];
            let s = &d.solver;
            for i in p.lo..p.hi {
                let l = i - p.base;
                assert_eq!(s.positions()[l], whole.positions()[i], "node {i}");
                assert_eq!(s.velocities()[l], whole.velocities()[i], "node {i}");
            }
            for b in p.bar_lo..p.bar_hi {
                let l = p.halo_bars + b - p.bar_lo;
                assert_eq!(s.bar_state(l), whole.bar_state(b), "bar {b}");
            }
        }
    }
}

#[test]
fn a_homogeneous_lattice_in_parts_on_the_compact_streams_steps_as_the_whole_bit_for_bit() {
    // Every part's solver reading the compact streams (the bars' ends from the nodes' kinds,
    // their entries in one byte, the nodes' dt / m, masses and constraints from their classes,
    // over the part's own and halo nodes), the whole lattice not: the same reports, bit for
    // bit, through softening and breaking. A homogeneous 24 x 8 x 8 box (random fields give
    // every bar an entry of its own, which the compact streams cannot hold).
    let m = material_1();
    let lattice = ldem_core::lattice::BoxSpec {
        modules: [24, 8, 8],
        module_size: 0.02,
    }
    .generate();
    let setup = TensionSetup::new(&lattice, 4.0, 0.0, ldem_core::tension::Lateral::Free);
    let model = Model::new(&lattice, &m, &BarFields::default());
    let dt = 0.9 * 2.0 / timestep::gershgorin(&model);
    let (steps, every) = (1200, 50);
    let mut whole = Solver::new(model.clone(), setup.loading.clone(), dt).unwrap();
    whole.set_compact(Some(false));
    let want: Vec<StepReport> = (0..steps)
        .map(|n| whole.step(n % every == 0 || n + 1 == steps))
        .collect();
    let last = want.last().unwrap().bars.unwrap();
    assert!(last.damaged > 100 && last.broken > 10, "{last:?}");
    assert!(
        want.iter().any(|r| r.kinetic > 0.0),
        "the free nodes must move"
    );
    for p in [2, 3] {
        let ranges = part::split(&model, p).unwrap();
        let got = in_parts(&model, &setup, dt, &ranges, 2, steps, every, Some(true));
        for (k, (reports, d)) in got.iter().enumerate() {
            // Where the CPU runs a vector kernel, every part read the compact streams.
            assert_eq!(
                d.solver.compacts(),
                ldem_core::Kernel::Avx2.is_supported(),
                "part {k} of {p}"
            );
            for (n, (a, b)) in reports.iter().zip(&want).enumerate() {
                assert_eq!(bits(a), bits(b), "{p} parts, part {k}, step {n}");
            }
        }
    }
}

#[test]
fn halo_plans_pair_up_and_splits_refuse_what_cannot_be_split() {
    let (model, setup, dt) = varied();
    let nn = model.node_count();
    let ranges = part::split(&model, 3).unwrap();
    // Contiguous, whole blocks, covering every node.
    assert_eq!(ranges[0].0, 0);
    assert_eq!(ranges[2].1, nn);
    for w in ranges.windows(2) {
        assert_eq!(w[0].1, w[1].0);
        assert_eq!(w[0].1 % NODE_BLOCK, 0);
    }
    let parts: Vec<_> = ranges
        .iter()
        .enumerate()
        .map(|(k, &(lo, hi))| part::part_of(&model, &setup.loading, k, lo, hi).1)
        .collect();
    // What part a receives from b is what b sends a.
    for a in 0..3 {
        let pa = HaloPlan::of(&parts, a);
        for b in 0..3 {
            let from_b: Vec<_> = pa
                .receive
                .iter()
                .filter(|r| r.0 == b)
                .map(|r| (r.1, r.2))
                .collect();
            let pb = HaloPlan::of(&parts, b);
            let b_sends: Vec<_> = pb
                .send
                .iter()
                .filter(|r| r.0 == a)
                .map(|r| (r.1, r.2))
                .collect();
            assert_eq!(from_b, b_sends, "{a} from {b}");
        }
        // The halo is every node of the part's model that it does not own.
        let p = &parts[a];
        let halo: usize = pa.receive.iter().map(|r| r.2 - r.1).sum();
        assert_eq!(halo, (p.end - p.base) - (p.hi - p.lo), "part {a}");
    }
    let blocks = nn.div_ceil(NODE_BLOCK);
    assert_eq!(
        part::split(&model, blocks + 1),
        Err(PartError::TooManyParts {
            parts: blocks + 1,
            nodes: nn,
            blocks
        })
    );
    assert_eq!(part::split(&model, 0), Err(PartError::NoParts));
    let _ = dt;
}

#[test]
fn a_part_step_reads_back_as_it_was_written_and_damaged_bytes_are_refused() {
    let s = PartStep {
        kinetic: vec![1.5, -0.0, f64::MIN_POSITIVE],
        elastic: vec![2.25],
        events: vec![
            BarEvent {
                bar: 7,
                kind: BarEventKind::Peak,
            },
            BarEvent {
                bar: 9,
                kind: BarEventKind::Break,
            },
        ],
        held: vec![(3, [1.0, 2.0, 3.0, f64::NAN])],
        states: vec![(1.0, 2e-4), (0.0, 1e-3)],
        fracture: vec![0.125, 1e-300],
        places: vec![
            EventPlace {
                position: [0.5, -1.25, 3.0],
                dissipated: 1e-9,
                released: 0.0,
            },
            EventPlace {
                position: [2.0, 0.0, -0.0],
                dissipated: 2e-9,
                released: 3e-9,
            },
        ],
        damaged: 12,
        broken: 4,
    };
    let b = s.encode();
    let back = PartStep::decode(&b).unwrap();
    assert_eq!(format!("{back:?}"), format!("{s:?}"));
    assert!(back.held[0].1[3].is_nan());
    assert_eq!(back.kinetic[1].to_bits(), (-0.0f64).to_bits());
    assert!(matches!(
        PartStep::decode(&b[..b.len() - 1]),
        Err(PartError::Damaged(_))
    ));
    let mut longer = b.clone();
    longer.push(0);
    assert!(matches!(
        PartStep::decode(&longer),
        Err(PartError::Damaged(_))
    ));
    // Cleared (a solver reuses its buffers from step to step): every list empty, the counts
    // zero, as a new one.
    let mut cleared = back;
    let capacity = cleared.held.capacity();
    cleared.clear();
    assert_eq!(cleared, PartStep::default());
    assert_eq!(cleared.held.capacity(), capacity);
}

/// Records a run's rows and events.
#[derive(Default)]
struct Record {
    rows: Vec<String>,
    events: Vec<String>,
}

impl<S> Monitor<S> for Record {
    fn keep_going(&mut self, _: &mut S, _: &RunState) -> bool {
        true
    }
    fn event(&mut self, e: Event<'_>) {
        match e {
            Event::Sample(s) => self.rows.push(format!("{s:?}")),
            Event::Decimate(k) => self.rows.push(format!("decimate {k}")),
        }
    }
    fn bar_events(&mut self, step: u64, _: f64, events: &[BarEvent], _: &S) {
        self.events.push(format!("{step} {events:?}"));
    }
}

/// Runs `test` on `s` to failure or 2.5 periods: the rows, events, responses and how it
/// stopped, as text.
fn run_on<S: Stepping>(s: &mut S, test: &Experiment, t1: f64) -> (Record, String) {
    let stop = StopRule {
        end_time: Some(2.5 * t1),
        end_strain: None,
        at_failure: true,
        failure_fraction: 0.3,
    };
    let sampling = Sampling {
        every: 20,
        max_rows: 40,
    };
    let mut state = RunState::new(sampling);
    let mut rec = Record::default();
    let r = experiment::run_monitored(s, test, &stop, sampling, &mut state, &mut rec);
    let end = format!("{:?}", r.map_err(|e| e.0.to_string()));
    (rec, end)
}

#[test]
fn a_notched_beam_run_in_parts_has_the_rows_cmod_and_events_of_the_whole() {
    // A notched beam 48 x 2 x 12 modules (3,063 nodes: three blocks) in three-point bending,
    // loaded to its peak within about one bending period, on 2 and 3 parts: the run loop on a
    // `Distributed` gives the whole run's history rows (its cmod gauge read across parts),
    // bar events, decimations and end.
    let m0 = material_1();
    let (nx, n, l) = (48, 12, 0.01);
    let (s, d) = (40.0 * l, n as f64 * l);
    let notch = Notch {
        normal: Axis::X,
        position: 0.5 * nx as f64 * l,
        from_axis: Axis::Z,
        from_high: false,
        depth: 0.25 * d,
        width: l,
        extent: None,
    };
    let body = Body::shaped([nx, 2, n], l, &Shape::Box, &[notch], &[]).unwrap();
    let lattice = body.generate();
    let mut m = m0;
    let omega1 = (PI / s).powi(2) * m.wave_speed() * d / 12f64.sqrt();
    let t1 = 2.0 * PI / omega1;
    m.damping = omega1;
    let test = Experiment::three_point_bending(&lattice, s, l, l, m.eps_p() / t1, None, 0.25 * t1)
        .unwrap();
    assert_eq!(test.columns()[2], "cmod");
    let model = Model::new(&lattice, &m, &BarFields::default());
    let dt = 0.9 * 2.0 / timestep::gershgorin(&model);
    let mut whole = Solver::new(model.clone(), test.loading.clone(), dt).unwrap();
    let (want, want_end) = run_on(&mut whole, &test, t1);
    assert!(
        want.events.len() > 5,
        "{} steps with events",
        want.events.len()
    );
    assert!(want.rows.iter().any(|r| r.starts_with("decimate")));
    for parts in [2, 3] {
        let ranges = part::split(&model, parts).unwrap();
        let handles: Vec<_> = part::channels(parts)
            .into_iter()
            .enumerate()
            .map(|(k, ch)| {
                let (model, test, ranges) = (model.clone(), test.clone(), ranges.clone());
                std::thread::spawn(move || {
                    let mut d =
                        Distributed::new(&model, &test.loading, dt, &ranges, k, ch).unwrap();
                    run_on(&mut d, &test, t1)
                })
            })
            .collect();
        for (k, h) in handles.into_iter().enumerate() {
            let (got, end) = h.join().unwrap();
            assert_eq!(got.rows, want.rows, "{parts} parts, part {k}");
            assert_eq!(got.events, want.events, "{parts} parts, part {k}");
            assert_eq!(end, want_end, "{parts} parts, part {k}");
        }
    }
}

#[test]
fn a_lattice_in_parts_gathers_the_whole_state_and_resumes_from_it() {
    let (model, setup, dt) = varied();
    let (half, steps) = (500, 900);
    let mut whole = Solver::new(model.clone(), setup.loading.clone(), dt).unwrap();
    for n in 0..half {
        whole.step(n % 50 == 0);
    }
    let at_half = whole.state();
    let prev_half = whole.previous_positions().to_vec();
    let want: Vec<String> = (half..steps)
        .map(|n| bits(&whole.step(n % 50 == 0)))
        .collect();
    let ranges = part::split(&model, 3).unwrap();
    let run = |k: usize, ch: Channels| {
        let (model, loading, ranges) = (model.clone(), setup.loading.clone(), ranges.clone());
        let at_half = at_half.clone();
        std::thread::spawn(move || {
            // Stepped to the half in parts, gathered; then a fresh set of parts restored from
            // the whole state continues.
            let mut d = Distributed::new(&model, &loading, dt, &ranges, k, ch).unwrap();
            for n in 0..half {
                Stepping::step(&mut d, n % 50 == 0);
            }
            let gathered = d.gather_state().unwrap();
            let mut e =
                Distributed::new(&model, &loading, dt, &ranges, k, d.into_transport()).unwrap();
            e.restore(&at_half).unwrap();
            let got: Vec<String> = (half..steps)
                .map(|n| bits(&Stepping::step(&mut e, n % 50 == 0)))
                .collect();
            (gathered, got)
        })
    };
    let handles: Vec<_> = part::channels(3)
        .into_iter()
        .enumerate()
        .map(|(k, ch)| run(k, ch))
        .collect();
    for (k, h) in handles.into_iter().enumerate() {
        let (gathered, got) = h.join().unwrap();
        if k == 0 {
            let g = gathered.expect("the whole state at part 0");
            assert!(g.state == at_half, "the gathered state is the whole's");
            assert!(
                g.previous == prev_half,
                "the gathered previous positions are the whole's"
            );
        } else {
            assert!(gathered.is_none());
        }
        assert_eq!(got, want, "part {k} after the restore");
    }
}

#[test]
fn nodes_stepped_first_change_no_bit_and_are_handed_out_before_the_others() {
    // The varied lattice (3,561 nodes: four blocks) with its first and third blocks stepped
    // before the others, on 1 and 3 threads, against the same solver without: every report
    // and state bit for bit, through softening and breaking; the positions handed out are
    // the step's new positions of exactly those nodes.
    let (model, setup, dt) = varied();
    for threads in [1, 3] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut plain = Solver::new(model.clone(), setup.loading.clone(), dt).unwrap();
            let mut early = Solver::new(model.clone(), setup.loading.clone(), dt).unwrap();
            // Widened to whole blocks: 0..1024 and 2048..3072.
            early.set_early_nodes(&[(10, 900), (2100, 3000)]);
            let mut broken = 0;
            for step in 0..400 {
                let sample = step % 7 == 0;
                let a = plain.step(sample);
                let mut handed = Vec::new();
                let b = early.step_with(sample, &mut |e| {
                    handed.push(e.positions(0, 1024).expect("the first block"));
                    handed.push(e.positions(2048, 3072).expect("the third block"));
                    assert!(e.positions(1024, 1100).is_none(), "not an early node");
                });
                assert_eq!(bits(&a), bits(&b), "{threads} threads, step {step}");
                assert!(plain.state() == early.state(), "step {step}: the state");
                let x = early.positions();
                assert_eq!(handed[0], x[..1024].as_flattened(), "step {step}");
                assert_eq!(handed[1], x[2048..3072].as_flattened(), "step {step}");
                if let Some(s) = a.bars {
                    broken = s.broken;
                }
            }
            assert!(broken > 0, "bars broke within the steps run");
        });
    }
}
