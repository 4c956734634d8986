//! A lattice in parts: each part steps its own nodes and bars, with a halo of the nodes its
//! bars reach, and the parts' contributions combine into the step report of the whole lattice,
//! bit for bit (`docs/parallel.md`).
//!
//! A part owns a contiguous range of nodes `lo..hi` that starts on a block of
//! [`NODE_BLOCK`] nodes (so that its kinetic and elastic block sums are the whole lattice's
//! blocks) and the bars whose first end it owns. Its model holds the nodes `base..end`:
//! below `lo` the first ends of the other parts' bars that end on its nodes (its *halo bars*,
//! evaluated for that end only, as the threaded solver evaluates a bar that crosses from one
//! thread's range into the next), above `hi` the second ends of its own bars. After each
//! step the halo's new positions come from the parts that own them ([`HaloPlan`]), and the
//! parts' [`PartStep`]s, taken in part order, give the report ([`Assembly::combine`]): the
//! block sums one after the other, the events and the damaged bars' terms in bar order, the
//! reactions from the constrained nodes' sums. No sum depends on the number of parts.
//!
//! The transport between parts is a [`Transport`]: threads of one process in the tests, MPI
//! ranks in `ldem-mpi`.

use crate::experiment::{Experiment, Stepping};
use crate::model::{BarTable, Model};
use crate::solver::{
    BarEvent, BarEventKind, BarSums, DAMAGED_CHUNK, EventPlace, ForceSum, Loading, NODE_BLOCK,
    ShareMut, Solver, SolverError, SolverState, StepReport, reactions_of, split_nodes,
};
use rayon::prelude::*;
use std::sync::mpsc::{Receiver, Sender, channel};

/// Why a lattice cannot be split as asked.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PartError {
    /// More parts than blocks of nodes.
    #[error(
        "{parts} parts of a lattice of {nodes} nodes: each part needs at least one block of {NODE_BLOCK} nodes, so at most {blocks} parts"
    )]
    TooManyParts {
        parts: usize,
        nodes: usize,
        blocks: usize,
    },
    /// No part at all.
    #[error("a lattice in 0 parts")]
    NoParts,
    /// The part's solver refused it.
    #[error("{0}")]
    Solver(#[from] SolverError),
    /// Another part could not start.
    #[error("part {0} could not start")]
    Peer(usize),
    /// A part's step could not be read back (a transport that mangled it).
    #[error("a part's step report is damaged: {0}")]
    Damaged(String),
}

/// One part of a lattice: where its nodes and bars lie in the whole.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Part {
    /// The part's index (0 for the first nodes).
    pub index: usize,
    /// The whole lattice's index of the part model's node 0 (the lowest halo node).
    pub base: usize,
    /// The own nodes `lo..hi` (whole lattice's indices).
    pub lo: usize,
    pub hi: usize,
    /// One past the highest node of the part's model.
    pub end: usize,
    /// The part model's first bars: the halo bars.
    pub halo_bars: usize,
    /// The whole lattice's index of the first own bar (own bars are `bar_lo..bar_hi`).
    pub bar_lo: usize,
    pub bar_hi: usize,
    /// The whole loading's index of each of the part loading's constraints.
    pub constraints: Vec<u32>,
    /// The whole lattice's index of each halo bar (the part model's bars `0..halo_bars`).
    pub halo_ids: Vec<u32>,
}

/// Splits a lattice into `parts` parts of whole node blocks, balanced by bar count (as the
/// threads of a step are): the own node ranges, in order.
pub fn split(model: &Model, parts: usize) -> Result<Vec<(usize, usize)>, PartError> {
    split_counted(&bar_start(model), parts)
}

/// [`split`] from the number of bars whose first end is below each node (`bar_start[i]`,
/// `nodes + 1` entries), as `Body::bar_start` counts them without making the bars.
pub fn split_counted(bar_start: &[u32], parts: usize) -> Result<Vec<(usize, usize)>, PartError> {
    let nn = bar_start.len().saturating_sub(1);
    let blocks = nn.div_ceil(NODE_BLOCK);
    if parts == 0 {
        return Err(PartError::NoParts);
    }
    if parts > blocks.max(1) {
        return Err(PartError::TooManyParts {
            parts,
            nodes: nn,
            blocks,
        });
    }
    let mut out = split_nodes(bar_start, 0, nn, parts);
    // Balancing by bars may leave a part empty (a lattice whose bars crowd a few blocks):
    // then every part takes one block more evenly, by nodes.
    if out.iter().any(|&(lo, hi)| lo == hi) && nn > 0 {
        out = (0..parts)
            .map(|k| {
                let lo = (blocks * k / parts * NODE_BLOCK).min(nn);
                let hi = if k + 1 == parts {
                    nn
                } else {
                    (blocks * (k + 1) / parts * NODE_BLOCK).min(nn)
                };
                (lo, hi)
            })
            .collect();
    }
    Ok(out)
}

fn bar_start(model: &Model) -> Vec<u32> {
    let nn = model.node_count();
    let mut bar_start = vec![0u32; nn + 1];
    for e in &model.ends {
        bar_start[e[0] as usize + 1] += 1;
    }
    for i in 0..nn {
        bar_start[i + 1] += bar_start[i];
    }
    bar_start
}

/// The model of the part that owns nodes `lo..hi` of `model` (bars sorted, as a [`Solver`]
/// needs them), with where it lies in the whole (its constraints among `loading`'s; its
/// loading is [`Part::loading`]).
pub fn part_of(
    model: &Model,
    loading: &Loading,
    index: usize,
    lo: usize,
    hi: usize,
) -> (Model, Part) {
    let ends = &model.ends;
    let mut part = extent(model, loading, index, lo, hi);
    let (base, end, bar_lo, bar_hi) = (part.base, part.end, part.bar_lo, part.bar_hi);
    // Halo bars: first end below lo, second end in lo..hi, in bar order.
    let halo: Vec<usize> = (0..bar_lo)
        .into_par_iter()
        .filter(|&b| (lo..hi).contains(&(ends[b][1] as usize)))
        .collect();
    let bars: Vec<usize> = halo.iter().copied().chain(bar_lo..bar_hi).collect();
    // The part's table: the entries its bars use, in the order of first use.
    let mut remap = vec![u32::MAX; model.table.len()];
    let mut table = BarTable::default();
    let class = bars
        .iter()
        .map(|&b| {
            let c = model.class[b] as usize;
            if remap[c] == u32::MAX {
                remap[c] = table.len() as u32;
                table.push(model.table.get(c));
            }
            remap[c]
        })
        .collect();
    let part_model = Model {
        positions: model.positions[base..end].to_vec(),
        mass: model.mass[base..end].to_vec(),
        ends: bars
            .iter()
            .map(|&b| [ends[b][0] - base as u32, ends[b][1] - base as u32])
            .collect(),
        class,
        table,
        damping: model.damping,
        softening: model.softening,
    };
    part.halo_ids = halo.iter().map(|&b| b as u32).collect();
    (part_model, part)
}

