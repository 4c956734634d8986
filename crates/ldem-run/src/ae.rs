//! Acoustic emission from bar ruptures: ruptures grouped into events as a sensor network sees
//! them, their magnitudes, and the Gutenberg-Richter b-value by Aki's maximum-likelihood
//! estimator above a completeness magnitude.
//!
//! - **Events.** Ruptures are taken in time order (ties by bar index). A rupture joins the
//!   latest open event when it comes at most `window` seconds after that event's last rupture
//!   and lies within `radius` metres of one of its ruptures (single linkage); otherwise it
//!   opens an event. An event's time is that of its first rupture, its centroid the
//!   energy-weighted mean of its ruptures' positions (the plain mean when every energy is
//!   zero), its energy the sum of theirs.
//! - **Magnitude.** `M = log10(E / E_ref)` with `E_ref = 1 J` by default: the energy
//!   magnitude of AE practice, `M` of an event of 1 J is 0.
//! - **b-value.** For magnitudes continuous above the completeness magnitude `Mc`, Aki's (1965)
//!   maximum-likelihood estimate is `b = log10(e) / (mean(M) - Mc)`, with the standard error
//!   `b / sqrt(n)` (Aki 1965); Shi and Bolt's (1982) standard error,
//!   `2.30 b^2 sqrt(sum (M_i - mean M)^2 / (n (n - 1)))`, is given beside it.
//! - **Completeness.** `Mc` is chosen from the data by the maximum-curvature method (Wiemer and
//!   Wyss 2000): the centre of the most populated magnitude bin (bins of 0.1), plus 0.2
//!   (Woessner and Wiemer 2005's correction for its known underestimate).

use crate::catalogue::BarRecord;
use ldem_case::Case;
pub use ldem_case::case::AeEnergy;
use ldem_core::experiment::Sample;
use ldem_core::solver::BarEventKind;

/// One bar rupture.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rupture {
    /// Time \[s\].
    pub time: f64,
    /// The bar.
    pub bar: u32,
    /// The bar's midpoint \[m\].
    pub position: [f64; 3],
    /// The energy it released \[J\].
    pub energy: f64,
}

/// An acoustic-emission event: ruptures close in time and space.
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    /// The time of its first rupture \[s\].
    pub time: f64,
    /// The energy-weighted centroid of its ruptures \[m\].
    pub centroid: [f64; 3],
    /// Its ruptures.
    pub bars: usize,
    /// The sum of their energies \[J\].
    pub energy: f64,
}

impl Event {
    /// `log10(energy / reference)`; `None` for an event without energy.
    pub fn magnitude(&self, reference: f64) -> Option<f64> {
        (self.energy > 0.0 && reference > 0.0).then(|| (self.energy / reference).log10())
    }
}

/// How ruptures are grouped into events.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grouping {
    /// The longest time between a rupture and the previous one of its event \[s\].
    pub window: f64,
    /// The largest distance from a rupture to the nearest other rupture of its event \[m\].
    pub radius: f64,
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

/// Groups ruptures into events (see the module's documentation); the events in time order.
/// An event whose last rupture is more than `window` before the current one can take no
/// more ruptures and is not looked at again.
///
/// The ruptures are found through a grid of cells a little wider than `radius`: every
/// rupture within `radius` of another lies in its cell or one of the 26 around it, so a
/// rupture's candidates are the ruptures of those cells whose event is still open, and it
/// joins the latest of those events that holds one within `radius`. That is the event the
/// plain search over every open event's every rupture finds, so the events are the same, bit
/// for bit; the plain search took time in the number of open ruptures for each rupture (a
/// macroscopic crack is one event of thousands of ruptures), the grid in the ruptures near it.
/// Where the grid cannot hold the catalogue (a radius that is not finite and positive, or
/// positions more than 10^12 radii apart or not finite) the plain search runs.
pub fn group(ruptures: &[Rupture], g: Grouping) -> Vec<Event> {
    let sorted = time_order(ruptures);
    let members = match Cells::new(&sorted, g.radius) {
        Some(cells) => members_by_cells(&sorted, g, cells),
        None => members_plain(&sorted, g),
    };
    events_of(&members)
}

