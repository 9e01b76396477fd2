//! The risk lower bound: least `-ln(safety)` from a cell to the goal, by a
//! backward Dijkstra from the goal on `-ln(1 - r)`.
//!
//! It is Dial's bucket-queue Dijkstra on costs rounded *down* to
//! multiples of `budget / QUANTA`: every value is then a lower bound of the
//! true least risk (never above it, so pruning with it is exact), and the
//! queue costs O(1) per operation. Cells are settled only up to the budget;
//! the rest can lie on no feasible route and read as infinite. A label
//! whose risk plus this bound exceeds the budget is pruned, and a start
//! beyond the budget means no feasible route exists. The least-risk route
//! found (ties broken towards fewer moves), when feasible by the exact
//! forward sum, bounds the optimal length from above.
//!
//! The Dijkstra is lazy and resumable: a query starts it at the goal in
//! O(1), and each question ("is this cell's bound above this limit?")
//! settles cells only until the answer is certain. Cells not yet settled
//! all lie beyond the current bucket, so the bucket is itself a valid
//! bound for them. The answers are exactly those of the full Dijkstra.

use crate::grid::{RiskGrid, Stamps};

/// Resolution of the rounded costs: the budget is split into
/// `quanta_for(grid)` steps, from this many on small maps...
pub const MIN_QUANTA: u32 = 1024;
/// ...to this many on maps of 1024 cells a side and more.
pub const MAX_QUANTA: u32 = 65536;

/// Steps for a grid: 16 per cell of width plus height, so that rounding
/// each step down loses at most 1/16 of the budget over a route across the
/// map and back (a long route over many small risks is where a loose bound
/// costs labels), but small maps do not walk empty buckets.
pub fn quanta_for(grid: &RiskGrid) -> u32 {
    (16 * (grid.width() + grid.height())).clamp(MIN_QUANTA as usize, MAX_QUANTA as usize) as u32
}

const WALL: u32 = u32::MAX;

/// Backward least-risk table, settled on demand.
#[derive(Debug, Clone, Default)]
pub struct RiskTable {
    /// `dist`, `moves` and `next` hold this query's values where `seen` is set.
    seen: Stamps,
    /// Settled: `dist` is final.
    done: Stamps,
    dist: Vec<u32>,
    moves: Vec<u32>,
    next: Vec<u32>,
    buckets: Vec<Vec<u32>>,
    /// The bucket being settled, and the position in it.
    cur: u32,
    /// The highest bucket pushed to this query: a new query clears only
    /// `cur..=top` (those below `cur` are emptied as it passes them).
    top: u32,
    pos: usize,
    pending: usize,
    delta: f64,
    budget: f64,
    quanta: u32,
}

impl RiskTable {
    /// Starts the table for `goal` and risk budget `budget`: O(1) on a reused table.
    pub fn start(&mut self, grid: &RiskGrid, goal: usize, budget: f64) {
        let n = grid.len();
        if self.seen.next_query(n) {
            // Read only where stamped, so zeroed (lazily mapped) memory will do.
            for v in [&mut self.dist, &mut self.moves, &mut self.next] {
                *v = vec![0; n];
            }
        }
        self.done.next_query(n);
        if let Some(used) = self.buckets.get_mut(self.cur as usize..=self.top as usize) {
            used.iter_mut().for_each(Vec::clear);
        }
        self.quanta = quanta_for(grid);
        self.buckets.resize_with(self.quanta as usize + 1, Vec::new);
        self.budget = budget;
        self.delta = budget / self.quanta as f64;
        self.seen.set(goal);
        self.dist[goal] = 0;
        self.moves[goal] = 0;
        self.next[goal] = WALL;
        self.buckets[0].push(goal as u32);
        self.cur = 0;
        self.top = 0;
        self.pos = 0;
        self.pending = 1;
    }

    /// Rounded-down step cost of entering a cell; WALL when one step breaks the budget.
    fn quantize(&self, c: f64) -> u32 {
        if c == 0.0 {
            0
        } else if self.delta > 0.0 && c <= self.budget {
            ((c / self.delta) as u32).min(self.quanta) // truncation is floor for c >= 0
        } else {
            WALL
        }
    }

