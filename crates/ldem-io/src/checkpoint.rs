//! Checkpoints: the full state of a run (solver, run bookkeeping, history so far, frames
//! written, and the case it belongs to), written atomically so that a kill at any moment
//! leaves the last complete checkpoint readable.
//!
//! Layout (little-endian): `LDEMCKP5`; the file's length in bytes `n` and its complement
//! `!n` (two u64: a flipped byte in either makes them disagree); the program version, the
//! commit it was built from and the case (TOML text), each a u64 length and its bytes; the
//! numbers; and a trailer of 8 bytes, the FNV-1a 64 hash of every byte before it.
//!
//! FNV-1a because it provably detects every change of a single byte, wherever it is: each
//! step `h = (h ^ b) * p` is a bijection of the 64-bit state for a fixed byte (`p` is odd,
//! so multiplying by it is invertible modulo 2^64), so two inputs that differ in one byte
//! differ in the state after that byte and in every state after it. (A change in the
//! trailer itself is a mismatch with the hash of the unchanged content.) It is not a
//! cryptographic hash: it guards against a damaged file, not a forged one.
//!
//! A run in parts (MPI ranks) saves a file per part and a manifest ([`Saved::Parts`]): each
//! part writes its own nodes' and bars' state to `checkpoint.parts/step-S.part-K.bin`
//! (`LDEMPRT1`, the same length fields and trailer; then the step, the part's node and bar
//! ranges, its positions, velocities, secants and largest strains), and once every part has,
//! `checkpoint.bin` is written as a manifest (`LDEMCKM1`: the layout above with, in place of
//! the solver's state, the step, work, damping, the lattice's node and bar counts and each
//! part's ranges, file, length and hash). The files are named by their step, so a kill at any
//! moment leaves the last manifest with its complete files; the older ones are removed after
//! the new manifest is in place. A run resumes from the manifest on any number of parts (each
//! reads its share from the files that hold it, [`load_own`]) or in one process
//! ([`load_whole`]).
//!
//! A checkpoint is refused with a message that says why: it is truncated (shorter than its
//! recorded length), corrupted (its hash or its length fields do not match its content), or
//! foreign (not an ldem checkpoint, an earlier format, or another version of ldem).

use ldem_case::Error;
use ldem_core::solver::{BarSums, Energies, SolverState};
use ldem_core::tension::{Responses, RunState, Sample};
use std::path::Path;

const MAGIC: &[u8; 8] = b"LDEMCKP5";
/// A checkpoint of a run in parts: the manifest of its parts' files.
const MANIFEST: &[u8; 8] = b"LDEMCKM1";
/// A part's file of a checkpoint of a run in parts.
const PART: &[u8; 8] = b"LDEMPRT1";
/// The folder of the parts' files, in the run directory.
pub const PARTS_DIR: &str = "checkpoint.parts";

/// Bytes before the version: the magic and the two length fields.
const HEAD: usize = 24;

/// The FNV-1a 64 hash of `bytes`.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// File name of the checkpoint in a run directory.
pub const FILE: &str = "checkpoint.bin";

/// The solver's state in a checkpoint: the whole lattice's, or a file per part of a run in
/// parts.
#[derive(Clone, Debug, PartialEq)]
pub enum Saved {
    Whole(SolverState),
    Parts(SavedParts),
}

pub use ldem_run::{SavedPart, SavedParts};

impl Saved {
    /// The step the state is of.
    pub fn step(&self) -> u64 {
        match self {
            Saved::Whole(s) => s.step,
            Saved::Parts(p) => p.step,
        }
    }
}

/// Everything needed to continue a run.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    pub case_text: String,
    pub solver: Saved,
    pub run: RunState,
    pub rows: Vec<Sample>,
    pub frames: Vec<(u64, f64)>,
    pub frame_every: u64,
    /// The length of `events.csv` when the checkpoint was taken (0 without one): a resumed
    /// run cuts the file there and appends from it.
    pub events_bytes: u64,
}

struct W(Vec<u8>);
impl W {
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn bytes(&mut self, b: &[u8]) {
        self.u64(b.len() as u64);
        self.0.extend_from_slice(b);
    }
    fn vec3(&mut self, v: &[[f64; 3]]) {
        self.u64(v.len() as u64);
        for p in v {
            p.iter().for_each(|&x| self.f64(x));
        }
    }
    fn vecf(&mut self, v: &[f64]) {
        self.u64(v.len() as u64);
        v.iter().for_each(|&x| self.f64(x));
    }
}

