//! `events.csv`: the catalogue of bar events of a run ([`ldem_run::catalogue`]), one line per
//! bar that reached its peak or broke, streamed as the run goes (memory does not grow with
//! the run). The file is appended to, not rewritten: a checkpoint records its length, and a
//! resumed run cuts it there before it appends, so that a run killed and resumed leaves the
//! same bytes as one that never stopped.

use ldem_case::Error;
use ldem_core::solver::BarEventKind;
use ldem_run::catalogue::BarRecord;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// File name of the catalogue in a run directory.
pub const FILE: &str = "events.csv";

/// The columns of `events.csv`.
pub const COLUMNS: [&str; 9] = [
    "step",
    "time",
    "kind",
    "bar",
    "x",
    "y",
    "z",
    "dissipated",
    "released",
];

/// The header line.
pub fn header() -> String {
    COLUMNS.join(",") + "\n"
}

/// Appends the line of `r` to `out` (numbers in Rust's shortest round-trip form).
pub fn push_line(out: &mut String, r: &BarRecord) {
    let _ = writeln!(
        out,
        "{},{:e},{},{},{:e},{:e},{:e},{:e},{:e}",
        r.step,
        r.time,
        r.kind.name(),
        r.bar,
        r.position[0],
        r.position[1],
        r.position[2],
        r.dissipated,
        r.released
    );
}

/// The whole file of `records`.
pub fn events_csv(records: &[BarRecord]) -> String {
    let mut s = header();
    for r in records {
        push_line(&mut s, r);
    }
    s
}

/// Reads `events.csv`; the error names the line and what is wrong with it.
pub fn parse_events_csv(text: &str) -> Result<Vec<BarRecord>, String> {
    let mut lines = text.lines();
    let head = lines.next().ok_or("empty file: no header")?;
    if head.trim() != COLUMNS.join(",") {
        return Err(format!(
            "line 1: the header is {head:?}, expected {:?}",
            COLUMNS.join(",")
        ));
    }
    let mut out = Vec::new();
    for (k, line) in lines.enumerate() {
        let n = k + 2;
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != COLUMNS.len() {
            return Err(format!(
                "line {n}: {} fields, expected {}",
                f.len(),
                COLUMNS.len()
            ));
        }
        let num = |i: usize| -> Result<f64, String> {
            f[i].trim()
                .parse::<f64>()
                .map_err(|_| format!("line {n}: {} = {:?} is not a number", COLUMNS[i], f[i]))
        };
        let int = |i: usize| -> Result<u64, String> {
            f[i].trim().parse::<u64>().map_err(|_| {
                format!(
                    "line {n}: {} = {:?} is not a whole number",
                    COLUMNS[i], f[i]
                )
            })
        };
        let kind = match f[2].trim() {
            "peak" => BarEventKind::Peak,
            "break" => BarEventKind::Break,
            other => {
                return Err(format!(
                    "line {n}: kind = {other:?}, expected \"peak\" or \"break\""
                ));
            }
        };
        let bar = u32::try_from(int(3)?).map_err(|_| format!("line {n}: bar out of range"))?;
        out.push(BarRecord {
            step: int(0)?,
            time: num(1)?,
            kind,
            bar,
            position: [num(4)?, num(5)?, num(6)?],
            dissipated: num(7)?,
            released: num(8)?,
        });
    }
    Ok(out)
}

/// Reads `events.csv` of a run directory.
pub fn read(dir: &Path) -> Result<Vec<BarRecord>, Error> {
    let path = dir.join(FILE);
    let text = std::fs::read_to_string(&path).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            Error::io(
                &path,
                "no such file: the run did not record its bar events; run the case with `--set output.events=true`",
            )
        } else {
            Error::io(&path, e)
        }
    })?;
    parse_events_csv(&text).map_err(|e| Error::Case(format!("{}: {e}", path.display())))
}

/// The catalogue of a run directory, written as the run goes.
pub struct EventsWriter {
    path: PathBuf,
    file: std::io::BufWriter<std::fs::File>,
    /// Bytes in the file once the buffer is written.
    bytes: u64,
    line: String,
}

impl EventsWriter {
    /// A new catalogue with its header (an existing file is replaced).
    pub fn create(dir: &Path) -> Result<EventsWriter, Error> {
        let path = dir.join(FILE);
        let head = header();
        crate::output::write_atomic(&path, head.as_bytes())?;
        EventsWriter::open(path, head.len() as u64)
    }

