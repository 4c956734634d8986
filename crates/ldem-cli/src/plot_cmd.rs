//! `ldem plot`: the histories of several runs on one set of axes (the paper's Fig. 3).

use crate::error::CliError;
use ldem_plot::{LinePlot, Series, line_plot_svg, svg_to_png};
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct PlotArgs {
    /// Run directories (each with history.csv, case.toml and summary.json).
    #[arg(required_unless_present = "csv")]
    pub runs: Vec<PathBuf>,
    /// Plot the columns of this CSV file instead of run directories' tables (any table with a
    /// header line: a study's size_effect.csv, a benchmark's results); its values must be
    /// numbers but in the `--by` column.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["runs", "dimensionless", "table"])]
    pub csv: Option<PathBuf>,
    /// With `--csv`: one line per distinct value of this column (in the order they first
    /// appear), labelled by it.
    #[arg(long, value_name = "COLUMN")]
    pub by: Option<String>,
    /// Output file, .png or .svg (both are written, the other beside it).
    #[arg(short, long, default_value = "plot.png")]
    pub out: PathBuf,
    /// The table of each run to plot from: history.csv, or one that `ldem events` writes
    /// (ae_events.csv, b_value.csv).
    #[arg(long, default_value = "history.csv", value_name = "FILE")]
    pub table: String,
    /// Column of the table on the x axis.
    #[arg(long, default_value = "strain")]
    pub x: String,
    /// Column of the table on the y axis.
    #[arg(long, default_value = "stress")]
    pub y: String,
    /// Logarithmic x axis.
    #[arg(long)]
    pub log_x: bool,
    /// Logarithmic y axis.
    #[arg(long)]
    pub log_y: bool,
    /// Dimensionless axes: stress / (E eps_p) and strain / eps_p (other columns as they are).
    #[arg(long)]
    pub dimensionless: bool,
}

/// A history table: header and rows of numbers.
pub struct History {
    pub file: String,
    pub header: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl History {
    /// Reads the table `file` (a CSV of numbers; an empty field is a missing value, NaN) of
    /// a run directory.
    pub fn read(dir: &Path, file: &str) -> Result<History, CliError> {
        if !dir.is_dir() {
            return Err(CliError::io(
                dir,
                "is not a run directory (it does not exist or is not a directory)",
            ));
        }
        let p = dir.join(file);
        let text = std::fs::read_to_string(&p).map_err(|e| {
            if e.kind() == std::io::ErrorKind::NotFound && file != "history.csv" {
                CliError::io(
                    &p,
                    "no such file: `ldem events RUN_DIR` writes ae_events.csv and b_value.csv of a run with output.events = true",
                )
            } else {
                CliError::io(&p, e)
            }
        })?;
        let (header, cells) = csv_cells(&p, &text)?;
        let rows = cells
            .iter()
            .enumerate()
            .map(|(k, row)| {
                (0..row.len())
                    .map(|c| number(&p, k, &header, row, c))
                    .collect::<Result<Vec<f64>, _>>()
            })
            .collect::<Result<_, _>>()?;
        Ok(History {
            file: file.to_string(),
            header,
            rows,
        })
    }

    /// The values of a column, or an error naming the columns there are.
    pub fn column(&self, name: &str, dir: &Path) -> Result<Vec<f64>, CliError> {
        let k = self.header.iter().position(|h| h == name).ok_or_else(|| {
            CliError::Usage(format!(
                "{}: {} has no column `{name}`; its columns are {}",
                dir.display(),
                self.file,
                self.header.join(", ")
            ))
        })?;
        Ok(self.rows.iter().map(|r| r[k]).collect())
    }
}

fn unit(col: &str) -> &'static str {
    match col {
        "time" => "[s]",
        "strain" => "[-]",
        "stress" => "[Pa]",
        "x" | "y" | "z" => "[m]",
        c if c.starts_with("energy")
            || c.starts_with("work")
            || c == "cumulative_energy"
            || c == "dissipated"
            || c == "released" =>
        {
            "[J]"
        }
        _ => "",
    }
}

/// E and eps_p of a run, from its case.toml and summary.json.
fn scales(dir: &Path) -> Result<(String, f64, f64), CliError> {
    let cp = dir.join("case.toml");
    let text = std::fs::read_to_string(&cp).map_err(|e| CliError::io(&cp, e))?;
    let case = ldem_case::case::Case::parse(&text, &cp.display().to_string(), &[])?;
    Ok((
        case.name.clone(),
        case.material.young_modulus,
        case.material().eps_p(),
    ))
}

/// The header and the rows of a CSV table (fields trimmed), every row as long as the header.
fn csv_cells<'t>(path: &Path, text: &'t str) -> Result<(Vec<String>, Vec<Vec<&'t str>>), CliError> {
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .ok_or_else(|| CliError::io(path, "is empty"))?
        .split(',')
        .map(|s| s.trim().to_string())
        .collect();
    let mut rows = Vec::new();
    for (k, l) in lines.enumerate() {
        let row: Vec<&str> = l.split(',').map(str::trim).collect();
        if row.len() != header.len() {
            return Err(CliError::io(
                path,
                format!(
                    "line {}: {} values for {} columns",
                    k + 2,
                    row.len(),
                    header.len()
                ),
            ));
        }
        rows.push(row);
    }
    Ok((header, rows))
}

