//! A Lagrangian bound on the cost-to-go of a label, admissible by
//! construction: for any multiplier lambda >= 0 and any route p from the
//! label's cell that stays within the label's remaining budget b,
//! `len(p) >= len(p) + lambda (risk(p) - b) >= D_lambda(v) - lambda b`,
//! where `D_lambda(v)` is the least `moves + lambda * risk` from v to the
//! goal. The estimate is the largest of these over a few multipliers and
//! the exact distance, rounded up (lengths are whole moves). It knows the
//! remaining safety, as Riskmap-state does, and is what a model that
//! predicts good multipliers would plug into while staying exact.
//!
//! Each `D_lambda` is a backward Dijkstra from the goal, lazy and resumable
//! like the exact distance: a cell's value is settled only when asked for,
//! so queries the set-up settles never pay for it.

use super::{ExactDistance, Heuristic, HeuristicError, LabelRef, Properties, Query};
use crate::grid::{RiskGrid, Stamps};
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// The multipliers, in moves per unit of `-ln(safety)`: a route that
/// spends the whole 0.9 budget (0.105) "costs" 10, 30 or 100 moves.
pub const LAMBDAS: [f64; 3] = [95.0, 285.0, 950.0];

/// Least `moves + lambda * risk` to the goal, settled on demand.
#[derive(Debug, Default, Clone)]
struct LagrangeTable {
    lambda: f64,
    seen: Stamps,
    done: Stamps,
    dist: Vec<f64>,
    heap: BinaryHeap<Reverse<(u64, u32)>>,
}

impl LagrangeTable {
    fn start(&mut self, grid: &RiskGrid, goal: usize) {
        let n = grid.len();
        if self.seen.next_query(n) {
            self.dist = vec![0.0; n];
        }
        self.done.next_query(n);
        self.heap.clear();
        self.seen.set(goal);
        self.dist[goal] = 0.0;
        self.heap.push(Reverse((0f64.to_bits(), goal as u32)));
    }

    /// `D_lambda(v)`, infinite when the goal cannot be reached.
    fn value(&mut self, grid: &RiskGrid, v: usize) -> f64 {
        let cost = grid.costs();
        while !self.done.has(v) {
            let Some(Reverse((bits, u))) = self.heap.pop() else { return f64::INFINITY };
            let u = u as usize;
            if self.done.has(u) {
                continue;
            }
            self.done.set(u);
            // Entering u from a neighbour costs one move and lambda * cost[u].
            let step = 1.0 + self.lambda * cost[u];
            let d = f64::from_bits(bits) + step;
            for &w in grid.open_neighbors(u) {
                let w = w as usize;
                if !self.seen.has(w) || d < self.dist[w] {
                    self.seen.set(w);
                    self.dist[w] = d;
                    self.heap.push(Reverse((d.to_bits(), w as u32)));
                }
            }
        }
        self.dist[v]
    }
}

/// The exact distance, tightened by Lagrangian bounds on the remaining budget.
#[derive(Debug, Default, Clone)]
pub struct Lagrange {
    exact: ExactDistance,
    tables: Vec<LagrangeTable>,
    budget: f64,
}

impl Heuristic for Lagrange {
    fn name(&self) -> &str {
        "lagrange"
    }

    fn properties(&self) -> Properties {
        // Admissible; not consistent (the value depends on the label's risk).
        Properties { admissible: true, consistent: false }
    }

    fn prepare(&mut self, q: &Query) -> Result<(), HeuristicError> {
        self.budget = q.budget;
        self.exact.prepare(q)
    }

    fn begin_search(&mut self, q: &Query) -> Result<(), HeuristicError> {
        if self.tables.len() != LAMBDAS.len() {
            self.tables = LAMBDAS.iter().map(|&lambda| LagrangeTable { lambda, ..Default::default() }).collect();
        }
        for t in &mut self.tables {
            t.start(q.grid, q.goal);
        }
        Ok(())
    }

    fn estimate(&mut self, q: &Query, labels: &[LabelRef], out: &mut Vec<f64>) -> Result<(), HeuristicError> {
        let start = out.len();
        self.exact.estimate(q, labels, out)?;
        if !self.budget.is_finite() || self.tables.is_empty() {
            return Ok(());
        }
        for (k, l) in labels.iter().enumerate() {
            let remaining = (self.budget - l.risk).max(0.0);
            let mut h = out[start + k];
            if h.is_infinite() {
                continue;
            }
            for t in &mut self.tables {
                let d = t.value(q.grid, l.cell);
                // Round up, less a hair for the float sums: still a lower bound on whole moves.
                h = h.max((d - t.lambda * remaining - 1e-6).ceil());
            }
            out[start + k] = h;
        }
        Ok(())
    }

    fn distance_table(&mut self) -> Option<&mut super::DistanceTable> {
        self.exact.distance_table()
    }
}
