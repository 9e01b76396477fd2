//! The independent route checker. Whatever search or heuristic produced a
//! route, this verifies it from the map alone before anyone uses it: it
//! starts at the start and ends at the goal, every move is one 4-connected
//! step inside the grid, no cell entered is blocked (risk 1 or geofenced)
//! and the accumulated safety meets the threshold.
//!
//! Feasibility is decided as everywhere in riskplan: the sum over entered
//! cells of `-ln(1 - r)`, in route order, is at most `-ln(threshold)`. The
//! checker recomputes every term itself and shares no code with the search.
//!
//! Straight legs ([`check_legs`]) are traced here too, by a method of the
//! checker's own: a flood fill from the leg's first cell over the
//! 8-neighbours whose square, grown by the margin, the segment meets (the
//! geofence's clipping test), so it shares no code with the traversal that
//! made them.

use crate::grid::geofence::segment_touches_box;
use crate::grid::{Cell, RiskGrid};

/// One way a route breaks the rules.
#[derive(Debug, Clone, PartialEq)]
pub enum Violation {
    /// The route has no cells.
    Empty,
    /// It does not start at the start.
    WrongStart(Cell),
    /// It does not end at the goal.
    WrongEnd(Cell),
    /// A cell lies outside the grid.
    Outside(usize),
    /// Step `k` is not a single 4-connected move.
    NotAdjacent(usize),
    /// Step `k` enters a blocked cell.
    Blocked(usize, Cell),
    /// Leg `k` touches a blocked cell (or a fenced one).
    LegBlocked(usize, Cell),
    /// Leg `k` leaves the grid.
    LegOutside(usize),
    /// The safety is below the threshold.
    Unsafe {
        /// Product of (1 - r) over entered cells.
        safety: f64,
        /// The threshold.
        threshold: f64,
    },
}

impl std::fmt::Display for Violation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Violation::Empty => write!(f, "the route is empty"),
            Violation::WrongStart(c) => write!(f, "the route starts at {c}, not at the start"),
            Violation::WrongEnd(c) => write!(f, "the route ends at {c}, not at the goal"),
            Violation::Outside(k) => write!(f, "cell {k} of the route is outside the grid"),
            Violation::NotAdjacent(k) => write!(f, "step {k} of the route is not a single north/east/south/west move"),
            Violation::Blocked(k, c) => write!(f, "step {k} of the route enters blocked cell {c}"),
            Violation::LegBlocked(k, c) => write!(f, "leg {k} of the route touches blocked cell {c}"),
            Violation::LegOutside(k) => write!(f, "leg {k} of the route leaves the grid"),
            Violation::Unsafe { safety, threshold } => {
                write!(f, "the route's safety {safety:.6} is below the threshold {threshold}")
            }
        }
    }
}

/// The checker's findings.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    /// Everything wrong with the route (empty when it is fine).
    pub violations: Vec<Violation>,
    /// Product of (1 - r) over the entered cells (inside the grid).
    pub safety: f64,
    /// Moves.
    pub length: usize,
}

impl Verdict {
    /// True when the route breaks no rule.
    pub fn ok(&self) -> bool {
        self.violations.is_empty()
    }

    /// The violations in words, joined by "; " (for error messages).
    pub fn explain(&self) -> String {
        self.violations.iter().map(ToString::to_string).collect::<Vec<_>>().join("; ")
    }
}

/// The checks every route shares, whatever its moves: it starts at the
/// start and ends at the goal, and its first cell is on the grid and free.
/// `None` for an empty route.
fn check_ends(grid: &RiskGrid, cells: &[Cell], start: Cell, goal: Cell) -> Option<Vec<Violation>> {
    let (&first, &last) = (cells.first()?, cells.last()?);
    let mut violations = Vec::new();
    if first != start {
        violations.push(Violation::WrongStart(first));
    }
    if last != goal {
        violations.push(Violation::WrongEnd(last));
    }
    if (first.x as usize) >= grid.width() || (first.y as usize) >= grid.height() {
        violations.push(Violation::Outside(0));
    } else if grid.risks()[first.y as usize * grid.width() + first.x as usize] >= 1.0 {
        violations.push(Violation::Blocked(0, first));
    }
    Some(violations)
}

