//! Files of a run directory: `case.toml`, `history.csv`, `summary.json`, `final.vtu`.

use ldem_case::Error;
use ldem_core::solver::Solver;
use ldem_core::tension::Sample;
use std::fmt::Write as _;
use std::path::Path;

/// Columns of `history.csv`, in order.
pub const HISTORY_COLUMNS: [&str; 12] = [
    "time",
    "strain",
    "stress",
    "energy_kinetic",
    "energy_elastic",
    "energy_fracture",
    "energy_damping",
    "work_external",
    "energy_residual",
    "damaged_bars",
    "broken_bars",
    "step",
];

/// The history as CSV text (numbers in Rust's shortest round-trip form): the columns of
/// [`HISTORY_COLUMNS`], then the test's own (`extra`, the names of each row's `extra` values).
pub fn history_csv(rows: &[Sample], extra: &[String]) -> String {
    let mut s = HISTORY_COLUMNS.join(",");
    for name in extra {
        s.push(',');
        s.push_str(name);
    }
    s.push('\n');
    for r in rows {
        let e = &r.energies;
        let _ = write!(
            s,
            "{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{},{},{}",
            r.time,
            r.strain,
            r.stress,
            e.kinetic,
            e.elastic,
            e.fracture,
            e.damping,
            e.work,
            e.residual(),
            r.bars.damaged,
            r.bars.broken,
            r.step
        );
        for v in &r.extra {
            let _ = write!(s, ",{v:e}");
        }
        s.push('\n');
    }
    s
}

/// Reads the rows of a `history.csv` written by [`history_csv`] back, exactly (the numbers
/// are in the shortest form that round-trips, so every f64 comes back with its bits), with
/// the names of the test's own columns. The bar sums that `history.csv` does not hold
/// (`bars.elastic`, `bars.fracture`) are the elastic and fracture energies of the row.
pub fn parse_history_csv(text: &str) -> Result<(Vec<Sample>, Vec<String>), String> {
    use ldem_core::solver::{BarSums, Energies};
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().ok_or("empty")?.split(',').collect();
    if header.len() < HISTORY_COLUMNS.len() || header[..HISTORY_COLUMNS.len()] != HISTORY_COLUMNS {
        return Err("not a history.csv of ldem (its columns differ)".into());
    }
    let extra: Vec<String> = header[HISTORY_COLUMNS.len()..]
        .iter()
        .map(|s| s.to_string())
        .collect();
    if !text.ends_with('\n') {
        return Err("its last line is not complete".into());
    }
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate() {
        let bad = |what: &str| format!("line {}: {what}", i + 2);
        let cells: Vec<&str> = line.split(',').collect();
        if cells.len() != header.len() {
            return Err(bad("a row of another width than the header"));
        }
        let f = |k: usize| cells[k].parse::<f64>().map_err(|_| bad(cells[k]));
        let u = |k: usize| cells[k].parse::<u64>().map_err(|_| bad(cells[k]));
        let energies = Energies {
            kinetic: f(3)?,
            elastic: f(4)?,
            fracture: f(5)?,
            damping: f(6)?,
            work: f(7)?,
        };
        rows.push(Sample {
            step: u(11)?,
            time: f(0)?,
            strain: f(1)?,
            stress: f(2)?,
            bars: BarSums {
                elastic: energies.elastic,
                fracture: energies.fracture,
                damaged: u(9)? as usize,
                broken: u(10)? as usize,
            },
            energies,
            extra: (HISTORY_COLUMNS.len()..cells.len())
                .map(f)
                .collect::<Result<_, _>>()?,
        });
    }
    Ok((rows, extra))
}

/// Writes a file atomically: the bytes go to a temporary file of a name no other writer uses
/// (`.NAME.PID.COUNTER.tmp`) in the target's folder, which is flushed to the disk (fsync),
/// renamed onto the target, and the folder flushed so that the rename is durable. A kill at
/// any moment leaves either the old file or the new one, never a mix; when any step fails
/// the temporary file is removed and the target is untouched.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    write_atomic_parts(path, &[bytes])
}

