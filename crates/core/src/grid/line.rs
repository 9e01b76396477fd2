//! The cells a straight leg touches.
//!
//! A leg is a segment (between the centres of two cells, or any two points
//! of a mission), widened by a
//! margin `m` (in cells, `0 <= m < 0.5`): a cell counts as touched when the
//! closed segment meets its square grown by `m` on every side. With `m = 0`
//! this is the supercover (a leg through a corner touches both side
//! cells); the margin stands for the vehicle's cross-track error. Computed
//! column by column: within a column the segment spans an interval of rows,
//! and every row whose grown square meets that interval is touched. The
//! bounds are widened by a hair against rounding, so the answer can hold a
//! cell too many, never one too few.

use super::{Cell, RiskGrid};

/// Slack against floating-point rounding, in cells.
const SLACK: f64 = 1e-9;

/// The largest margin, in cells: at half a cell a leg along a row would
/// touch the rows beside it.
pub const MAX_MARGIN: f64 = 0.49;

/// Cells touched by the leg from the centre of `a` to the centre of `b`
/// with `margin` cells on each side, column by column in travel order.
/// Coordinates may fall outside any grid (negative ones too).
pub fn leg_cells(a: Cell, b: Cell, margin: f64) -> Vec<(i64, i64)> {
    let c = |p: Cell| (p.x as f64 + 0.5, p.y as f64 + 0.5);
    segment_cells(c(a), c(b), margin)
}

/// Cells touched by the segment from `a` to `b` in grid coordinates (cell
/// (x, y) is the square [x, x + 1] x [y, y + 1]) with `margin` cells on each
/// side, column by column in travel order, rows in travel order within.
pub fn segment_cells(a: (f64, f64), b: (f64, f64), margin: f64) -> Vec<(i64, i64)> {
    band_cells(a, b, margin.clamp(0.0, MAX_MARGIN))
}

/// Cells touched by the segment from `a` to `b` widened by `radius` cells
/// on every side, with no upper bound on the radius: the cells a vehicle
/// may cross when it can be up to `radius` off the segment (a loiter
/// circle, an acceptance radius it turns inside). A cell counts when the
/// segment meets its square grown by `radius`, which holds every point
/// within `radius` of the segment (and a little more at the corners).
pub fn band_cells(a: (f64, f64), b: (f64, f64), radius: f64) -> Vec<(i64, i64)> {
    let m = if radius.is_finite() { radius.max(0.0) } else { 0.0 };
    let (xmin, xmax) = (a.0.min(b.0), a.0.max(b.0));
    let first_col = (xmin - 1.0 - m - SLACK).ceil() as i64;
    let last_col = (xmax + m + SLACK).floor() as i64;
    let cols: Vec<i64> =
        if b.0 >= a.0 { (first_col..=last_col).collect() } else { (first_col..=last_col).rev().collect() };
    let mut out = Vec::new();
    for x in cols {
        let (lo, hi) = if xmax - xmin < 1e-12 {
            (a.1.min(b.1), a.1.max(b.1))
        } else {
            // The part of the segment over this column's grown interval.
            let x0 = (x as f64 - m - SLACK).max(xmin);
            let x1 = (x as f64 + 1.0 + m + SLACK).min(xmax);
            if x0 > x1 {
                continue;
            }
            let slope = (b.1 - a.1) / (b.0 - a.0);
            let (y0, y1) = (a.1 + slope * (x0 - a.0), a.1 + slope * (x1 - a.0));
            (y0.min(y1), y0.max(y1))
        };
        let first = (lo - 1.0 - m - SLACK).ceil() as i64;
        let last = (hi + m + SLACK).floor() as i64;
        if b.1 >= a.1 {
            out.extend((first..=last).map(|y| (x, y)));
        } else {
            out.extend((first..=last).rev().map(|y| (x, y)));
        }
    }
    out
}

/// Length of the leg between the centres of `a` and `b`, in cells.
pub fn leg_length(a: Cell, b: Cell) -> f64 {
    (a.x as f64 - b.x as f64).hypot(a.y as f64 - b.y as f64)
}