/// The verdict once the entered cells' `-ln(1 - r)` summed to `log_sum`.
fn verdict(mut violations: Vec<Violation>, log_sum: f64, product: f64, threshold: f64, length: usize) -> Verdict {
    if log_sum > -threshold.ln() {
        violations.push(Violation::Unsafe { safety: product, threshold });
    }
    Verdict { violations, safety: product, length }
}

/// Checks `route` (cells from start to goal) on `grid` against `threshold`.
pub fn check_route(grid: &RiskGrid, route: &[Cell], start: Cell, goal: Cell, threshold: f64) -> Verdict {
    let Some(mut violations) = check_ends(grid, route, start, goal) else {
        return Verdict { violations: vec![Violation::Empty], safety: 0.0, length: 0 };
    };
    let inside = |c: Cell| (c.x as usize) < grid.width() && (c.y as usize) < grid.height();
    let risk_at = |c: Cell| grid.risks()[c.y as usize * grid.width() + c.x as usize];
    let mut log_sum = 0.0f64;
    let mut product = 1.0f64;
    for (k, pair) in route.windows(2).enumerate() {
        let (a, b) = (pair[0], pair[1]);
        let step = k + 1;
        if !inside(b) {
            violations.push(Violation::Outside(step));
            continue;
        }
        if a.x.abs_diff(b.x) + a.y.abs_diff(b.y) != 1 {
            violations.push(Violation::NotAdjacent(step));
        }
        let r = risk_at(b);
        if r >= 1.0 {
            violations.push(Violation::Blocked(step, b));
            product = 0.0;
            log_sum = f64::INFINITY;
            continue;
        }
        product *= 1.0 - r;
        log_sum += -(-r).ln_1p();
    }
    verdict(violations, log_sum, product, threshold, route.len() - 1)
}

/// The cells the leg from the centre of `a` to the centre of `b` touches,
/// grown by `margin` cells: a flood fill over 8-neighbours from `a`.
fn touched(a: Cell, b: Cell, margin: f64) -> Vec<(i64, i64)> {
    let (pa, pb) = ((a.x as f64, a.y as f64), (b.x as f64, b.y as f64));
    // Liang-Barsky clipping (the geofence's), with a hair of slack so that touching counts.
    let h = 0.5 + margin + 1e-9;
    let meets =
        |(x, y): (i64, i64)| segment_touches_box(pa, pb, (x as f64 - h, y as f64 - h), (x as f64 + h, y as f64 + h));
    let mut seen = std::collections::HashSet::new();
    let first = (a.x as i64, a.y as i64);
    let mut todo = vec![first];
    seen.insert(first);
    let mut out = Vec::new();
    while let Some((x, y)) = todo.pop() {
        out.push((x, y));
        for (ox, oy) in [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)] {
            let n = (x + ox, y + oy);
            if !seen.contains(&n) && meets(n) {
                seen.insert(n);
                todo.push(n);
            }
        }
    }
    out
}

