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
    pub nodes: usize,
    /// Entries of the model's table of distinct bar constants.
    pub classes: usize,
    pub steps: u64,
    /// Wall time of the steps \[s\].
    pub loop_seconds: f64,
    /// Whether the vector kernels prefetched (`Solver::prefetches`).
    pub prefetch: bool,
    /// Whether the vector kernels read the compact streams (`Solver::compacts`).
    pub compact: bool,
}

/// How the vector kernels sweep the bars: with software prefetch (`Solver::set_prefetch`)
/// and from the compact streams (`Solver::set_compact`); `None`: by the lattice's size.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Sweep {
    pub prefetch: Option<bool>,
    pub compact: Option<bool>,
}

impl Measurement {
    /// Bar-steps per second.
    pub fn rate(&self) -> f64 {
        self.bars as f64 * self.steps as f64 / self.loop_seconds
    }

    /// Bytes per bar-step of the lattice ([`bytes_per_bar_step`]), as the kernel swept it.
    pub fn bytes_per_bar_step(&self) -> f64 {
        bytes_per_bar_step(self.bars, self.nodes, self.classes, self.compact)
    }
}

/// Times `steps` steps (energies every `sample_every`) of `case` with `kernel` on a pool of
/// `threads` threads, the vector kernels sweeping as `sweep` says; `after` sees the measurement while the solver
/// still holds its memory (for the process's peak resident size).
#[allow(clippy::too_many_arguments)]
pub fn measure<T: Send>(
    case: &Case,
    kernel: Kernel,
    sweep: Sweep,
    threads: usize,
    repetition: usize,
    steps: u64,
    sample_every: u64,
    after: impl FnOnce(&Measurement) -> T + Send,
) -> Result<(Measurement, T), Error> {
    let pool = crate::thread_pool(threads)?;
    let p = prepare(case)?;
    let bars = p.model.bar_count();
    let nodes = p.model.node_count();
    let classes = p.model.table().len();
    pool.install(|| {
        // The lattice is not needed by the solver: dropped first, as a run does, so that the
        // peak resident size is the run's.
        drop(p.lattice);
        let mut s = Solver::new(p.model, p.setup.loading.clone(), p.dt)
            .map_err(|e| Error::Case(e.to_string()))?;
        s.set_kernel(kernel)
            .map_err(|e| Error::Usage(format!("--kernel {}: {e}", kernel.name())))?;
        s.set_prefetch(sweep.prefetch);
        s.set_compact(sweep.compact);
        // The first step makes what the sweep needs (the kinds of the compact streams), as a
        // run's first step does: not timed.
        let first = s.step(false);
        std::hint::black_box(first);
        let t0 = Instant::now();
        for n in 0..steps {
            std::hint::black_box(s.step(n.is_multiple_of(sample_every.max(1))));
        }
        let m = Measurement {
            threads: pool.current_num_threads(),
            repetition,
            bars,
            nodes,
            classes,
            steps,
            loop_seconds: t0.elapsed().as_secs_f64(),
            prefetch: s.prefetches(),
            compact: s.compacts(),
        };
        let t = after(&m);
        Ok((m, t))
    })
}

/// What an array of the step is indexed by.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Per {
    Bar,
    Node,
    /// An entry of the model's table of distinct bar constants (`Model::table`).
    Entry,
}

/// One array that a step of the solver streams through memory: the size of one element and
/// how many times per step it is read from and written to memory (docs/performance.md).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stream {
    /// The array (the solver's or the model's field).
    pub array: &'static str,
    pub per: Per,
    /// Bytes of one element.
    pub element: usize,
    /// Reads of the element from memory per step.
    pub reads: usize,
    /// Writes of the element to memory per step.
    pub writes: usize,
}

impl Stream {
    /// Bytes moved per element and step.
    pub const fn bytes(&self) -> usize {
        self.element * (self.reads + self.writes)
    }
}

const fn stream(
    array: &'static str,
    per: Per,
    element: usize,
    reads: usize,
    writes: usize,
) -> Stream {
    Stream {
        array,
        per,
        element,
        reads,
        writes,
    }
}

