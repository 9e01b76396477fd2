//! The exact distance heuristic: breadth-first search from the goal over
//! non-blocked cells, ignoring risk. It is the true unconstrained distance,
//! so admissible and consistent, and never worse than Manhattan.
//!
//! The search is lazy and resumable (as in Reverse Resumable A*): a query
//! starts it at the goal in O(1), and each distance asked for expands the
//! BFS only until that cell's layer is final. A query that stays near its
//! goal touches only the cells around it, whatever the map's size; the
//! per-cell arrays are reused across queries, valid where their stamp is
//! the current query's.
//!
//! Among the shortest routes it also tracks the least risky one (ties in
//! distance broken by accumulated `-ln(1 - r)`), so that the search can
//! stop in set-up when that route is already feasible: it is then optimal.

use super::{Heuristic, HeuristicError, LabelRef, Properties, Query};
use crate::grid::{RiskGrid, Stamps};

/// Unreachable marker returned by [`DistanceTable::distance`].
pub const UNREACHABLE: u32 = u32::MAX;

/// Backward BFS from the goal, expanded on demand.
#[derive(Debug, Clone, Default)]
pub struct DistanceTable {
    seen: Stamps,
    dist: Vec<u32>,
    risk_to_go: Vec<f64>,
    next: Vec<u32>,
    queue: Vec<u32>,
    head: usize,
}

impl DistanceTable {
    /// Starts the BFS for the query's goal: O(1) on a reused table.
    pub fn start(&mut self, q: &Query) {
        let n = q.grid.len();
        if self.seen.next_query(n) {
            // Read only where stamped, so zeroed (lazily mapped) memory will do.
            self.dist = vec![0; n];
            self.risk_to_go = vec![0.0; n];
            self.next = vec![0; n];
        }
        self.queue.clear();
        self.head = 0;
        let goal = q.goal;
        self.seen.set(goal);
        self.dist[goal] = 0;
        self.risk_to_go[goal] = 0.0;
        self.next[goal] = u32::MAX;
        self.queue.push(goal as u32);
    }

    /// Expands the BFS until `v`'s distance and least risk to go are final:
    /// every cell of a lower layer has been expanded (or the BFS is done).
    fn settle(&mut self, grid: &RiskGrid, v: usize) {
        while !self.is_final(v) {
            self.expand_next(grid);
        }
    }

    /// True when `v`'s values are final: the BFS is done, or `v` is found
    /// and every cell of a lower layer has been expanded.
    fn is_final(&self, v: usize) -> bool {
        self.head >= self.queue.len() || (self.seen.has(v) && self.dist[self.queue[self.head] as usize] >= self.dist[v])
    }

    /// Like [`Self::distance`], but gives up after `steps` expansions: true
    /// when `v`'s distance is final (or the BFS is done), false when
    /// there is more to expand.
    pub fn settle_within(&mut self, grid: &RiskGrid, v: usize, steps: usize) -> bool {
        for _ in 0..steps {
            if self.is_final(v) {
                return true;
            }
            self.expand_next(grid);
        }
        self.is_final(v)
    }

    /// Expands the cell at the head of the BFS queue.
    fn expand_next(&mut self, grid: &RiskGrid) {
        let u = self.queue[self.head] as usize;
        self.head += 1;
        let du = self.dist[u] + 1;
        let via = grid.costs()[u] + self.risk_to_go[u];
        for &w in &grid.open_neighbors(u) {
            let w = w as usize;
            if !self.seen.has(w) {
                self.seen.set(w);
                self.dist[w] = du;
                self.risk_to_go[w] = via;
                self.next[w] = u as u32;
                self.queue.push(w as u32);
            } else if self.dist[w] == du && via < self.risk_to_go[w] {
                self.risk_to_go[w] = via;
                self.next[w] = u as u32;
            }
        }
    }

    /// Moves from `v` to the goal ignoring risk ([`UNREACHABLE`] if none).
    pub fn distance(&mut self, grid: &RiskGrid, v: usize) -> u32 {
        self.settle(grid, v);
        if self.seen.has(v) {
            self.dist[v]
        } else {
            UNREACHABLE
        }
    }

    /// The least `-ln(safety)` among the shortest routes from `v` (infinite if none).
    pub fn risk_to_go(&mut self, grid: &RiskGrid, v: usize) -> f64 {
        if self.distance(grid, v) == UNREACHABLE {
            f64::INFINITY
        } else {
            self.risk_to_go[v]
        }
    }

    /// Expands the whole BFS (what an eager table holds); returns the cells reached.
    pub fn finish(&mut self, grid: &RiskGrid) -> usize {
        while self.head < self.queue.len() {
            self.expand_next(grid);
        }
        self.queue.len()
    }

    /// The least-risk shortest route from `start` (inclusive) to the goal.
    pub fn route_from(&mut self, grid: &RiskGrid, start: usize) -> Option<Vec<usize>> {
        let d = self.distance(grid, start);
        if d == UNREACHABLE {
            return None;
        }
        let mut route = Vec::with_capacity(d as usize + 1);
        let mut c = start;
        route.push(c);
        while self.dist[c] > 0 {
            c = self.next[c] as usize;
            route.push(c);
        }
        Some(route)
    }
}

/// The exact (risk-ignoring) distance to the goal.
#[derive(Debug, Default, Clone)]
pub struct ExactDistance {
    table: DistanceTable,
}

impl Heuristic for ExactDistance {
    fn costly_estimates(&self) -> bool {
        false
    }

    fn name(&self) -> &str {
        "exact"
    }

    fn properties(&self) -> Properties {
        Properties { admissible: true, consistent: true }
    }

    fn prepare(&mut self, q: &Query) -> Result<(), HeuristicError> {
        self.table.start(q);
        Ok(())
    }

    fn estimate(&mut self, q: &Query, labels: &[LabelRef], out: &mut Vec<f64>) -> Result<(), HeuristicError> {
        out.extend(labels.iter().map(|l| match self.table.distance(q.grid, l.cell) {
            UNREACHABLE => f64::INFINITY,
            d => d as f64,
        }));
        Ok(())
    }

    fn distance_table(&mut self) -> Option<&mut DistanceTable> {
        Some(&mut self.table)
    }
}