/// The ruptures in time order, ties by bar index.
fn time_order(ruptures: &[Rupture]) -> Vec<&Rupture> {
    let mut sorted: Vec<&Rupture> = ruptures.iter().collect();
    sorted.sort_by(|a, b| a.time.total_cmp(&b.time).then(a.bar.cmp(&b.bar)));
    sorted
}

/// The events' ruptures by the plain search: for each rupture in time order, the latest open
/// event with a rupture within `radius` of it, among every open event's every rupture.
fn members_plain<'a>(sorted: &[&'a Rupture], g: Grouping) -> Vec<Vec<&'a Rupture>> {
    let mut members: Vec<Vec<&Rupture>> = Vec::new();
    // The events still open, oldest first.
    let mut open: Vec<usize> = Vec::new();
    for &r in sorted {
        open.retain(|&k| {
            let last = members[k].last().map_or(f64::NEG_INFINITY, |x| x.time);
            r.time - last <= g.window
        });
        let joins = open.iter().rposition(|&k| {
            members[k]
                .iter()
                .any(|x| distance(x.position, r.position) <= g.radius)
        });
        match joins {
            Some(i) => members[open[i]].push(r),
            None => {
                open.push(members.len());
                members.push(vec![r]);
            }
        }
    }
    members
}

/// A grid of cubic cells over the ruptures' positions ([`group`]).
struct Cells {
    /// The cells' side: `radius` widened by a part in 10^9, so that two points within
    /// `radius` of each other have cell indices at most 1 apart along each axis in spite of
    /// the divisions' rounding.
    side: f64,
    /// Per occupied cell, its ruptures: each one's event (its index) and position.
    map: std::collections::HashMap<[i64; 3], Vec<(u32, [f64; 3])>>,
}

impl Cells {
    /// The empty grid for these ruptures; `None` where it cannot hold them ([`group`]).
    fn new(sorted: &[&Rupture], radius: f64) -> Option<Cells> {
        if !(radius.is_finite() && radius > 0.0) || sorted.len() > u32::MAX as usize {
            return None;
        }
        let side = radius * (1.0 + 1e-9);
        let fits = sorted.iter().all(|r| {
            r.position
                .iter()
                .all(|&x| x.is_finite() && (x / side).abs() < 1e12)
        });
        fits.then(|| Cells {
            side,
            map: std::collections::HashMap::new(),
        })
    }

    /// The cell of position `p`.
    fn of(&self, p: [f64; 3]) -> [i64; 3] {
        // |p / side| < 1e12 (`Cells::new`): the floor is an exact i64.
        p.map(|x| (x / self.side).floor() as i64)
    }
}

/// [`members_plain`] through the grid `cells` ([`group`]).
fn members_by_cells<'a>(
    sorted: &[&'a Rupture],
    g: Grouping,
    mut cells: Cells,
) -> Vec<Vec<&'a Rupture>> {
    let mut members: Vec<Vec<&Rupture>> = Vec::new();
    // Per event, the time of its last rupture.
    let mut last: Vec<f64> = Vec::new();
    for &r in sorted {
        let c = cells.of(r.position);
        // The latest event, open at `r` (its last rupture at most `window` before: the plain
        // search's test, which once false stays false, the times coming in order), with a
        // rupture within `radius` of `r`.
        let mut best: Option<usize> = None;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(list) = cells.map.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) else {
                        continue;
                    };
                    for &(k, x) in list {
                        let k = k as usize;
                        if best.is_some_and(|b| k <= b) {
                            continue;
                        }
                        if r.time - last[k] <= g.window && distance(x, r.position) <= g.radius {
                            best = Some(k);
                        }
                    }
                }
            }
        }
        let k = match best {
            Some(k) => {
                members[k].push(r);
                last[k] = r.time;
                k
            }
            None => {
                members.push(vec![r]);
                last.push(r.time);
                members.len() - 1
            }
        };
        // `k < members.len() <= sorted.len() <= u32::MAX` (`Cells::new`).
        cells.map.entry(c).or_default().push((k as u32, r.position));
    }
    members
}