impl Part {
    /// The part's loading: the constraints of `loading` (the whole lattice's) on its own
    /// nodes, numbered from [`Part::base`]. Reaction groups stay with the whole
    /// ([`Assembly`]).
    pub fn loading(&self, loading: &Loading) -> Loading {
        Loading {
            constraints: self
                .constraints
                .iter()
                .map(|&k| {
                    let mut c = loading.constraints[k as usize];
                    c.node -= self.base as u32;
                    c
                })
                .collect(),
            ramp: loading.ramp,
            groups: Vec::new(),
        }
    }

    /// Where the part lies, as bytes ([`Part::decode_extent`]): its index, nodes and bars,
    /// without its constraints and halo bars' ids (which only the part itself needs).
    fn encode_extent(&self) -> Vec<u8> {
        [
            self.index,
            self.base,
            self.lo,
            self.hi,
            self.end,
            self.halo_bars,
            self.bar_lo,
            self.bar_hi,
        ]
        .iter()
        .flat_map(|&v| (v as u64).to_le_bytes())
        .collect()
    }

    fn decode_extent(b: &[u8]) -> Result<Part, PartError> {
        if b.len() != 64 {
            return Err(PartError::Damaged(format!(
                "a part's extent is {} bytes, not 64",
                b.len()
            )));
        }
        let v: Vec<usize> = b
            .chunks_exact(8)
            .map(|c| u64::from_le_bytes(c.try_into().unwrap_or([0; 8])) as usize)
            .collect();
        Ok(Part {
            index: v[0],
            base: v[1],
            lo: v[2],
            hi: v[3],
            end: v[4],
            halo_bars: v[5],
            bar_lo: v[6],
            bar_hi: v[7],
            constraints: Vec::new(),
            halo_ids: Vec::new(),
        })
    }

    /// The part's solver, from [`part_of`]'s model and loading and the whole's time step.
    pub fn solver(&self, model: Model, loading: Loading, dt: f64) -> Result<Solver, PartError> {
        Ok(Solver::new_part(
            model,
            loading,
            dt,
            (self.lo - self.base, self.hi - self.base),
            self.halo_bars,
            self.bar_lo.wrapping_sub(self.halo_bars),
            self.constraints.clone(),
        )?)
    }
}

/// What one part contributes to a step's report ([`Solver::step_part`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PartStep {
    /// `sum m |v|^2` per node block of the own nodes, in block order.
    pub kinetic: Vec<f64>,
    /// On a sampled step, the elastic energy per node block of the own bars' first ends.
    pub elastic: Vec<f64>,
    /// The own bars' events, in bar order (whole lattice's bar indices).
    pub events: Vec<BarEvent>,
    /// Each event's bar state after the step, `(secant, eps_max)` (a catalogue of the events
    /// needs it).
    pub states: Vec<(f64, f64)>,
    /// Each event's place ([`Solver::event_place`], the catalogue's record of it), computed
    /// by the part that owns the bar (a run in parts; empty from [`Solver::step_part`]).
    pub places: Vec<EventPlace>,
    /// The constrained own nodes' force sums: the whole loading's constraint index and the sum.
    pub held: Vec<(u32, ForceSum)>,
    /// On a sampled step, the fracture energy of each damaged own bar, in bar order.
    pub fracture: Vec<f64>,
    /// Damaged and broken own bars.
    pub damaged: u64,
    pub broken: u64,
}

impl PartStep {
    /// Empties every list and zeroes the counts, keeping the lists' buffers.
    pub fn clear(&mut self) {
        let PartStep {
            kinetic,
            elastic,
            events,
            states,
            places,
            held,
            fracture,
            damaged,
            broken,
        } = self;
        kinetic.clear();
        elastic.clear();
        events.clear();
        states.clear();
        places.clear();
        held.clear();
        fracture.clear();
        (*damaged, *broken) = (0, 0);
    }

    /// The step as bytes (little-endian; floats by their bits), for a transport.
    pub fn encode(&self) -> Vec<u8> {
        let mut b = Vec::with_capacity(
            56 + 8 * (self.kinetic.len() + self.elastic.len() + self.fracture.len())
                + 61 * self.events.len()
                + 36 * self.held.len(),
        );
        for n in [
            self.kinetic.len(),
            self.elastic.len(),
            self.events.len(),
            self.held.len(),
            self.fracture.len(),
            self.places.len(),
        ] {
            b.extend_from_slice(&(n as u64).to_le_bytes());
        }
        b.extend_from_slice(&self.damaged.to_le_bytes());
        b.extend_from_slice(&self.broken.to_le_bytes());
        for v in self.kinetic.iter().chain(&self.elastic) {
            b.extend_from_slice(&v.to_bits().to_le_bytes());
        }
        for (e, st) in self.events.iter().zip(&self.states) {
            b.extend_from_slice(&e.bar.to_le_bytes());
            b.push(match e.kind {
                BarEventKind::Peak => 0,
                BarEventKind::Break => 1,
            });
            b.extend_from_slice(&st.0.to_bits().to_le_bytes());
            b.extend_from_slice(&st.1.to_bits().to_le_bytes());
        }
        for (k, f) in &self.held {
            b.extend_from_slice(&k.to_le_bytes());
            for v in f {
                b.extend_from_slice(&v.to_bits().to_le_bytes());
            }
        }
        for v in &self.fracture {
            b.extend_from_slice(&v.to_bits().to_le_bytes());
        }
        for p in &self.places {
            for v in p.position.iter().chain([&p.dissipated, &p.released]) {
                b.extend_from_slice(&v.to_bits().to_le_bytes());
            }
        }
        b
    }