struct R<'a> {
    b: &'a [u8],
    at: usize,
}
impl R<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8], String> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.b.len());
        let end = end.ok_or("corrupted: a field runs past its end")?;
        let s = &self.b[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(
            self.take(8)?.try_into().map_err(|_| "bad")?,
        ))
    }
    fn f64(&mut self) -> Result<f64, String> {
        Ok(f64::from_bits(self.u64()?))
    }
    fn len(&mut self, each: usize) -> Result<usize, String> {
        let n = self.u64()? as usize;
        if n.saturating_mul(each) > self.b.len() {
            return Err("corrupted: a length runs past its end".into());
        }
        Ok(n)
    }
    fn bytes(&mut self) -> Result<Vec<u8>, String> {
        let n = self.len(1)?;
        Ok(self.take(n)?.to_vec())
    }
    fn vec3(&mut self) -> Result<Vec<[f64; 3]>, String> {
        let n = self.len(24)?;
        (0..n)
            .map(|_| Ok([self.f64()?, self.f64()?, self.f64()?]))
            .collect()
    }
    fn vecf(&mut self) -> Result<Vec<f64>, String> {
        let n = self.len(8)?;
        (0..n).map(|_| self.f64()).collect()
    }
}

fn responses_w(w: &mut W, r: &Responses) {
    for v in r.floats() {
        w.f64(v);
    }
    w.u64(r.steps);
    w.u64(r.damaged_bars as u64);
    w.u64(r.broken_bars as u64);
}

fn responses_r(r: &mut R) -> Result<Responses, String> {
    Ok(Responses {
        stress_first_damage: r.f64()?,
        peak_stress: r.f64()?,
        strain_at_peak: r.f64()?,
        strain_at_end: r.f64()?,
        energy_elastic_max: r.f64()?,
        energy_kinetic_max: r.f64()?,
        energy_fracture_max: r.f64()?,
        energy_fracture_final: r.f64()?,
        energy_residual_max: r.f64()?,
        peak_load: r.f64()?,
        displacement_at_peak: r.f64()?,
        kinetic_ratio_at_peak: r.f64()?,
        steps: r.u64()?,
        damaged_bars: r.u64()? as usize,
        broken_bars: r.u64()? as usize,
    })
}

impl Checkpoint {
    /// Where a run of the whole lattice (one process, or part 0's copy) resumes from: the
    /// solver's state (a run in parts' files read from `dir`), the run's bookkeeping, the
    /// rows.
    pub fn into_resume(self, dir: &Path) -> Result<ldem_run::Resume, Error> {
        let solver = match self.solver {
            Saved::Whole(s) => s,
            Saved::Parts(p) => load_whole(dir, &p)?,
        };
        Ok(ldem_run::Resume {
            solver,
            own: false,
            state: self.run,
            rows: self.rows,
        })
    }

    /// Where part `part` of a run in parts resumes from: its own share of a run in parts'
    /// files ([`load_own`]), or the whole lattice's state of a one-process checkpoint.
    pub fn into_resume_own(
        self,
        dir: &Path,
        part: &ldem_core::part::Part,
    ) -> Result<ldem_run::Resume, Error> {
        let (solver, own) = match self.solver {
            Saved::Whole(s) => (s, false),
            Saved::Parts(p) => (load_own(dir, &p, part)?, true),
        };
        Ok(ldem_run::Resume {
            solver,
            own,
            state: self.run,
            rows: self.rows,
        })
    }

    /// Encodes the checkpoint.
    pub fn encode(&self) -> Vec<u8> {
        let mut w = W(Vec::new());
        w.0.extend_from_slice(match self.solver {
            Saved::Whole(_) => MAGIC,
            Saved::Parts(_) => MANIFEST,
        });
        // The length fields, filled in at the end.
        w.u64(0);
        w.u64(0);
        w.bytes(env!("CARGO_PKG_VERSION").as_bytes());
        w.bytes(ldem_run::COMMIT.as_bytes());
        w.bytes(self.case_text.as_bytes());
        match &self.solver {
            Saved::Whole(s) => {
                w.u64(s.step);
                w.vec3(&s.x);
                w.vec3(&s.v);
                w.vecf(&s.secant);
                w.vecf(&s.eps_max);
                w.f64(s.work);
                w.f64(s.damping);
            }
            Saved::Parts(p) => {
                w.u64(p.step);
                w.f64(p.work);
                w.f64(p.damping);
                w.u64(p.nodes);
                w.u64(p.bars);
                w.u64(p.parts.len() as u64);
                for q in &p.parts {
                    for v in [q.lo, q.hi, q.bar_lo, q.bar_hi] {
                        w.u64(v);
                    }
                    w.bytes(q.file.as_bytes());
                    w.u64(q.bytes);
                    w.u64(q.hash);
                }
            }
        }
        let r = &self.run;
        responses_w(&mut w, &r.r);
        w.f64(r.largest);
        w.f64(r.residual_max);
        w.u64(u64::from(r.first_damage));
        w.u64(u64::from(r.failed));
        w.u64(r.sample_every);
        w.u64(r.rows);
        w.u64(self.rows.len() as u64);
        for row in &self.rows {
            w.u64(row.step);
            for v in [row.time, row.strain, row.stress] {
                w.f64(v);
            }
            let e = &row.energies;
            for v in [e.kinetic, e.elastic, e.fracture, e.damping, e.work] {
                w.f64(v);
            }
            w.f64(row.bars.elastic);
            w.f64(row.bars.fracture);
            w.u64(row.bars.damaged as u64);
            w.u64(row.bars.broken as u64);
            w.vecf(&row.extra);
        }
        w.u64(self.frames.len() as u64);
        for &(s, t) in &self.frames {
            w.u64(s);
            w.f64(t);
        }
        w.u64(self.frame_every);
        w.u64(self.events_bytes);
        let n = w.0.len() as u64 + 8;
        w.0[8..16].copy_from_slice(&n.to_le_bytes());
        w.0[16..24].copy_from_slice(&(!n).to_le_bytes());
        let h = fnv1a64(&w.0);
        w.u64(h);
        w.0
    }

