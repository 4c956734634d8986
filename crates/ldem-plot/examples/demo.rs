//! Writes one example of each picture into a folder (default `/tmp/ldem-plot-demo`):
//! `cargo run -p ldem-plot --example demo -- OUT_DIR`.

use std::path::{Path, PathBuf};

use ldem_plot::{
    ErrorBar, LatticeView, LinePlot, LineStyle, Series, error_bar_plot_svg, lattice_picture,
    line_plot_svg, svg_to_png,
};

fn save(dir: &Path, name: &str, svg: &str) -> Result<(), Box<dyn std::error::Error>> {
    std::fs::write(dir.join(format!("{name}.svg")), svg)?;
    std::fs::write(dir.join(format!("{name}.png")), svg_to_png(svg)?)?;
    println!("{name}: {} bytes of SVG", svg.len());
    Ok(())
}

/// A quasi-brittle softening curve: linear up to the peak, then exponential softening.
fn softening(e: f64, peak_strain: f64, young: f64, decay: f64) -> f64 {
    if e <= peak_strain {
        young * e
    } else {
        young * peak_strain * (-(e - peak_strain) / decay).exp()
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "/tmp/ldem-plot-demo".into()),
    );
    std::fs::create_dir_all(&dir)?;

    // Fig. 3: stress-strain
    let strain: Vec<f64> = (0..400).map(|i| i as f64 * 1e-6).collect();
    let curves: Vec<Series> = [("Y1", 1.0), ("Y1a", 0.92), ("Y2", 0.8), ("Y2a", 0.75)]
        .iter()
        .enumerate()
        .map(|(k, &(name, f))| {
            let y = strain
                .iter()
                .map(|&e| softening(e, 1e-4 * f, 3.0e10, 4e-5 * f) / 1e6)
                .collect();
            let s = Series::new(name, strain.clone(), y);
            if k % 2 == 1 {
                s.with_style(LineStyle::Dashed)
            } else {
                s
            }
        })
        .collect();
    let plot = LinePlot::new(
        "Stress versus strain (uniaxial tension)",
        "overall strain ε [-]",
        "stress σ [MPa]",
    );
    save(&dir, "stress_strain", &line_plot_svg(&plot, &curves)?)?;

    // Fig. 4: energies over time, residual on the right axis
    let t: Vec<f64> = (0..2000).map(|i| i as f64 * 1e-6).collect();
    let elastic: Vec<f64> = t
        .iter()
        .map(|&t| 12.0 * (t / 1e-3).powi(2) * (-(t / 1.2e-3).powi(4)).exp())
        .collect();
    let damaged: Vec<f64> = t
        .iter()
        .map(|&t| 6.0 / (1.0 + (-(t - 1.2e-3) / 1e-4).exp()))
        .collect();
    let kinetic: Vec<f64> = t
        .iter()
        .map(|&t| 0.8 * (-((t - 1.3e-3) / 1.5e-4).powi(2)).exp())
        .collect();
    let residual: Vec<f64> = t
        .iter()
        .map(|&t| 2e-3 * (t * 4e3).sin() * t / 2e-3)
        .collect();
    let mut eplot = LinePlot::new("Energies", "time t [s]", "energy [J]");
    eplot.y2_label = Some("balance residual [J]".into());
    let energies = [
        Series::new("elastic", t.clone(), elastic),
        Series::new("kinetic", t.clone(), kinetic),
        Series::new("damage", t.clone(), damaged),
        Series::new("residual (right axis)", t.clone(), residual)
            .with_style(LineStyle::Dashed)
            .on_right(),
    ];
    save(&dir, "energies", &line_plot_svg(&eplot, &energies)?)?;

    // size effect, log-log
    let sizes = [0.05, 0.1, 0.2, 0.4, 0.8];
    let bars: Vec<ErrorBar> = sizes
        .iter()
        .map(|&d: &f64| {
            let y = 3.2 / (1.0 + d / 0.15).sqrt();
            ErrorBar {
                x: d,
                y,
                y_low: 0.9 * y,
                y_high: 1.1 * y,
            }
        })
        .collect();
    let fit_x: Vec<f64> = (0..60).map(|i| 0.03 * 1.07f64.powi(i)).collect();
    let fit_y = fit_x
        .iter()
        .map(|d| 3.2 / (1.0 + d / 0.15).sqrt())
        .collect();
    let mut splot = LinePlot::new("Size effect", "size D [m]", "nominal strength σN [MPa]");
    splot.log_x = true;
    splot.log_y = true;
    let svg = error_bar_plot_svg(
        &splot,
        &[("LDEM (mean, min-max)".to_string(), bars)],
        &[Series::new("Bažant SEL fit", fit_x, fit_y).with_style(LineStyle::Dashed)],
    )?;
    save(&dir, "size_effect", &svg)?;

    // Fig. 5: a prism 16 x 8 x 8 cells, cubic lattice with face diagonals, cracked near x = 12
    let (nx, ny, nz) = (32usize, 8usize, 8usize);
    let id = |i: usize, j: usize, k: usize| (i * (ny + 1) + j) * (nz + 1) + k;
    let mut nodes = Vec::new();
    for i in 0..=nx {
        for j in 0..=ny {
            for k in 0..=nz {
                nodes.push([i as f64 * 0.01, j as f64 * 0.01, k as f64 * 0.01]);
            }
        }
    }
    let mut bars = Vec::new();
    for i in 0..=nx {
        for j in 0..=ny {
            for k in 0..=nz {
                let a = id(i, j, k) as u32;
                if i < nx {
                    bars.push([a, id(i + 1, j, k) as u32]);
                }
                if j < ny {
                    bars.push([a, id(i, j + 1, k) as u32]);
                }
                if k < nz {
                    bars.push([a, id(i, j, k + 1) as u32]);
                }
                if i < nx && k < nz {
                    bars.push([a, id(i + 1, j, k + 1) as u32]);
                }
            }
        }
    }
    let crack_x = |z: f64| 0.24 + 0.02 * (z * 300.0).sin();
    let mut damage = Vec::new();
    let mut broken = Vec::new();
    for b in &bars {
        let (p, q) = (nodes[b[0] as usize], nodes[b[1] as usize]);
        let mid = [(p[0] + q[0]) / 2.0, (p[2] + q[2]) / 2.0];
        let dist = (mid[0] - crack_x(mid[1])).abs();
        let crosses = (p[0] - crack_x(p[2])) * (q[0] - crack_x(q[2])) < 0.0;
        broken.push(crosses);
        damage.push(if crosses {
            1.0
        } else {
            (1.0 - dist / 0.04).max(0.0)
        });
    }
    // open the crack: move nodes right of it
    let current: Vec<[f64; 3]> = nodes
        .iter()
        .map(|p| {
            if p[0] > crack_x(p[2]) {
                [p[0] + 0.004, p[1], p[2]]
            } else {
                *p
            }
        })
        .collect();
    let mut view = LatticeView::new(&current, &bars, &damage, &broken);
    view.reference = Some(&nodes);
    view.displacement_scale = 1.0;
    view.title = format!("Final configuration ({} bars)", bars.len());
    let pic = lattice_picture(&view)?;
    save(&dir, "lattice", &pic.svg)?;
    // the same with a small budget, as a large lattice would be drawn
    view.max_bars = 5000;
    view.title = "Final configuration (only damaged bars shown)".into();
    save(&dir, "lattice_damaged_only", &lattice_picture(&view)?.svg)?;
    Ok(())
}