/// [`write_atomic`] of the file made of `parts` one after the other, written without
/// gathering them first.
pub fn write_atomic_parts(path: &Path, parts: &[impl AsRef<[u8]>]) -> Result<(), Error> {
    use std::io::Write;
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let tmp = dir.join(format!(
        ".{name}.{}.{}.tmp",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let written = (|| {
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
            .map_err(|e| Error::io(&tmp, e))?;
        for part in parts {
            f.write_all(part.as_ref()).map_err(|e| Error::io(&tmp, e))?;
        }
        f.sync_all().map_err(|e| Error::io(&tmp, e))?;
        drop(f);
        std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
        return written;
    }
    sync_dir(dir)
}

/// Removes the temporary files [`write_atomic`] leaves in `dir` when its process is killed
/// in the middle of a write (`.NAME.PID.COUNTER.tmp`). Only for a directory whose lock the
/// caller holds: no other process writes there, so every such file is stale.
pub fn remove_stale_temporaries(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        let Some(inner) = name.strip_prefix('.').and_then(|n| n.strip_suffix(".tmp")) else {
            continue;
        };
        // NAME.PID.COUNTER: the last two parts are numbers.
        let mut parts = inner.rsplitn(3, '.');
        let (counter, pid, base) = (parts.next(), parts.next(), parts.next());
        let numeric = |p: Option<&str>| {
            p.is_some_and(|p| !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit()))
        };
        if numeric(counter) && numeric(pid) && base.is_some_and(|b| !b.is_empty()) {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// Flushes a folder's entries to the disk (a rename or a new file in it becomes durable).
pub fn sync_dir(dir: &Path) -> Result<(), Error> {
    #[cfg(unix)]
    {
        let d = std::fs::File::open(dir).map_err(|e| Error::io(dir, e))?;
        d.sync_all().map_err(|e| Error::io(dir, e))?;
    }
    Ok(())
}

/// Appends a line to a file (created if missing) and flushes it to the disk: a journal.
/// The line is written with one `write` of a file opened for appending, so that lines of
/// several writers do not interleave.
pub fn append_line(path: &Path, line: &str) -> Result<(), Error> {
    use std::io::Write;
    let new = !path.exists();
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .create(true)
        .open(path)
        .map_err(|e| Error::io(path, e))?;
    let mut text = line.trim_end_matches('\n').to_string();
    text.push('\n');
    f.write_all(text.as_bytes())
        .map_err(|e| Error::io(path, e))?;
    f.sync_all().map_err(|e| Error::io(path, e))?;
    if new && let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        sync_dir(dir)?;
    }
    Ok(())
}

/// Numbers that VTK arrays hold, written little-endian.
pub trait LeBytes: Copy {
    /// Appends the value's little-endian bytes.
    fn put(self, out: &mut Vec<u8>);
}
macro_rules! le_bytes {
    ($($t:ty),*) => {$(impl LeBytes for $t {
        fn put(self, out: &mut Vec<u8>) {
            out.extend_from_slice(&self.to_le_bytes());
        }
    })*};
}
le_bytes!(f64, i32, i64, u8);

/// Uncompressed bytes per block of a compressed VTK array. VTK writes blocks of 32 KiB by
/// default and reads any size the header gives; larger blocks deflate a little smaller and
/// faster (each block starts a new zlib stream, with its own tables).
pub const VTK_BLOCK: usize = 256 * 1024;

/// The zlib level of the VTK arrays. Level 3 of the zlib-rs backend deflates the arrays of a
/// 4.5 M-bar state in a quarter of the time of its level 6 and a twelfth of that of
/// miniz_oxide's level 6, for files 4 % (broken specimen) to 6 % (intact) larger than the
/// latter's (docs/performance.md).
pub const VTK_LEVEL: u32 = 3;

/// Bytes at the start of a block deflated first, to tell whether the block is worth deflating.
pub const VTK_SAMPLE: usize = 16 * 1024;

/// A block whose first [`VTK_SAMPLE`] bytes deflate to more than this many tenths of their size
/// is stored (zlib level 0) rather than deflated: the floating-point fields of a broken state
/// (velocities, strains, forces) shrink by 5 to 7 % at a sixtieth of the speed of storing them
/// (docs/performance.md, "The end of a run").
pub const VTK_STORE_ABOVE_TENTHS: usize = 9;

/// One block as a zlib stream, appended to `out`: deflated at [`VTK_LEVEL`], or stored when
/// its first [`VTK_SAMPLE`] bytes barely shrink. The choice depends on the block's bytes alone,
/// so the stream is the same on any number of threads.
fn deflate_block(block: &[u8], out: &mut Vec<u8>) {
    let barely_shrinks = || {
        let mut sample = Vec::with_capacity(VTK_SAMPLE);
        zlib_stream(&block[..VTK_SAMPLE], VTK_LEVEL, &mut sample);
        10 * sample.len() > VTK_STORE_ABOVE_TENTHS * VTK_SAMPLE
    };
    let level = if block.len() > 2 * VTK_SAMPLE && barely_shrinks() {
        0
    } else {
        VTK_LEVEL
    };
    zlib_stream(block, level, out);
}

/// `bytes` as one zlib stream at `level`, appended to `out`.
fn zlib_stream(bytes: &[u8], level: u32, out: &mut Vec<u8>) {
    use flate2::Compression;
    use flate2::write::ZlibEncoder;
    use std::io::Write;
    let mut z = ZlibEncoder::new(out, Compression::new(level));
    // Writing into a Vec cannot fail.
    z.write_all(bytes).expect("compressing into memory");
    z.finish().expect("compressing into memory");
}

/// An array of a VTK file, not yet laid out: `values` numbers of one type, each given by
/// `value(k)` and written little-endian, so that any block of the array's bytes can be
/// made (and compressed) on its own, without the whole array in memory.
pub struct VtkArray<'a> {
    /// `Name` of the `DataArray`.
    pub name: &'a str,
    /// VTK type (`Float64`, `Int32`, `Int64`, `UInt8`).
    pub ty: &'a str,
    /// `NumberOfComponents` (the values are the components, flattened).
    pub components: usize,
    values: usize,
    size: usize,
    fill: Box<Fill<'a>>,
}

/// Appends the little-endian bytes of a range of an array's values.
type Fill<'a> = dyn Fn(std::ops::Range<usize>, &mut Vec<u8>) + Sync + 'a;

impl<'a> VtkArray<'a> {
    /// The array of `values` numbers `value(0)`, `value(1)`, ... (the components of a
    /// vector array flattened, node by node).
    pub fn new<T: LeBytes>(
        name: &'a str,
        ty: &'a str,
        components: usize,
        values: usize,
        value: impl Fn(usize) -> T + Sync + 'a,
    ) -> VtkArray<'a> {
        let size = std::mem::size_of::<T>();
        assert!(VTK_BLOCK.is_multiple_of(size), "a block holds whole values");
        VtkArray {
            name,
            ty,
            components,
            values,
            size,
            fill: Box::new(move |r, out| {
                for k in r {
                    value(k).put(out);
                }
            }),
        }
    }

    /// The array of the values of a slice.
    pub fn of<T: LeBytes + Sync>(
        name: &'a str,
        ty: &'a str,
        components: usize,
        values: &'a [T],
    ) -> VtkArray<'a> {
        VtkArray::new(name, ty, components, values.len(), move |k| values[k])
    }

    /// Uncompressed bytes.
    pub fn bytes(&self) -> usize {
        self.values * self.size
    }

    fn blocks(&self, block: usize) -> usize {
        self.bytes().div_ceil(block)
    }

    /// The uncompressed bytes of block `k` of `block` bytes, appended to `out`.
    fn block(&self, k: usize, block: usize, out: &mut Vec<u8>) {
        let per = block / self.size;
        (self.fill)(k * per..((k + 1) * per).min(self.values), out);
    }
}