/// Checks a route flown as straight legs between `points` (cell centres,
/// start first, goal last) on `grid`: every cell each leg touches, with
/// `margin` cells either side, must lie on the grid and be free, and the
/// safety is the product of `(1 - r)` over every cell each leg touches
/// besides the cell it starts from, which must meet `threshold`.
/// `length` is the number of legs.
pub fn check_legs(grid: &RiskGrid, points: &[Cell], start: Cell, goal: Cell, threshold: f64, margin: f64) -> Verdict {
    let Some(mut violations) = check_ends(grid, points, start, goal) else {
        return Verdict { violations: vec![Violation::Empty], safety: 0.0, length: 0 };
    };
    let (w, h) = (grid.width() as i64, grid.height() as i64);
    let risk_at = |x: i64, y: i64| grid.risks()[(y * w + x) as usize];
    let (mut log_sum, mut product) = (0.0f64, 1.0f64);
    for (k, pair) in points.windows(2).enumerate() {
        let leg = k + 1;
        let from = (pair[0].x as i64, pair[0].y as i64);
        let mut outside = false;
        for (x, y) in touched(pair[0], pair[1], margin) {
            if x < 0 || y < 0 || x >= w || y >= h {
                outside = true;
                continue;
            }
            let r = risk_at(x, y);
            if r >= 1.0 {
                violations.push(Violation::LegBlocked(leg, Cell::new(x as u32, y as u32)));
                product = 0.0;
                log_sum = f64::INFINITY;
            } else if (x, y) != from {
                product *= 1.0 - r;
                log_sum += -(-r).ln_1p();
            }
        }
        if outside {
            violations.push(Violation::LegOutside(leg));
        }
    }
    verdict(violations, log_sum, product, threshold, points.len() - 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn legs_are_traced_with_their_corners_and_margin() {
        // 3 x 3, blocked (1, 0): the diagonal (0, 0) -> (2, 2) passes the
        // corners of (1, 0) and (0, 1), so it touches them.
        let mut r = vec![0.0; 9];
        r[1] = 1.0;
        let g = RiskGrid::new(3, 3, r, "t").unwrap();
        let v = check_legs(&g, &[Cell::new(0, 0), Cell::new(2, 2)], Cell::new(0, 0), Cell::new(2, 2), 0.9, 0.0);
        assert!(v.violations.contains(&Violation::LegBlocked(1, Cell::new(1, 0))), "{:?}", v.violations);
        // Round the blocked cell: fine, and a leg off the map is refused.
        let ok = [Cell::new(0, 0), Cell::new(0, 2), Cell::new(2, 2)];
        assert!(check_legs(&g, &ok, ok[0], ok[2], 0.9, 0.2).ok());
        let g2 = RiskGrid::new(4, 1, vec![0.0, 0.05, 0.05, 0.0], "t").unwrap();
        let v = check_legs(&g2, &[Cell::new(0, 0), Cell::new(3, 0)], Cell::new(0, 0), Cell::new(3, 0), 0.9, 0.2);
        assert!((v.safety - 0.95f64.powi(2)).abs() < 1e-12 && v.ok());
        assert!(!check_legs(&g2, &[Cell::new(0, 0), Cell::new(3, 0)], Cell::new(0, 0), Cell::new(3, 0), 0.95, 0.2).ok());
        // Touching counts: with a margin the leg along row 0 stays in row 0.
        assert_eq!(touched(Cell::new(0, 0), Cell::new(3, 0), 0.3).len(), 4);
    }

    fn grid() -> RiskGrid {
        // 3 x 2: a blocked cell at (1, 0) and a risky one at (2, 1).
        RiskGrid::new(3, 2, vec![0.0, 1.0, 0.0, 0.0, 0.0, 0.2], "t").unwrap()
    }

    #[test]
    fn accepts_a_good_route() {
        let g = grid();
        let r = [Cell::new(0, 0), Cell::new(0, 1), Cell::new(1, 1)];
        let v = check_route(&g, &r, r[0], r[2], 0.9);
        assert!(v.ok(), "{:?}", v.violations);
        assert_eq!(v.length, 2);
    }

    #[test]
    fn finds_every_kind_of_violation() {
        let g = grid();
        let through_block = [Cell::new(0, 0), Cell::new(1, 0), Cell::new(2, 0)];
        let v = check_route(&g, &through_block, through_block[0], through_block[2], 0.9);
        assert!(matches!(v.violations[..], [Violation::Blocked(1, _), Violation::Unsafe { .. }]));
        let jump = [Cell::new(0, 0), Cell::new(1, 1)];
        assert!(check_route(&g, &jump, jump[0], jump[1], 0.9).violations.contains(&Violation::NotAdjacent(1)));
        let risky = [Cell::new(0, 1), Cell::new(1, 1), Cell::new(2, 1)];
        let v = check_route(&g, &risky, risky[0], risky[2], 0.9);
        assert!(matches!(v.violations[..], [Violation::Unsafe { .. }]) && (v.safety - 0.8).abs() < 1e-12);
        assert!(check_route(&g, &risky, risky[0], risky[2], 0.79).ok());
        let off = [Cell::new(0, 1), Cell::new(0, 2)];
        assert!(check_route(&g, &off, off[0], off[1], 0.9).violations.contains(&Violation::Outside(1)));
        assert!(!check_route(&g, &risky, risky[1], risky[2], 0.5).ok());
    }
}
