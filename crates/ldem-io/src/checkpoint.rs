//! Checkpoints: the full state of a run (solver, run bookkeeping, history so far, frames
//! written, and the case it belongs to), written atomically so that a kill at any moment
//! leaves the last complete checkpoint readable. Little-endian binary:
//! `LDEMCKP3`, the program version, the commit it was built from, the case (TOML text), then the numbers.

use ldem_case::Error;
use ldem_core::solver::{BarSums, Energies, SolverState};
use ldem_core::tension::{Responses, RunState, Sample};
use std::path::Path;

const MAGIC: &[u8; 8] = b"LDEMCKP3";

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
        let end = end.ok_or("the checkpoint is truncated")?;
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
            return Err("the checkpoint is truncated".into());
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
    for v in [
        r.stress_first_damage,
        r.peak_stress,
        r.strain_at_peak,
        r.strain_at_end,
        r.energy_elastic_max,
        r.energy_kinetic_max,
        r.energy_fracture_max,
        r.energy_fracture_final,
        r.energy_residual_max,
        r.peak_load,
        r.displacement_at_peak,
        r.kinetic_ratio_at_peak,
    ] {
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
    /// Encodes the checkpoint.
    pub fn encode(&self) -> Vec<u8> {
        let mut w = W(Vec::new());
        w.0.extend_from_slice(MAGIC);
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
        w.0
    }

    /// Decodes a checkpoint, refusing one of another version.
    pub fn decode(bytes: &[u8]) -> Result<Checkpoint, String> {
        let mut r = R { b: bytes, at: 0 };
        let magic = r.take(8)?;
        if magic == b"LDEMCKP1" || magic == b"LDEMCKP2" {
            return Err(
                "the checkpoint is of an earlier format of ldem: run the case again".into(),
            );
        }
        if magic != MAGIC {
            return Err("not an ldem checkpoint".into());
        }
        let version = String::from_utf8_lossy(&r.bytes()?).into_owned();
        if version != env!("CARGO_PKG_VERSION") {
            return Err(format!(
                "the checkpoint was written by ldem {version}, this is ldem {}: resume it with that version",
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
        Ok(Checkpoint {
            case_text,
            solver,
            run,
            rows,
            frames,
            frame_every,
        })
    }

    /// Reads the checkpoint of a run directory.
    pub fn read(dir: &Path) -> Result<Checkpoint, Error> {
        let p = dir.join(FILE);
        let bytes = std::fs::read(&p).map_err(|e| Error::io(&p, e))?;
        Checkpoint::decode(&bytes).map_err(|e| Error::Case(format!("{}: {e}", p.display())))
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
        // Every proper prefix, the empty one included, is an error, never a checkpoint.
        for n in 0..bytes.len() {
            match Checkpoint::decode(&bytes[..n]) {
                Err(e) => assert!(
                    e.contains("truncated") || e.contains("not an ldem checkpoint"),
                    "prefix of {n} bytes: {e}"
                ),
                Ok(_) => panic!("a prefix of {n} of {} bytes decoded", bytes.len()),
            }
        }
        // A length field past the end of the file (that of the case text, after the magic
        // and the version) is refused before anything of that length is allocated.
        let mut bad = bytes.clone();
        let at = 8 + 8 + env!("CARGO_PKG_VERSION").len();
        bad[at..at + 8].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(Checkpoint::decode(&bad).unwrap_err().contains("truncated"));
        let mut other = bytes;
        other[0] = b'X';
        assert!(
            Checkpoint::decode(&other)
                .unwrap_err()
                .contains("not an ldem checkpoint")
        );
    }
}
