//! The Riskmap2.0 label encoding: a cell's class is its Manhattan
//! distance to the goal, plus a penalty off the optimal route, and the last
//! class is "blocked". One definition for the dataset generator, the
//! learned heuristic's decoding and the oracle.

use crate::grid::RiskGrid;

/// The class of a free cell on the route: its Manhattan distance to the
/// goal on a map `width` cells wide (off the route it is this plus the
/// penalty).
pub fn on_route_class(width: usize, goal: usize, cell: usize) -> u32 {
    ((cell % width).abs_diff(goal % width) + (cell / width).abs_diff(goal / width)) as u32
}

/// The class of every cell for one task.
pub fn riskmap2_labels(g: &RiskGrid, goal: usize, route: &[usize], penalty: u32, blocked_class: u8) -> Vec<u8> {
    let w = g.width();
    let mut on = vec![false; g.len()];
    for &c in route {
        on[c] = true;
    }
    (0..g.len())
        .map(|i| {
            if g.is_blocked(i) {
                blocked_class
            } else {
                (on_route_class(w, goal, i) + if on[i] { 0 } else { penalty }) as u8
            }
        })
        .collect()
}

/// The number of Riskmap2.0 classes on an `n` x `n` map: every Manhattan
/// distance, with and without `penalty`, and the blocked class (the last).
pub fn riskmap2_classes(n: usize, penalty: u32) -> u32 {
    (2 * (n as u32 - 1) + penalty + 2).min(256)
}
