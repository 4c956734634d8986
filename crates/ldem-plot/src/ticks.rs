//! Axis ranges, tick positions and compact tick labels.
//!
//! Axes work in "plot space": the data value itself on a linear axis, `log10` of it on a
//! logarithmic one. [`Axis`] holds the range and ticks in plot space and formats labels back
//! in data units (`0.5`, `250`, `1e-4`, `2.5e7`; never a 15-digit float).

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::coord::types::RangedCoordf64;

/// One axis: range and ticks in plot space, plus how to label them.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Axis {
    /// Lower end in plot space.
    pub lo: f64,
    /// Upper end in plot space.
    pub hi: f64,
    /// Labelled ticks (plot space).
    pub ticks: Vec<f64>,
    /// Minor grid positions (plot space).
    pub minor: Vec<f64>,
    /// Logarithmic axis?
    pub log: bool,
    /// Step of linear ticks (data units); for labels.
    step: f64,
    /// Use scientific notation for linear labels?
    sci: bool,
}

/// Data value -> plot-space value; `None` when it cannot be shown on this axis.
pub(crate) fn to_plot(v: f64, log: bool) -> Option<f64> {
    if !v.is_finite() {
        return None;
    }
    if log {
        if v > 0.0 { Some(v.log10()) } else { None }
    } else {
        Some(v)
    }
}

/// Plot-space value -> data value.
pub(crate) fn from_plot(v: f64, log: bool) -> f64 {
    if log { 10f64.powf(v) } else { v }
}

impl Axis {
    /// An axis covering the plot-space values `min..=max` (already finite), aiming at
    /// about `target` labelled ticks. A zero range is widened; a linear range gets 5 % padding
    /// on each side, but does not cross zero when the data do not.
    pub fn new(min: f64, max: f64, log: bool, target: usize) -> Self {
        let (mut lo, mut hi) = (min.min(max), min.max(max));
        let span = hi - lo;
        if span <= 1e-12 * lo.abs().max(hi.abs()) || span < f64::MIN_POSITIVE {
            // zero range: widen around the value
            let c = 0.5 * (lo + hi);
            let half = if log {
                0.5
            } else if c == 0.0 {
                1.0
            } else {
                0.1 * c.abs()
            };
            lo = c - half;
            hi = c + half;
            if !log && min >= 0.0 && lo < 0.0 && c != 0.0 {
                lo = 0.0;
            }
        } else {
            let pad = 0.05 * span;
            let (l, h) = (lo - pad, hi + pad);
            lo = if !log && min >= 0.0 && l < 0.0 {
                0.0
            } else {
                l
            };
            hi = if !log && max <= 0.0 && h > 0.0 {
                0.0
            } else {
                h
            };
        }
        let target = target.clamp(2, 12);
        if log {
            Self::log_axis(lo, hi, target)
        } else {
            Self::linear_axis(lo, hi, target)
        }
    }

    fn linear_axis(lo: f64, hi: f64, target: usize) -> Self {
        let step = nice_step((hi - lo) / target as f64);
        let first = (lo / step).ceil() as i64;
        let last = (hi / step).floor() as i64;
        let ticks: Vec<f64> = (first..=last)
            .map(|k| {
                let v = k as f64 * step;
                if v.abs() < 1e-9 * step { 0.0 } else { v }
            })
            .collect();
        let minor_step = step / 2.0;
        let mfirst = (lo / minor_step).ceil() as i64;
        let mlast = (hi / minor_step).floor() as i64;
        let minor = (mfirst..=mlast)
            .filter(|k| k % 2 != 0)
            .map(|k| k as f64 * minor_step)
            .collect();
        let mag = lo.abs().max(hi.abs());
        let sci = !(1e-3..1e5).contains(&mag);
        Axis {
            lo,
            hi,
            ticks,
            minor,
            log: false,
            step,
            sci,
        }
    }

