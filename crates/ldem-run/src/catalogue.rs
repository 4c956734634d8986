//! The catalogue of bar events: every bar that reaches its peak strain (softening begins) and
//! every bar that breaks, with the step, the time, where the bar is and the energies it
//! stands for (`docs/model.md` §11).
//!
//! - `dissipated`: the energy the bar has dissipated by fracture when the event is recorded,
//!   `law::dissipated` of its state after the step, the same function as the run's fracture
//!   energy. At a break it is the bar's whole fracture energy (`Gf A_f` of its law), so the
//!   break records of a run plus the partial dissipation of the bars still softening at its
//!   end sum to the run's fracture energy.
//! - `released`: the elastic energy a break releases, the energy `EA eps_p^2 l0 / 2` the bar
//!   held at its peak, given back as its force falls to zero; 0 for a peak record.
//! - The position is the bar's midpoint in the reference configuration (the displacements
//!   of a quasi-brittle specimen before failure are a fraction of a module).

use crate::run::{BarEvents, Observer};
use ldem_core::law;
use ldem_core::solver::{BarEvent, BarEventKind, Solver};

/// One bar event.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BarRecord {
    /// The step during which it happened (from `t_n` to `t_n + dt`).
    pub step: u64,
    /// `t_n` \[s\].
    pub time: f64,
    pub kind: BarEventKind,
    /// The bar's index in the model (as in `final.vtu`'s cells).
    pub bar: u32,
    /// The bar's midpoint in the reference configuration \[m\].
    pub position: [f64; 3],
    /// Energy dissipated by the bar so far \[J\].
    pub dissipated: f64,
    /// Elastic energy released by a break \[J\] (0 for a peak).
    pub released: f64,
}

/// The record of `event` in the step `step` from time `time`, from the solver after that
/// step.
pub fn record(step: u64, time: f64, event: BarEvent, solver: &Solver) -> BarRecord {
    let m = solver.model();
    let b = event.bar as usize;
    let p = m.params(b);
    let [i, j] = m.ends[b];
    let (xi, xj) = (m.positions[i as usize], m.positions[j as usize]);
    let l0 = m.l0(b);
    BarRecord {
        step,
        time,
        kind: event.kind,
        bar: event.bar,
        position: [
            0.5 * (xi[0] + xj[0]),
            0.5 * (xi[1] + xj[1]),
            0.5 * (xi[2] + xj[2]),
        ],
        dissipated: law::dissipated(&p, &solver.bar_state(b), l0),
        released: match event.kind {
            BarEventKind::Peak => 0.0,
            BarEventKind::Break => law::elastic(p.ea * p.eps_p, p.eps_p, l0),
        },
    }
}

/// The records of one step's events, in bar order.
pub fn records<'a>(events: &'a BarEvents<'a>) -> impl Iterator<Item = BarRecord> + 'a {
    events
        .events
        .iter()
        .map(|&e| record(events.step, events.time, e, events.solver))
}

/// An observer that keeps the whole catalogue in memory (a run directory streams it to
/// `events.csv` instead).
#[derive(Clone, Debug, Default)]
pub struct Catalogue {
    pub records: Vec<BarRecord>,
}

impl Observer for Catalogue {
    fn bar_events(&mut self, events: &BarEvents<'_>) {
        self.records.extend(records(events));
    }
}