    /// A step from [`PartStep::encode`]'s bytes.
    pub fn decode(bytes: &[u8]) -> Result<PartStep, PartError> {
        let mut r = Reader { b: bytes, at: 0 };
        let mut n = [0usize; 6];
        for v in &mut n {
            *v = r.u64()? as usize;
        }
        let damaged = r.u64()?;
        let broken = r.u64()?;
        let mut s = PartStep {
            damaged,
            broken,
            ..PartStep::default()
        };
        s.kinetic = (0..n[0]).map(|_| r.f64()).collect::<Result<_, _>>()?;
        s.elastic = (0..n[1]).map(|_| r.f64()).collect::<Result<_, _>>()?;
        for _ in 0..n[2] {
            let bar = r.u32()?;
            let kind = match r.take(1)?[0] {
                0 => BarEventKind::Peak,
                1 => BarEventKind::Break,
                k => return Err(PartError::Damaged(format!("event kind {k}"))),
            };
            s.events.push(BarEvent { bar, kind });
            s.states.push((r.f64()?, r.f64()?));
        }
        for _ in 0..n[3] {
            let k = r.u32()?;
            let mut f = [0.0; 4];
            for v in &mut f {
                *v = r.f64()?;
            }
            s.held.push((k, f));
        }
        s.fracture = (0..n[4]).map(|_| r.f64()).collect::<Result<_, _>>()?;
        for _ in 0..n[5] {
            s.places.push(EventPlace {
                position: [r.f64()?, r.f64()?, r.f64()?],
                dissipated: r.f64()?,
                released: r.f64()?,
            });
        }
        if r.at != bytes.len() {
            return Err(PartError::Damaged(format!(
                "{} bytes left over of {}",
                bytes.len() - r.at,
                bytes.len()
            )));
        }
        Ok(s)
    }
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8], PartError> {
        let s = self
            .b
            .get(self.at..self.at + n)
            .ok_or_else(|| PartError::Damaged(format!("{} bytes end early", self.b.len())))?;
        self.at += n;
        Ok(s)
    }
    fn u64(&mut self) -> Result<u64, PartError> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
    fn u32(&mut self) -> Result<u32, PartError> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }
    fn f64(&mut self) -> Result<f64, PartError> {
        Ok(f64::from_bits(self.u64()?))
    }
}

/// The whole lattice's bookkeeping, the same in every part: the loading with its reaction
/// groups, and the running work and damping that [`Solver::step`] keeps.
#[derive(Clone, Debug)]
pub struct Assembly {
    loading: Loading,
    /// Per reaction group, its nodes' constraint indices.
    group_constraints: Vec<Vec<u32>>,
    held: Vec<ForceSum>,
    dt: f64,
    damping_factor: f64,
    work: f64,
    damping: f64,
    step: u64,
}

impl Assembly {
    /// For the whole lattice's loading, time step and damping factor `Df`.
    pub fn new(loading: Loading, dt: f64, damping_factor: f64) -> Assembly {
        let mut constraint_of = std::collections::HashMap::new();
        for (k, c) in loading.constraints.iter().enumerate() {
            constraint_of.insert(c.node, k as u32);
        }
        let group_constraints = loading
            .groups
            .iter()
            .map(|g| {
                g.iter()
                    .map(|i| constraint_of.get(i).copied().unwrap_or(u32::MAX))
                    .collect()
            })
            .collect();
        Assembly {
            held: vec![[0.0; 4]; loading.constraints.len()],
            loading,
            group_constraints,
            dt,
            damping_factor,
            work: 0.0,
            damping: 0.0,
            step: 0,
        }
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// `t_n = n dt`.
    pub fn time(&self) -> f64 {
        self.step as f64 * self.dt
    }

    /// The external work and the damping dissipation so far.
    pub fn work(&self) -> f64 {
        self.work
    }
    pub fn damping(&self) -> f64 {
        self.damping
    }

    /// Continues from a saved state: `step` steps taken, `work` and `damping` so far.
    pub fn continue_from(&mut self, step: u64, work: f64, damping: f64) {
        self.step = step;
        self.work = work;
        self.damping = damping;
    }

    /// The report of the step from `t_n` from the parts' steps in part order: the report of
    /// the whole lattice ([`Solver::step`] is this combine of a whole lattice's one part).
    pub fn combine(&mut self, parts: &[PartStep], sample: bool) -> StepReport {
        self.combine_on(parts, sample, None)
    }

    /// [`Assembly::combine`], the fracture energy's chunks summed on `team` (on rayon's
    /// threads without one); the same sums, chunk by chunk in order.
    pub(crate) fn combine_on(
        &mut self,
        parts: &[PartStep],
        sample: bool,
        team: Option<&crate::team::Team>,
    ) -> StepReport {
        let t = self.time();
        let mut kinetic2 = 0.0;
        let mut events = Vec::new();
        let mut sums = BarSums::default();
        for p in parts {
            events.extend_from_slice(&p.events);
            for &(k, f) in &p.held {
                self.held[k as usize] = f;
            }
            for k in &p.kinetic {
                kinetic2 += k;
            }
            if sample {
                for e in &p.elastic {
                    sums.elastic += e;
                }
            }
        }
        if sample {
            // `Solver::fracture_energy`: chunks of the damaged bars in bar order.
            // (One part's terms as they are: no copy of 8 bytes per damaged bar each step.)
            let terms: std::borrow::Cow<'_, [f64]> = match parts {
                [one] => std::borrow::Cow::Borrowed(&one.fracture),
                _ => parts
                    .iter()
                    .flat_map(|p| p.fracture.iter().copied())
                    .collect(),
            };
            let chunk_sum = |c: &[f64]| {
                let mut s = 0.0;
                for &v in c {
                    s += v;
                }
                s
            };
            let chunk_sums: Vec<f64> = match team {
                None => terms.par_chunks(DAMAGED_CHUNK).map(chunk_sum).collect(),
                Some(_) => {
                    let chunks: Vec<&[f64]> = terms.chunks(DAMAGED_CHUNK).collect();
                    let mut sums = vec![0.0; chunks.len()];
                    crate::team::for_each_mut(team, &mut sums, |t, s| *s = chunk_sum(chunks[t]));
                    sums
                }
            };
            for c in chunk_sums {
                sums.fracture += c;
            }
            sums.damaged = parts.iter().map(|p| p.damaged as usize).sum();
            sums.broken = parts.iter().map(|p| p.broken as usize).sum();
        }
        let newly_damaged = events
            .iter()
            .filter(|e| e.kind == BarEventKind::Peak)
            .count();
        let (reactions, dwork) = reactions_of(
            &self.loading,
            &self.held,
            |g, k| self.group_constraints[g][k],
            t,
            self.dt,
        );
        let report = StepReport {
            time: t,
            reactions,
            kinetic: 0.5 * kinetic2,
            work: self.work + 0.5 * dwork,
            damping: self.damping + 0.5 * self.damping_factor * self.dt * kinetic2,
            newly_damaged,
            events,
            bars: sample.then_some(sums),
        };
        self.work += dwork;
        self.damping += self.damping_factor * self.dt * kinetic2;
        self.step += 1;
        report
    }
}

/// Which halo positions a part receives from which part, and which of its own it sends:
/// `(peer, from, to)` in the whole lattice's node indices, peers in increasing order.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct HaloPlan {
    pub receive: Vec<(usize, usize, usize)>,
    pub send: Vec<(usize, usize, usize)>,
}

