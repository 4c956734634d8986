//! The paper's test (its section 5 and Fig. 2): a prism pulled in tension by prescribed
//! displacement of its end faces, the nominal stress-strain curve, energies, and the response
//! measures of its Table 5 (model reference §8).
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