/// The arrays one step streams, in the elastic regime (every bar on the law's fast path,
/// `eps < eps_max`), counting each read and each write of an element once, as STREAM counts
/// its arrays (no write-allocate reads). A bar's constants are read through its class from
/// the table of distinct constants: `l0`, `ea` and `eps_p` once per entry (a small table
/// stays in cache; with random fields there is about one entry per bar). An undamaged bar's
/// secant and largest strain are its entry's `ea` and `eps_p` (its `own_state` flag is 0), so
/// `secant` and `eps_max` are read only for damaged bars and written only on the softening
/// branch, where `eps_r` is read: they are listed with no traffic. `x` is read through both
/// ends of every bar, but the lattice's neighbours of a node lie within a few planes of nodes,
/// which stay in cache: once per node. The force sums `f` are a ring per thread of a few
/// planes of nodes (`docs/performance.md`): summed into while the bars sweep by, read and
/// reset to zero as their nodes advance, and reused by the nodes a ring's length further on,
/// they stay in cache and are listed with no traffic.
pub const STEP_STREAMS: [Stream; 15] = [
    stream("ends", Per::Bar, 8, 1, 0),
    stream("class", Per::Bar, 4, 1, 0),
    stream("own_state", Per::Bar, 1, 1, 0),
    // Read only for the bars whose own state is set (damaged; none in the elastic regime).
    stream("secant", Per::Bar, 8, 0, 0),
    stream("eps_max", Per::Bar, 8, 0, 0),
    stream("l0_ea", Per::Entry, 16, 1, 0),
    stream("eps_p", Per::Entry, 8, 1, 0),
    stream("eps_r", Per::Entry, 8, 0, 0),
    stream("x", Per::Node, 24, 1, 0),
    stream("x_next", Per::Node, 24, 0, 1),
    stream("v", Per::Node, 24, 1, 1),
    stream("f", Per::Node, 32, 0, 0),
    stream("dt_over_m", Per::Node, 8, 1, 0),
    stream("node_constraint", Per::Node, 4, 1, 0),
    stream("mass", Per::Node, 8, 1, 0),
];

/// [`STEP_STREAMS`] when the vector kernels read the compact streams
/// (`Solver::set_compact`): in place of the bars' `ends` and `class`, each node's `kind`
/// (`u16`) and each bar's entry in one byte (`class_u8`); in place of `dt_over_m`, the
/// constraints and the masses, each node's class in one byte (`node_class`: the index of
/// its `dt / m` and mass in a table, and whether it is constrained). The kinds' templates (64
/// bytes each, a few hundred on a box) and the classes' pairs (16 bytes each, a few on a box)
/// stay in cache. A node that the node update does not take in a group of four free nodes
/// (a constrained node, or one of the last few of a node block) still reads its own
/// `dt_over_m`, constraint and mass: a few per cent of the nodes, not counted.
pub const COMPACT_STEP_STREAMS: [Stream; 16] = {
    let s = STEP_STREAMS;
    [
        stream("kind", Per::Node, 2, 1, 0),
        stream("class_u8", Per::Bar, 1, 1, 0),
        s[2],
        s[3],
        s[4],
        s[5],
        s[6],
        s[7],
        s[8],
        s[9],
        s[10],
        s[11],
        stream("dt_over_m", Per::Node, 8, 0, 0),
        stream("node_constraint", Per::Node, 4, 0, 0),
        stream("mass", Per::Node, 8, 0, 0),
        stream("node_class", Per::Node, 1, 1, 0),
    ]
};

/// The arrays a step streams: [`COMPACT_STEP_STREAMS`] when the kernel reads the compact
/// streams, else [`STEP_STREAMS`].
pub const fn step_streams(compact: bool) -> &'static [Stream] {
    if compact {
        &COMPACT_STEP_STREAMS
    } else {
        &STEP_STREAMS
    }
}

/// Bytes one step moves per bar, per node or per entry ([`step_streams`] summed).
pub const fn step_bytes(per: Per, compact: bool) -> usize {
    let streams = step_streams(compact);
    let mut sum = 0;
    let mut k = 0;
    while k < streams.len() {
        let s = &streams[k];
        if matches!(
            (s.per, per),
            (Per::Bar, Per::Bar) | (Per::Node, Per::Node) | (Per::Entry, Per::Entry)
        ) {
            sum += s.bytes();
        }
        k += 1;
    }
    sum
}

/// Bytes per bar and step of a lattice of `bars` bars, `nodes` nodes and `classes` entries of
/// distinct bar constants, swept from the compact streams or not: the bar arrays' bytes, and
/// the node arrays' and the entries' bytes shared among the bars.
pub fn bytes_per_bar_step(bars: usize, nodes: usize, classes: usize, compact: bool) -> f64 {
    let b = bars.max(1) as f64;
    step_bytes(Per::Bar, compact) as f64
        + step_bytes(Per::Node, compact) as f64 * nodes as f64 / b
        + step_bytes(Per::Entry, compact) as f64 * classes as f64 / b
}

