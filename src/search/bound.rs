//! The risk lower bound: least `-ln(safety)` from every cell to the goal,
//! by Dijkstra backwards from the goal (ties broken by fewer moves). A
//! label whose risk plus this bound exceeds the budget cannot finish
//! feasibly and is pruned; if the start's bound exceeds the budget the
//! query is infeasible before any search. The least-risk route, when it is
//! feasible, also bounds the optimal length from above.

use crate::grid::RiskGrid;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// Backward Dijkstra on `-ln(1 - r)`.
#[derive(Debug, Clone, Default)]
pub struct RiskTable {
    /// Least risk to the goal (cells entered after this one); infinite if unreachable.
    pub min_risk: Vec<f64>,
    /// Moves on that least-risk route.
    pub moves: Vec<u32>,
    /// Next cell on it.
    pub next: Vec<u32>,
    heap: BinaryHeap<Reverse<(u64, u32, u32)>>,
}

impl RiskTable {
    /// Recomputes the table for `goal`.
    pub fn compute(&mut self, grid: &RiskGrid, goal: usize) {
        let n = grid.len();
        self.min_risk.clear();
        self.min_risk.resize(n, f64::INFINITY);
        self.moves.clear();
        self.moves.resize(n, u32::MAX);
        self.next.clear();
        self.next.resize(n, u32::MAX);
        let cost = grid.costs();
        self.heap.clear();
        self.min_risk[goal] = 0.0;
        self.moves[goal] = 0;
        // Non-negative f64 order like their bit patterns.
        self.heap.push(Reverse((0f64.to_bits(), 0, goal as u32)));
        while let Some(Reverse((rb, m, u))) = self.heap.pop() {
            let u = u as usize;
            let r = f64::from_bits(rb);
            if r > self.min_risk[u] || (r == self.min_risk[u] && m > self.moves[u]) {
                continue;
            }
            let via = r + cost[u];
            if !via.is_finite() {
                continue;
            }
            for &v in grid.neighbors(u).as_slice() {
                if !cost[v].is_finite() {
                    continue;
                }
                let better = via < self.min_risk[v] || (via == self.min_risk[v] && m + 1 < self.moves[v]);
                if better {
                    self.min_risk[v] = via;
                    self.moves[v] = m + 1;
                    self.next[v] = u as u32;
                    self.heap.push(Reverse((via.to_bits(), m + 1, v as u32)));
                }
            }
        }
    }

    /// The least-risk route from `start` to the goal, inclusive.
    pub fn route_from(&self, start: usize) -> Option<Vec<usize>> {
        if !self.min_risk[start].is_finite() {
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
