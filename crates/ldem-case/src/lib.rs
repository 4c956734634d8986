//! Cases of the lattice discrete element method: the case schema with its defaults and
//! `--set` overrides, its validation, the specimen it describes (body and test), and the one
//! preparation of a run (lattice, random fields, perturbed coordinates, kr clipping, time step
//! and history sampling) that every caller uses.
//!
//! ```
//! use ldem_case::{Case, prepare};
//! // The default case on a small lattice.
//! let case = Case::default_with(&["geometry.modules=[10,2,2]".into()]).unwrap();
//! let p = prepare(&case).unwrap();
//! assert_eq!(p.lattice.bar_count(), p.model.bar_count());
//! assert!(p.dt > 0.0 && p.dt < 2.0 / p.omega_bound);
//! ```

pub mod case;
pub mod error;
pub mod npy;
pub mod preparation;
pub mod specimen;

pub use case::{Case, DEFAULT_CASE};
pub use error::Error;
pub use preparation::{
    Prepared, PreparedPart, TimeStep, load_case, memory_estimate, prepare, prepare_part,
    resolve_seed, sampling, seed_of, time_step_in_parts,
};