    fn log_axis(lo: f64, hi: f64, target: usize) -> Self {
        let d0 = lo.ceil() as i64;
        let d1 = hi.floor() as i64;
        let decades: Vec<i64> = (d0..=d1).collect();
        let in_range = |v: f64| v >= lo - 1e-12 && v <= hi + 1e-12;
        let mults = |ms: &[f64]| -> Vec<f64> {
            let mut out = Vec::new();
            for e in (lo.floor() as i64)..=(hi.ceil() as i64) {
                for &m in ms {
                    let v = m.log10() + e as f64;
                    if in_range(v) {
                        out.push(v);
                    }
                }
            }
            out
        };
        let all: [f64; 8] = [2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0];
        let (ticks, minor) = if decades.len() >= 3 {
            // decades only, thinned when there are too many
            let every = decades.len().div_ceil(target.max(2)).max(1) as i64;
            let ticks = decades
                .iter()
                .filter(|e| (*e - d0) % every == 0)
                .map(|&e| e as f64)
                .collect();
            let minor = if every == 1 { mults(&all) } else { Vec::new() };
            (ticks, minor)
        } else {
            let t125 = mults(&[1.0, 2.0, 5.0]);
            let t1to9 = mults(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
            if t125.len() >= 3 {
                (t125, mults(&[3.0, 4.0, 6.0, 7.0, 8.0, 9.0]))
            } else if t1to9.len() >= 3 && t1to9.len() <= target + 3 {
                // drop ticks crowding a neighbour (0.9 next to 1), keeping decades
                let gap = (hi - lo) / (2.5 * target as f64);
                let mut kept: Vec<f64> = Vec::new();
                for &t in &t1to9 {
                    let is_decade = (t - t.round()).abs() < 1e-9;
                    match kept.last().copied() {
                        Some(prev) if t - prev < gap => {
                            if is_decade {
                                kept.pop();
                                kept.push(t);
                            }
                        }
                        _ => kept.push(t),
                    }
                }
                (kept, Vec::new())
            } else {
                // less than a factor of ~3: linear ticks in data units
                let lin = Self::linear_axis(10f64.powf(lo), 10f64.powf(hi), target);
                let ticks = lin.ticks.iter().filter_map(|&v| to_plot(v, true)).collect();
                let minor = lin.minor.iter().filter_map(|&v| to_plot(v, true)).collect();
                return Axis {
                    lo,
                    hi,
                    ticks,
                    minor,
                    log: true,
                    step: lin.step,
                    sci: lin.sci,
                };
            }
        };
        Axis {
            lo,
            hi,
            ticks,
            minor,
            log: true,
            step: 0.0,
            sci: false,
        }
    }

    /// The label of a tick at plot-space position `v`.
    pub fn label(&self, v: f64) -> String {
        if self.log {
            let d = 10f64.powf(v);
            if self.step > 0.0 {
                format_linear(d, self.step, self.sci)
            } else {
                format_significant(d, 3)
            }
        } else {
            format_linear(v, self.step, self.sci)
        }
    }

    /// The plotters coordinate of this axis: linear in plot space, with our own ticks.
    pub fn coord(&self) -> TickedRange {
        self.coord_over(self.lo, self.hi)
    }

    /// The same ticks over another plot-space range (used to line up the secondary axes).
    pub fn coord_over(&self, lo: f64, hi: f64) -> TickedRange {
        TickedRange {
            inner: RangedCoordf64::from(lo..hi),
            lo,
            hi,
            ticks: self.ticks.clone(),
            minor: self.minor.clone(),
        }
    }

    /// The widest tick label, in characters.
    pub fn max_label_chars(&self) -> usize {
        self.ticks
            .iter()
            .map(|&t| self.label(t).chars().count())
            .max()
            .unwrap_or(1)
    }
}

/// A plotters 1-D coordinate over `lo..hi` (plot space) whose major ticks and minor grid lines
/// are given, not computed by plotters.
pub(crate) struct TickedRange {
    inner: RangedCoordf64,
    lo: f64,
    hi: f64,
    ticks: Vec<f64>,
    minor: Vec<f64>,
}

impl Ranged for TickedRange {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.inner.map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.minor.clone()
        } else {
            self.ticks.clone()
        }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.lo..self.hi
    }
}

/// The "nice" step (1, 2 or 5 times a power of ten) nearest above `raw`.
pub(crate) fn nice_step(raw: f64) -> f64 {
    if !raw.is_finite() || raw <= 0.0 {
        return 1.0;
    }
    let mag = 10f64.powf(raw.log10().floor());
    let n = raw / mag;
    let m = if n <= 1.0 + 1e-9 {
        1.0
    } else if n <= 2.0 + 1e-9 {
        2.0
    } else if n <= 5.0 + 1e-9 {
        5.0
    } else {
        10.0
    };
    m * mag
}

/// Formats a linear tick `v` that is a multiple of `step`.
pub(crate) fn format_linear(v: f64, step: f64, sci: bool) -> String {
    if v == 0.0 || v.abs() < 1e-9 * step.abs() {
        return "0".to_string();
    }
    let step_exp = step.abs().log10().floor() as i32;
    if sci {
        let mut e = v.abs().log10().floor() as i32;
        let mut decimals = (e - step_exp).max(0) as usize;
        let mut s = trim_zeros(format!("{:.decimals$}", v / 10f64.powi(e)));
        if s == "10" || s == "-10" {
            // the mantissa rounded up to 10: move to the next power of ten
            e += 1;
            decimals = (e - step_exp).max(0) as usize;
            s = trim_zeros(format!("{:.decimals$}", v / 10f64.powi(e)));
        }
        s.push('e');
        s.push_str(&e.to_string());
        s
    } else {
        let decimals = (-step_exp).max(0) as usize;
        trim_zeros(format!("{v:.decimals$}"))
    }
}