impl HaloPlan {
    /// Part `k`'s plan among `parts` (every part's [`Part`], in order).
    pub fn of(parts: &[Part], k: usize) -> HaloPlan {
        let me = &parts[k];
        let overlap = |a: (usize, usize), b: (usize, usize)| {
            let (lo, hi) = (a.0.max(b.0), a.1.min(b.1));
            (lo < hi).then_some((lo, hi))
        };
        let mut plan = HaloPlan::default();
        for (q, other) in parts.iter().enumerate() {
            if q == k {
                continue;
            }
            for want in [(me.base, me.lo), (me.hi, me.end)] {
                if let Some((lo, hi)) = overlap(want, (other.lo, other.hi)) {
                    plan.receive.push((q, lo, hi));
                }
            }
            for theirs in [(other.base, other.lo), (other.hi, other.end)] {
                if let Some((lo, hi)) = overlap(theirs, (me.lo, me.hi)) {
                    plan.send.push((q, lo, hi));
                }
            }
        }
        plan
    }
}

impl HaloPlan {
    /// Each received range as `(peer, values)`: three coordinates per node, for
    /// [`Transport::exchange`].
    fn receive_counts(&self) -> Vec<(usize, usize)> {
        self.receive
            .iter()
            .map(|&(q, lo, hi)| (q, 3 * (hi - lo)))
            .collect()
    }
}

/// What [`Transport::exchange_during`] runs around the exchange: it hands the sends
/// (`(peer, values)`) to the function it is given as they become ready.
pub type HaloWork<'a> = dyn FnMut(&mut dyn FnMut(Vec<(usize, Vec<f64>)>)) + 'a;

/// How parts talk: every part calls the same methods in the same order.
pub trait Transport {
    /// This part's index and the number of parts.
    fn part(&self) -> (usize, usize);
    /// Sends each `(peer, values)` and returns, for each `(peer, count)` of `receive`, the
    /// `count` values that peer sent this part (in the order of `receive`).
    fn exchange(
        &mut self,
        send: Vec<(usize, Vec<f64>)>,
        receive: &[(usize, usize)],
    ) -> Vec<Vec<f64>>;
    /// [`Transport::exchange`] around `work`: the receives may be posted before it runs, and
    /// `work` hands the sends to `post` as soon as they are ready (a part's boundary
    /// positions, while it steps its interior), at most two per peer, in the order
    /// [`Transport::exchange`] would take them; then every message completes. The default
    /// sends once `work` is done.
    fn exchange_during(
        &mut self,
        receive: &[(usize, usize)],
        work: &mut HaloWork<'_>,
    ) -> Vec<Vec<f64>> {
        let mut sends = Vec::new();
        work(&mut |s| sends.extend(s));
        self.exchange(sends, receive)
    }
    /// The stepping starts (after the parts are made and agree): a transport that counts its
    /// traffic counts the stepping's from here.
    fn stepping_starts(&mut self) {}
    /// Every part's `mine`, in part order.
    fn all_gather(&mut self, mine: Vec<u8>) -> Vec<Vec<u8>>;
    /// Every part's `mine` in part order at part 0, `None` at the others.
    fn gather(&mut self, mine: Vec<u8>) -> Option<Vec<Vec<u8>>>;
    /// [`Transport::gather`] one part at a time: at part 0 `take(k, bytes)` is called with
    /// every part's `mine` in part order (a transport may receive each only when the one
    /// before is taken, so that part 0 never holds them all at once), and `true` returned;
    /// `false` at the others.
    fn gather_each(&mut self, mine: Vec<u8>, take: &mut dyn FnMut(usize, Vec<u8>)) -> bool {
        match self.gather(mine) {
            Some(all) => {
                for (k, b) in all.into_iter().enumerate() {
                    take(k, b);
                }
                true
            }
            None => false,
        }
    }
    /// Every part's byte, in part order ([`Transport::all_gather`] of one byte, which a
    /// transport may do in one call).
    fn all_gather_byte(&mut self, mine: u8) -> Vec<u8> {
        self.all_gather(vec![mine])
            .into_iter()
            .map(|b| b.first().copied().unwrap_or(0))
            .collect()
    }
}

impl<T: Transport + ?Sized> Transport for &mut T {
    fn part(&self) -> (usize, usize) {
        (**self).part()
    }
    fn exchange(
        &mut self,
        send: Vec<(usize, Vec<f64>)>,
        receive: &[(usize, usize)],
    ) -> Vec<Vec<f64>> {
        (**self).exchange(send, receive)
    }
    fn exchange_during(
        &mut self,
        receive: &[(usize, usize)],
        work: &mut HaloWork<'_>,
    ) -> Vec<Vec<f64>> {
        (**self).exchange_during(receive, work)
    }
    fn stepping_starts(&mut self) {
        (**self).stepping_starts()
    }
    fn all_gather(&mut self, mine: Vec<u8>) -> Vec<Vec<u8>> {
        (**self).all_gather(mine)
    }
    fn gather(&mut self, mine: Vec<u8>) -> Option<Vec<Vec<u8>>> {
        (**self).gather(mine)
    }
    fn gather_each(&mut self, mine: Vec<u8>, take: &mut dyn FnMut(usize, Vec<u8>)) -> bool {
        (**self).gather_each(mine, take)
    }
    fn all_gather_byte(&mut self, mine: u8) -> Vec<u8> {
        (**self).all_gather_byte(mine)
    }
}

/// One part of a lattice stepping with the others through a transport: its [`Stepping`]
/// reports are the whole lattice's, the same in every part.
pub struct Distributed<T: Transport> {
    /// The part's solver (its nodes numbered from [`Part::base`]).
    pub solver: Solver,
    /// Every part, in order; this one is `parts[index]`.
    pub parts: Vec<Part>,
    pub index: usize,
    plan: HaloPlan,
    assembly: Assembly,
    transport: T,
    /// The bar states after the last step of its report's events, in their order.
    event_states: Vec<(f64, f64)>,
    /// The places of the last step's report's events, in their order.
    event_places: Vec<EventPlace>,
}

impl<T: Transport> Distributed<T> {
    /// Part `index` of `model` split as `ranges` ([`split`]), with the whole loading, time step
    /// and transport. Every part must be given the same model, loading, time step and ranges.
    pub fn new(
        model: &Model,
        loading: &Loading,
        dt: f64,
        ranges: &[(usize, usize)],
        index: usize,
        transport: T,
    ) -> Result<Distributed<T>, PartError> {
        let &(lo, hi) = ranges.get(index).ok_or(PartError::NoParts)?;
        let (m, p) = part_of(model, loading, index, lo, hi);
        Self::from_part(m, p, loading, dt, transport)
    }

