//! What the picture of a final lattice (`final.png`) is drawn from, and how the parts of a
//! lattice in parts that none holds whole give it to part 0: the bars to draw (every bar of a
//! small lattice, else the damaged and broken ones) with their ends' positions, the body's
//! outline and the bounding box of all the nodes.

use ldem_core::lattice::Family;
use ldem_core::model::Model;
use ldem_core::part::{Part, Transport};
use ldem_core::solver::Solver;

/// Whether bar `b` outlines the body: a corner-lattice normal bar carrying a quarter or three
/// quarters of the interior's share (1 or 3 of its 4 modules exist: the convex and re-entrant
/// edges of the shape, of notches and holes). The share is the fracture area over `full`, the
/// family's largest ([`corner_normal_area`]), which no random field changes.
pub fn is_outline(model: &Model, b: usize, full: f64) -> bool {
    let share = model.fracture_area(b) / full;
    model.family(b) == Family::CornerNormal
        && ((share - 0.25).abs() < 1e-9 || (share - 0.75).abs() < 1e-9)
}

/// The largest fracture area of the corner-lattice normal bars among `bars` (0 if none).
pub fn corner_normal_area(model: &Model, bars: std::ops::Range<usize>) -> f64 {
    bars.filter(|&b| model.family(b) == Family::CornerNormal)
        .map(|b| model.fracture_area(b))
        .fold(0.0, f64::max)
}

/// A bar as drawn: its ends' positions, its damage and whether it is broken.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DrawnBar {
    pub ends: [[f64; 3]; 2],
    pub damage: f64,
    pub broken: bool,
}

/// Bar `b` of `solver` as drawn from the state of its last step (as `Solver::damage` and
/// `Solver::broken` give it).
pub fn drawn_bar(solver: &Solver, b: usize) -> DrawnBar {
    let m = solver.model();
    let x = solver.previous_positions();
    let [i, j] = m.ends[b];
    let st = solver.bar_state(b);
    DrawnBar {
        ends: [x[i as usize], x[j as usize]],
        damage: st.damage(&m.params(b)),
        broken: st.eps_max >= m.eps_r(b),
    }
}

/// The final lattice of a run in parts whose parts each hold only their share, gathered at
/// part 0 to be drawn: the bars to draw in bar order (every bar if the lattice has at most
/// the picture's budget of bars, else its damaged and broken ones), the outline's segments
/// in bar order, and the whole lattice's bar count and nodes' bounding box.
#[derive(Clone, Debug, PartialEq)]
pub struct LatticeShares {
    pub bars: Vec<DrawnBar>,
    pub outline: Vec<[[f64; 3]; 2]>,
    pub total_bars: usize,
    pub bounds: ([f64; 3], [f64; 3]),
    /// The first node (whole lattice's index) with a non-finite coordinate, if any.
    pub non_finite: Option<u64>,
    /// The steps taken and the time step (the picture's time).
    pub steps: u64,
    pub dt: f64,
}

/// Every part's share of the final lattice's picture ([`LatticeShares`]), drawn with at most
/// `budget` bars: part 0 gets it (the others `None`). Every part calls it at once.
pub(crate) fn gather<T: Transport>(
    solver: &Solver,
    part: &Part,
    total_bars: usize,
    budget: usize,
    transport: &mut T,
) -> Option<LatticeShares> {
    let m = solver.model();
    let own = part.halo_bars..m.bar_count();
    // The outline's share is relative to the largest corner-normal area of the whole.
    let mine = corner_normal_area(m, own.clone());
    let full = transport
        .all_gather(mine.to_le_bytes().to_vec())
        .iter()
        .map(|b| f64::from_le_bytes(b.get(..8).and_then(|b| b.try_into().ok()).unwrap_or([0; 8])))
        .fold(0.0, f64::max);
    let every = total_bars <= budget;
    let mut b = Vec::new();
    let put = |b: &mut Vec<u8>, v: f64| b.extend_from_slice(&v.to_bits().to_le_bytes());
    // The own nodes' box and first non-finite coordinate.
    let x = solver.previous_positions();
    let own_nodes = &x[part.lo - part.base..part.hi - part.base];
    let (lo, hi) = own_nodes.iter().fold(
        ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
        |(mut lo, mut hi), p| {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
            (lo, hi)
        },
    );
    for v in lo.iter().chain(&hi) {
        put(&mut b, *v);
    }
    let bad = own_nodes
        .iter()
        .position(|p| p.iter().any(|c| !c.is_finite()))
        .map_or(u64::MAX, |k| (part.lo + k) as u64);
    b.extend_from_slice(&bad.to_le_bytes());
    let drawn: Vec<DrawnBar> = own
        .clone()
        .map(|k| drawn_bar(solver, k))
        .filter(|d| every || d.broken || d.damage > 0.0)
        .collect();
    let outline: Vec<[[f64; 3]; 2]> = own
        .filter(|&k| is_outline(m, k, full))
        .map(|k| {
            let [i, j] = m.ends[k];
            [x[i as usize], x[j as usize]]
        })
        .collect();
    b.extend_from_slice(&(drawn.len() as u64).to_le_bytes());
    b.extend_from_slice(&(outline.len() as u64).to_le_bytes());
    for d in &drawn {
        for v in d.ends.iter().flatten() {
            put(&mut b, *v);
        }
        put(&mut b, d.damage);
        b.push(u8::from(d.broken));
    }
    for e in &outline {
        for v in e.iter().flatten() {
            put(&mut b, *v);
        }
    }
    let all = transport.gather(b)?;
    let mut out = LatticeShares {
        bars: Vec::new(),
        outline: Vec::new(),
        total_bars,
        bounds: ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
        non_finite: None,
        steps: solver.steps(),
        dt: solver.dt(),
    };
    for bytes in &all {
        let mut r = Bytes(bytes, 0);
        for k in 0..3 {
            out.bounds.0[k] = out.bounds.0[k].min(r.f64());
        }
        for k in 0..3 {
            out.bounds.1[k] = out.bounds.1[k].max(r.f64());
        }
        let bad = r.u64();
        if bad != u64::MAX && out.non_finite.is_none() {
            out.non_finite = Some(bad);
        }
        let (nd, ne) = (r.u64(), r.u64());
        for _ in 0..nd {
            let ends = [r.point(), r.point()];
            let damage = r.f64();
            let broken = r.byte() != 0;
            out.bars.push(DrawnBar {
                ends,
                damage,
                broken,
            });
        }
        for _ in 0..ne {
            out.outline.push([r.point(), r.point()]);
        }
    }
    Some(out)
}

/// Reads the little-endian values [`gather`] wrote (a short message reads as zeros).
struct Bytes<'a>(&'a [u8], usize);

impl Bytes<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let v = self
            .0
            .get(self.1..self.1 + N)
            .and_then(|b| b.try_into().ok())
            .unwrap_or([0; N]);
        self.1 += N;
        v
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    fn f64(&mut self) -> f64 {
        f64::from_bits(self.u64())
    }
    fn byte(&mut self) -> u8 {
        self.take::<1>()[0]
    }
    fn point(&mut self) -> [f64; 3] {
        [self.f64(), self.f64(), self.f64()]
    }
}