/// A STREAM-like triad measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triad {
    pub threads: usize,
    /// Elements of each of the three `f64` arrays.
    pub elements: usize,
    /// The fastest repetition \[s\].
    pub best_seconds: f64,
}

impl Triad {
    /// Bytes per second, counted as STREAM counts them: two arrays read and one written,
    /// 24 bytes per element.
    pub fn bandwidth(&self) -> f64 {
        24.0 * self.elements as f64 / self.best_seconds
    }
}

/// The size of the largest cache of the CPU (Linux's sysfs), if known.
pub fn last_level_cache_bytes() -> Option<u64> {
    let mut best: Option<(u32, u64)> = None;
    for k in 0..16 {
        let d = format!("/sys/devices/system/cpu/cpu0/cache/index{k}");
        let Ok(level) = std::fs::read_to_string(format!("{d}/level")) else {
            continue;
        };
        let Ok(size) = std::fs::read_to_string(format!("{d}/size")) else {
            continue;
        };
        let (Ok(level), size) = (level.trim().parse::<u32>(), size.trim()) else {
            continue;
        };
        let bytes = match size.strip_suffix('K') {
            Some(k) => k.parse::<u64>().ok().map(|k| k * 1024),
            None => match size.strip_suffix('M') {
                Some(m) => m.parse::<u64>().ok().map(|m| m << 20),
                None => size.parse().ok(),
            },
        };
        if let Some(b) = bytes
            && best.is_none_or(|(l, _)| level > l)
        {
            best = Some((level, b));
        }
    }
    best.map(|b| b.1)
}

/// The default size of each triad array: four times the largest cache (STREAM's rule), at
/// least 64 MiB, at most 1 GiB (3 GiB for the three).
pub fn default_triad_bytes() -> usize {
    let llc = last_level_cache_bytes().unwrap_or(32 << 20) as usize;
    (4 * llc).clamp(64 << 20, 1 << 30)
}