    /// Checks the integrity of a checkpoint's bytes (magic, length, hash) and gives its
    /// content without the trailer.
    fn verify(bytes: &[u8]) -> Result<&[u8], String> {
        let foreign = "foreign: not an ldem checkpoint";
        if bytes.len() < 8 {
            if !bytes.is_empty() && MAGIC.starts_with(bytes) {
                return Err(format!(
                    "truncated: {} bytes, less than its header",
                    bytes.len()
                ));
            }
            return Err(foreign.into());
        }
        let magic = &bytes[..8];
        if magic != MAGIC && magic != MANIFEST {
            if magic.starts_with(b"LDEMCKP") {
                return Err(format!(
                    "foreign: a checkpoint of an earlier format of ldem ({}), which this ldem cannot read: run the case again",
                    String::from_utf8_lossy(magic)
                ));
            }
            return Err(foreign.into());
        }
        if bytes.len() < HEAD {
            return Err(format!(
                "truncated: {} bytes, less than its header",
                bytes.len()
            ));
        }
        let n = u64::from_le_bytes(bytes[8..16].try_into().unwrap_or_default());
        let not_n = u64::from_le_bytes(bytes[16..24].try_into().unwrap_or_default());
        if n != !not_n {
            return Err("corrupted: its length fields disagree".into());
        }
        if (bytes.len() as u64) < n {
            return Err(format!("truncated: {} of its {n} bytes", bytes.len()));
        }
        if bytes.len() as u64 > n || n < HEAD as u64 + 8 {
            return Err(format!(
                "corrupted: {} bytes where its header records {n}",
                bytes.len()
            ));
        }
        let (content, trailer) = bytes.split_at(bytes.len() - 8);
        let stored = u64::from_le_bytes(trailer.try_into().unwrap_or_default());
        let h = fnv1a64(content);
        if h != stored {
            return Err(format!(
                "corrupted: its checksum (FNV-1a 64) {stored:016x} does not match its content's {h:016x}"
            ));
        }
        Ok(content)
    }

    /// Decodes a checkpoint, refusing a truncated, corrupted or foreign one (the message
    /// starts with `truncated`, `corrupted` or `foreign`).
    pub fn decode(bytes: &[u8]) -> Result<Checkpoint, String> {
        let content = Checkpoint::verify(bytes)?;
        let mut r = R {
            b: content,
            at: HEAD,
        };
        let version = String::from_utf8_lossy(&r.bytes()?).into_owned();
        if version != env!("CARGO_PKG_VERSION") {
            return Err(format!(
                "foreign: the checkpoint was written by ldem {version}, this is ldem {}: resume it with that version",
                env!("CARGO_PKG_VERSION")
            ));
        }
        // The commit is a record only: a checkpoint resumes on any build of its version.
        let _commit = r.bytes()?;
        let case_text = String::from_utf8(r.bytes()?).map_err(|_| "the saved case is not UTF-8")?;
        let solver = if &bytes[..8] == MAGIC {
            Saved::Whole(SolverState {
                step: r.u64()?,
                x: r.vec3()?,
                v: r.vec3()?,
                secant: r.vecf()?,
                eps_max: r.vecf()?,
                work: r.f64()?,
                damping: r.f64()?,
            })
        } else {
            let (step, work, damping) = (r.u64()?, r.f64()?, r.f64()?);
            let (nodes, bars) = (r.u64()?, r.u64()?);
            let n = r.len(8 * 7)?;
            let mut parts = Vec::with_capacity(n);
            for _ in 0..n {
                let (lo, hi, bar_lo, bar_hi) = (r.u64()?, r.u64()?, r.u64()?, r.u64()?);
                let file =
                    String::from_utf8(r.bytes()?).map_err(|_| "a part's file name is not UTF-8")?;
                parts.push(ldem_run::SavedPart {
                    lo,
                    hi,
                    bar_lo,
                    bar_hi,
                    file,
                    bytes: r.u64()?,
                    hash: r.u64()?,
                });
            }
            Saved::Parts(SavedParts {
                step,
                work,
                damping,
                nodes,
                bars,
                parts,
            })
        };
        let run = RunState {
            r: responses_r(&mut r)?,
            largest: r.f64()?,
            residual_max: r.f64()?,
            first_damage: r.u64()? != 0,
            failed: r.u64()? != 0,
            sample_every: r.u64()?,
            rows: r.u64()?,
        };
        let n = r.len(8 * 15)?;
        let mut rows = Vec::with_capacity(n);
        for _ in 0..n {
            let step = r.u64()?;
            let (time, strain, stress) = (r.f64()?, r.f64()?, r.f64()?);
            let energies = Energies {
                kinetic: r.f64()?,
                elastic: r.f64()?,
                fracture: r.f64()?,
                damping: r.f64()?,
                work: r.f64()?,
            };
            let bars = BarSums {
                elastic: r.f64()?,
                fracture: r.f64()?,
                damaged: r.u64()? as usize,
                broken: r.u64()? as usize,
            };
            let extra = r.vecf()?;
            rows.push(Sample {
                step,
                time,
                strain,
                stress,
                energies,
                bars,
                extra,
            });
        }
        let n = r.len(16)?;
        let mut frames = Vec::with_capacity(n);
        for _ in 0..n {
            frames.push((r.u64()?, r.f64()?));
        }
        let frame_every = r.u64()?;
        let events_bytes = r.u64()?;
        if r.at != content.len() {
            return Err("corrupted: bytes left after its content".into());
        }
        Ok(Checkpoint {
            case_text,
            solver,
            run,
            rows,
            frames,
            frame_every,
            events_bytes,
        })
    }