/// The events of the ruptures `members` of each, in time order.
fn events_of(members: &[Vec<&Rupture>]) -> Vec<Event> {
    let mut events: Vec<Event> = members
        .iter()
        .map(|m| {
            let energy: f64 = m.iter().map(|r| r.energy).sum();
            let weights: Vec<f64> = if energy > 0.0 {
                m.iter().map(|r| r.energy / energy).collect()
            } else {
                vec![1.0 / m.len() as f64; m.len()]
            };
            let mut c = [0.0; 3];
            for (r, w) in m.iter().zip(&weights) {
                for (ca, pa) in c.iter_mut().zip(r.position) {
                    *ca += w * pa;
                }
            }
            Event {
                time: m[0].time,
                centroid: c,
                bars: m.len(),
                energy,
            }
        })
        .collect();
    events.sort_by(|a, b| a.time.total_cmp(&b.time));
    events
}

/// The width of the magnitude bins of the maximum-curvature method.
pub const BIN: f64 = 0.1;

/// The completeness magnitude of a sample by maximum curvature plus 0.2 (see the module's
/// documentation); `None` for an empty sample.
pub fn completeness_magnitude(magnitudes: &[f64]) -> Option<f64> {
    let finite: Vec<f64> = magnitudes
        .iter()
        .copied()
        .filter(|m| m.is_finite())
        .collect();
    let lo = finite.iter().copied().fold(f64::INFINITY, f64::min);
    if !lo.is_finite() {
        return None;
    }
    let base = (lo / BIN).floor();
    let mut counts: Vec<usize> = Vec::new();
    for m in &finite {
        let k = ((m / BIN).floor() - base) as usize;
        if counts.len() <= k {
            counts.resize(k + 1, 0);
        }
        counts[k] += 1;
    }
    // The first of the most populated bins.
    let (k, _) = counts.iter().enumerate().fold(
        (0, 0),
        |best, (k, &c)| if c > best.1 { (k, c) } else { best },
    );
    Some((base + k as f64 + 0.5) * BIN + 0.2)
}

/// A b-value estimate.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct BValue {
    /// Aki's maximum-likelihood b.
    pub b: f64,
    /// Aki's standard error `b / sqrt(n)`.
    pub se_aki: f64,
    /// Shi and Bolt's standard error.
    pub se_shi_bolt: f64,
    /// The completeness magnitude used.
    pub mc: f64,
    /// Magnitudes at or above it.
    pub n: usize,
}

/// Aki's b-value of the magnitudes at or above `mc`; `None` with fewer than two of them or
/// when they do not rise above `mc` on average.
pub fn b_value(magnitudes: &[f64], mc: f64) -> Option<BValue> {
    let above: Vec<f64> = magnitudes.iter().copied().filter(|&m| m >= mc).collect();
    let n = above.len();
    if n < 2 {
        return None;
    }
    let mean = above.iter().sum::<f64>() / n as f64;
    if mean.partial_cmp(&mc) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let b = std::f64::consts::LOG10_E / (mean - mc);
    let ss: f64 = above.iter().map(|m| (m - mean) * (m - mean)).sum();
    Some(BValue {
        b,
        se_aki: b / (n as f64).sqrt(),
        se_shi_bolt: 2.30 * b * b * (ss / (n as f64 * (n as f64 - 1.0))).sqrt(),
        mc,
        n,
    })
}