/// Formats `v` with at most `sig` significant digits, compactly.
pub(crate) fn format_significant(v: f64, sig: usize) -> String {
    if v == 0.0 || !v.is_finite() {
        return if v == 0.0 { "0".into() } else { format!("{v}") };
    }
    // round to `sig` digits first: 99999.99 becomes 1e5, not 100000
    let e0 = v.abs().log10().floor() as i32;
    let unit = 10f64.powi(e0 - sig as i32 + 1);
    let r = (v / unit).round() * unit;
    let e = r.abs().log10().floor() as i32;
    if (-3..5).contains(&e) {
        let decimals = (sig as i32 - 1 - e).max(0) as usize;
        trim_zeros(format!("{r:.decimals$}"))
    } else {
        let decimals = sig.saturating_sub(1);
        let s = trim_zeros(format!("{:.decimals$}", r / 10f64.powi(e)));
        format!("{s}e{e}")
    }
}

fn trim_zeros(s: String) -> String {
    if s.contains('.') {
        let t = s.trim_end_matches('0').trim_end_matches('.');
        if t == "-0" { "0".into() } else { t.to_string() }
    } else if s == "-0" {
        "0".into()
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_steps() {
        assert_eq!(nice_step(0.13), 0.2);
        assert_eq!(nice_step(3.0), 5.0);
        assert_eq!(nice_step(7.0), 10.0);
        assert_eq!(nice_step(1e-4), 1e-4);
    }

    #[test]
    fn compact_labels() {
        assert_eq!(format_linear(0.30000000000000004, 0.1, false), "0.3");
        assert_eq!(format_linear(1.5e7, 5e6, true), "1.5e7");
        assert_eq!(format_linear(1e7, 5e6, true), "1e7");
        assert_eq!(format_linear(2e-4, 1e-4, true), "2e-4");
        assert_eq!(format_linear(-2.5e-4, 5e-5, true), "-2.5e-4");
        assert_eq!(format_linear(250.0, 50.0, false), "250");
        assert_eq!(format_significant(1e-4, 3), "1e-4");
        assert_eq!(format_significant(0.001, 3), "0.001");
        assert_eq!(format_significant(99999.99, 3), "1e5");
        assert_eq!(format_significant(200.0, 3), "200");
    }

    #[test]
    fn linear_axis_ticks_inside_and_short() {
        let a = Axis::new(0.0, 3.7e-3, false, 6);
        assert_eq!(a.lo, 0.0);
        assert!(a.ticks.len() >= 3 && a.ticks.len() <= 13, "{:?}", a.ticks);
        for &t in &a.ticks {
            assert!(t >= a.lo && t <= a.hi);
            assert!(a.label(t).len() <= 7, "{}", a.label(t));
        }
    }

    #[test]
    fn zero_range_is_widened() {
        let a = Axis::new(5.0, 5.0, false, 5);
        assert!(a.lo < 5.0 && a.hi > 5.0);
        let z = Axis::new(0.0, 0.0, false, 5);
        assert!(z.lo < 0.0 && z.hi > 0.0);
        let l = Axis::new(2.0, 2.0, true, 5);
        assert!(l.lo < 2.0 && l.hi > 2.0 && !l.ticks.is_empty());
    }

    #[test]
    fn log_axis_decades() {
        // 1e-5 .. 1e-1
        let a = Axis::new(-5.0, -1.0, true, 6);
        let labels: Vec<String> = a.ticks.iter().map(|&t| a.label(t)).collect();
        assert_eq!(labels, ["1e-5", "1e-4", "0.001", "0.01", "0.1"]);
        // narrow: 3 .. 7
        let n = Axis::new(3f64.log10(), 7f64.log10(), true, 6);
        assert!(n.ticks.len() >= 2);
        let narrow = Axis::new(3f64.log10(), 3.2f64.log10(), true, 6);
        assert!(narrow.ticks.len() >= 2, "{:?}", narrow.ticks);
        // 0.9 .. 2.8: a single decade tick is not enough
        let one = Axis::new(0.9f64.log10(), 2.8f64.log10(), true, 6);
        assert!(one.ticks.len() >= 3, "{:?}", one.ticks);
        for &t in &one.ticks {
            assert!(one.label(t).len() <= 4, "{}", one.label(t));
        }
    }
}
