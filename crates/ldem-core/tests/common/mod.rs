//! Shared builders for the physics tests.
#![allow(dead_code, clippy::needless_range_loop)]

use ldem_core::lattice::{BoxSpec, Lattice};
use ldem_core::material::Material;
use ldem_core::model::{BarFields, Model};
use ldem_core::solver::Solver;
use ldem_core::tension::{
    self, Lateral, Responses, Sample, Sampling, StopReason, StopRule, TensionSetup,
};
use ldem_core::timestep;

pub use ldem_core::material::paper_material_1 as material_1;

/// Rayon pools of 1 to `max` threads, in that order.
pub fn thread_pools(max: usize) -> Vec<rayon::ThreadPool> {
    (1..=max)
        .map(|t| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(t)
                .build()
                .unwrap()
        })
        .collect()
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

/// A uniform number in [0, 1) from a seed and an index (splitmix64).
pub fn uniform(seed: u64, i: u64) -> f64 {
    let mut z = seed
        .wrapping_add(i.wrapping_mul(0x9E37_79B9_7F4A_7C15))
        .wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// A varied lattice: 24 x 8 x 8 modules (3,561 nodes, four node
/// blocks), coordinates moved by up to 5 % of L, E and Gf varying per bar, pulled fast enough
/// to damage and break bars across every block boundary within the steps run.
pub fn varied() -> (Model, TensionSetup, f64) {
    varied_with(true, None)
}

/// [`varied`] with the coordinates moved or not, and E and Gf each on `levels` values (`None`:
/// any): without moves and on a few levels, bars share entries of a table of more than 256.
pub fn varied_with(moved: bool, levels: Option<f64>) -> (Model, TensionSetup, f64) {
    let on = |x: f64| match levels {
        Some(n) => (x * n).floor() / n,
        None => x,
    };
    let m = material_1();
    let l = 0.02;
    let mut lattice = BoxSpec {
        modules: [24, 8, 8],
        module_size: l,
    }
    .generate();
    let setup = TensionSetup::new(&lattice, 4.0, 0.0, Lateral::Free);
    if moved {
        for (i, p) in lattice.positions.iter_mut().enumerate() {
            for a in 0..3 {
                p[a] += 0.05 * l * (uniform(1, (3 * i + a) as u64) - 0.5) * 2.0;
            }
        }
    }
    let nb = lattice.bar_count();
    let fields = BarFields {
        young_modulus: Some(
            (0..nb)
                .map(|b| m.young_modulus * (1.0 + 0.6 * (on(uniform(2, b as u64)) - 0.5)))
                .collect(),
        ),
        fracture_energy: Some(
            (0..nb)
                .map(|b| m.fracture_energy * (1.0 + 0.8 * (on(uniform(3, b as u64)) - 0.5)))
                .collect(),
        ),
    };
    let model = Model::new(&lattice, &m, &fields);
    let dt = 0.9 * 2.0 / timestep::gershgorin(&model);
    (model, setup, dt)
}
