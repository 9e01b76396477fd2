//! The risk lower bound: least `-ln(safety)` from every cell to the goal,
//! by a backward Dijkstra from the goal on `-ln(1 - r)`.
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

use crate::grid::RiskGrid;

/// Resolution of the rounded costs: the budget is split into this many steps.
pub const QUANTA: u32 = 1024;

const WALL: u32 = u32::MAX;

/// Backward least-risk table.
#[derive(Debug, Clone, Default)]
pub struct RiskTable {
    /// Lower bound of the least risk to the goal (cells entered after this
    /// one); infinite where it exceeds the budget.
    pub min_risk: Vec<f64>,
    /// Moves on the least-risk route found.
    pub moves: Vec<u32>,
    /// Next cell on it.
    pub next: Vec<u32>,
    dist: Vec<u32>,
    buckets: Vec<Vec<u32>>,
}

impl RiskTable {
    /// Recomputes the table for `goal` and risk budget `budget`.
    pub fn compute(&mut self, grid: &RiskGrid, goal: usize, budget: f64) {
        let n = grid.len();
        let cost = grid.costs();
        let delta = budget / QUANTA as f64;
        let inv = if delta > 0.0 { 1.0 / delta } else { 0.0 };
        // Rounded-down step cost of entering a cell; WALL when one step breaks the budget.
        let quantize = |c: f64| -> u32 {
            if c == 0.0 {
                0
            } else if delta > 0.0 && c <= budget {
                ((c * inv) as u32).min(QUANTA) // truncation is floor for c >= 0
            } else {
                WALL
            }
        };
        for v in [&mut self.dist, &mut self.moves, &mut self.next] {
            v.clear();
            v.resize(n, WALL);
        }
        self.min_risk.clear();
        self.min_risk.resize(n, f64::INFINITY);
        self.buckets.resize_with(QUANTA as usize + 1, Vec::new);
        self.buckets.iter_mut().for_each(Vec::clear);
        self.dist[goal] = 0;
        self.moves[goal] = 0;
        self.buckets[0].push(goal as u32);
        let mut pending = 1usize;
        for b in 0..=QUANTA {
            if self.buckets[b as usize].is_empty() {
                continue;
            }
            let mut bucket = std::mem::take(&mut self.buckets[b as usize]);
            let mut k = 0;
            // FIFO within a bucket, so zero-cost spreads in BFS order (fewer moves).
            while k < bucket.len() {
                let u = bucket[k] as usize;
                k += 1;
                pending -= 1;
                if self.dist[u] != b {
                    continue;
                }
                self.min_risk[u] = b as f64 * delta;
                let qu = quantize(cost[u]);
                if qu == WALL || b + qu > QUANTA {
                    continue;
                }
                let (nd, nm) = (b + qu, self.moves[u] + 1);
                // A cell too risky to enter may still be where a route starts.
                for &v in grid.open_neighbors(u) {
                    let v = v as usize;
                    if nd < self.dist[v] || (nd == self.dist[v] && nm < self.moves[v]) {
                        if nd < self.dist[v] {
                            if nd == b {
                                bucket.push(v as u32);
                            } else {
                                self.buckets[nd as usize].push(v as u32);
                            }
                            pending += 1;
                        }
                        self.dist[v] = nd;
                        self.moves[v] = nm;
                        self.next[v] = u as u32;
                    }
                }
            }
            bucket.clear();
            self.buckets[b as usize] = bucket;
            if pending == 0 {
                break;
            }
        }
    }

    /// The least-risk route from `start` to the goal, inclusive.
    pub fn route_from(&self, start: usize) -> Option<Vec<usize>> {
        if self.dist[start] == WALL {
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
        t.compute(&g, 0, budget);
        let c = g.costs();
        let exact = [0.0, c[0], c[0] + c[1], c[0] + c[1] + c[2]];
        for (i, e) in exact.iter().enumerate() {
            assert!(t.min_risk[i] <= *e && t.min_risk[i] >= e - 4.0 * budget / QUANTA as f64, "{i}");
        }
        assert_eq!(t.route_from(3), Some(vec![3, 2, 1, 0]));
    }

    #[test]
    fn cells_beyond_the_budget_read_infinite() {
        let g = RiskGrid::new(3, 1, vec![0.0, 0.2, 0.0], "t").unwrap();
        let mut t = RiskTable::default();
        t.compute(&g, 0, -(0.9f64).ln());
        assert!(t.min_risk[2].is_infinite(), "entering the 0.2 cell breaks the budget");
        assert_eq!(t.min_risk[1], 0.0, "but a route may start there");
    }
}