/// Field `c` of row `k` (line `k + 2`) as a number; an empty field is a missing value, NaN.
fn number(
    path: &Path,
    k: usize,
    header: &[String],
    row: &[&str],
    c: usize,
) -> Result<f64, CliError> {
    match row[c] {
        "" => Ok(f64::NAN),
        s => s.parse::<f64>().map_err(|e| {
            CliError::io(
                path,
                format!("line {}, column `{}`: {s:?}: {e}", k + 2, header[c]),
            )
        }),
    }
}

/// The lines of a CSV file: `x` against `y`, one line per value of the column `by` (all rows
/// one line without it), in the order the values first appear.
fn csv_series(path: &Path, x: &str, y: &str, by: Option<&str>) -> Result<Vec<Series>, CliError> {
    let text = std::fs::read_to_string(path).map_err(|e| CliError::io(path, e))?;
    let (header, rows) = csv_cells(path, &text)?;
    let col = |name: &str| {
        header.iter().position(|h| h == name).ok_or_else(|| {
            CliError::Usage(format!(
                "{}: no column `{name}`; its columns are {}",
                path.display(),
                header.join(", ")
            ))
        })
    };
    let (kx, ky) = (col(x)?, col(y)?);
    let kb = by.map(col).transpose()?;
    let mut groups: Vec<(String, Vec<f64>, Vec<f64>)> = Vec::new();
    for (k, row) in rows.iter().enumerate() {
        let (xv, yv) = (
            number(path, k, &header, row, kx)?,
            number(path, k, &header, row, ky)?,
        );
        let key = kb.map_or(String::new(), |c| row[c].to_string());
        match groups.iter_mut().find(|g| g.0 == key) {
            Some(g) => {
                g.1.push(xv);
                g.2.push(yv);
            }
            None => groups.push((key, vec![xv], vec![yv])),
        }
    }
    Ok(groups
        .into_iter()
        .map(|(key, xs, ys)| {
            let label = match by {
                Some(b) => format!("{b} = {key}"),
                None => y.to_string(),
            };
            Series::new(&label, xs, ys)
        })
        .collect())
}

/// `ldem plot`.
pub fn plot(a: PlotArgs) -> Result<(), CliError> {
    let mut series = Vec::new();
    if a.by.is_some() && a.csv.is_none() {
        return Err(CliError::Usage(
            "--by groups the rows of a --csv file; run directories are one line each".into(),
        ));
    }
    if let Some(csv) = &a.csv {
        series = csv_series(csv, &a.x, &a.y, a.by.as_deref())?;
    }
    for dir in &a.runs {
        let h = History::read(dir, &a.table)?;
        let (name, e, eps_p) = scales(dir)?;
        let mut x = h.column(&a.x, dir)?;
        let mut y = h.column(&a.y, dir)?;
        if a.dimensionless {
            for (v, col) in [(&mut x, &a.x), (&mut y, &a.y)] {
                let f = match col.as_str() {
                    "stress" => 1.0 / (e * eps_p),
                    "strain" => 1.0 / eps_p,
                    _ => 1.0,
                };
                v.iter_mut().for_each(|z| *z *= f);
            }
        }
        let label = if a.runs.len() > 1
            && a.runs
                .iter()
                .filter(|d| scales(d).map(|s| s.0 == name).unwrap_or(false))
                .count()
                > 1
        {
            dir.display().to_string()
        } else {
            name
        };
        series.push(Series::new(&label, x, y));
    }
    let label = |col: &str| {
        if a.dimensionless && col == "stress" {
            "stress / (E eps_p) [-]".to_string()
        } else if a.dimensionless && col == "strain" {
            "strain / eps_p [-]".to_string()
        } else {
            format!("{col} {}", unit(col))
        }
    };
    let mut plot = LinePlot::new(format!("{} against {}", a.y, a.x), label(&a.x), label(&a.y));
    plot.log_x = a.log_x;
    plot.log_y = a.log_y;
    let svg =
        line_plot_svg(&plot, &series).map_err(|e| CliError::Usage(format!("cannot plot: {e}")))?;
    let (svg_path, png_path) = match a.out.extension().and_then(|e| e.to_str()) {
        Some("svg") => (a.out.clone(), a.out.with_extension("png")),
        Some("png") => (a.out.with_extension("svg"), a.out.clone()),
        _ => {
            return Err(CliError::Usage(format!(
                "--out {}: the file must end in .png or .svg",
                a.out.display()
            )));
        }
    };
    let png = svg_to_png(&svg).map_err(|e| CliError::Usage(format!("cannot render: {e}")))?;
    std::fs::write(&svg_path, &svg).map_err(|e| CliError::io(&svg_path, e))?;
    std::fs::write(&png_path, png).map_err(|e| CliError::io(&png_path, e))?;
    eprintln!(
        "ldem: wrote {} and {}",
        png_path.display(),
        svg_path.display()
    );
    Ok(())
}
