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
//! A checkpoint is refused with a message that says why: it is truncated (shorter than its
//! recorded length), corrupted (its hash or its length fields do not match its content), or
//! foreign (not an ldem checkpoint, an earlier format, or another version of ldem).

use ldem_case::Error;
use ldem_core::solver::{BarSums, Energies, SolverState};
use ldem_core::tension::{Responses, RunState, Sample};
use std::path::Path;

const MAGIC: &[u8; 8] = b"LDEMCKP5";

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

/// Everything needed to continue a run.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    pub case_text: String,
    pub solver: SolverState,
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
    /// Where a run resumes from: the solver's state, the run's bookkeeping, the rows.
    pub fn into_resume(self) -> ldem_run::Resume {
        ldem_run::Resume {
            solver: self.solver,
            state: self.run,
            rows: self.rows,
        }
    }

    /// Encodes the checkpoint.
    pub fn encode(&self) -> Vec<u8> {
        let mut w = W(Vec::new());
        w.0.extend_from_slice(MAGIC);
        // The length fields, filled in at the end.
        w.u64(0);
        w.u64(0);
        w.bytes(env!("CARGO_PKG_VERSION").as_bytes());
        w.bytes(ldem_run::COMMIT.as_bytes());
        w.bytes(self.case_text.as_bytes());
        let s = &self.solver;
        w.u64(s.step);
        w.vec3(&s.x);
        w.vec3(&s.v);
        w.vecf(&s.secant);
        w.vecf(&s.eps_max);
        w.f64(s.work);
        w.f64(s.damping);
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
        if magic != MAGIC {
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
        let solver = SolverState {
            step: r.u64()?,
            x: r.vec3()?,
            v: r.vec3()?,
            secant: r.vecf()?,
            eps_max: r.vecf()?,
            work: r.f64()?,
            damping: r.f64()?,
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
            solver,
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
