//! The lattice discrete element method (LDEM) of Riera, Rocha and Iturrioz: a body as a cubic
//! lattice of truss bars with a bilinear softening law, integrated explicitly in time.
//!
//! This crate holds the model and the solver and does no I/O. It works on a list of nodes and
//! bars ([`lattice::Lattice`], [`model::Model`]); [`lattice::BoxSpec`] is one generator of such
//! lists. Formulas cite the sections of `docs/model.md` (the model, formula by formula, with
//! its sources and the choices where published versions differ).

// Numeric kernels index several arrays with one loop counter; iterator chains would hide that.
#![allow(clippy::needless_range_loop)]

pub mod body;
pub mod calibrate;
pub mod experiment;
mod kernel;
pub mod lattice;
pub mod law;
pub mod material;
pub mod model;
pub mod solver;
pub mod tension;
pub mod timestep;

pub use kernel::{Kernel, KernelError};