/// The triad `a[i] = b[i] + s * c[i]` over three arrays of `elements` `f64`s, on a pool of
/// `threads` threads (each taking one contiguous share, touched first by the thread that
/// works on it), `repetitions` times; the fastest is kept. The product and the sum are two
/// roundings (Rust does not contract them into a fused multiply-add); every result is
/// checked.
pub fn triad(threads: usize, elements: usize, repetitions: usize) -> Result<Triad, Error> {
    use rayon::prelude::*;
    let pool = crate::thread_pool(threads)?;
    let n = elements.max(1);
    pool.install(|| {
        let t = rayon::current_num_threads();
        let share = n.div_ceil(t);
        let mut a = vec![0.0f64; n];
        let mut b = vec![0.0f64; n];
        let mut c = vec![0.0f64; n];
        a.par_chunks_mut(share)
            .zip(b.par_chunks_mut(share))
            .zip(c.par_chunks_mut(share))
            .for_each(|((a, b), c)| {
                a.fill(0.0);
                b.fill(1.0);
                c.fill(2.0);
            });
        let s = std::hint::black_box(3.0f64);
        let mut best = f64::INFINITY;
        for _ in 0..repetitions.max(1) {
            let t0 = Instant::now();
            a.par_chunks_mut(share)
                .zip(b.par_chunks(share))
                .zip(c.par_chunks(share))
                .for_each(|((a, b), c)| {
                    for ((a, &b), &c) in a.iter_mut().zip(b).zip(c) {
                        let p = s * c;
                        *a = b + p;
                    }
                });
            std::hint::black_box(&mut a);
            best = best.min(t0.elapsed().as_secs_f64());
        }
        if let Some(k) = a.iter().position(|&v| v != 7.0) {
            return Err(Error::Numerical(format!(
                "the triad computed {} at {k}, not 7",
                a[k]
            )));
        }
        Ok(Triad {
            threads: t,
            elements: n,
            best_seconds: best.max(f64::MIN_POSITIVE),
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::size_of_val;

    #[test]
    fn byte_budget_is_the_sum_of_the_arrays_element_sizes() {
        let p = prepare(&bench_case([2, 2, 3]).unwrap()).unwrap();
        let (m, nn, nb) = (&p.model, p.model.node_count(), p.model.bar_count());
        let s = Solver::new(p.model.clone(), p.setup.loading.clone(), p.dt).unwrap();
        let st = s.bar_state(0);
        // The element size of each array, from the types the model and the solver hold
        // (`f`, `dt_over_m` and `node_constraint` are the solver's own: [f64; 3], f64, u32).
        let size = |name: &str| match name {
            "ends" => size_of_val(&m.ends[0]),
            "class" => size_of_val(&m.classes()[0]),
            "l0_ea" => size_of_val(&m.table().l0_ea[0]),
            "eps_p" => size_of_val(&m.table().eps_p[0]),
            "eps_r" => size_of_val(&m.table().eps_r[0]),
            "own_state" => size_of_val(&0u8),
            "secant" => size_of_val(&st.secant),
            "eps_max" => size_of_val(&st.eps_max),
            "x" | "x_next" => size_of_val(&s.previous_positions()[0]),
            "v" => size_of_val(&s.velocities()[0]),
            "f" => size_of::<ldem_core::solver::ForceSum>(),
            "dt_over_m" => size_of_val(&0.0f64),
            "node_constraint" => size_of_val(&0u32),
            "mass" => size_of_val(&m.mass[0]),
            // The compact streams' (`ldem_core::kinds`): a node's kind, a bar's entry.
            "kind" => size_of::<u16>(),
            "class_u8" => size_of::<u8>(),
            // A node's class (`ldem_core::kinds::NodeClasses`).
            "node_class" => size_of::<u8>(),
            other => panic!("no array {other}"),
        };
        let sums = |streams: &[Stream]| {
            let mut sum = [0usize; 3];
            for a in streams {
                assert_eq!(a.element, size(a.array), "{}", a.array);
                assert!(a.reads + a.writes <= 3, "{}", a.array);
                let k = match a.per {
                    Per::Bar => 0,
                    Per::Node => 1,
                    Per::Entry => 2,
                };
                sum[k] += size(a.array) * (a.reads + a.writes);
            }
            sum
        };
        let sum = sums(&STEP_STREAMS);
        // The budget docs/performance.md tabulates, and the one the kernels' prefetch goes by.
        assert_eq!(sum, [13, 116, 24]);
        assert_eq!((sum[0], sum[1]), ldem_core::STREAM_BYTES);
        // The compact streams: 2 bytes per bar (the 1-byte entry and the flag), and per node
        // its 2-byte kind and 1-byte class in place of `dt / m`, the constraint and the mass.
        assert_eq!(sums(&COMPACT_STEP_STREAMS), [2, 99, 24]);
        for compact in [false, true] {
            assert_eq!(
                sums(step_streams(compact)),
                [
                    step_bytes(Per::Bar, compact),
                    step_bytes(Per::Node, compact),
                    step_bytes(Per::Entry, compact)
                ]
            );
        }
        let nc = m.table().len();
        // A homogeneous box: a few entries, shared by many bars.
        assert!(nc < nb / 10, "{nc} entries for {nb} bars");
        let want = 13.0 + (116.0 * nn as f64 + 24.0 * nc as f64) / nb as f64;
        assert!((bytes_per_bar_step(nb, nn, nc, false) - want).abs() < 1e-12 * want);
        let want = 2.0 + (99.0 * nn as f64 + 24.0 * nc as f64) / nb as f64;
        assert!((bytes_per_bar_step(nb, nn, nc, true) - want).abs() < 1e-12 * want);
        // Every array the step touches is listed once.
        for streams in [&STEP_STREAMS[..], &COMPACT_STEP_STREAMS[..]] {
            let mut names: Vec<&str> = streams.iter().map(|a| a.array).collect();
            names.sort_unstable();
            names.dedup();
            assert_eq!(names.len(), streams.len());
        }
    }

    #[test]
    fn triad_bandwidth_is_positive_and_finite() {
        for threads in [1, 2] {
            let t = triad(threads, 1 << 20, 3).unwrap();
            assert_eq!((t.threads, t.elements), (threads, 1 << 20));
            let bw = t.bandwidth();
            // More than 10 MB/s and less than 100 TB/s on any machine that runs the tests.
            assert!(bw.is_finite() && bw > 1e7 && bw < 1e14, "{bw} B/s");
        }
        assert!(default_triad_bytes() >= 64 << 20 && default_triad_bytes() <= 1 << 30);
    }
}