/// The b-value in sliding windows of `size` consecutive events of magnitude at least `mc`
/// (the whole run's completeness magnitude: every window has `size` events above it, and
/// its estimate the standard error of `size` magnitudes), stepping by `step` such events:
/// the time of each window's last event and its estimate (`None` where it has none).
pub fn windowed_b_values(
    events: &[Event],
    reference: f64,
    mc: f64,
    size: usize,
    step: usize,
) -> Vec<(f64, Option<BValue>)> {
    let with_m: Vec<(f64, f64)> = events
        .iter()
        .filter_map(|e| e.magnitude(reference).map(|m| (e.time, m)))
        .filter(|&(_, m)| m >= mc)
        .collect();
    if size < 2 || step == 0 || with_m.len() < size {
        return Vec::new();
    }
    (0..=with_m.len() - size)
        .step_by(step)
        .map(|i| {
            let w = &with_m[i..i + size];
            let m: Vec<f64> = w.iter().map(|x| x.1).collect();
            (w[size - 1].0, b_value(&m, mc))
        })
        .collect()
}

/// How a run's bar events are read as acoustic emission (the case's `[ae]` keys).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AeOptions {
    pub grouping: Grouping,
    /// Which energy of a broken bar is its rupture's.
    pub energy: AeEnergy,
    /// `E_ref` of the magnitudes \[J\].
    pub reference: f64,
    /// Events per window of the sliding b-value, and events between window starts.
    pub b_window: usize,
    pub b_step: usize,
}

impl AeOptions {
    /// The options of a case: its `[ae]` keys with their defaults.
    pub fn of(case: &Case) -> AeOptions {
        AeOptions {
            grouping: Grouping {
                window: case.ae_window(),
                radius: case.ae_radius(),
            },
            energy: case.ae.energy,
            reference: case.ae.reference_energy,
            b_window: case.ae.b_window as usize,
            b_step: case.ae.b_step.max(1) as usize,
        }
    }
}

/// The ruptures of a catalogue: its break records, with the chosen energy.
pub fn ruptures(records: &[BarRecord], energy: AeEnergy) -> Vec<Rupture> {
    records
        .iter()
        .filter(|r| r.kind == BarEventKind::Break)
        .map(|r| Rupture {
            time: r.time,
            bar: r.bar,
            position: r.position,
            energy: match energy {
                AeEnergy::Dissipated => r.dissipated,
                AeEnergy::Released => r.released,
            },
        })
        .collect()
}

/// A window of the sliding b-value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Window {
    /// The time of the window's last event \[s\].
    pub time: f64,
    /// Its estimate, if it has one.
    pub b: Option<BValue>,
}

/// The acoustic emission of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct Analysis {
    /// Ruptures (broken bars).
    pub ruptures: usize,
    /// The events, in time order.
    pub events: Vec<Event>,
    /// Their magnitudes (`None` for an event without energy).
    pub magnitudes: Vec<Option<f64>>,
    /// The b-value of the whole run above its completeness magnitude.
    pub b: Option<BValue>,
    /// The sliding b-values.
    pub windows: Vec<Window>,
}

/// The acoustic emission of a catalogue.
pub fn analyse(records: &[BarRecord], o: &AeOptions) -> Analysis {
    let r = ruptures(records, o.energy);
    let events = group(&r, o.grouping);
    let magnitudes: Vec<Option<f64>> = events.iter().map(|e| e.magnitude(o.reference)).collect();
    let m: Vec<f64> = magnitudes.iter().flatten().copied().collect();
    let mc = completeness_magnitude(&m);
    let b = mc.and_then(|mc| b_value(&m, mc));
    let windows = match mc {
        Some(mc) => windowed_b_values(&events, o.reference, mc, o.b_window, o.b_step)
            .into_iter()
            .map(|(time, b)| Window { time, b })
            .collect(),
        None => Vec::new(),
    };
    Analysis {
        ruptures: r.len(),
        events,
        magnitudes,
        b,
        windows,
    }
}

