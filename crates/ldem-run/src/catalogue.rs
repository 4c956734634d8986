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
use ldem_core::solver::{BarEvent, BarEventKind, EventPlace};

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

/// The record of `event` in the step `step` from time `time`, at its place `place`
/// ([`ldem_core::solver::Solver::event_place`], from the solver after that step).
pub fn record(step: u64, time: f64, event: BarEvent, place: EventPlace) -> BarRecord {
    BarRecord {
        step,
        time,
        kind: event.kind,
        bar: event.bar,
        position: place.position,
        dissipated: place.dissipated,
        released: place.released,
    }
}

/// The records of one step's events, in bar order.
pub fn records<'a>(events: &'a BarEvents<'a>) -> impl Iterator<Item = BarRecord> + 'a {
    events
        .events
        .iter()
        .zip(events.places)
        .map(|(&e, &p)| record(events.step, events.time, e, p))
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