    /// A part from its own model and place in the whole (`part_of`'s, or one made from its
    /// own slabs of the lattice, `Body::part_lattice`), with the whole loading and time step.
    /// Every part calls it (or [`Distributed::new`]) at once: the parts' extents are
    /// exchanged, and a part that cannot make its solver makes every part return an error
    /// (none waits for it).
    pub fn from_part(
        model: Model,
        part: Part,
        loading: &Loading,
        dt: f64,
        mut transport: T,
    ) -> Result<Distributed<T>, PartError> {
        let (index, count) = transport.part();
        let damping = model.damping;
        let solver = if part.index == index {
            part.solver(model, part.loading(loading), dt)
        } else {
            Err(PartError::NoParts)
        };
        // An empty extent says that this part cannot go on.
        let mine = solver.as_ref().map_or(Vec::new(), |_| part.encode_extent());
        let extents = transport.all_gather(mine);
        let solver = solver?;
        let mut parts = Vec::with_capacity(count);
        for (k, b) in extents.iter().enumerate() {
            if b.is_empty() {
                return Err(PartError::Peer(k));
            }
            let p = Part::decode_extent(b)?;
            if p.index != k {
                return Err(PartError::Damaged(format!(
                    "part {k} says it is part {}",
                    p.index
                )));
            }
            parts.push(p);
        }
        parts[index] = part;
        let plan = HaloPlan::of(&parts, index);
        // The nodes the other parts' halos hold are stepped first, so that their positions
        // travel while the interior is stepped.
        let base = parts[index].base;
        let mut solver = solver;
        let early: Vec<(usize, usize)> = plan
            .send
            .iter()
            .map(|&(_, lo, hi)| (lo - base, hi - base))
            .collect();
        solver.set_early_nodes(&early);
        Ok(Distributed {
            solver,
            plan,
            parts,
            index,
            assembly: Assembly::new(loading.clone(), dt, damping),
            transport,
            event_states: Vec::new(),
            event_places: Vec::new(),
        })
    }

    /// The part's solver, its place in the whole and the transport, at once.
    pub fn solver_part_transport(&mut self) -> (&Solver, &Part, &mut T) {
        (&self.solver, &self.parts[self.index], &mut self.transport)
    }

    /// The transport.
    pub fn transport(&mut self) -> &mut T {
        &mut self.transport
    }

    /// The transport, the part dropped.
    pub fn into_transport(self) -> T {
        self.transport
    }

    /// The part's step with the halo exchange around it: the own positions the other
    /// parts' halos hold are sent as soon as they are stepped (the early nodes,
    /// [`Solver::set_early_nodes`]), while the interior is stepped; then this part's halo is
    /// received.
    fn step_exchanging(&mut self, sample: bool) -> PartStep {
        let base = self.parts[self.index].base;
        let receive = self.plan.receive_counts();
        let (solver, send) = (&mut self.solver, &self.plan.send);
        let mut mine = None;
        let got = self.transport.exchange_during(&receive, &mut |post| {
            let mut posted = false;
            let step = solver.step_part_with(sample, &mut |e| {
                let ready: Option<Vec<(usize, Vec<f64>)>> = send
                    .iter()
                    .map(|&(q, lo, hi)| e.positions(lo - base, hi - base).map(|x| (q, x)))
                    .collect();
                if let Some(ready) = ready {
                    post(ready);
                    posted = true;
                }
            });
            if !posted {
                // No early nodes (nothing to send, or a part too small to have an interior
                // apart from them): the new positions after the step.
                let x = solver.positions();
                post(
                    send.iter()
                        .map(|&(q, lo, hi)| (q, x[lo - base..hi - base].as_flattened().to_vec()))
                        .collect(),
                );
            }
            mine = Some(step);
        });
        for (&(_, lo, hi), v) in self.plan.receive.iter().zip(got) {
            if let Some(h) = self.solver.halo_positions_mut(lo - base, hi - base) {
                for (x, c) in h.iter_mut().zip(v.chunks_exact(3)) {
                    *x = [c[0], c[1], c[2]];
                }
            }
        }
        mine.expect("a transport's exchange_during runs its work once")
    }

    /// The velocities of the part's nodes `lo..end` (its own, then the halo above them, which
    /// the parts that own those nodes send: a part's solver does not step its halo's), for
    /// a piece of the state with every bar's two ends. Every part calls it at once.
    pub fn piece_velocities(&mut self) -> Vec<[f64; 3]> {
        let p = &self.parts[self.index];
        let (base, lo, end) = (p.base, p.lo, p.end);
        let v = self.solver.velocities();
        let send = self
            .plan
            .send
            .iter()
            .map(|&(q, a, b)| (q, v[a - base..b - base].as_flattened().to_vec()))
            .collect();
        let got = self.transport.exchange(send, &self.plan.receive_counts());
        let mut out = v[lo - base..end - base].to_vec();
        for (&(_, a, b), values) in self.plan.receive.iter().zip(got) {
            if a < lo {
                continue;
            }
            for (x, c) in out[a - lo..b - lo].iter_mut().zip(values.chunks_exact(3)) {
                *x = [c[0], c[1], c[2]];
            }
        }
        out
    }

    /// One step: the part's, the halo exchanged, the report combined from every part's.
    pub fn try_step(&mut self, sample: bool) -> Result<StepReport, PartError> {
        let mut mine = self.step_exchanging(sample);
        // The own events' places, from the own bars' constants and states.
        let base = self.solver.bar_base();
        mine.places = mine
            .events
            .iter()
            .map(|e| {
                let b = (e.bar as usize).wrapping_sub(base);
                self.solver.event_place(b, e.kind)
            })
            .collect();
        let all = self.transport.all_gather(mine.encode());
        let steps = all
            .iter()
            .map(|b| PartStep::decode(b))
            .collect::<Result<Vec<_>, _>>()?;
        self.event_states.clear();
        self.event_places.clear();
        for s in &steps {
            self.event_states.extend_from_slice(&s.states);
            self.event_places.extend_from_slice(&s.places);
        }
        Ok(self.assembly.combine(&steps, sample))
    }

    /// The bar state `(secant, eps_max)` after the last step of each of its report's events,
    /// in the report's order.
    pub fn event_states(&self) -> &[(f64, f64)] {
        &self.event_states
    }

    /// The place of each of the last step's report's events ([`Solver::event_place`], from the
    /// part that owns its bar), in the report's order.
    pub fn event_places(&self) -> &[EventPlace] {
        &self.event_places
    }
}