/// The figures of a run's acoustic emission (`ae_summary.json`).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Summary {
    /// Broken bars.
    pub ruptures: usize,
    /// AE events.
    pub events: usize,
    /// The grouping window \[s\] and radius \[m\].
    pub window: f64,
    pub radius: f64,
    /// `dissipated` or `released`.
    pub energy: AeEnergy,
    /// `E_ref` \[J\].
    pub reference_energy: f64,
    /// The sum of the events' energies \[J\].
    pub energy_total: f64,
    /// The smallest and largest magnitudes.
    pub magnitude_min: Option<f64>,
    pub magnitude_max: Option<f64>,
    /// The b-value of the whole run.
    pub b: Option<BValue>,
    /// Sliding windows, and those with an estimate.
    pub windows: usize,
    pub windows_with_b: usize,
    /// The time of the peak stress of the history \[s\].
    pub time_at_peak: Option<f64>,
    /// The b-value of the last window that ends at or before the peak stress.
    pub b_before_peak: Option<BValue>,
    /// The smallest windowed b-value, and when its window ended \[s\].
    pub b_min: Option<BValue>,
    pub time_at_b_min: Option<f64>,
}

impl Analysis {
    /// The figures of the analysis, with the history `rows` for the peak.
    pub fn summary(&self, o: &AeOptions, rows: &[Sample]) -> Summary {
        let m: Vec<f64> = self.magnitudes.iter().flatten().copied().collect();
        let time_at_peak = rows
            .iter()
            .fold(None::<&Sample>, |best, r| match best {
                Some(b) if b.stress >= r.stress => Some(b),
                _ => Some(r),
            })
            .map(|r| r.time);
        let with_b: Vec<(f64, BValue)> = self
            .windows
            .iter()
            .filter_map(|w| w.b.map(|b| (w.time, b)))
            .collect();
        let b_before_peak = time_at_peak
            .and_then(|tp| with_b.iter().rev().find(|(t, _)| *t <= tp).map(|(_, b)| *b));
        let min = with_b
            .iter()
            .fold(None::<&(f64, BValue)>, |best, w| match best {
                Some(b) if b.1.b <= w.1.b => Some(b),
                _ => Some(w),
            });
        Summary {
            ruptures: self.ruptures,
            events: self.events.len(),
            window: o.grouping.window,
            radius: o.grouping.radius,
            energy: o.energy,
            reference_energy: o.reference,
            energy_total: self.events.iter().map(|e| e.energy).sum(),
            magnitude_min: m.iter().copied().reduce(f64::min),
            magnitude_max: m.iter().copied().reduce(f64::max),
            b: self.b,
            windows: self.windows.len(),
            windows_with_b: with_b.len(),
            time_at_peak,
            b_before_peak,
            b_min: min.map(|w| w.1),
            time_at_b_min: min.map(|w| w.0),
        }
    }
}

