//! The independent route checker. Whatever search or heuristic produced a
//! route, this verifies it from the map alone before anyone uses it: it
//! starts at the start and ends at the goal, every move is one 4-connected
//! step inside the grid, no cell entered is blocked (risk 1 or geofenced)
//! and the accumulated safety meets the threshold.
//!
//! Feasibility is decided as everywhere in riskplan: the sum over entered
//! cells of `-ln(1 - r)`, in route order, is at most `-ln(threshold)`. The
//! checker recomputes every term itself and shares no code with the search.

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

/// Checks `route` (cells from start to goal) on `grid` against `threshold`.
pub fn check_route(grid: &RiskGrid, route: &[Cell], start: Cell, goal: Cell, threshold: f64) -> Verdict {
    let mut violations = Vec::new();
    let (Some(&first), Some(&last)) = (route.first(), route.last()) else {
        return Verdict { violations: vec![Violation::Empty], safety: 0.0, length: 0 };
    };
    if first != start {
        violations.push(Violation::WrongStart(first));
    }
    if last != goal {
        violations.push(Violation::WrongEnd(last));
    }
    let inside = |c: Cell| (c.x as usize) < grid.width() && (c.y as usize) < grid.height();
    let risk_at = |c: Cell| grid.risks()[c.y as usize * grid.width() + c.x as usize];
    if !inside(first) {
        violations.push(Violation::Outside(0));
    } else if risk_at(first) >= 1.0 {
        violations.push(Violation::Blocked(0, first));
    }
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
    if log_sum > -threshold.ln() {
        violations.push(Violation::Unsafe { safety: product, threshold });
    }
    Verdict { violations, safety: product, length: route.len() - 1 }
}

#[cfg(test)]
mod tests {
    use super::*;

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