/// The risk (`-ln` safety) of flying from `a` to `b` in a straight line:
/// the sum over every cell the leg touches besides `a`; `None` when it
/// touches a blocked cell or leaves the grid.
pub fn leg_risk(grid: &RiskGrid, a: Cell, b: Cell, margin: f64) -> Option<f64> {
    let (w, h) = (grid.width() as i64, grid.height() as i64);
    let mut sum = 0.0;
    for (x, y) in leg_cells(a, b, margin) {
        if x < 0 || y < 0 || x >= w || y >= h {
            return None;
        }
        let i = (y * w + x) as usize;
        if grid.is_blocked(i) {
            return None;
        }
        if (x, y) != (a.x as i64, a.y as i64) {
            sum += grid.costs()[i];
        }
    }
    Some(sum)
}

/// `points` with every point left out that lies on the straight line
/// between its neighbours, going on in the same direction, where
/// `can_merge(a, c)` allows flying straight from the one before it to the
/// one after.
pub fn merge_collinear(points: &[Cell], can_merge: impl Fn(Cell, Cell) -> bool) -> Vec<Cell> {
    let mut out: Vec<Cell> = Vec::with_capacity(points.len());
    for &p in points {
        if out.len() >= 2 {
            let (a, b) = (out[out.len() - 2], out[out.len() - 1]);
            let (ux, uy) = (b.x as i64 - a.x as i64, b.y as i64 - a.y as i64);
            let (vx, vy) = (p.x as i64 - b.x as i64, p.y as i64 - b.y as i64);
            if ux * vy - uy * vx == 0 && ux * vx + uy * vy > 0 && can_merge(a, p) {
                out.pop();
            }
        }
        out.push(p);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn c(x: u32, y: u32) -> Cell {
        Cell::new(x, y)
    }

    /// The oracle: every cell in a padded bounding box whose grown square the
    /// segment meets, by sampling the segment densely (a sample inside the
    /// square proves contact; the exact routine may only add cells the
    /// samples miss by less than the sampling step).
    fn sampled(a: Cell, b: Cell, m: f64) -> std::collections::BTreeSet<(i64, i64)> {
        let mut s = std::collections::BTreeSet::new();
        let n = 4000;
        for k in 0..=n {
            let t = k as f64 / n as f64;
            let px = a.x as f64 + t * (b.x as f64 - a.x as f64);
            let py = a.y as f64 + t * (b.y as f64 - a.y as f64);
            for x in (px - 1.0).floor() as i64..=(px + 1.0).ceil() as i64 {
                for y in (py - 1.0).floor() as i64..=(py + 1.0).ceil() as i64 {
                    if (px - x as f64).abs() < 0.5 + m - 1e-6 && (py - y as f64).abs() < 0.5 + m - 1e-6 {
                        s.insert((x, y));
                    }
                }
            }
        }
        s
    }

    #[test]
    fn axis_legs_stay_in_their_row_or_column() {
        assert_eq!(leg_cells(c(0, 0), c(3, 0), 0.2), vec![(0, 0), (1, 0), (2, 0), (3, 0)]);
        assert_eq!(leg_cells(c(2, 3), c(2, 1), 0.2), vec![(2, 3), (2, 2), (2, 1)]);
        assert_eq!(leg_cells(c(4, 4), c(4, 4), 0.0), vec![(4, 4)]);
    }

    #[test]
    fn a_diagonal_through_a_corner_touches_both_side_cells() {
        let cells: std::collections::BTreeSet<_> = leg_cells(c(0, 0), c(1, 1), 0.0).into_iter().collect();
        assert_eq!(cells, [(0, 0), (0, 1), (1, 0), (1, 1)].into_iter().collect());
    }

    #[test]
    fn the_margin_widens_and_never_misses_a_sampled_cell() {
        for (a, b) in
            [(c(0, 0), c(5, 2)), (c(3, 7), c(0, 0)), (c(1, 1), c(9, 4)), (c(6, 0), c(0, 5)), (c(0, 0), c(2, 9))]
        {
            for m in [0.0, 0.1, 0.3] {
                let got: std::collections::BTreeSet<_> = leg_cells(a, b, m).into_iter().collect();
                let want = sampled(a, b, m);
                assert!(
                    want.is_subset(&got),
                    "{a} -> {b} margin {m}: missing {:?}",
                    want.difference(&got).collect::<Vec<_>>()
                );
                // Every cell listed is within reach of the segment (no stray cells).
                for &(x, y) in &got {
                    let near = sampled(a, b, m + 0.05).contains(&(x, y));
                    assert!(near, "{a} -> {b} margin {m}: ({x}, {y}) is not near the leg");
                }
            }
        }
        assert!(leg_cells(c(0, 0), c(5, 2), 0.3).len() > leg_cells(c(0, 0), c(5, 2), 0.0).len());
    }
}