/// A whole lattice's state gathered from its parts ([`Distributed::gather_state`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Gathered {
    /// What [`Solver::state`] of the whole would give.
    pub state: SolverState,
    /// What [`Solver::previous_positions`] of the whole would give.
    pub previous: Vec<[f64; 3]>,
}

impl<T: Transport> Distributed<T> {
    /// The whole lattice's state, gathered at part 0 from every part's own nodes and bars
    /// (`None` at the other parts; every part must call it at the same step): the state of
    /// [`Solver::state`] and the positions of [`Solver::previous_positions`].
    pub fn gather_state(&mut self) -> Result<Option<Gathered>, PartError> {
        let b = self.own_bytes();
        let Some(all) = self.transport.gather(b) else {
            return Ok(None);
        };
        let nn = self.parts.last().map_or(0, |p| p.hi);
        let nb = self.parts.last().map_or(0, |p| p.bar_hi);
        let mut state = SolverState {
            step: self.assembly.steps(),
            x: vec![[0.0; 3]; nn],
            v: vec![[0.0; 3]; nn],
            secant: vec![0.0; nb],
            eps_max: vec![0.0; nb],
            work: self.assembly.work,
            damping: self.assembly.damping,
        };
        let mut previous = vec![[0.0; 3]; nn];
        for (p, bytes) in self.parts.iter().zip(&all) {
            let (nodes, bars) = (p.lo..p.hi, p.bar_lo..p.bar_hi);
            write_share(
                p,
                bytes,
                ShareMut {
                    x: &mut state.x[nodes.clone()],
                    v: &mut state.v[nodes.clone()],
                    previous: &mut previous[nodes],
                    secant: &mut state.secant[bars.clone()],
                    eps_max: &mut state.eps_max[bars],
                },
            )?;
        }
        Ok(Some(Gathered { state, previous }))
    }

    /// This part's own share of the whole lattice's state: its own nodes' positions and
    /// velocities (`lo..hi`) and its own bars' states (`bar_lo..bar_hi`), with the step and
    /// the whole's work and damping, as a [`SolverState`] over those ranges. The parts' shares
    /// in part order are the whole's state ([`Solver::state`]): what a checkpoint of a run in
    /// parts saves, a file per part.
    pub fn own_state(&self) -> SolverState {
        let p = &self.parts[self.index];
        let s = &self.solver;
        let nodes = p.lo - p.base..p.hi - p.base;
        let bars = p.halo_bars..s.model().bar_count();
        let (secant, eps_max) = bars
            .map(|k| {
                let st = s.bar_state(k);
                (st.secant, st.eps_max)
            })
            .unzip();
        SolverState {
            step: self.assembly.steps(),
            x: s.positions()[nodes.clone()].to_vec(),
            v: s.velocities()[nodes].to_vec(),
            secant,
            eps_max,
            work: self.assembly.work,
            damping: self.assembly.damping,
        }
    }

    /// [`Distributed::gather_state`] straight into `whole` (part 0's solver of the whole
    /// lattice, `None` at the other parts): each part's nodes and bars are written into it
    /// as they arrive, so that part 0 holds one part's bytes at a time beside it. Every part
    /// must call it at the same step.
    pub fn gather_into(&mut self, whole: Option<&mut Solver>) -> Result<(), PartError> {
        let b = self.own_bytes();
        let (step, work, damping) = (
            self.assembly.steps(),
            self.assembly.work,
            self.assembly.damping,
        );
        let parts = &self.parts;
        let mut err = None;
        let mut whole = whole;
        self.transport.gather_each(b, &mut |k, bytes| {
            let (Some(w), Some(p)) = (whole.as_deref_mut(), parts.get(k)) else {
                return;
            };
            if let Err(e) = write_share(p, &bytes, w.share_mut(p.lo..p.hi, p.bar_lo..p.bar_hi)) {
                err.get_or_insert(e);
            }
        });
        if let Some(e) = err {
            return Err(e);
        }
        if let Some(w) = whole {
            w.share_restored(step, work, damping);
        }
        Ok(())
    }

    /// This part's own nodes' positions, velocities and last positions and its own bars'
    /// states, as the bytes [`Distributed::gather_state`] sends.
    fn own_bytes(&self) -> Vec<u8> {
        let p = &self.parts[self.index];
        let s = &self.solver;
        let (nodes, bars) = (
            p.lo - p.base..p.hi - p.base,
            p.halo_bars..s.model().bar_count(),
        );
        let mut b = Vec::with_capacity(72 * nodes.len() + 16 * bars.len());
        let put = |b: &mut Vec<u8>, v: f64| b.extend_from_slice(&v.to_bits().to_le_bytes());
        for x in [s.positions(), s.velocities(), s.previous_positions()] {
            for c in x[nodes.clone()].iter().flatten() {
                put(&mut b, *c);
            }
        }
        for k in bars {
            let st = s.bar_state(k);
            put(&mut b, st.secant);
            put(&mut b, st.eps_max);
        }
        b
    }

    /// Continues from this part's share of a saved state: the positions and velocities of the
    /// part model's nodes (`base..end`) and the states of its bars (halo bars, then own), with
    /// the step and the whole's work and damping.
    pub fn restore_own(&mut self, s: SolverState) -> Result<(), PartError> {
        let (step, work, damping) = (s.step, s.work, s.damping);
        self.solver.restore(SolverState {
            work: 0.0,
            damping: 0.0,
            ..s
        })?;
        self.assembly.continue_from(step, work, damping);
        Ok(())
    }

    /// Continues from a whole lattice's state ([`Solver::state`], a checkpoint's): this part
    /// takes its nodes' and bars' share, halo included.
    pub fn restore(&mut self, s: &SolverState) -> Result<(), PartError> {
        let p = &self.parts[self.index];
        let nn = self.parts.last().map_or(0, |p| p.hi);
        let nb = self.parts.last().map_or(0, |p| p.bar_hi);
        if s.x.len() != nn || s.v.len() != nn || s.secant.len() != nb || s.eps_max.len() != nb {
            return Err(PartError::Solver(SolverError::BadLoading(format!(
                "the saved state has {} nodes and {} bars, the lattice {nn} and {nb}",
                s.x.len(),
                s.secant.len()
            ))));
        }
        let bars = p
            .halo_ids
            .iter()
            .map(|&b| b as usize)
            .chain(p.bar_lo..p.bar_hi);
        let (secant, eps_max) = bars.map(|b| (s.secant[b], s.eps_max[b])).unzip();
        self.solver.restore(SolverState {
            step: s.step,
            x: s.x[p.base..p.end].to_vec(),
            v: s.v[p.base..p.end].to_vec(),
            secant,
            eps_max,
            work: 0.0,
            damping: 0.0,
        })?;
        self.assembly.continue_from(s.step, s.work, s.damping);
        Ok(())
    }
}