/// Arrays in VTK's zlib block format with a 64-bit header, each `[nblocks, blocksize,
/// lastblocksize, compressed size of each block]` (little-endian `u64`s; `lastblocksize` is
/// the uncompressed size of a last partial block, 0 when every block is full), then the zlib
/// streams of its blocks, each of [`VTK_BLOCK`] uncompressed bytes but the last.
///
/// The blocks of all the arrays are made and deflated in parallel (on the current rayon
/// pool), each on its own: the bytes are the same on any number of threads. Returns each
/// array's compressed form, as its header and its blocks.
pub fn zlib_arrays(arrays: &[VtkArray<'_>]) -> Vec<Vec<Vec<u8>>> {
    zlib_arrays_in(arrays, VTK_BLOCK)
}

/// [`zlib_arrays`] in blocks of `block` bytes (a multiple of every value's size).
fn zlib_arrays_in(arrays: &[VtkArray<'_>], block: usize) -> Vec<Vec<Vec<u8>>> {
    use rayon::prelude::*;
    assert!(arrays.iter().all(|a| block.is_multiple_of(a.size)));
    let tasks: Vec<(usize, usize)> = arrays
        .iter()
        .enumerate()
        .flat_map(|(a, x)| (0..x.blocks(block)).map(move |k| (a, k)))
        .collect();
    let mut deflated: Vec<Vec<u8>> = tasks
        .par_iter()
        .map_init(
            || Vec::with_capacity(VTK_BLOCK),
            |raw, &(a, k)| {
                raw.clear();
                arrays[a].block(k, block, raw);
                let mut z = Vec::with_capacity(raw.len() / 4 + 64);
                deflate_block(raw, &mut z);
                // The blocks are held until the file is written: their size, not the
                // capacity a stream grew to (up to twice a stored block's).
                z.shrink_to_fit();
                z
            },
        )
        .collect();
    let mut rest = deflated.drain(..);
    arrays
        .iter()
        .map(|x| {
            let n = x.blocks(block);
            let mut head = Vec::with_capacity(8 * (3 + n));
            let blocks: Vec<Vec<u8>> = rest.by_ref().take(n).collect();
            for v in [n, block, x.bytes() % block] {
                head.extend_from_slice(&(v as u64).to_le_bytes());
            }
            for b in &blocks {
                head.extend_from_slice(&(b.len() as u64).to_le_bytes());
            }
            std::iter::once(head).chain(blocks).collect()
        })
        .collect()
}

/// An array's bytes in VTK's zlib block format (see [`zlib_arrays`]), deflated in parallel.
pub fn zlib_blocks(bytes: &[u8]) -> Vec<u8> {
    zlib_arrays(&[VtkArray::of("", "UInt8", 1, bytes)])
        .concat()
        .concat()
}

/// An upper bound of the size in bytes of a VTU file written by [`vtu`]: its 14 arrays
/// uncompressed (72 bytes per node and 81 per bar), plus per block of [`VTK_BLOCK`] bytes
/// deflate's worst case on data that does not compress (zlib's `deflateBound`: `n/4096 +
/// n/16384 + 19` bytes for `n` bytes, the 19 counted as 32) and its size word, plus the array
/// headers and the XML around them.
/// Compression makes the file about 3 times smaller than this on a specimen broken through
/// (the paper's case 1), 7 times on one with fewer damaged bars (its case 1a) and 20 times on
/// an intact one; by how much depends on the state.
pub fn vtu_bytes(nodes: usize, bars: usize) -> u64 {
    let raw = nodes as u64 * 72 + bars as u64 * 81;
    let blocks = raw.div_ceil(VTK_BLOCK as u64) + 14;
    let worst = (VTK_BLOCK as u64 >> 12) + (VTK_BLOCK as u64 >> 14) + 32;
    raw + blocks * (worst + 8) + 14 * 24 + 4096
}

/// The strain and the force of bar `b` in the state of the solver's last step (its
/// positions `x_n` and the bar state after that step).
fn bar_strain_force(solver: &Solver, b: usize) -> (f64, f64) {
    let m = solver.model();
    let x = solver.previous_positions();
    let [i, j] = m.ends[b];
    let l = ldem_core::lattice::distance(x[i as usize], x[j as usize]);
    let strain = (l - m.l0(b)) / m.l0(b);
    let mut st = solver.bar_state(b);
    (strain, ldem_core::law::force(&m.params(b), &mut st, strain))
}

/// The strain and the force of every bar in the state of the solver's last step (its
/// positions `x_n` and the bar states after that step), as `final.vtu` holds them.
pub fn final_bars(solver: &Solver) -> (Vec<f64>, Vec<f64>) {
    (0..solver.model().bar_count())
        .map(|b| bar_strain_force(solver, b))
        .unzip()
}

/// The state of a solver as a VTK XML unstructured grid: points at the current positions,
/// one line cell per bar; per bar `damage`, `strain`, `force`, `broken`, `family` and the
/// bar's parameters `stiffness_ea`, `peak_strain`, `fracture_energy_gf_af` (which carry the
/// random fields); per node
/// `displacement` and `velocity`. The arrays are zlib-compressed (VTK's
/// `vtkZLibDataCompressor`, 64-bit headers) and appended as raw binary; [`read_vtu`] reads
/// them back.
///
/// The state is that of the solver's last step: its positions `x_n` (the positions that step's
/// forces were computed from), the bar states after that step, and the velocities
/// `v_{n+1/2}`: exactly the state of the history row of that step.
///
/// Every value is computed where its block is compressed, in parallel (no array is gathered
/// first); the bytes do not depend on the number of threads.
pub fn vtu(solver: &Solver) -> Vec<u8> {
    vtu_parts(solver).concat()
}

/// [`vtu`]'s bytes in parts (the XML, each array's header and compressed blocks, the tail),
/// which one after the other are the file: for [`write_atomic_parts`], which writes them
/// without gathering them into one buffer as large as the file.
pub fn vtu_parts(solver: &Solver) -> Vec<Vec<u8>> {
    vtu_in(solver, VTK_BLOCK)
}

/// [`vtu_parts`] with its arrays in blocks of `block` bytes.
fn vtu_in(solver: &Solver, block: usize) -> Vec<Vec<u8>> {
    let m = solver.model();
    vtu_of(
        &Cut {
            solver,
            nodes: 0..m.node_count(),
            bars: 0..m.bar_count(),
            velocities: solver.velocities(),
            ids: None,
        },
        block,
    )
}

/// The piece of a run in parts' final state that part `piece.index` writes
/// (`final/piece-K.vtu`): the arrays of [`vtu`] over the part's nodes `lo..end` (its own,
/// then the second ends of its bars above them, which the next parts own too) and its own
/// bars, with each node's and bar's index in the whole lattice (`node`, `bar`). Its values
/// are those of the whole lattice's [`vtu`] at those nodes and bars, bit for bit. In parts, as
/// [`vtu_parts`] gives them.
pub fn vtu_piece(piece: &ldem_run::Piece<'_>) -> Vec<Vec<u8>> {
    let p = piece.part;
    let bars = p.halo_bars..piece.solver.model().bar_count();
    vtu_of(
        &Cut {
            solver: piece.solver,
            nodes: p.lo - p.base..p.end - p.base,
            bars,
            velocities: piece.velocities,
            ids: Some((p.lo as i64, p.bar_lo as i64)),
        },
        VTK_BLOCK,
    )
}

/// Writes the file of `parts` (as [`vtu_parts`] gives) as piece `index` of a parallel VTK
/// file into the folder `folder` of the run directory `dir` (made if need be), atomically:
/// the piece's name relative to `dir`.
pub(crate) fn write_piece(
    dir: &Path,
    folder: &str,
    index: usize,
    parts: &[Vec<u8>],
) -> Result<String, Error> {
    let name = format!("{folder}/piece-{index}.vtu");
    let at = dir.join(folder);
    std::fs::create_dir_all(&at).map_err(|e| Error::io(&at, e))?;
    write_atomic_parts(&dir.join(&name), parts)?;
    Ok(name)
}

/// [`vtu_piece`] of a whole lattice's solver: one piece, every node and bar (in parts).
pub fn vtu_whole_piece(solver: &Solver) -> Vec<Vec<u8>> {
    let m = solver.model();
    vtu_of(
        &Cut {
            solver,
            nodes: 0..m.node_count(),
            bars: 0..m.bar_count(),
            velocities: solver.velocities(),
            ids: Some((0, 0)),
        },
        VTK_BLOCK,
    )
}

/// What a VTU file is written from: the solver's nodes `nodes` (their velocities
/// `velocities`, one per node of the range) and bars `bars` (whose ends lie in `nodes`), and
/// for a piece the whole lattice's index of the range's first node and bar (arrays `node`
/// and `bar`).
struct Cut<'a> {
    solver: &'a Solver,
    nodes: std::ops::Range<usize>,
    bars: std::ops::Range<usize>,
    velocities: &'a [[f64; 3]],
    ids: Option<(i64, i64)>,
}

/// Where an array of a VTU file goes.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Section {
    PointData,
    CellData,
    Points,
    Cells,
}

