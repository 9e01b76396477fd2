//! The exact distance heuristic: breadth-first search from the goal over
//! non-blocked cells, ignoring risk. It is the true unconstrained distance,
//! so admissible and consistent, and never worse than Manhattan.
//!
//! Among the shortest routes it also tracks the least risky one (ties in
//! distance broken by accumulated `-ln(1 - r)`), so that the search can
//! stop in set-up when that route is already feasible: it is then optimal.

use super::{Heuristic, HeuristicError, LabelRef, Properties, Query};

/// Unreachable marker in [`DistanceTable::dist`].
pub const UNREACHABLE: u32 = u32::MAX;

/// Backward BFS from the goal.
#[derive(Debug, Clone, Default)]
pub struct DistanceTable {
    /// Moves to the goal ignoring risk ([`UNREACHABLE`] if none).
    pub dist: Vec<u32>,
    /// Least `-ln(safety)` over the shortest routes to the goal (cells entered after this one).
    pub risk_to_go: Vec<f64>,
    /// Next cell on that least-risk shortest route.
    pub next: Vec<u32>,
    queue: Vec<u32>,
}

impl DistanceTable {
    /// Recomputes the table for the query's goal on its grid.
    pub fn compute(&mut self, q: &Query) {
        let (grid, goal) = (q.grid, q.goal);
        let n = grid.len();
        self.dist.clear();
        self.dist.resize(n, UNREACHABLE);
        self.risk_to_go.clear();
        self.risk_to_go.resize(n, f64::INFINITY);
        self.next.clear();
        self.next.resize(n, u32::MAX);
        let cost = grid.costs();
        self.queue.clear();
        self.dist[goal] = 0;
        self.risk_to_go[goal] = 0.0;
        self.queue.push(goal as u32);
        // Each cell enters the queue once, so a vector with a read head is a FIFO.
        let mut head = 0;
        while head < self.queue.len() {
            let u = self.queue[head] as usize;
            head += 1;
            let du = self.dist[u] + 1;
            let via = cost[u] + self.risk_to_go[u];
            for &v in grid.open_neighbors(u) {
                let v = v as usize;
                if self.dist[v] == UNREACHABLE {
                    self.dist[v] = du;
                    self.risk_to_go[v] = via;
                    self.next[v] = u as u32;
                    self.queue.push(v as u32);
                } else if self.dist[v] == du && via < self.risk_to_go[v] {
                    self.risk_to_go[v] = via;
                    self.next[v] = u as u32;
                }
            }
        }
    }

    /// The least-risk shortest route from `start` (inclusive) to the goal.
    pub fn route_from(&self, start: usize) -> Option<Vec<usize>> {
        if self.dist[start] == UNREACHABLE {
            return None;
        }
        let mut route = Vec::with_capacity(self.dist[start] as usize + 1);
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
    fn name(&self) -> &str {
        "exact"
    }

    fn properties(&self) -> Properties {
        Properties { admissible: true, consistent: true }
    }

    fn prepare(&mut self, q: &Query) -> Result<(), HeuristicError> {
        self.table.compute(q);
        Ok(())
    }

    fn estimate(&mut self, labels: &[LabelRef], out: &mut Vec<f64>) -> Result<(), HeuristicError> {
        out.extend(labels.iter().map(|l| match self.table.dist[l.cell] {
            UNREACHABLE => f64::INFINITY,
            d => d as f64,
        }));
        Ok(())
    }

    fn distance_table(&self) -> Option<&DistanceTable> {
        Some(&self.table)
    }
}