    /// The catalogue of an interrupted run, cut at `bytes` (the checkpoint's record of it).
    pub fn resume(dir: &Path, bytes: u64) -> Result<EventsWriter, Error> {
        let path = dir.join(FILE);
        let len = std::fs::metadata(&path)
            .map_err(|e| Error::io(&path, e))?
            .len();
        if len < bytes {
            return Err(Error::Case(format!(
                "{}: {len} bytes, but the checkpoint was taken when it had {bytes}: the file was cut or replaced; run the case again",
                path.display()
            )));
        }
        let f = std::fs::OpenOptions::new()
            .write(true)
            .open(&path)
            .map_err(|e| Error::io(&path, e))?;
        f.set_len(bytes).map_err(|e| Error::io(&path, e))?;
        f.sync_all().map_err(|e| Error::io(&path, e))?;
        EventsWriter::open(path, bytes)
    }

    fn open(path: PathBuf, bytes: u64) -> Result<EventsWriter, Error> {
        let f = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .map_err(|e| Error::io(&path, e))?;
        Ok(EventsWriter {
            path,
            file: std::io::BufWriter::with_capacity(1 << 16, f),
            bytes,
            line: String::new(),
        })
    }

    /// Adds records.
    pub fn write(&mut self, records: impl Iterator<Item = BarRecord>) -> Result<(), Error> {
        self.line.clear();
        for r in records {
            push_line(&mut self.line, &r);
        }
        self.file
            .write_all(self.line.as_bytes())
            .map_err(|e| Error::io(&self.path, e))?;
        self.bytes += self.line.len() as u64;
        Ok(())
    }

    /// Writes what is buffered to the file; with `sync`, to the disk too.
    pub fn flush(&mut self, sync: bool) -> Result<(), Error> {
        self.file.flush().map_err(|e| Error::io(&self.path, e))?;
        if sync {
            self.file
                .get_ref()
                .sync_data()
                .map_err(|e| Error::io(&self.path, e))?;
        }
        Ok(())
    }

    /// The file's length once flushed.
    pub fn bytes(&self) -> u64 {
        self.bytes
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Vec<BarRecord> {
        vec![
            BarRecord {
                step: 12,
                time: 1.234_567_890_123e-5,
                kind: BarEventKind::Peak,
                bar: 7,
                position: [0.1, -2.5e-3, 1.0 / 3.0],
                dissipated: 1.0e-300,
                released: 0.0,
            },
            BarRecord {
                step: 40,
                time: 4.0e-5,
                kind: BarEventKind::Break,
                bar: 4_000_000_000,
                position: [0.7, 0.0, -0.0],
                dissipated: 2.0 / 7.0,
                released: 1.0 / 7.0,
            },
        ]
    }

    #[test]
    fn the_file_reads_back_bit_for_bit() {
        let r = sample();
        let back = parse_events_csv(&events_csv(&r)).unwrap();
        assert_eq!(back.len(), 2);
        for (a, b) in r.iter().zip(&back) {
            assert_eq!((a.step, a.kind, a.bar), (b.step, b.kind, b.bar));
            assert_eq!(a.time.to_bits(), b.time.to_bits());
            assert_eq!(a.dissipated.to_bits(), b.dissipated.to_bits());
            assert_eq!(a.released.to_bits(), b.released.to_bits());
            for k in 0..3 {
                assert_eq!(a.position[k].to_bits(), b.position[k].to_bits());
            }
        }
    }

    #[test]
    fn bad_lines_are_named() {
        let mut text = events_csv(&sample());
        text.push_str("41,1e-5,bend,3,0,0,0,0,0\n");
        let e = parse_events_csv(&text).unwrap_err();
        assert!(e.contains("line 4") && e.contains("bend"), "{e}");
        let e = parse_events_csv("step,time\n").unwrap_err();
        assert!(e.contains("header"), "{e}");
        let e = parse_events_csv(&(header() + "1,x,peak,1,0,0,0,0,0\n")).unwrap_err();
        assert!(e.contains("line 2") && e.contains("time"), "{e}");
    }

    #[test]
    fn a_resumed_writer_cuts_the_file_at_the_checkpoint() {
        let dir = tempfile::tempdir().unwrap();
        let r = sample();
        let mut w = EventsWriter::create(dir.path()).unwrap();
        w.write(r[..1].iter().copied()).unwrap();
        w.flush(true).unwrap();
        let at = w.bytes();
        // Written after the checkpoint, then killed.
        w.write(r[1..].iter().copied()).unwrap();
        w.flush(false).unwrap();
        drop(w);
        let mut w = EventsWriter::resume(dir.path(), at).unwrap();
        w.write(r[1..].iter().copied()).unwrap();
        w.flush(true).unwrap();
        let text = std::fs::read_to_string(dir.path().join(FILE)).unwrap();
        assert_eq!(text, events_csv(&r));
        assert_eq!(w.bytes(), text.len() as u64);
        // A file shorter than the checkpoint says is refused, and left as it is.
        let e = EventsWriter::resume(dir.path(), text.len() as u64 + 1)
            .err()
            .unwrap();
        assert!(e.to_string().contains("checkpoint"), "{e}");
        assert_eq!(
            std::fs::read_to_string(dir.path().join(FILE)).unwrap(),
            text
        );
    }
}