/// The VTU file of `cut` ([`vtu`]) with its arrays in blocks of `block` bytes.
fn vtu_of(cut: &Cut<'_>, block: usize) -> Vec<Vec<u8>> {
    let solver = cut.solver;
    let m = solver.model();
    let (n0, b0) = (cut.nodes.start, cut.bars.start);
    let nn = cut.nodes.len();
    let nb = cut.bars.len();
    let x = &solver.previous_positions()[cut.nodes.clone()];
    let v = cut.velocities;
    let p0 = &m.positions[cut.nodes.clone()];
    let ends = &m.ends[cut.bars.clone()];
    let mut arrays = vec![
        (
            Section::PointData,
            VtkArray::new("displacement", "Float64", 3, 3 * nn, |k| {
                x[k / 3][k % 3] - p0[k / 3][k % 3]
            }),
        ),
        (
            Section::PointData,
            VtkArray::new("velocity", "Float64", 3, 3 * nn, |k| v[k / 3][k % 3]),
        ),
    ];
    if let Some((node0, _)) = cut.ids {
        arrays.push((
            Section::PointData,
            VtkArray::new("node", "Int64", 1, nn, move |k| node0 + k as i64),
        ));
    }
    arrays.extend([
        (
            Section::CellData,
            VtkArray::new("damage", "Float64", 1, nb, |b| {
                solver.bar_state(b0 + b).damage(&m.params(b0 + b))
            }),
        ),
        (
            Section::CellData,
            VtkArray::new("strain", "Float64", 1, nb, |b| {
                bar_strain_force(solver, b0 + b).0
            }),
        ),
        (
            Section::CellData,
            VtkArray::new("force", "Float64", 1, nb, |b| {
                bar_strain_force(solver, b0 + b).1
            }),
        ),
        (
            Section::CellData,
            VtkArray::new("broken", "Int32", 1, nb, |b| {
                i32::from(solver.bar_state(b0 + b).eps_max >= m.eps_r(b0 + b))
            }),
        ),
        (
            Section::CellData,
            VtkArray::new("family", "Int32", 1, nb, |b| m.family(b0 + b) as i32),
        ),
        (
            Section::CellData,
            VtkArray::new("stiffness_ea", "Float64", 1, nb, |b| m.ea(b0 + b)),
        ),
        (
            Section::CellData,
            VtkArray::new("peak_strain", "Float64", 1, nb, |b| m.eps_p(b0 + b)),
        ),
        (
            Section::CellData,
            VtkArray::new("fracture_energy_gf_af", "Float64", 1, nb, |b| {
                m.fracture_energy_of(b0 + b)
            }),
        ),
    ]);
    if let Some((_, bar0)) = cut.ids {
        arrays.push((
            Section::CellData,
            VtkArray::new("bar", "Int64", 1, nb, move |b| bar0 + b as i64),
        ));
    }
    arrays.extend([
        (
            Section::Points,
            VtkArray::new("Points", "Float64", 3, 3 * nn, |k| x[k / 3][k % 3]),
        ),
        (
            Section::Cells,
            VtkArray::new("connectivity", "Int64", 1, 2 * nb, |k| {
                ends[k / 2][k % 2] as i64 - n0 as i64
            }),
        ),
        (
            Section::Cells,
            VtkArray::new("offsets", "Int64", 1, nb, |b| 2 * (b as i64 + 1)),
        ),
        (
            Section::Cells,
            VtkArray::new("types", "UInt8", 1, nb, |_| 3u8),
        ),
    ]);
    let (sections, arrays): (Vec<Section>, Vec<VtkArray<'_>>) = arrays.into_iter().unzip();
    let compressed = zlib_arrays_in(&arrays, block);
    let mut xml = String::new();
    xml.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\" compressor=\"vtkZLibDataCompressor\">\n<UnstructuredGrid>\n");
    let _ = writeln!(
        xml,
        "<Piece NumberOfPoints=\"{nn}\" NumberOfCells=\"{nb}\">"
    );
    let mut offset = 0;
    let mut open: Option<Section> = None;
    for ((a, c), &section) in arrays.iter().zip(&compressed).zip(&sections) {
        if open != Some(section) {
            xml.push_str(match (open, section) {
                (None, _) => "<PointData Vectors=\"displacement\">\n",
                (_, Section::CellData) => "</PointData>\n<CellData Scalars=\"damage\">\n",
                (_, Section::Points) => "</CellData>\n<Points>\n",
                _ => "</Points>\n<Cells>\n",
            });
            open = Some(section);
        }
        let _ = writeln!(
            xml,
            "<DataArray type=\"{}\" Name=\"{}\" NumberOfComponents=\"{}\" format=\"appended\" offset=\"{offset}\"/>",
            a.ty, a.name, a.components
        );
        offset += c.iter().map(Vec::len).sum::<usize>();
    }
    xml.push_str("</Cells>\n</Piece>\n</UnstructuredGrid>\n<AppendedData encoding=\"raw\">\n_");
    const TAIL: &[u8] = b"\n</AppendedData>\n</VTKFile>\n";
    std::iter::once(xml.into_bytes())
        .chain(compressed.into_iter().flatten())
        .chain(std::iter::once(TAIL.to_vec()))
        .collect()
}