/// Part `p`'s own nodes and bars from the bytes it sent (`Distributed::own_bytes`: positions,
/// velocities, last positions, then per bar secant and largest strain) into `sh`.
fn write_share(p: &Part, bytes: &[u8], sh: ShareMut<'_>) -> Result<(), PartError> {
    let (n, m) = (p.hi - p.lo, p.bar_hi - p.bar_lo);
    if bytes.len() != 8 * (9 * n + 2 * m) {
        return Err(PartError::Damaged(format!(
            "part {}'s state is {} bytes, not {} for {n} nodes and {m} bars",
            p.index,
            bytes.len(),
            8 * (9 * n + 2 * m)
        )));
    }
    let mut v = bytes
        .chunks_exact(8)
        .map(|c| f64::from_bits(u64::from_le_bytes(c.try_into().unwrap_or([0; 8]))));
    for x in [sh.x, sh.v, sh.previous] {
        for c in x.iter_mut().flatten() {
            *c = v.next().unwrap_or(f64::NAN);
        }
    }
    for (se, em) in sh.secant.iter_mut().zip(sh.eps_max.iter_mut()) {
        *se = v.next().unwrap_or(f64::NAN);
        *em = v.next().unwrap_or(f64::NAN);
    }
    Ok(())
}

/// Where part `index` (own nodes `lo..hi`) lies, without building its model (its
/// [`Part::halo_ids`] left empty).
pub fn extent(model: &Model, loading: &Loading, index: usize, lo: usize, hi: usize) -> Part {
    let ends = &model.ends;
    let bar_lo = ends.partition_point(|e| (e[0] as usize) < lo);
    let bar_hi = ends.partition_point(|e| (e[0] as usize) < hi);
    let (base, halo_bars) = ends[..bar_lo]
        .par_iter()
        .filter(|e| (lo..hi).contains(&(e[1] as usize)))
        .map(|e| (e[0] as usize, 1usize))
        .reduce(|| (lo, 0), |a, b| (a.0.min(b.0), a.1 + b.1));
    let end = ends[bar_lo..bar_hi]
        .iter()
        .map(|e| e[1] as usize + 1)
        .max()
        .unwrap_or(hi)
        .max(hi);
    Part {
        index,
        base,
        lo,
        hi,
        end,
        halo_bars,
        bar_lo,
        bar_hi,
        constraints: constraints_in(loading, lo, hi),
        halo_ids: Vec::new(),
    }
}

/// The whole lattice's time-step bounds, computed by part `part` of it (its model from
/// [`part_of`] or `Body::part_lattice`, every part's own nodes in `ranges`) with the others:
/// every part calls it at once and gets the whole lattice's
/// `timestep::bar_space_and_gershgorin` (`iterations` given) or `(g, g)` with `g` its
/// `timestep::gershgorin`, bit for bit, without any part holding the whole lattice.
///
/// Each part sums the rows of its own nodes (it holds every bar at them: its own and its
/// halo bars); a bar's first-end row goes to the part that owns its second end, which
/// computes the bar's `(|G| u)_a` and sends it back, and every maximum is taken over the
/// parts (`docs/model.md` §5, "The bar-space bound in parts"). A part whose model cannot be
/// bounded this way (bars not grouped by their first end) makes every part return an error.
pub fn bounds_in_parts<T: Transport>(
    model: &Model,
    part: &Part,
    ranges: &[(usize, usize)],
    iterations: Option<usize>,
    transport: &mut T,
) -> Result<(f64, f64), PartError> {
    let ok = crate::timestep::spreadable(model)
        && ranges.get(part.index) == Some(&(part.lo, part.hi))
        && part.halo_bars <= model.bar_count();
    let all = transport.all_gather_byte(u8::from(ok));
    if let Some(k) = all.iter().position(|&b| b != 1) {
        return Err(if k == part.index {
            PartError::Damaged(format!(
                "part {k}'s model does not fit its place in the split (bars not grouped by their first end, or other nodes)"
            ))
        } else {
            PartError::Peer(k)
        });
    }
    let mut spread = BoundSpread::new(model, part, ranges, transport);
    Ok(crate::timestep::bounds_spread(
        model,
        iterations,
        &mut spread,
    ))
}

/// [`bounds_in_parts`]'s side of `timestep::Spread`: which bars' values go where.
struct BoundSpread<'t, T: Transport> {
    nodes: (usize, usize),
    /// Own bars whose second end another part owns: `(that part, its bars in order)`.
    crossing: Vec<(usize, Vec<usize>)>,
    /// Halo bars: `(the part that owns their first end, its bars in order)`.
    halo: Vec<(usize, Vec<usize>)>,
    transport: &'t mut T,
}

impl<'t, T: Transport> BoundSpread<'t, T> {
    fn new(model: &Model, part: &Part, ranges: &[(usize, usize)], transport: &'t mut T) -> Self {
        let owner = |node: usize| ranges.partition_point(|&(_, hi)| hi <= node);
        let mut crossing = std::collections::BTreeMap::<usize, Vec<usize>>::new();
        let mut halo = std::collections::BTreeMap::<usize, Vec<usize>>::new();
        for (b, e) in model.ends.iter().enumerate() {
            let (i, j) = (e[0] as usize + part.base, e[1] as usize + part.base);
            if b < part.halo_bars {
                halo.entry(owner(i)).or_default().push(b);
            } else if !(part.lo..part.hi).contains(&j) {
                crossing.entry(owner(j)).or_default().push(b);
            }
        }
        BoundSpread {
            nodes: (part.lo - part.base, part.hi - part.base),
            crossing: crossing.into_iter().collect(),
            halo: halo.into_iter().collect(),
            transport,
        }
    }

    /// Sends `w` of the bars of `out` to their parts and sets those of `into` from theirs.
    /// The values go as the f64 of their bits (exact).
    fn send(
        transport: &mut T,
        w: &[std::sync::atomic::AtomicU32],
        out: &[(usize, Vec<usize>)],
        into: &[(usize, Vec<usize>)],
    ) {
        use std::sync::atomic::Ordering::Relaxed;
        let send = out
            .iter()
            .map(|(q, bars)| {
                (
                    *q,
                    bars.iter()
                        .map(|&b| f64::from(w[b].load(Relaxed)))
                        .collect(),
                )
            })
            .collect();
        let receive: Vec<(usize, usize)> = into.iter().map(|(p, b)| (*p, b.len())).collect();
        let got = transport.exchange(send, &receive);
        for ((_, bars), values) in into.iter().zip(&got) {
            for (&b, &v) in bars.iter().zip(values) {
                w[b].store(v as u32, Relaxed);
            }
        }
    }
}