/// The specimen's nominal strain and stress at time `t`, interpolated linearly between the
/// history rows around it (the first or last row outside them); `None` without rows.
pub fn load_at(rows: &[Sample], t: f64) -> Option<(f64, f64)> {
    let k = rows.partition_point(|r| r.time <= t);
    match (k.checked_sub(1).and_then(|i| rows.get(i)), rows.get(k)) {
        (Some(a), Some(b)) if b.time > a.time => {
            let w = (t - a.time) / (b.time - a.time);
            Some((
                a.strain + w * (b.strain - a.strain),
                a.stress + w * (b.stress - a.stress),
            ))
        }
        (Some(a), _) => Some((a.strain, a.stress)),
        (None, Some(b)) => Some((b.strain, b.stress)),
        (None, None) => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// A Gutenberg-Richter sample of `n` continuous magnitudes above `mc` with slope `b`:
    /// `M - mc` is exponential with rate `b ln 10`.
    fn gutenberg_richter(n: usize, b: f64, mc: f64, seed: u64) -> Vec<f64> {
        let mut rng = rand_chacha::ChaCha20Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let u: f64 = rng.random();
                mc - (1.0 - u).ln() / (b * std::f64::consts::LN_10)
            })
            .collect()
    }

    #[test]
    fn aki_recovers_a_known_b_within_its_standard_error() {
        for (b, seed) in [(0.8, 1), (1.0, 2), (1.5, 3)] {
            let m = gutenberg_richter(4000, b, 1.0, seed);
            let e = b_value(&m, 1.0).unwrap();
            // Within two standard errors (a 95 % statement; fixed seeds).
            assert!((e.b - b).abs() < 2.0 * e.se_aki, "{e:?} for b = {b}");
            // Both standard errors agree for an exponential sample to within a few per cent.
            assert!((e.se_shi_bolt / e.se_aki - 1.0).abs() < 0.05, "{e:?}");
        }
    }

    #[test]
    fn the_standard_error_is_the_spread_of_the_estimates() {
        // 400 samples of 200: the standard deviation of the estimates equals b / sqrt(n)
        // within 10 % (its own sampling error is about 1 / sqrt(2 * 400) = 3.5 %).
        let (b, n) = (1.2, 200);
        let est: Vec<f64> = (0..400)
            .map(|k| {
                b_value(&gutenberg_richter(n, b, 0.0, 100 + k), 0.0)
                    .unwrap()
                    .b
            })
            .collect();
        let mean = est.iter().sum::<f64>() / est.len() as f64;
        let sd =
            (est.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (est.len() - 1) as f64).sqrt();
        let se = b / (n as f64).sqrt();
        assert!((sd / se - 1.0).abs() < 0.10, "sd {sd}, b/sqrt(n) {se}");
        // The estimator's known bias n / (n - 1) is within the spread of the mean.
        assert!((mean - b * n as f64 / (n as f64 - 1.0)).abs() < 3.0 * sd / 20.0);
    }

    #[test]
    fn completeness_is_found_above_a_roll_off() {
        // Complete above 2.0, seen with a probability falling linearly to 0 at 1.7 below it,
        // as a network misses small events. (Over a wider roll-off the maximum curvature lies
        // lower and the method underestimates Mc more, as Woessner and Wiemer report.)
        let full = gutenberg_richter(20000, 1.0, 1.0, 7);
        let mut rng = rand_chacha::ChaCha20Rng::seed_from_u64(8);
        let seen: Vec<f64> = full
            .into_iter()
            .filter(|&m| m >= 2.0 || rng.random::<f64>() < (m - 1.7) / 0.3)
            .collect();
        let mc = completeness_magnitude(&seen).unwrap();
        assert!((1.9..=2.4).contains(&mc), "{mc}");
        let e = b_value(&seen, mc).unwrap();
        assert!((e.b - 1.0).abs() < 3.0 * e.se_aki, "{e:?}");
        assert_eq!(completeness_magnitude(&[]), None);
    }

    fn rupture(time: f64, bar: u32, x: f64, energy: f64) -> Rupture {
        Rupture {
            time,
            bar,
            position: [x, 0.0, 0.0],
            energy,
        }
    }

    /// The grid's events are the plain search's, bit for bit: catalogues of clustered and of
    /// scattered ruptures in 3D, with ties in time, zero energies, and radii from a fraction
    /// of the spacing to many times it (one macroscopic event), on both sides of cell edges.
    #[test]
    fn the_grid_groups_as_the_plain_search() {
        let mut rng = rand_chacha::ChaCha20Rng::seed_from_u64(21);
        let mut checked = 0;
        for case in 0..12 {
            let n = 200 + 300 * (case % 4);
            // Ruptures on a lattice of spacing 0.01 (as bar midpoints), near a few crack
            // planes, at steps of 1e-7 s (many ruptures per step: ties in time).
            let r: Vec<Rupture> = (0..n)
                .map(|k| {
                    let plane = rng.random_range(0..3) as f64 * 0.1;
                    let p = [
                        plane + 0.01 * rng.random_range(0..3) as f64,
                        0.01 * rng.random_range(0..8) as f64,
                        0.01 * rng.random_range(0..8) as f64,
                    ];
                    Rupture {
                        time: 1e-7 * rng.random_range(0..(n / 5)) as f64,
                        bar: k as u32,
                        position: p,
                        energy: if case % 3 == 0 {
                            0.0
                        } else {
                            rng.random::<f64>()
                        },
                    }
                })
                .collect();
            for (radius, window) in [(0.005, 3e-7), (0.01, 2e-7), (0.02, 5e-7), (0.3, 1e-6)] {
                let g = Grouping { window, radius };
                let plain = events_of(&members_plain(&time_order(&r), g));
                let grid = group(&r, g);
                assert_eq!(grid, plain, "case {case}, radius {radius}");
                // Neither all alone nor all one event, between the spacing and the largest
                // radius (below the spacing, ruptures join only where they coincide).
                if (0.01..0.3).contains(&radius) {
                    assert!(grid.len() > 1 && grid.len() < n, "{} events", grid.len());
                }
                checked += 1;
            }
        }
        assert_eq!(checked, 48);
        // Radii the grid cannot take: the plain search, the same events.
        let r = [
            rupture(0.0, 0, 0.0, 1.0),
            rupture(0.0, 1, 5.0, 1.0),
            rupture(1e-7, 2, 1e300, 1.0),
        ];
        for radius in [f64::INFINITY, 0.0, 1.0] {
            let g = Grouping {
                window: 1.0,
                radius,
            };
            assert_eq!(group(&r, g), events_of(&members_plain(&time_order(&r), g)));
        }
        assert_eq!(
            group(
                &r,
                Grouping {
                    window: 1.0,
                    radius: f64::INFINITY
                }
            )
            .len(),
            1
        );
    }

    #[test]
    fn grouping_of_hand_built_catalogues() {
        let g = Grouping {
            window: 1e-6,
            radius: 0.02,
        };
        // Two bars at the same time far apart: two events.
        let e = group(&[rupture(1e-3, 0, 0.0, 1.0), rupture(1e-3, 1, 1.0, 2.0)], g);
        assert_eq!(e.len(), 2);
        assert_eq!((e[0].bars, e[1].bars), (1, 1));
        // Two neighbours a window apart: one event; just beyond it: two.
        let e = group(&[rupture(0.0, 0, 0.0, 1.0), rupture(1e-6, 1, 0.01, 3.0)], g);
        assert_eq!(e.len(), 1);
        assert_eq!(e[0].bars, 2);
        assert_eq!(e[0].energy, 4.0);
        // Energy-weighted centroid: (1 * 0 + 3 * 0.01) / 4.
        assert!((e[0].centroid[0] - 0.0075).abs() < 1e-15);
        let e = group(
            &[rupture(0.0, 0, 0.0, 1.0), rupture(1.5e-6, 1, 0.01, 3.0)],
            g,
        );
        assert_eq!(e.len(), 2);
        // A chain: each rupture near the previous one, within the window of the previous one.
        let chain: Vec<Rupture> = (0..5)
            .map(|k| rupture(k as f64 * 0.9e-6, k, k as f64 * 0.015, 1.0))
            .collect();
        let e = group(&chain, g);
        assert_eq!(e.len(), 1);
        assert_eq!(e[0].bars, 5);
        // The input order does not matter.
        let mut rev = chain.clone();
        rev.reverse();
        assert_eq!(group(&rev, g), e);
        // Magnitude: log10(E / 1 J).
        assert!((e[0].magnitude(1.0).unwrap() - 5f64.log10()).abs() < 1e-15);
        assert_eq!(
            Event {
                energy: 0.0,
                ..e[0].clone()
            }
            .magnitude(1.0),
            None
        );
    }

    #[test]
    fn windows_slide_over_events() {
        let m = gutenberg_richter(300, 1.0, 0.0, 11);
        let events: Vec<Event> = m
            .iter()
            .enumerate()
            .map(|(k, m)| Event {
                time: k as f64,
                centroid: [0.0; 3],
                bars: 1,
                energy: 10f64.powf(*m),
            })
            .collect();
        let w = windowed_b_values(&events, 1.0, 0.0, 100, 50);
        assert_eq!(w.len(), 5);
        assert_eq!(w[0].0, 99.0);
        assert_eq!(w[4].0, 299.0);
        for (_, b) in &w {
            let b = b.unwrap();
            assert_eq!(b.n, 100);
            assert!((b.b - 1.0).abs() < 4.0 * b.se_aki, "{b:?}");
        }
        assert!(windowed_b_values(&events, 1.0, 0.0, 1000, 50).is_empty());
        // Above a higher threshold only the events above it fill the windows.
        let above = m.iter().filter(|&&x| x >= 0.5).count();
        let w = windowed_b_values(&events, 1.0, 0.5, 20, 20);
        assert_eq!(w.len(), (above - 20) / 20 + 1);
        assert!(
            w.iter()
                .all(|(_, b)| b.unwrap().n == 20 && b.unwrap().mc == 0.5)
        );
    }

    #[test]
    fn the_load_at_a_time_is_interpolated_between_rows() {
        let row = |time: f64, strain: f64, stress: f64| Sample {
            step: 0,
            time,
            strain,
            stress,
            energies: Default::default(),
            bars: Default::default(),
            extra: Vec::new(),
        };
        let rows = [row(0.0, 0.0, 0.0), row(2.0, 0.2, 10.0), row(4.0, 0.4, 6.0)];
        assert_eq!(load_at(&rows, 1.0), Some((0.1, 5.0)));
        assert_eq!(load_at(&rows, 3.0), Some((0.30000000000000004, 8.0)));
        assert_eq!(load_at(&rows, 2.0), Some((0.2, 10.0)));
        assert_eq!(load_at(&rows, 9.0), Some((0.4, 6.0)));
        assert_eq!(load_at(&rows, -1.0), Some((0.0, 0.0)));
        assert_eq!(load_at(&[], 1.0), None);
    }

    #[test]
    fn closing_old_events_changes_nothing() {
        // Against grouping with every event kept open (the definition), on a random
        // catalogue of ruptures on a line.
        let mut rng = rand_chacha::ChaCha20Rng::seed_from_u64(5);
        let r: Vec<Rupture> = (0..400)
            .map(|k| {
                let t: f64 = rng.random::<f64>() * 1e-4;
                let x: f64 = rng.random::<f64>();
                rupture(t, k, x, 1.0 + k as f64)
            })
            .collect();
        let g = Grouping {
            window: 2e-6,
            radius: 0.05,
        };
        let mut members: Vec<Vec<&Rupture>> = Vec::new();
        for x in time_order(&r) {
            let joins = members.iter().rposition(|m| {
                x.time - m.last().unwrap().time <= g.window
                    && m.iter()
                        .any(|y| distance(y.position, x.position) <= g.radius)
            });
            match joins {
                Some(k) => members[k].push(x),
                None => members.push(vec![x]),
            }
        }
        let e = group(&r, g);
        assert_eq!(e.len(), members.len());
        assert!(e.len() > 100 && e.len() < 400, "{}", e.len());
        let mut sizes: Vec<usize> = members.iter().map(|m| m.len()).collect();
        let mut got: Vec<usize> = e.iter().map(|x| x.bars).collect();
        sizes.sort();
        got.sort();
        assert_eq!(sizes, got);
    }
}
