//! The lattice discrete element method (LDEM) of Riera, Rocha and Iturrioz: a body as a cubic
//! lattice of truss bars with a bilinear softening law, integrated explicitly in time.
//!
//! This crate holds the model and the solver and does no I/O. It works on a list of nodes and
//! bars ([`lattice::Lattice`], [`model::Model`]); [`lattice::BoxSpec`] is one generator of such
//! lists. Formulas cite the sections of `docs/model.md` (the model, formula by formula, with
//! its sources and the choices where published versions differ).
//!
//! A prism of the paper's material 1 pulled apart to failure:
//!
//! ```
//! use ldem_core::experiment::{self, Experiment, Lateral, Sampling, StopReason, StopRule};
//! use ldem_core::lattice::BoxSpec;
//! use ldem_core::material::{FractureArea, Material, PeakStrain};
//! use ldem_core::model::{BarFields, Model};
//! use ldem_core::{solver::Solver, timestep};
//!
//! let material = Material {
//!     young_modulus: 2e11,
//!     density: 1e3,
//!     poisson_ratio: 0.25,
//!     fracture_energy: 1e2,
//!     failure_factor: 5.0,
//!     damping: 10.0,
//!     peak_strain: PeakStrain::Classic,
//!     fracture_area: FractureArea::Balanced,
//! };
//! let lattice = BoxSpec { modules: [10, 2, 2], module_size: 0.02 }.generate();
//! let test = Experiment::tension(&lattice, None, 10.0, 0.0, Lateral::Free).unwrap();
//! let model = Model::new(&lattice, &material, &BarFields::default());
//! let dt = 0.9 * 2.0 / timestep::gershgorin(&model);
//! let mut solver = Solver::new(model, test.loading.clone(), dt).unwrap();
//! let stop = StopRule { end_time: None, end_strain: None, at_failure: true, failure_fraction: 0.01 };
//! let sampling = Sampling { every: 10, max_rows: 1000 };
//! let (r, reason) = experiment::run(&mut solver, &test, &stop, sampling, |_| true, |_| {})
//!     .unwrap();
//! assert_eq!(reason, StopReason::Failed);
//! // The peak stress lies near E eps_p (the lattice's strength is of that order).
//! let e_eps_p = material.young_modulus * material.eps_p();
//! assert!(r.peak_stress > 0.5 * e_eps_p && r.peak_stress < 3.0 * e_eps_p);
//! assert!(r.broken_bars > 0);
//! ```

// Numeric kernels index several arrays with one loop counter; iterator chains would hide that.
#![allow(clippy::needless_range_loop)]

pub mod body;
pub mod calibrate;
pub mod experiment;
mod kernel;
mod kinds;
pub mod lattice;
pub mod law;
pub mod material;
pub mod model;
mod pages;
pub mod part;
pub mod solver;
mod team;
pub mod tension;
pub mod timestep;

pub use kernel::{Kernel, KernelError, STREAM_BYTES};
