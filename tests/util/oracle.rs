//! An independent oracle for the constrained shortest path: an exhaustive
//! label-correcting search that keeps the full Pareto set of (moves, risk)
//! at every cell, with no heuristic, no bounds and no shortcuts. It shares
//! no code with `riskplan::search`: neighbours come from coordinates and the
//! risk terms are computed here.

use riskplan::grid::RiskGrid;
use std::collections::VecDeque;

/// The optimal number of moves from `start` to `goal` whose product of
/// (1 - r) over entered cells is at least `threshold`, or `None`.
pub fn optimal_length(grid: &RiskGrid, start: usize, goal: usize, threshold: f64) -> Option<usize> {
    let (w, h) = (grid.width() as i64, grid.height() as i64);
    let budget = -threshold.ln();
    let risks = grid.risks();
    let mut sets: Vec<Vec<(usize, f64)>> = vec![Vec::new(); risks.len()];
    let mut queue = VecDeque::new();
    sets[start].push((0, 0.0));
    queue.push_back((start, 0usize, 0.0f64));
    while let Some((c, g, r)) = queue.pop_front() {
        if c == goal || !sets[c].contains(&(g, r)) {
            continue;
        }
        let (x, y) = (c as i64 % w, c as i64 / w);
        for (dx, dy) in [(0i64, 1i64), (1, 0), (0, -1), (-1, 0)] {
            let (nx, ny) = (x + dx, y + dy);
            if nx < 0 || ny < 0 || nx >= w || ny >= h {
                continue;
            }
            let n = (ny * w + nx) as usize;
            if risks[n] >= 1.0 {
                continue;
            }
            let (ng, nr) = (g + 1, r + -(-risks[n]).ln_1p());
            if nr > budget || sets[n].iter().any(|&(g2, r2)| g2 <= ng && r2 <= nr) {
                continue;
            }
            sets[n].retain(|&(g2, r2)| !(ng <= g2 && nr <= r2));
            sets[n].push((ng, nr));
            queue.push_back((n, ng, nr));
        }
    }
    sets[goal].iter().map(|&(g, _)| g).min()
}
