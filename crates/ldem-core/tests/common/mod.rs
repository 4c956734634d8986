//! Shared builders for the physics tests.
#![allow(dead_code)]

use ldem_core::lattice::{BoxSpec, Lattice};
use ldem_core::material::{FractureArea, Material, PeakStrain};
use ldem_core::model::{BarFields, Model};
use ldem_core::solver::Solver;
use ldem_core::tension::{
    self, Lateral, Responses, Sample, Sampling, StopReason, StopRule, TensionSetup,
};
use ldem_core::timestep;

/// The paper's material 1 (its Table 4, first row) with nu = 0.25.
pub fn material_1() -> Material {
    Material {
        young_modulus: 2e11,
        density: 1e3,
        poisson_ratio: 0.25,
        fracture_energy: 1e2,
        failure_factor: 5.0,
        damping: 10.0,
        peak_strain: PeakStrain::Classic,
        fracture_area: FractureArea::Balanced,
    }
}

pub struct Run {
    pub solver: Solver,
    pub setup: TensionSetup,
    pub lattice: Lattice,
}

/// Like [`build`], with a velocity ramp.
#[allow(clippy::too_many_arguments)]
pub fn build_ramped(
    modules: [usize; 3],
    module_size: f64,
    material: &Material,
    fields: &BarFields,
    strain_rate: f64,
    ramp_time: f64,
    lateral: Lateral,
    safety: f64,
) -> Run {
    build_softening(
        modules,
        module_size,
        material,
        fields,
        strain_rate,
        ramp_time,
        lateral,
        safety,
        ldem_core::law::Softening::Linear,
    )
}

/// Like [`build_ramped`], with a softening law.
#[allow(clippy::too_many_arguments)]
pub fn build_softening(
    modules: [usize; 3],
    module_size: f64,
    material: &Material,
    fields: &BarFields,
    strain_rate: f64,
    ramp_time: f64,
    lateral: Lateral,
    safety: f64,
    softening: ldem_core::law::Softening,
) -> Run {
    let lattice = BoxSpec {
        modules,
        module_size,
    }
    .generate();
    let mut model = Model::new(&lattice, material, fields);
    model.set_softening(softening);
    let dt = safety * 2.0 / timestep::gershgorin(&model);
    let setup = TensionSetup::new(&lattice, strain_rate, ramp_time, lateral);
    let solver = Solver::new(model, setup.loading.clone(), dt).unwrap();
    Run {
        solver,
        setup,
        lattice,
    }
}

pub fn build(
    modules: [usize; 3],
    module_size: f64,
    material: &Material,
    fields: &BarFields,
    strain_rate: f64,
    lateral: Lateral,
    safety: f64,
) -> Run {
    build_ramped(
        modules,
        module_size,
        material,
        fields,
        strain_rate,
        0.0,
        lateral,
        safety,
    )
}

pub fn run_to(run: &mut Run, stop: StopRule, every: u64) -> (Responses, StopReason, Vec<Sample>) {
    let mut rows = Vec::new();
    let (r, reason) = tension::run(
        &mut run.solver,
        &run.setup,
        &stop,
        Sampling {
            every,
            max_rows: u64::MAX,
        },
        |_| true,
        |e| match e {
            tension::Event::Sample(s) => rows.push(s.clone()),
            tension::Event::Decimate(k) => rows.retain(|s| s.step % k == 0),
        },
    )
    .unwrap();
    (r, reason, rows)
}

pub fn to_failure() -> StopRule {
    StopRule {
        end_time: None,
        end_strain: None,
        at_failure: true,
        failure_fraction: 0.01,
    }
}