/// The parallel VTK file (`final.pvtu`) over `pieces` (their paths relative to it), each
/// written by [`vtu_piece`]: the arrays' names, types and components, then the pieces.
pub fn pvtu(pieces: &[String]) -> String {
    let mut xml = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"PUnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n<PUnstructuredGrid GhostLevel=\"0\">\n<PPointData Vectors=\"displacement\">\n",
    );
    let array = |xml: &mut String, ty: &str, name: &str, components: usize| {
        let _ = writeln!(
            xml,
            "<PDataArray type=\"{ty}\" Name=\"{name}\" NumberOfComponents=\"{components}\"/>"
        );
    };
    array(&mut xml, "Float64", "displacement", 3);
    array(&mut xml, "Float64", "velocity", 3);
    array(&mut xml, "Int64", "node", 1);
    xml.push_str("</PPointData>\n<PCellData Scalars=\"damage\">\n");
    for name in ["damage", "strain", "force"] {
        array(&mut xml, "Float64", name, 1);
    }
    array(&mut xml, "Int32", "broken", 1);
    array(&mut xml, "Int32", "family", 1);
    for name in ["stiffness_ea", "peak_strain", "fracture_energy_gf_af"] {
        array(&mut xml, "Float64", name, 1);
    }
    array(&mut xml, "Int64", "bar", 1);
    xml.push_str("</PCellData>\n<PPoints>\n");
    array(&mut xml, "Float64", "Points", 3);
    xml.push_str("</PPoints>\n");
    for p in pieces {
        let _ = writeln!(xml, "<Piece Source=\"{p}\"/>");
    }
    xml.push_str("</PUnstructuredGrid>\n</VTKFile>\n");
    xml
}

/// The arrays of a VTU file written by [`vtu`], read back.
#[derive(Debug, Clone, PartialEq)]
pub struct VtuArrays {
    /// `NumberOfPoints` of the piece.
    pub points: usize,
    /// `NumberOfCells` of the piece.
    pub cells: usize,
    /// Each array: name, VTK type (`Float64`, `Int32`, `Int64`, `UInt8`), components and its
    /// little-endian bytes, uncompressed.
    pub arrays: Vec<(String, String, usize, Vec<u8>)>,
}

impl VtuArrays {
    fn bytes_of(&self, name: &str, ty: &str) -> Result<&[u8], String> {
        let (_, t, _, b) = self
            .arrays
            .iter()
            .find(|a| a.0 == name)
            .ok_or_else(|| format!("no array {name}"))?;
        if t != ty {
            return Err(format!("array {name} is {t}, not {ty}"));
        }
        Ok(b)
    }

    /// The values of a `Float64` array.
    pub fn f64s(&self, name: &str) -> Result<Vec<f64>, String> {
        let b = self.bytes_of(name, "Float64")?;
        Ok(b.chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
            .collect())
    }

    /// The values of an `Int32` array.
    pub fn i32s(&self, name: &str) -> Result<Vec<i32>, String> {
        let b = self.bytes_of(name, "Int32")?;
        Ok(b.chunks_exact(4)
            .map(|c| i32::from_le_bytes(c.try_into().unwrap_or([0; 4])))
            .collect())
    }

    /// The values of an `Int64` array.
    pub fn i64s(&self, name: &str) -> Result<Vec<i64>, String> {
        let b = self.bytes_of(name, "Int64")?;
        Ok(b.chunks_exact(8)
            .map(|c| i64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
            .collect())
    }
}

/// The value of attribute `name` in an XML tag's text.
fn attribute<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let key = format!(" {name}=\"");
    let at = tag.find(&key)? + key.len();
    let len = tag[at..].find('"')?;
    Some(&tag[at..at + len])
}

