//! The pictures of a run: `stress_strain`, `energies` and `final` (the paper's Figs. 3, 4, 5),
//! each as SVG and PNG, and the ParaView time series `lattice.pvd` with its frames.

use crate::output::write_atomic;
use ldem_case::Error;
use ldem_core::lattice::Family;
use ldem_core::solver::Solver;
use ldem_core::tension::Sample;
use ldem_plot::{LatticeView, LinePlot, LineStyle, Series, line_plot_svg, svg_to_png};
use std::path::Path;

fn plot_err(what: &str, e: impl std::fmt::Display) -> Error {
    Error::Numerical(format!("cannot draw {what}: {e}"))
}

/// Writes `NAME.svg` and `NAME.png` (rendered while the SVG is written).
pub fn write_svg_png(dir: &Path, name: &str, svg: &str) -> Result<(), Error> {
    let (svg_written, png) = rayon::join(
        || write_atomic(&dir.join(format!("{name}.svg")), svg.as_bytes()),
        || svg_to_png(svg).map_err(|e| plot_err(name, e)),
    );
    svg_written?;
    write_atomic(&dir.join(format!("{name}.png")), &png?)
}

/// The curves of a history: the stress-strain curve of a tension test, or the
/// load-displacement curve (and the load against the CMOD in bending) of the other tests,
/// whose stress is not uniform; and the energies. `columns` names each row's `extra` values.
pub fn curves(dir: &Path, title: &str, rows: &[Sample], columns: &[String]) -> Result<(), Error> {
    if rows.len() < 2 {
        return Ok(());
    }
    let col = |f: fn(&Sample) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    let extra = |name: &str| {
        columns
            .iter()
            .position(|c| c == name)
            .map(|k| rows.iter().map(|r| r.extra[k]).collect::<Vec<f64>>())
    };
    let (response, energies) = rayon::join(
        || response_curves(dir, title, &col, &extra),
        || energy_curves(dir, title, &col),
    );
    response.and(energies)
}

/// The stress-strain or load curves of [`curves`].
fn response_curves(
    dir: &Path,
    title: &str,
    col: &(dyn Fn(fn(&Sample) -> f64) -> Vec<f64> + Sync),
    extra: &(dyn Fn(&str) -> Option<Vec<f64>> + Sync),
) -> Result<(), Error> {
    match (extra("load"), extra("displacement")) {
        (Some(load), Some(disp)) => {
            let plot = LinePlot::new(
                format!("{title}: load against displacement"),
                "displacement [m]",
                "load [N]",
            );
            let s = [Series::new("load", disp, load.clone())];
            let svg = line_plot_svg(&plot, &s).map_err(|e| plot_err("load_displacement", e))?;
            write_svg_png(dir, "load_displacement", &svg)?;
            if let Some(cmod) = extra("cmod") {
                let plot = LinePlot::new(
                    format!("{title}: load against crack mouth opening"),
                    "CMOD [m]",
                    "load [N]",
                );
                let s = [Series::new("load", cmod, load)];
                let svg = line_plot_svg(&plot, &s).map_err(|e| plot_err("load_cmod", e))?;
                write_svg_png(dir, "load_cmod", &svg)?;
            }
        }
        _ => {
            let plot = LinePlot::new(
                format!("{title}: nominal stress against overall strain"),
                "overall strain [-]",
                "nominal stress [Pa]",
            );
            let s = [Series::new("stress", col(|r| r.strain), col(|r| r.stress))];
            let svg = line_plot_svg(&plot, &s).map_err(|e| plot_err("stress_strain", e))?;
            write_svg_png(dir, "stress_strain", &svg)?;
        }
    }
    Ok(())
}

/// The energies of [`curves`].
fn energy_curves(
    dir: &Path,
    title: &str,
    col: &(dyn Fn(fn(&Sample) -> f64) -> Vec<f64> + Sync),
) -> Result<(), Error> {
    let mut plot = LinePlot::new(format!("{title}: energies"), "time [s]", "energy [J]");
    plot.y2_label = Some("balance residual W - (K+U+F+D) [J]".into());
    let t = col(|r| r.time);
    let series = [
        Series::new("elastic", t.clone(), col(|r| r.energies.elastic)),
        Series::new("kinetic", t.clone(), col(|r| r.energies.kinetic)),
        Series::new("fracture (damage)", t.clone(), col(|r| r.energies.fracture)),
        Series::new("damping", t.clone(), col(|r| r.energies.damping)),
        Series::new("external work", t.clone(), col(|r| r.energies.work))
            .with_style(LineStyle::Dashed),
        Series::new("residual (right)", t, col(|r| r.energies.residual()))
            .with_style(LineStyle::Dashed)
            .on_right(),
    ];
    let svg = line_plot_svg(&plot, &series).map_err(|e| plot_err("energies", e))?;
    write_svg_png(dir, "energies", &svg)
}