    /// Reads the checkpoint of a run directory. A checkpoint that cannot be used is a case
    /// error (exit 65) that names the file and says whether it is truncated, corrupted or
    /// foreign.
    pub fn read(dir: &Path) -> Result<Checkpoint, Error> {
        let p = dir.join(FILE);
        let bytes = std::fs::read(&p).map_err(|e| Error::io(&p, e))?;
        Checkpoint::decode(&bytes).map_err(|e| {
            Error::Case(format!(
                "{}: the checkpoint is {e}; nothing was changed in {} (run the case again, or restore a good checkpoint.bin)",
                p.display(),
                dir.display()
            ))
        })
    }
}

/// The name of part `index`'s file of the checkpoint at `step`, relative to the run
/// directory.
pub fn part_file(step: u64, index: usize) -> String {
    format!("{PARTS_DIR}/step-{step}.part-{index}.bin")
}

/// Writes part `index`'s share `own` of a run in parts' state at its step (`ranges`: its
/// nodes `lo..hi` and bars `bar_lo..bar_hi` of the whole lattice) into `dir` atomically: the
/// file's name (relative to `dir`), length and hash, for the manifest.
pub fn write_part(
    dir: &Path,
    index: usize,
    own: &SolverState,
    ranges: [u64; 4],
) -> Result<(String, u64, u64), Error> {
    let [lo, hi, bar_lo, bar_hi] = ranges;
    if own.x.len() as u64 != hi - lo || own.secant.len() as u64 != bar_hi - bar_lo {
        return Err(Error::Usage(format!(
            "part {index}'s share has {} nodes and {} bars, its ranges {} and {}",
            own.x.len(),
            own.secant.len(),
            hi - lo,
            bar_hi - bar_lo
        )));
    }
    let mut w = W(Vec::with_capacity(
        48 * own.x.len() + 16 * own.secant.len() + 96,
    ));
    w.0.extend_from_slice(PART);
    w.u64(0);
    w.u64(0);
    w.u64(own.step);
    for v in ranges {
        w.u64(v);
    }
    for x in [&own.x, &own.v] {
        x.iter().flatten().for_each(|&c| w.f64(c));
    }
    for x in [&own.secant, &own.eps_max] {
        x.iter().for_each(|&c| w.f64(c));
    }
    let n = w.0.len() as u64 + 8;
    w.0[8..16].copy_from_slice(&n.to_le_bytes());
    w.0[16..24].copy_from_slice(&(!n).to_le_bytes());
    let h = fnv1a64(&w.0);
    w.u64(h);
    let file = part_file(own.step, index);
    let path = dir.join(&file);
    let parts = dir.join(PARTS_DIR);
    std::fs::create_dir_all(&parts).map_err(|e| Error::io(&parts, e))?;
    crate::write_atomic(&path, &w.0)?;
    Ok((file, n, h))
}