/// Inflates one array in VTK's zlib block format (see [`zlib_blocks`]) starting at `data\[0\]`.
fn inflate_blocks(data: &[u8]) -> Result<Vec<u8>, String> {
    use std::io::Read;
    let word = |k: usize| -> Result<u64, String> {
        let b = data
            .get(8 * k..8 * k + 8)
            .ok_or("the appended data is truncated")?;
        Ok(u64::from_le_bytes(b.try_into().map_err(|_| "bad header")?))
    };
    let n = word(0)? as usize;
    let (block, last) = (word(1)? as usize, word(2)? as usize);
    if n > data.len() / 8 {
        return Err("a block header is corrupt".into());
    }
    let mut at = 8 * (3 + n);
    let mut out = Vec::with_capacity(n.saturating_mul(block));
    for k in 0..n {
        let size = word(3 + k)? as usize;
        let end = at
            .checked_add(size)
            .filter(|&e| e <= data.len())
            .ok_or("the appended data is truncated")?;
        let before = out.len();
        flate2::read::ZlibDecoder::new(&data[at..end])
            .read_to_end(&mut out)
            .map_err(|e| format!("a compressed block does not inflate: {e}"))?;
        let want = if k + 1 == n && last != 0 { last } else { block };
        if out.len() - before != want {
            return Err(format!(
                "a block inflates to {} bytes, its header says {want}",
                out.len() - before
            ));
        }
        at = end;
    }
    Ok(out)
}