/// The cracked lattice at the solver's current state.
pub fn lattice(dir: &Path, title: &str, solver: &Solver) -> Result<(), Error> {
    use rayon::prelude::*;
    let m = solver.model();
    let nb = m.bar_count();
    // As Solver::damage and Solver::broken, bar by bar in parallel.
    let damage: Vec<f64> = (0..nb)
        .into_par_iter()
        .map(|b| solver.bar_state(b).damage(&m.params(b)))
        .collect();
    let broken: Vec<bool> = (0..nb)
        .into_par_iter()
        .map(|b| solver.bar_state(b).eps_max >= m.eps_r(b))
        .collect();
    // The body's edges (`ldem_run::drawing::is_outline`).
    let full = (0..nb)
        .into_par_iter()
        .filter(|&b| m.family(b) == Family::CornerNormal)
        .map(|b| m.fracture_area(b))
        .reduce(|| 0.0, f64::max);
    let edges: Vec<[u32; 2]> = (0..nb)
        .into_par_iter()
        .filter(|&b| ldem_run::drawing::is_outline(m, b, full))
        .map(|b| m.ends[b])
        .collect();
    let mut view = LatticeView::new(solver.previous_positions(), &m.ends, &damage, &broken);
    view.outline = Some(&edges);
    view.title = final_title(title, solver.steps(), solver.dt());
    let svg = ldem_plot::lattice_svg(&view).map_err(|e| plot_err("final", e))?;
    write_svg_png(dir, "final", &svg)
}

fn final_title(title: &str, steps: u64, dt: f64) -> String {
    format!(
        "{title}: final state at t = {:.4e} s (bars coloured by damage, broken in red)",
        steps.saturating_sub(1) as f64 * dt
    )
}

/// [`lattice`] from what the parts of a run in parts gave of the final lattice (none holding
/// it whole): the same picture, bit for bit.
pub fn lattice_of_shares(
    dir: &Path,
    title: &str,
    s: &ldem_run::drawing::LatticeShares,
) -> Result<(), Error> {
    if let Some(i) = s.non_finite {
        return Err(plot_err(
            "final",
            format!("invalid input: node {i} has a non-finite coordinate"),
        ));
    }
    // Each drawn bar and outline segment with two nodes of its own.
    let mut nodes = Vec::with_capacity(2 * (s.bars.len() + s.outline.len()));
    let mut bars = Vec::with_capacity(s.bars.len());
    for d in &s.bars {
        bars.push([nodes.len() as u32, nodes.len() as u32 + 1]);
        nodes.extend(d.ends);
    }
    let mut edges = Vec::with_capacity(s.outline.len());
    for e in &s.outline {
        edges.push([nodes.len() as u32, nodes.len() as u32 + 1]);
        nodes.extend(e);
    }
    let damage: Vec<f64> = s.bars.iter().map(|d| d.damage).collect();
    let broken: Vec<bool> = s.bars.iter().map(|d| d.broken).collect();
    let mut view = LatticeView::new(&nodes, &bars, &damage, &broken);
    view.outline = Some(&edges);
    view.whole = Some(ldem_plot::WholeLattice {
        bars: s.total_bars,
        bounds: s.bounds,
    });
    view.title = final_title(title, s.steps, s.dt);
    let svg = ldem_plot::lattice_svg(&view).map_err(|e| plot_err("final", e))?;
    write_svg_png(dir, "final", &svg)
}

/// A ParaView time series: `lattice.pvd` naming `frames/frame_NNNNN.vtu`, or, in pieces
/// (`output.vtk_pieces`), `frames/frame_NNNNN.pvtu` over `frames/frame_NNNNN/piece-K.vtu`.
pub struct Frames {
    /// Steps between frames (doubles as the history's interval doubles).
    pub every: u64,
    written: Vec<(u64, f64)>,
    /// The frames are parallel VTK files over pieces.
    pieces: bool,
}

impl Frames {
    /// The frames written so far: (step, time).
    pub fn written(&self) -> &[(u64, f64)] {
        &self.written
    }

    /// Frames already written (from a checkpoint), continuing every `every` steps.
    pub fn resumed(every: u64, written: Vec<(u64, f64)>) -> Frames {
        Frames {
            every: every.max(1),
            written,
            pieces: false,
        }
    }