/// Removes the parts' files that the manifest `keep` does not list (those of earlier
/// checkpoints, once a new manifest is in place).
pub fn remove_other_parts(dir: &Path, keep: &SavedParts) {
    let Ok(entries) = std::fs::read_dir(dir.join(PARTS_DIR)) else {
        return;
    };
    for e in entries.flatten() {
        let name = format!("{PARTS_DIR}/{}", e.file_name().to_string_lossy());
        if !keep.parts.iter().any(|p| p.file == name) {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// Reads part file `q` of a manifest, streaming: checks its header against the manifest, and
/// its length and hash, and calls `node(k, x, v)` for each of its nodes `k` (whole lattice's
/// index) and `bar(b, secant, eps_max)` for each of its bars.
fn read_part(
    dir: &Path,
    saved: &SavedParts,
    q: &ldem_run::SavedPart,
    mut node: impl FnMut(usize, [f64; 3], [f64; 3]),
    mut bar: impl FnMut(usize, f64, f64),
) -> Result<(), Error> {
    use std::io::Read;
    let path = dir.join(&q.file);
    let bad = |why: String| {
        Error::Case(format!(
            "{}: the checkpoint's part is {why}; nothing was changed in {} (run the case again)",
            path.display(),
            dir.display()
        ))
    };
    let file = std::fs::File::open(&path).map_err(|e| Error::io(&path, e))?;
    let len = file.metadata().map_err(|e| Error::io(&path, e))?.len();
    if len != q.bytes {
        return Err(bad(format!(
            "{} bytes where the manifest records {}",
            len, q.bytes
        )));
    }
    struct Stream<R> {
        r: R,
        h: u64,
    }
    impl<R: Read> Stream<R> {
        fn word(&mut self) -> std::io::Result<u64> {
            let mut b = [0u8; 8];
            self.r.read_exact(&mut b)?;
            for &x in &b {
                self.h ^= u64::from(x);
                self.h = self.h.wrapping_mul(0x0000_0100_0000_01b3);
            }
            Ok(u64::from_le_bytes(b))
        }
    }
    let mut s = Stream {
        r: std::io::BufReader::with_capacity(1 << 16, file),
        h: 0xcbf2_9ce4_8422_2325,
    };
    let io = |e: std::io::Error| Error::io(&path, e);
    let magic = s.word().map_err(io)?;
    if magic.to_le_bytes() != *PART {
        return Err(bad("foreign: not a part of an ldem checkpoint".into()));
    }
    let (n, not_n) = (s.word().map_err(io)?, s.word().map_err(io)?);
    let step = s.word().map_err(io)?;
    let ranges = [0; 4].map(|_| s.word());
    let ranges: Vec<u64> = ranges.into_iter().collect::<Result<_, _>>().map_err(io)?;
    if n != !not_n || n != q.bytes {
        return Err(bad("corrupted: its length fields disagree".into()));
    }
    if step != saved.step || ranges != [q.lo, q.hi, q.bar_lo, q.bar_hi] {
        return Err(bad(format!(
            "of step {step} and ranges {ranges:?}, the manifest's {} and {:?}",
            saved.step,
            [q.lo, q.hi, q.bar_lo, q.bar_hi]
        )));
    }
    let (nodes, bars) = ((q.hi - q.lo) as usize, (q.bar_hi - q.bar_lo) as usize);
    if n != 8 * (8 + 6 * nodes as u64 + 2 * bars as u64) + 8 {
        return Err(bad("corrupted: its length does not fit its ranges".into()));
    }
    // The positions, then the velocities: kept until both are read.
    let mut x = Vec::with_capacity(nodes);
    for _ in 0..nodes {
        let c = [0; 3].map(|_| s.word());
        let c: Vec<u64> = c.into_iter().collect::<Result<_, _>>().map_err(io)?;
        x.push([c[0], c[1], c[2]].map(f64::from_bits));
    }
    for (k, x) in x.into_iter().enumerate() {
        let c = [0; 3].map(|_| s.word());
        let c: Vec<u64> = c.into_iter().collect::<Result<_, _>>().map_err(io)?;
        node(q.lo as usize + k, x, [c[0], c[1], c[2]].map(f64::from_bits));
    }
    let mut secant = Vec::with_capacity(bars);
    for _ in 0..bars {
        secant.push(f64::from_bits(s.word().map_err(io)?));
    }
    for (k, sec) in secant.into_iter().enumerate() {
        bar(
            q.bar_lo as usize + k,
            sec,
            f64::from_bits(s.word().map_err(io)?),
        );
    }
    let h = s.h;
    let mut t = [0u8; 8];
    s.r.read_exact(&mut t).map_err(io)?;
    let stored = u64::from_le_bytes(t);
    if stored != h || stored != q.hash {
        return Err(bad(format!(
            "corrupted: its checksum (FNV-1a 64) {stored:016x} does not match its content's {h:016x} (the manifest records {:016x})",
            q.hash
        )));
    }
    Ok(())
}

/// The whole lattice's state from a run in parts' files (for a run in one process, or part
/// 0's copy of the whole).
pub fn load_whole(dir: &Path, saved: &SavedParts) -> Result<SolverState, Error> {
    let (nn, nb) = (saved.nodes as usize, saved.bars as usize);
    let mut s = SolverState {
        step: saved.step,
        x: Vec::with_capacity(nn),
        v: Vec::with_capacity(nn),
        secant: Vec::with_capacity(nb),
        eps_max: Vec::with_capacity(nb),
        work: saved.work,
        damping: saved.damping,
    };
    for q in &saved.parts {
        read_part(
            dir,
            saved,
            q,
            |_, x, v| {
                s.x.push(x);
                s.v.push(v);
            },
            |_, a, b| {
                s.secant.push(a);
                s.eps_max.push(b);
            },
        )?;
    }
    if s.x.len() != nn || s.secant.len() != nb {
        return Err(Error::Case(format!(
            "{}: the checkpoint's parts hold {} nodes and {} bars, its manifest {nn} and {nb}",
            dir.join(FILE).display(),
            s.x.len(),
            s.secant.len()
        )));
    }
    Ok(s)
}

/// A part's share of a run in parts' state, read from the files that hold it (on any number
/// of parts): the positions and velocities of the part model's nodes `base..end` and the
/// states of its bars (halo bars, then own), as [`ldem_core::part::Distributed::restore_own`]
/// takes them. Only the share is kept (each file is read through once).
pub fn load_own(
    dir: &Path,
    saved: &SavedParts,
    part: &ldem_core::part::Part,
) -> Result<SolverState, Error> {
    let (base, end) = (part.base, part.end);
    let halo = &part.halo_ids;
    let nb = halo.len() + part.bar_hi - part.bar_lo;
    let mut s = SolverState {
        step: saved.step,
        x: vec![[f64::NAN; 3]; end - base],
        v: vec![[f64::NAN; 3]; end - base],
        secant: vec![f64::NAN; nb],
        eps_max: vec![f64::NAN; nb],
        work: saved.work,
        damping: saved.damping,
    };
    let (mut got_nodes, mut got_bars) = (0usize, 0usize);
    for q in &saved.parts {
        let (lo, hi, blo, bhi) = (
            q.lo as usize,
            q.hi as usize,
            q.bar_lo as usize,
            q.bar_hi as usize,
        );
        let nodes_here = lo < end && base < hi;
        let bars_here = (blo < part.bar_hi && part.bar_lo < bhi)
            || halo.iter().any(|&b| (blo..bhi).contains(&(b as usize)));
        if !nodes_here && !bars_here {
            continue;
        }
        // The halo bars in this file: `halo[h..]` from the first at or after `blo`.
        let mut h = halo.partition_point(|&b| (b as usize) < blo);
        read_part(
            dir,
            saved,
            q,
            |k, x, v| {
                if (base..end).contains(&k) {
                    s.x[k - base] = x;
                    s.v[k - base] = v;
                    got_nodes += 1;
                }
            },
            |b, a, e| {
                let at = if (part.bar_lo..part.bar_hi).contains(&b) {
                    Some(halo.len() + b - part.bar_lo)
                } else if halo.get(h).is_some_and(|&g| g as usize == b) {
                    h += 1;
                    Some(h - 1)
                } else {
                    None
                };
                if let Some(at) = at {
                    s.secant[at] = a;
                    s.eps_max[at] = e;
                    got_bars += 1;
                }
            },
        )?;
    }
    if got_nodes != end - base || got_bars != nb {
        return Err(Error::Case(format!(
            "{}: the checkpoint's parts hold {got_nodes} of part {}'s {} nodes and {got_bars} of its {nb} bars",
            dir.join(FILE).display(),
            part.index,
            end - base
        )));
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A checkpoint whose every number differs from every other (so that a field dropped,
    /// swapped with another or written as a default does not decode to the same value);
    /// `k` varies them and the flags between two checkpoints.
    fn sample(k: u64) -> Checkpoint {
        let mut next = 0.0_f64;
        let mut val = || {
            next += 1.0;
            // Non-round values of mixed sign and magnitude, all distinct.
            (next + 0.123_456_789 * k as f64)
                * 1.7e-3
                * if (next as u64).is_multiple_of(3) {
                    -1.0
                } else {
                    1.0
                }
        };
        let x: Vec<[f64; 3]> = (0..5).map(|_| [val(), val(), val()]).collect();
        let v: Vec<[f64; 3]> = (0..5).map(|_| [val(), val(), val()]).collect();
        let secant: Vec<f64> = (0..7).map(|_| val()).collect();
        let eps_max: Vec<f64> = (0..7).map(|_| val()).collect();
        let solver = SolverState {
            step: 12_345 + k,
            x,
            v,
            secant,
            eps_max,
            work: val(),
            damping: val(),
        };
        let r = Responses {
            stress_first_damage: val(),
            peak_stress: val(),
            strain_at_peak: val(),
            strain_at_end: val(),
            energy_elastic_max: val(),
            energy_kinetic_max: val(),
            energy_fracture_max: val(),
            energy_fracture_final: val(),
            energy_residual_max: val(),
            peak_load: val(),
            displacement_at_peak: val(),
            kinetic_ratio_at_peak: val(),
            steps: 12_000 + k,
            damaged_bars: 31 + k as usize,
            broken_bars: 17 + k as usize,
        };
        let run = RunState {
            r,
            largest: val(),
            residual_max: val(),
            first_damage: k.is_multiple_of(2),
            failed: k % 2 == 1,
            sample_every: 64 + k,
            rows: 3 + k,
        };
        let rows = (0..3)
            .map(|i| Sample {
                step: 100 * (i + 1) + k,
                time: val(),
                strain: val(),
                stress: val(),
                energies: Energies {
                    kinetic: val(),
                    elastic: val(),
                    fracture: val(),
                    damping: val(),
                    work: val(),
                },
                bars: BarSums {
                    elastic: val(),
                    fracture: val(),
                    damaged: 5 + i as usize,
                    broken: 2 + i as usize,
                },
                // Rows of different tests have different numbers of columns.
                extra: (0..i).map(|_| val()).collect(),
            })
            .collect();
        Checkpoint {
            case_text: format!("name = \"ckp-{k}\"\n[geometry]\nmodules = [3, 2, 2] # é ü\n"),
            solver: Saved::Whole(solver),
            run,
            rows,
            frames: vec![(0, 0.0), (200 + k, val()), (400 + k, val())],
            frame_every: 200 + k,
            events_bytes: 3000 + k,
        }
    }

    #[test]
    fn every_field_survives_encoding_and_decoding() {
        // Exact equality (no tolerance): the codec stores the bits of every f64.
        for k in 0..2 {
            let c = sample(k);
            let bytes = c.encode();
            let d = Checkpoint::decode(&bytes).unwrap();
            assert_eq!(d, c, "checkpoint {k}");
            // Both values of each flag went through (k = 0 and k = 1 swap them).
            assert_eq!(d.run.first_damage, k == 0);
            assert_eq!(d.run.failed, k == 1);
        }
        assert_ne!(sample(0), sample(1));
    }

    /// A whole state of 10 nodes and 14 bars in three parts (nodes 0..4, 4..7, 7..10; bars
    /// 0..6, 6..10, 10..14), saved as a run in parts saves it, with its manifest.
    fn saved_in_parts(dir: &Path) -> (SolverState, Checkpoint) {
        let whole = SolverState {
            step: 700,
            x: (0..10)
                .map(|i| [i as f64 + 0.1, -0.2 * i as f64, 1e-3 * i as f64])
                .collect(),
            v: (0..10)
                .map(|i| [0.5 - i as f64, 7.0 * i as f64, -1e-4])
                .collect(),
            secant: (0..14).map(|b| 1e9 + b as f64).collect(),
            eps_max: (0..14).map(|b| 1e-5 * b as f64).collect(),
            work: 1.25,
            damping: 0.375,
        };
        let cuts = [(0, 4, 0, 6), (4, 7, 6, 10), (7, 10, 10, 14)];
        let parts = cuts
            .iter()
            .enumerate()
            .map(|(k, &(lo, hi, blo, bhi))| {
                let own = SolverState {
                    x: whole.x[lo..hi].to_vec(),
                    v: whole.v[lo..hi].to_vec(),
                    secant: whole.secant[blo..bhi].to_vec(),
                    eps_max: whole.eps_max[blo..bhi].to_vec(),
                    ..whole.clone()
                };
                let r = [lo, hi, blo, bhi].map(|v| v as u64);
                let (file, bytes, hash) = write_part(dir, k, &own, r).unwrap();
                SavedPart {
                    lo: r[0],
                    hi: r[1],
                    bar_lo: r[2],
                    bar_hi: r[3],
                    file,
                    bytes,
                    hash,
                }
            })
            .collect();
        let mut ck = sample(3);
        ck.solver = Saved::Parts(SavedParts {
            step: 700,
            work: 1.25,
            damping: 0.375,
            nodes: 10,
            bars: 14,
            parts,
        });
        (whole, ck)
    }

    #[test]
    fn a_run_in_parts_saves_its_parts_files_and_a_manifest() {
        let d = tempfile::tempdir().unwrap();
        let (whole, ck) = saved_in_parts(d.path());
        // The manifest goes through its codec.
        let back = Checkpoint::decode(&ck.encode()).unwrap();
        assert_eq!(back, ck);
        assert_eq!(&ck.encode()[..8], MANIFEST);
        let Saved::Parts(p) = &back.solver else {
            panic!("a manifest")
        };
        assert_eq!(p.parts[1].file, "checkpoint.parts/step-700.part-1.bin");
        // The whole state from the three files (bit for bit: PartialEq on f64).
        assert_eq!(load_whole(d.path(), p).unwrap(), whole);
        // A part of another split (nodes 2..8 with bars 3 and 5 as its halo, own bars
        // 7..12) reads its share across the three files.
        let part = ldem_core::part::Part {
            index: 1,
            base: 2,
            lo: 4,
            hi: 7,
            end: 8,
            halo_bars: 2,
            bar_lo: 7,
            bar_hi: 12,
            constraints: Vec::new(),
            halo_ids: vec![3, 5],
        };
        let own = load_own(d.path(), p, &part).unwrap();
        assert_eq!(own.x, whole.x[2..8]);
        assert_eq!(own.v, whole.v[2..8]);
        let bars = [3, 5, 7, 8, 9, 10, 11];
        assert_eq!(own.secant, bars.map(|b| whole.secant[b]));
        assert_eq!(own.eps_max, bars.map(|b| whole.eps_max[b]));
        assert_eq!((own.step, own.work, own.damping), (700, 1.25, 0.375));
        // Older parts' files go once a newer manifest lists others.
        std::fs::write(d.path().join(part_file(600, 0)), b"old").unwrap();
        remove_other_parts(d.path(), p);
        let mut left: Vec<String> = std::fs::read_dir(d.path().join(PARTS_DIR))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(
            left,
            [
                "step-700.part-0.bin",
                "step-700.part-1.bin",
                "step-700.part-2.bin"
            ]
        );
    }

    #[test]
    fn a_damaged_or_missing_part_file_is_refused() {
        let d = tempfile::tempdir().unwrap();
        let (_, ck) = saved_in_parts(d.path());
        let Saved::Parts(p) = &ck.solver else {
            panic!("a manifest")
        };
        let f = d.path().join(&p.parts[2].file);
        let good = std::fs::read(&f).unwrap();
        // Every byte flipped in turn: refused each time (the length, the header against the
        // manifest, or the hash).
        for at in 0..good.len() {
            let mut b = good.clone();
            b[at] ^= 0x10;
            std::fs::write(&f, &b).unwrap();
            let e = load_whole(d.path(), p).unwrap_err().to_string();
            assert!(e.contains("step-700.part-2.bin"), "byte {at}: {e}");
        }
        std::fs::write(&f, &good[..good.len() - 1]).unwrap();
        let e = load_whole(d.path(), p).unwrap_err().to_string();
        assert!(e.contains("bytes where the manifest records"), "{e}");
        std::fs::remove_file(&f).unwrap();
        assert!(load_whole(d.path(), p).is_err());
        std::fs::write(&f, &good).unwrap();
        assert!(load_whole(d.path(), p).is_ok());
    }

    #[test]
    fn truncated_or_corrupt_checkpoints_are_refused() {
        let bytes = sample(0).encode();
        assert_eq!(&bytes[..8], MAGIC);
        // Every proper prefix, the empty one included, is an error, never a checkpoint.
        for n in 0..bytes.len() {
            match Checkpoint::decode(&bytes[..n]) {
                Err(e) => assert!(
                    if n >= HEAD {
                        e.starts_with("truncated")
                    } else {
                        e.starts_with("truncated") || e.starts_with("foreign")
                    },
                    "prefix of {n} bytes: {e}"
                ),
                Ok(_) => panic!("a prefix of {n} of {} bytes decoded", bytes.len()),
            }
        }
        // Every single-byte change anywhere, to every other value at a sample of positions
        // and to one other value everywhere, is refused as corrupted (or foreign, in the magic).
        for at in 0..bytes.len() {
            let values: Vec<u8> = if at % 97 == 0 {
                (0..=255).collect()
            } else {
                vec![bytes[at] ^ 0x10]
            };
            for v in values.into_iter().filter(|&v| v != bytes[at]) {
                let mut bad = bytes.clone();
                bad[at] = v;
                let e = Checkpoint::decode(&bad).unwrap_err();
                let ok = if at < 8 {
                    e.starts_with("foreign")
                } else {
                    // A larger length is read as a truncation, a smaller one as corruption,
                    // unless the complement disagrees first.
                    e.starts_with("corrupted") || (at < HEAD && e.starts_with("truncated"))
                };
                assert!(ok, "byte {at} set to {v}: {e}");
            }
        }
        // A length field inside the content past its end (that of the case text, after the
        // version), with the hash made to match, is refused before anything of that length
        // is allocated.
        let mut bad = bytes.clone();
        let at = HEAD + 8 + env!("CARGO_PKG_VERSION").len();
        let at = at + 8 + ldem_run::COMMIT.len();
        bad[at..at + 8].copy_from_slice(&u64::MAX.to_le_bytes());
        let end = bad.len() - 8;
        let h = fnv1a64(&bad[..end]);
        bad[end..].copy_from_slice(&h.to_le_bytes());
        assert!(
            Checkpoint::decode(&bad)
                .unwrap_err()
                .starts_with("corrupted")
        );
        for (magic, needle) in [
            (&b"LDEMCKP3"[..], "earlier format"),
            (b"XDEMCKP4", "not an ldem checkpoint"),
        ] {
            let mut other = bytes.clone();
            other[..8].copy_from_slice(magic);
            let e = Checkpoint::decode(&other).unwrap_err();
            assert!(e.starts_with("foreign") && e.contains(needle), "{e}");
        }
        // Another version, with a valid hash: foreign.
        let mut c = W(Vec::new());
        c.0.extend_from_slice(MAGIC);
        c.u64(0);
        c.u64(0);
        c.bytes(b"9.9.9");
        let n = c.0.len() as u64 + 8;
        c.0[8..16].copy_from_slice(&n.to_le_bytes());
        c.0[16..24].copy_from_slice(&(!n).to_le_bytes());
        let h = fnv1a64(&c.0);
        c.u64(h);
        let e = Checkpoint::decode(&c.0).unwrap_err();
        assert!(e.starts_with("foreign") && e.contains("9.9.9"), "{e}");
    }

    #[test]
    fn fnv1a64_is_the_reference_hash() {
        // The published test vectors of FNV-1a 64.
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a64(b"foobar"), 0x8594_4171_f739_67e8);
    }
}