    /// Settles one more cell; false when nothing within the budget is left.
    fn step(&mut self, grid: &RiskGrid) -> bool {
        loop {
            if self.pending == 0 || self.cur > self.quanta {
                return false;
            }
            let b = self.cur as usize;
            if self.pos < self.buckets[b].len() {
                break;
            }
            self.buckets[b].clear();
            self.cur += 1;
            self.pos = 0;
        }
        let b = self.cur;
        let u = self.buckets[b as usize][self.pos] as usize;
        self.pos += 1;
        self.pending -= 1;
        if self.dist[u] != b || self.done.has(u) {
            return true; // a stale entry
        }
        self.done.set(u);
        let qu = self.quantize(grid.costs()[u]);
        if qu == WALL || b + qu > self.quanta {
            return true;
        }
        let (nd, nm) = (b + qu, self.moves[u] + 1);
        // A cell too risky to enter may still be where a route starts.
        for &v in &grid.open_neighbors(u) {
            let v = v as usize;
            let known = self.seen.has(v);
            if !known || nd < self.dist[v] || (nd == self.dist[v] && nm < self.moves[v]) {
                if !known || nd < self.dist[v] {
                    // FIFO within a bucket, so zero-cost spreads in BFS order (fewer moves).
                    self.buckets[nd as usize].push(v as u32);
                    self.top = self.top.max(nd);
                    self.pending += 1;
                }
                self.seen.set(v);
                self.dist[v] = nd;
                self.moves[v] = nm;
                self.next[v] = u as u32;
            }
        }
        true
    }

    /// Whether the lower bound of the least risk from `v` to the goal is
    /// above `limit` (infinite beyond the budget). Settles cells only
    /// until that is certain.
    pub fn exceeds(&mut self, grid: &RiskGrid, v: usize, limit: f64) -> bool {
        while !self.done.has(v) {
            // Every cell below the current bucket is settled: v's bound is at least its value.
            if self.cur as f64 * self.delta > limit || !self.step(grid) {
                return true;
            }
        }
        self.dist[v] as f64 * self.delta > limit
    }

    /// Settles at most `steps` cells: true when `v` is settled or nothing
    /// within the budget is left.
    pub fn settle_within(&mut self, grid: &RiskGrid, v: usize, steps: usize) -> bool {
        for _ in 0..steps {
            if self.done.has(v) || !self.step(grid) {
                return true;
            }
        }
        self.done.has(v)
    }

    /// The lower bound of the least risk from `v` (infinite beyond the budget).
    pub fn min_risk(&mut self, grid: &RiskGrid, v: usize) -> f64 {
        while !self.done.has(v) {
            if !self.step(grid) {
                return f64::INFINITY;
            }
        }
        self.dist[v] as f64 * self.delta
    }

    /// The least-risk route from `start` to the goal, inclusive.
    pub fn route_from(&mut self, grid: &RiskGrid, start: usize) -> Option<Vec<usize>> {
        if self.min_risk(grid, start).is_infinite() {
            return None;
        }
        let mut route = vec![start];
        let mut c = start;
        while self.moves[c] > 0 {
            c = self.next[c] as usize;
            route.push(c);
        }
        Some(route)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bound_never_exceeds_the_true_least_risk() {
        // 1 x 4 corridor: risks 0, 0.01, 0.02, 0 from the goal at 0.
        let g = RiskGrid::new(4, 1, vec![0.0, 0.01, 0.02, 0.0], "t").unwrap();
        let budget = -(0.9f64).ln();
        let mut t = RiskTable::default();
        t.start(&g, 0, budget);
        let c = g.costs();
        let exact = [0.0, c[0], c[0] + c[1], c[0] + c[1] + c[2]];
        for (i, e) in exact.iter().enumerate() {
            let m = t.min_risk(&g, i);
            assert!(m <= *e && m >= e - 4.0 * budget / MIN_QUANTA as f64, "{i}");
        }
        assert_eq!(t.route_from(&g, 3), Some(vec![3, 2, 1, 0]));
    }

    #[test]
    fn cells_beyond_the_budget_read_infinite() {
        let g = RiskGrid::new(3, 1, vec![0.0, 0.2, 0.0], "t").unwrap();
        let mut t = RiskTable::default();
        t.start(&g, 0, -(0.9f64).ln());
        assert!(t.min_risk(&g, 2).is_infinite(), "entering the 0.2 cell breaks the budget");
        assert_eq!(t.min_risk(&g, 1), 0.0, "but a route may start there");
    }
}