    /// Frames every `every` steps.
    pub fn new(every: u64) -> Frames {
        Frames {
            every: every.max(1),
            written: Vec::new(),
            pieces: false,
        }
    }

    /// The frames in pieces (`true`) or as one file each.
    pub fn in_pieces(mut self, pieces: bool) -> Frames {
        self.pieces = pieces;
        self
    }

    fn file(&self, step: u64) -> String {
        frame_file(step, self.pieces)
    }

    /// Whether the frame of step `step` is written.
    pub fn has(&self, step: u64) -> bool {
        self.written.last().map(|w| w.0) == Some(step)
    }

    /// The folder of the pieces of frame `step` (relative to the run directory).
    pub fn pieces_dir(step: u64) -> String {
        format!("frames/frame_{step:09}")
    }

    /// Whether the state of the solver's last step is due as a frame and not yet written.
    pub fn due(&self, steps: u64) -> bool {
        let Some(step) = steps.checked_sub(1) else {
            return false;
        };
        step.is_multiple_of(self.every) && !self.has(step)
    }

    /// Writes the frame of the solver's last step (see [`crate::output::vtu`]; in pieces, one
    /// piece of the whole lattice, [`crate::output::vtu_whole_piece`]), unless written.
    pub fn write(&mut self, dir: &Path, solver: &Solver) -> Result<(), Error> {
        let Some(step) = solver.steps().checked_sub(1) else {
            return Ok(());
        };
        if self.has(step) {
            return Ok(());
        }
        let d = dir.join("frames");
        std::fs::create_dir_all(&d).map_err(|e| Error::io(&d, e))?;
        if self.pieces {
            let folder = Self::pieces_dir(step);
            let parts = crate::output::vtu_whole_piece(solver);
            let piece = crate::output::write_piece(dir, &folder, 0, &parts)?;
            return self.write_pieces(dir, step, step as f64 * solver.dt(), &[piece]);
        }
        crate::output::write_atomic_parts(
            &dir.join(self.file(step)),
            &crate::output::vtu_parts(solver),
        )?;
        self.written.push((step, step as f64 * solver.dt()));
        Ok(())
    }

    /// Writes the parallel VTK file of frame `step` at time `time` over its `pieces` (their
    /// names relative to the run directory, every part's, written by the parts), unless
    /// written.
    pub fn write_pieces(
        &mut self,
        dir: &Path,
        step: u64,
        time: f64,
        pieces: &[String],
    ) -> Result<(), Error> {
        if self.has(step) {
            return Ok(());
        }
        // The pieces' names relative to the frame's file, which lies in frames/.
        let names: Vec<String> = pieces
            .iter()
            .map(|p| p.strip_prefix("frames/").unwrap_or(p).to_string())
            .collect();
        write_atomic(
            &dir.join(self.file(step)),
            crate::output::pvtu(&names).as_bytes(),
        )?;
        self.written.push((step, time));
        Ok(())
    }

    /// Keeps only the frames whose step is a multiple of `every` (after the history's interval
    /// doubled), deleting the others.
    pub fn thin(&mut self, dir: &Path, every: u64) {
        self.every = every.max(1);
        let keep = self.every;
        self.written.retain(|&(s, _)| {
            let ok = s % keep == 0;
            if !ok {
                let _ = std::fs::remove_file(dir.join(frame_file(s, false)));
                let _ = std::fs::remove_file(dir.join(frame_file(s, true)));
                let _ = std::fs::remove_dir_all(dir.join(Self::pieces_dir(s)));
            }
            ok
        });
    }

    /// Writes `lattice.pvd`.
    pub fn finish(&self, dir: &Path) -> Result<(), Error> {
        if self.written.is_empty() {
            return Ok(());
        }
        let mut s = String::from(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"1.0\" byte_order=\"LittleEndian\">\n<Collection>\n",
        );
        for &(step, t) in &self.written {
            s.push_str(&format!(
                "<DataSet timestep=\"{t:e}\" part=\"0\" file=\"{}\"/>\n",
                self.file(step)
            ));
        }
        s.push_str("</Collection>\n</VTKFile>\n");
        write_atomic(&dir.join("lattice.pvd"), s.as_bytes())
    }
}

/// The file of frame `step` (relative to the run directory): a parallel VTK file over pieces,
/// or one VTU file.
pub fn frame_file(step: u64, pieces: bool) -> String {
    if pieces {
        format!("frames/frame_{step:09}.pvtu")
    } else {
        format!("frames/frame_{step:09}.vtu")
    }
}