impl<T: Transport> crate::timestep::Spread for BoundSpread<'_, T> {
    fn nodes(&self) -> (usize, usize) {
        self.nodes
    }
    fn max(&mut self, v: Vec<f64>) -> Vec<f64> {
        let mine: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        let mut out = v;
        for b in self.transport.all_gather(mine) {
            for (o, c) in out.iter_mut().zip(b.chunks_exact(8)) {
                let x = f64::from_le_bytes(c.try_into().unwrap_or([0; 8]));
                *o = o.max(x);
            }
        }
        out
    }
    fn forward(&mut self, w: &[std::sync::atomic::AtomicU32]) {
        Self::send(self.transport, w, &self.crossing, &self.halo);
    }
    fn backward(&mut self, w: &[std::sync::atomic::AtomicU32]) {
        Self::send(self.transport, w, &self.halo, &self.crossing);
    }
}

/// The indices of `loading`'s constraints on the nodes `lo..hi`.
pub fn constraints_in(loading: &Loading, lo: usize, hi: usize) -> Vec<u32> {
    (0..loading.constraints.len() as u32)
        .filter(|&k| (lo..hi).contains(&(loading.constraints[k as usize].node as usize)))
        .collect()
}

impl<T: Transport> Stepping for Distributed<T> {
    fn step(&mut self, sample: bool) -> StepReport {
        match self.try_step(sample) {
            Ok(r) => r,
            // Only a transport that damages the bytes gets here; the report is then NaN, which
            // the run loop takes as a numerical failure and ends the run.
            Err(_) => StepReport {
                time: self.assembly.time(),
                kinetic: f64::NAN,
                reactions: vec![[f64::NAN; 3]; self.assembly.loading.groups.len()],
                ..StepReport::default()
            },
        }
    }
    fn steps(&self) -> u64 {
        self.assembly.steps()
    }
    fn time(&self) -> f64 {
        self.assembly.time()
    }
    fn column_values(&mut self, test: &Experiment, report: &StepReport) -> Vec<f64> {
        // Every part sends the positions of the gauges' nodes it owns; each then reads the
        // gauges as a whole lattice would (the same sums in the same order).
        let p = &self.parts[self.index];
        let (x, x0) = (
            self.solver.previous_positions(),
            &self.solver.model().positions,
        );
        let mut b = Vec::new();
        for i in test.gauge_nodes() {
            let i = i as usize;
            if (p.lo..p.hi).contains(&i) {
                b.extend_from_slice(&(i as u32).to_le_bytes());
                for c in x[i - p.base].iter().chain(&x0[i - p.base]) {
                    b.extend_from_slice(&c.to_bits().to_le_bytes());
                }
            }
        }
        let mut at = std::collections::HashMap::new();
        for bytes in self.transport.all_gather(b) {
            for r in bytes.chunks_exact(52) {
                let f = |k: usize| {
                    f64::from_bits(u64::from_le_bytes(
                        r[4 + 8 * k..12 + 8 * k].try_into().unwrap(),
                    ))
                };
                let i = u32::from_le_bytes(r[..4].try_into().unwrap());
                at.insert(i, ([f(0), f(1), f(2)], [f(3), f(4), f(5)]));
            }
        }
        let nan = ([f64::NAN; 3], [f64::NAN; 3]);
        test.column_values_with(report, |i| at.get(&i).copied().unwrap_or(nan))
    }
}

/// A [`Transport`] between parts on threads of one process: a channel for each ordered pair
/// of parts ([`channels`]). For tests, and for running a lattice in parts without MPI.
pub struct Channels {
    me: usize,
    to: Vec<Option<Sender<Vec<u8>>>>,
    from: Vec<Option<Receiver<Vec<u8>>>>,
}

/// The transports of `n` parts, part `k`'s at index `k`: each to be moved to its own thread.
pub fn channels(n: usize) -> Vec<Channels> {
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

impl Channels {
    fn send_halo(&self, send: Vec<(usize, Vec<f64>)>) {
        for (q, v) in send {
            let bytes = v.iter().flat_map(|x| x.to_le_bytes()).collect();
            self.to[q]
                .as_ref()
                .expect("a channel to every other part")
                .send(bytes)
                .expect("every part takes the same steps: a part ended early");
        }
    }
}

impl Transport for Channels {
    /// The sends go as `work` posts them (a channel does not wait for its receiver).
    fn exchange_during(
        &mut self,
        receive: &[(usize, usize)],
        work: &mut HaloWork<'_>,
    ) -> Vec<Vec<f64>> {
        work(&mut |s| self.send_halo(s));
        self.exchange(Vec::new(), receive)
    }

    fn part(&self) -> (usize, usize) {
        (self.me, self.to.len())
    }

    fn exchange(
        &mut self,
        send: Vec<(usize, Vec<f64>)>,
        receive: &[(usize, usize)],
    ) -> Vec<Vec<f64>> {
        self.send_halo(send);
        receive
            .iter()
            .map(|&(q, n)| {
                let b = self.from[q]
                    .as_ref()
                    .expect("a channel to every other part")
                    .recv()
                    .expect("every part takes the same steps: a part ended early");
                assert_eq!(b.len(), 8 * n, "halo values from part {q}");
                b.chunks_exact(8)
                    .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
                    .collect()
            })
            .collect()
    }

    fn all_gather(&mut self, mine: Vec<u8>) -> Vec<Vec<u8>> {
        for (q, s) in self.to.iter().enumerate() {
            if q != self.me {
                s.as_ref()
                    .expect("a channel to every other part")
                    .send(mine.clone())
                    .expect("every part takes the same steps: a part ended early");
            }
        }
        (0..self.to.len())
            .map(|q| {
                if q == self.me {
                    mine.clone()
                } else {
                    self.from[q]
                        .as_ref()
                        .expect("a channel to every other part")
                        .recv()
                        .expect("every part takes the same steps: a part ended early")
                }
            })
            .collect()
    }

    fn gather(&mut self, mine: Vec<u8>) -> Option<Vec<Vec<u8>>> {
        if self.me != 0 {
            self.to[0]
                .as_ref()
                .expect("a channel to every other part")
                .send(mine)
                .expect("every part takes the same steps: a part ended early");
            return None;
        }
        let mut all = vec![mine];
        for q in 1..self.to.len() {
            all.push(
                self.from[q]
                    .as_ref()
                    .expect("a channel to every other part")
                    .recv()
                    .expect("every part takes the same steps: a part ended early"),
            );
        }
        Some(all)
    }
}
