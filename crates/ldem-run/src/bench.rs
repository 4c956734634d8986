//! The speed benchmark: the peer benchmark's lattice and loading (E = 30 GPa,
//! rho = 2400 kg/m^3, nu = 0.25, L = 0.01 m, Df = 2000 1/s, one end pulled at 0.03 m/s, the
//! deck in `bench/`), timed over the stepping loop alone.

use ldem_case::{Case, Error, prepare};
use ldem_core::Kernel;
use ldem_core::solver::Solver;
use std::time::Instant;

/// The benchmark's case on a box of `modules` (counts across, across, along the pulled
/// axis, as in the peer's deck, whose long axis is z).
pub fn bench_case(modules: [usize; 3]) -> Result<Case, Error> {
    let [nx, ny, nz] = modules;
    if modules.contains(&0) {
        return Err(Error::Usage(
            "--modules takes three positive counts, e.g. 20,20,40".into(),
        ));
    }
    let mut case = Case {
        name: "bench".into(),
        ..Case::default()
    };
    // The long axis is x here (z in the peer's deck).
    case.geometry.modules = [nz as u64, nx as u64, ny as u64];
    case.geometry.module_size = 0.01;
    case.material.young_modulus = 30e9;
    case.material.density = 2400.0;
    case.material.damping = 2000.0;
    case.material.fracture_energy = 100.0;
    case.material.failure_factor = 5.0;
    case.loading.strain_rate = 0.03 / (nz as f64 * 0.01);
    case.validate()?;
    Ok(case)
}

/// One timed measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measurement {
    pub threads: usize,
    /// Which repetition (from 1).
    pub repetition: usize,
    pub bars: usize,
    pub steps: u64,
    /// Wall time of the steps \[s\].
    pub loop_seconds: f64,
}

impl Measurement {
    /// Bar-steps per second.
    pub fn rate(&self) -> f64 {
        self.bars as f64 * self.steps as f64 / self.loop_seconds
    }
}

/// Times `steps` steps (energies every 500) of `case` with `kernel` on a pool of `threads`
/// threads; `after` sees the measurement while the solver still holds its memory (for the
/// process's peak resident size).
pub fn measure<T: Send>(
    case: &Case,
    kernel: Kernel,
    threads: usize,
    repetition: usize,
    steps: u64,
    after: impl FnOnce(&Measurement) -> T + Send,
) -> Result<(Measurement, T), Error> {
    let pool = crate::thread_pool(threads)?;
    let p = prepare(case)?;
    let bars = p.model.bar_count();
    pool.install(|| {
        let mut s = Solver::new(p.model, p.setup.loading.clone(), p.dt)
            .map_err(|e| Error::Case(e.to_string()))?;
        s.set_kernel(kernel)
            .map_err(|e| Error::Usage(format!("--kernel {}: {e}", kernel.name())))?;
        drop(p.lattice);
        let t0 = Instant::now();
        for n in 0..steps {
            std::hint::black_box(s.step(n % 500 == 0));
        }
        let m = Measurement {
            threads: pool.current_num_threads(),
            repetition,
            bars,
            steps,
            loop_seconds: t0.elapsed().as_secs_f64(),
        };
        let t = after(&m);
        Ok((m, t))
    })
}
