//! A lattice stepped in parts (`ldem_core::part`), each part on its own thread talking to the
//! others through channels, gives the step reports of the whole lattice bit for bit, and its
//! parts' states are the whole's.

mod common;

use common::*;
use ldem_core::experiment::Stepping;
use ldem_core::model::Model;
use ldem_core::part::{self, Distributed, HaloPlan, PartError, PartStep, Transport};
use ldem_core::solver::{BarEvent, BarEventKind, NODE_BLOCK, Solver, StepReport};
use ldem_core::tension::TensionSetup;
use std::sync::mpsc::{Receiver, Sender, channel};

/// Parts on threads of one process: a channel for each ordered pair of parts.
struct Channels {
    me: usize,
    to: Vec<Option<Sender<Vec<u8>>>>,
    from: Vec<Option<Receiver<Vec<u8>>>>,
}

fn channels(n: usize) -> Vec<Channels> {
    let mut to: Vec<Vec<Option<Sender<Vec<u8>>>>> = (0..n).map(|_| vec![None; n]).collect();
    let mut from: Vec<Vec<Option<Receiver<Vec<u8>>>>> =
        (0..n).map(|_| (0..n).map(|_| None).collect()).collect();
    for a in 0..n {
        for b in 0..n {
            if a != b {
                let (s, r) = channel();
                to[a][b] = Some(s);
                from[b][a] = Some(r);
            }
        }
    }
    to.into_iter()
        .zip(from)
        .enumerate()
        .map(|(me, (to, from))| Channels { me, to, from })
        .collect()
}

impl Transport for Channels {
    fn exchange(
        &mut self,
        send: Vec<(usize, Vec<f64>)>,
        receive: &[(usize, usize)],
    ) -> Vec<Vec<f64>> {
        for (q, v) in send {
            let bytes = v.iter().flat_map(|x| x.to_le_bytes()).collect();
            self.to[q].as_ref().unwrap().send(bytes).unwrap();
        }
        receive
            .iter()
            .map(|&(q, n)| {
                let b = self.from[q].as_ref().unwrap().recv().unwrap();
                assert_eq!(b.len(), 8 * n, "halo from part {q}");
                b.chunks_exact(8)
                    .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
                    .collect()
            })
            .collect()
    }

    fn all_gather(&mut self, mine: Vec<u8>) -> Vec<Vec<u8>> {
        for (q, s) in self.to.iter().enumerate() {
            if q != self.me {
                s.as_ref().unwrap().send(mine.clone()).unwrap();
            }
        }
        (0..self.to.len())
            .map(|q| {
                if q == self.me {
                    mine.clone()
                } else {
                    self.from[q].as_ref().unwrap().recv().unwrap()
                }
            })
            .collect()
    }
}

/// Every report of a step, as bits.
fn bits(r: &StepReport) -> String {
    format!("{r:?}")
}

/// Steps `model` in the parts `ranges` on threads (each part's steps on `threads` worker
/// threads), sampling every `every` steps: every part's reports, and the parts' solvers.
fn in_parts(
    model: &Model,
    setup: &TensionSetup,
    dt: f64,
    ranges: &[(usize, usize)],
    threads: usize,
    steps: usize,
    every: usize,
) -> Vec<(Vec<StepReport>, Distributed<Channels>)> {
    let handles: Vec<_> = channels(ranges.len())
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
        let got = in_parts(&model, &setup, dt, ranges, threads, steps, every);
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
        .map(|(k, &(lo, hi))| part::part_of(&model, &setup.loading, k, lo, hi).2)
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
        fracture: vec![0.125, 1e-300],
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
}