/// Reads a VTU file written by [`vtu`] (raw appended arrays, zlib-compressed, 64-bit
/// headers). Files in other encodings, as other programs write them, are refused with the
/// reason.
pub fn read_vtu(bytes: &[u8]) -> Result<VtuArrays, String> {
    const MARK: &[u8] = b"<AppendedData encoding=\"raw\">";
    let at = bytes
        .windows(MARK.len())
        .position(|w| w == MARK)
        .ok_or("no raw appended data (not a VTU file written by ldem 0.1 or later)")?;
    let xml = std::str::from_utf8(&bytes[..at]).map_err(|_| "the XML header is not UTF-8")?;
    let under = bytes[at + MARK.len()..]
        .iter()
        .position(|&b| b == b'_')
        .ok_or("the appended data has no leading underscore")?;
    let data = &bytes[at + MARK.len() + under + 1..];
    let root = xml
        .find("<VTKFile ")
        .map(|k| &xml[k..k + xml[k..].find('>').unwrap_or(0)])
        .ok_or("no VTKFile element")?;
    if attribute(root, "compressor") != Some("vtkZLibDataCompressor")
        || attribute(root, "header_type") != Some("UInt64")
        || attribute(root, "byte_order") != Some("LittleEndian")
    {
        return Err("not zlib-compressed with 64-bit little-endian headers".into());
    }
    let piece = xml
        .find("<Piece ")
        .map(|k| &xml[k..k + xml[k..].find('>').unwrap_or(0)])
        .ok_or("no Piece element")?;
    let count = |name: &str| -> Result<usize, String> {
        attribute(piece, name)
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| format!("the Piece has no {name}"))
    };
    let (points, cells) = (count("NumberOfPoints")?, count("NumberOfCells")?);
    let mut arrays = Vec::new();
    for tag in xml.split("<DataArray ").skip(1) {
        let tag = format!(" {}", &tag[..tag.find('>').unwrap_or(tag.len())]);
        let tag = tag.as_str();
        let get = |k: &str| attribute(tag, k).ok_or_else(|| format!("a DataArray has no {k}"));
        let name = get("Name")?.to_string();
        if get("format")? != "appended" {
            return Err(format!("array {name} is not appended"));
        }
        let offset: usize = get("offset")?
            .parse()
            .map_err(|_| format!("array {name}: bad offset"))?;
        let components: usize = get("NumberOfComponents")?
            .parse()
            .map_err(|_| format!("array {name}: bad NumberOfComponents"))?;
        let values = inflate_blocks(data.get(offset..).ok_or("an offset is past the end")?)
            .map_err(|e| format!("array {name}: {e}"))?;
        arrays.push((name, get("type")?.to_string(), components, values));
    }
    Ok(VtuArrays {
        points,
        cells,
        arrays,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;

    #[test]
    fn zlib_blocks_header_and_round_trip() {
        // Three full blocks and a partial one, of data that compresses and data that does not.
        let n = 3 * VTK_BLOCK + 1000;
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        let bytes: Vec<u8> = (0..n)
            .map(|k| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                if k < VTK_BLOCK { 7 } else { x as u8 }
            })
            .collect();
        let z = zlib_blocks(&bytes);
        let word = |k: usize| u64::from_le_bytes(z[8 * k..8 * k + 8].try_into().unwrap());
        assert_eq!(word(0), 4);
        assert_eq!(word(1), VTK_BLOCK as u64);
        assert_eq!(word(2), 1000);
        let sizes: u64 = (0..4).map(|k| word(3 + k)).sum();
        assert_eq!(z.len() as u64, 8 * 7 + sizes);
        // The worst case vtu_bytes counts per block holds for data that does not compress.
        let worst = (VTK_BLOCK >> 12) + (VTK_BLOCK >> 14) + 32;
        assert!(
            z.len() <= n + 4 * (worst + 8) + 24,
            "{} > {n} + bound",
            z.len()
        );
        assert!(
            word(5) as usize > VTK_BLOCK - VTK_BLOCK / 100,
            "a random block barely shrinks"
        );
        // The constant block compresses to almost nothing, the random ones do not.
        assert!(word(3) < VTK_BLOCK as u64 / 200 && word(4) > VTK_BLOCK as u64 / 2);
        assert_eq!(inflate_blocks(&z).unwrap(), bytes);
        // A full last block has lastblocksize 0; no data, no blocks.
        assert_eq!(
            u64::from_le_bytes(zlib_blocks(&bytes[..VTK_BLOCK])[16..24].try_into().unwrap()),
            0
        );
        let empty = zlib_blocks(&[]);
        assert_eq!(empty.len(), 24);
        assert_eq!(inflate_blocks(&empty).unwrap(), Vec::<u8>::new());
        // A corrupt block is an error, not garbage.
        let mut bad = z.clone();
        let last = bad.len() - 3;
        bad[last] ^= 0xff;
        assert!(inflate_blocks(&bad).is_err());
    }

    #[test]
    fn a_block_that_barely_shrinks_is_stored_and_one_that_shrinks_is_deflated() {
        let mut x: u64 = 0x2545_f491_4f6c_dd1d;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        // Eight-byte values with one byte shared and seven random: deflate saves a few per
        // cent (fewer bits for the shared byte), less than a tenth.
        let barely: Vec<u8> = (0..VTK_BLOCK / 8)
            .flat_map(|_| ((next() >> 8) | 0x3f00_0000_0000_0000).to_le_bytes())
            .collect();
        // Doubles of a field: sign, exponent and the mantissa's top byte shared, the rest
        // random (5 of 8 bytes random: deflate saves more than a tenth, less than a half).
        let field: Vec<u8> = (0..VTK_BLOCK / 8)
            .flat_map(|_| (1.5 + (next() >> 24) as f64 * 2f64.powi(-41)).to_le_bytes())
            .collect();
        // A compressible start and a random rest: the sample speaks for the block.
        let mixed: Vec<u8> = (0..VTK_BLOCK)
            .map(|k| if k < VTK_SAMPLE { 0 } else { next() as u8 })
            .collect();
        let streams: Vec<Vec<u8>> = [&barely, &field, &mixed]
            .iter()
            .map(|b| {
                let mut z = Vec::new();
                deflate_block(b, &mut z);
                z
            })
            .collect();
        let mut deflated = Vec::new();
        zlib_stream(&barely, VTK_LEVEL, &mut deflated);
        let deflated = deflated.len();
        assert!(
            deflated < VTK_BLOCK && deflated > VTK_BLOCK * 9 / 10,
            "deflate would shrink the block a little: {deflated} of {VTK_BLOCK} bytes"
        );
        // Stored: the zlib header (2 bytes), deflate blocks of type 0 (the block's first
        // header byte's bits 1 and 2), each the bytes themselves after 5 bytes of header
        // (zlib-rs stores at least 16 KiB per block), and the checksum (4 bytes).
        let r = streams[0].len();
        assert!(
            r > VTK_BLOCK + 6 && r <= VTK_BLOCK + 6 + 5 * (VTK_BLOCK / 16_384),
            "the block that barely shrinks is stored: {r} bytes"
        );
        assert_eq!(streams[0][2] & 0b110, 0, "a stored block");
        assert_eq!(
            &streams[0][7..107],
            &barely[..100],
            "stored bytes appear as they are"
        );
        let (f, m) = (streams[1].len(), streams[2].len());
        assert!(
            f < VTK_BLOCK * 9 / 10 && f > VTK_BLOCK / 2,
            "the field block deflated: {f} of {VTK_BLOCK} bytes"
        );
        assert!(
            m < VTK_BLOCK - VTK_SAMPLE / 2,
            "the mixed block deflated: {m}"
        );
        for (z, raw) in streams.iter().zip([&barely, &field, &mixed]) {
            let mut out = Vec::new();
            flate2::read::ZlibDecoder::new(&z[..])
                .read_to_end(&mut out)
                .unwrap();
            assert_eq!(&out, raw);
        }
    }

    #[test]
    fn vtu_reads_back_and_is_bounded() {
        let case = ldem_case::Case::default_with(&[
            "geometry.modules=[6,2,2]".into(),
            "output.plots=false".into(),
        ])
        .unwrap();
        let r = ldem_run::run(&case, &ldem_run::RunOptions::default(), &mut ()).unwrap();
        let solver = r.solver.as_ref().unwrap();
        let bytes = vtu(solver);
        let m = solver.model();
        let (nn, nb) = (m.node_count(), m.bar_count());
        assert!((bytes.len() as u64) < vtu_bytes(nn, nb));
        let text = String::from_utf8_lossy(&bytes);
        assert!(text.contains("compressor=\"vtkZLibDataCompressor\""));
        assert!(text.contains("header_type=\"UInt64\""));
        let a = read_vtu(&bytes).unwrap();
        assert_eq!((a.points, a.cells), (nn, nb));
        let names: Vec<&str> = a.arrays.iter().map(|x| x.0.as_str()).collect();
        assert_eq!(
            names,
            [
                "displacement",
                "velocity",
                "damage",
                "strain",
                "force",
                "broken",
                "family",
                "stiffness_ea",
                "peak_strain",
                "fracture_energy_gf_af",
                "Points",
                "connectivity",
                "offsets",
                "types"
            ]
        );
        let p = a.f64s("Points").unwrap();
        let x: Vec<f64> = solver
            .previous_positions()
            .iter()
            .flatten()
            .copied()
            .collect();
        assert_eq!(p, x);
        let conn = a.i64s("connectivity").unwrap();
        assert_eq!(conn.len(), 2 * nb);
        assert_eq!([conn[2] as u32, conn[3] as u32], m.ends[1]);
        let broken = a.i32s("broken").unwrap();
        let want: Vec<i32> = solver.broken().iter().map(|&b| i32::from(b)).collect();
        assert_eq!(broken, want);
        assert!(a.i32s("Points").is_err());
        assert!(read_vtu(&bytes[..bytes.len() / 2]).is_err());
    }

    #[test]
    fn vtu_is_the_same_on_any_thread_count_and_holds_the_state() {
        let case = ldem_case::Case::default_with(&[
            // Enough bars for many blocks per bar array, loaded until bars soften and break.
            "geometry.modules=[40,8,8]".into(),
            "output.plots=false".into(),
            "run.end_strain=2.5e-4".into(),
        ])
        .unwrap();
        let r = ldem_run::run(&case, &ldem_run::RunOptions::default(), &mut ()).unwrap();
        let s = r.solver.as_ref().unwrap();
        let on = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| (vtu(s), vtu_in(s, 4096).concat()))
        };
        let (one, small) = on(1);
        assert_eq!((&one, &small), (&on(2).0, &on(2).1), "1 and 2 threads");
        assert_eq!((&one, &small), (&on(5).0, &on(5).1), "1 and 5 threads");
        let m = s.model();
        let nb = m.bar_count();
        assert!(
            8 * nb > 8 * 4096,
            "each Float64 bar array spans several small blocks"
        );
        // Small blocks hold the same arrays.
        assert_eq!(read_vtu(&small).unwrap(), read_vtu(&one).unwrap());
        let a = read_vtu(&one).unwrap();
        let broken = a.i32s("broken").unwrap();
        assert!(broken.contains(&1), "some bars broke");
        let (strain, force) = final_bars(s);
        // The values computed block by block are those of the serial functions, bit for bit.
        assert_eq!(a.f64s("strain").unwrap(), strain);
        assert_eq!(a.f64s("force").unwrap(), force);
        assert_eq!(a.f64s("damage").unwrap(), s.damage());
        let want: Vec<i32> = s.broken().iter().map(|&b| i32::from(b)).collect();
        assert_eq!(broken, want);
        let ea: Vec<f64> = (0..m.bar_count()).map(|b| m.ea(b)).collect();
        assert_eq!(a.f64s("stiffness_ea").unwrap(), ea);
        let gf: Vec<f64> = (0..nb).map(|b| m.fracture_energy_of(b)).collect();
        assert_eq!(a.f64s("fracture_energy_gf_af").unwrap(), gf);
        let fam: Vec<i32> = (0..m.bar_count()).map(|b| m.family(b) as i32).collect();
        assert_eq!(a.i32s("family").unwrap(), fam);
        let x = s.previous_positions();
        let disp: Vec<f64> = x
            .iter()
            .zip(&m.positions)
            .flat_map(|(p, q)| [p[0] - q[0], p[1] - q[1], p[2] - q[2]])
            .collect();
        assert_eq!(a.f64s("displacement").unwrap(), disp);
        let vel: Vec<f64> = s.velocities().iter().flatten().copied().collect();
        assert_eq!(a.f64s("velocity").unwrap(), vel);
        let offsets = a.i64s("offsets").unwrap();
        assert_eq!((offsets[0], offsets[nb - 1]), (2, 2 * nb as i64));
        let types = a.arrays.iter().find(|x| x.0 == "types").unwrap();
        assert!(types.3.len() == nb && types.3.iter().all(|&t| t == 3));
    }

    #[test]
    fn history_csv_reads_back_bit_for_bit() {
        use ldem_core::solver::{BarSums, Energies};
        // Awkward values: shortest forms of every length, subnormal, negative zero, huge.
        let vals = [
            0.1,
            -0.0,
            1.0 / 3.0,
            5e-324,
            1.7976931348623157e308,
            -2.5e-7,
            123_456_789.123_456_78,
            std::f64::consts::PI,
        ];
        let rows: Vec<_> = (0..8)
            .map(|i| {
                let v = |j: usize| vals[(i + j) % vals.len()];
                ldem_core::tension::Sample {
                    step: 10 * i as u64,
                    time: v(0),
                    strain: v(1),
                    stress: v(2),
                    energies: Energies {
                        kinetic: v(3),
                        elastic: v(4),
                        fracture: v(5),
                        damping: v(6),
                        work: v(7),
                    },
                    bars: BarSums {
                        elastic: v(4),
                        fracture: v(5),
                        damaged: i,
                        broken: i / 2,
                    },
                    extra: vec![v(1), v(6)],
                }
            })
            .collect();
        let extra = vec!["a".to_string(), "b".to_string()];
        let text = super::history_csv(&rows, &extra);
        let (back, names) = super::parse_history_csv(&text).unwrap();
        assert_eq!(names, extra);
        assert_eq!(back.len(), rows.len());
        for (a, b) in rows.iter().zip(&back) {
            assert_eq!(a.strain.to_bits(), b.strain.to_bits());
            assert_eq!(a.stress.to_bits(), b.stress.to_bits());
            assert_eq!(a.time.to_bits(), b.time.to_bits());
            assert_eq!(a.extra[0].to_bits(), b.extra[0].to_bits());
        }
        assert_eq!(back, rows);
        assert!(super::parse_history_csv(&text[..text.len() - 3]).is_err());
    }

    #[test]
    fn write_atomic_leaves_no_temporary() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("x.txt");
        super::write_atomic(&p, b"one").unwrap();
        super::write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        // A target that is a directory: the rename fails, the temporary is removed.
        std::fs::create_dir(d.path().join("sub")).unwrap();
        std::fs::write(d.path().join("sub").join("f"), b"").unwrap();
        assert!(super::write_atomic(&d.path().join("sub"), b"three").is_err());
        let names: Vec<String> = std::fs::read_dir(d.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
            .collect();
        let mut names = names;
        names.sort();
        assert_eq!(names, ["sub", "x.txt"]);
        // Temporaries of a killed writer are removed; other dot files are not.
        for n in [
            ".x.txt.123.4.tmp",
            ".a.b.9.0.tmp",
            ".keep.tmp",
            ".x.txt.12a.4.tmp",
        ] {
            std::fs::write(d.path().join(n), b"").unwrap();
        }
        super::remove_stale_temporaries(d.path());
        let mut names: Vec<String> = std::fs::read_dir(d.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
            .collect();
        names.sort();
        assert_eq!(names, [".keep.tmp", ".x.txt.12a.4.tmp", "sub", "x.txt"]);
    }
}
