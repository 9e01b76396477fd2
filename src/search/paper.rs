//! ASD A* as the authors' public code runs it (the reproduction baseline
//! for the paper's Table I; never the default).
//!
//! What it reproduces, from their `aStarSearch`: labels are keyed by
//! (cell, safety rounded to 3 decimals after every step, as Python's
//! `round(x, 3)`); a successor is kept only if its rounded safety is
//! strictly above the threshold; a label with a known key replaces the old
//! one only when its f is strictly lower (and may then be expanded again);
//! the open list is first-in-first-out among equal f; successors are tried
//! east, north, south, west; the goal test is on pop. There is no Pareto
//! dominance across different safeties. The rounding makes it return
//! routes that are longer than optimal, infeasible in exact arithmetic, or
//! a false "no path" on about 1% of queries; [`crate::check`] catches the
//! infeasible ones.

use super::{route_risk, Route, SearchError, SearchOptions, SearchResult, SearchStats};
use crate::grid::RiskGrid;
use crate::heuristic::{Heuristic, LabelRef};
use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};
use std::time::Instant;

/// Python's `round(x, 3)` for x in [0, 1], as thousandths: correctly
/// rounded from the exact binary value, ties to even (Rust's `{:.3}` does
/// the same).
pub fn round3_milli(x: f64) -> u32 {
    let s = format!("{x:.3}");
    s.bytes().filter(u8::is_ascii_digit).fold(0u32, |acc, d| acc * 10 + (d - b'0') as u32)
}

struct Node {
    g: u32,
    f: f64,
    seq: u64,
    arena: u32,
}

pub(super) fn search(
    grid: &RiskGrid,
    start: usize,
    goal: usize,
    h: &mut dyn Heuristic,
    opts: &SearchOptions,
) -> Result<SearchResult, SearchError> {
    let t0 = Instant::now();
    let mut stats = SearchStats::default();
    let mut expansions = if opts.record_expansions { vec![0u32; grid.len()] } else { Vec::new() };
    let th = Instant::now();
    h.prepare(grid, start, goal)?;
    stats.heuristic_time += th.elapsed();

    let (w, hgt) = (grid.width() as i64, grid.height() as i64);
    // Arena of (cell, parent) for route reconstruction.
    let mut arena: Vec<(u32, u32)> = Vec::new();
    let mut nodes: HashMap<(u32, u32), Node> = HashMap::new();
    let mut open: BinaryHeap<Reverse<(OrdF64, u64, u32, u32)>> = BinaryHeap::new();
    let mut seq = 0u64;
    let mut hs = Vec::with_capacity(4);
    let mut batch = Vec::with_capacity(4);

    let th = Instant::now();
    h.estimate(&[LabelRef { cell: start, g: 0, risk: 0.0 }], &mut hs)?;
    stats.heuristic_time += th.elapsed();
    arena.push((start as u32, u32::MAX));
    nodes.insert((start as u32, 1000), Node { g: 0, f: hs[0], seq, arena: 0 });
    open.push(Reverse((OrdF64(hs[0]), seq, start as u32, 1000)));
    stats.nodes_generated += 1;

    let mut found = None;
    while let Some(Reverse((_, s, cell, milli))) = open.pop() {
        let node = &nodes[&(cell, milli)];
        if node.seq != s {
            continue; // replaced by a better copy (removed from the queue in the original)
        }
        let c = cell as usize;
        if c == goal {
            found = Some(node.arena);
            break;
        }
        let (g, parent) = (node.g, node.arena);
        stats.nodes_explored += 1;
        if opts.record_expansions {
            expansions[c] += 1;
        }
        let safety = milli as f64 / 1000.0;
        let (x, y) = ((c as i64) % w, (c as i64) / w);
        batch.clear();
        let mut keys = [(0u32, 0u32); 4];
        for (dx, dy) in [(1i64, 0i64), (0, -1), (0, 1), (-1, 0)] {
            let (nx, ny) = (x + dx, y + dy);
            if nx < 0 || ny < 0 || nx >= w || ny >= hgt {
                continue;
            }
            let n = (ny * w + nx) as usize;
            let new_milli = round3_milli(safety * (1.0 - grid.risk(n)));
            if !(new_milli as f64 / 1000.0 > opts.threshold) {
                continue;
            }
            keys[batch.len()] = (n as u32, new_milli);
            batch.push(LabelRef { cell: n, g: g + 1, risk: -(new_milli as f64 / 1000.0).ln() });
        }
        if batch.is_empty() {
            continue;
        }
        hs.clear();
        let th = Instant::now();
        h.estimate(&batch, &mut hs)?;
        stats.heuristic_time += th.elapsed();
        for (k, &hv) in hs.iter().enumerate() {
            let key = keys[k];
            let f = (g + 1) as f64 + hv;
            if !f.is_finite() {
                continue;
            }
            let replace = match nodes.get(&key) {
                None => true,
                Some(old) => f < old.f,
            };
            if replace {
                seq += 1;
                arena.push((key.0, parent));
                nodes.insert(key, Node { g: g + 1, f, seq, arena: arena.len() as u32 - 1 });
                open.push(Reverse((OrdF64(f), seq, key.0, key.1)));
                stats.nodes_generated += 1;
            }
        }
    }
    let route = found.map(|mut id| {
        let mut cells = Vec::new();
        while id != u32::MAX {
            cells.push(arena[id as usize].0 as usize);
            id = arena[id as usize].1;
        }
        cells.reverse();
        Route { safety: (-route_risk(grid, &cells)).exp(), cells }
    });
    stats.total_time = t0.elapsed();
    Ok(SearchResult { route, stats, expansions })
}

/// f64 with a total order, for the heap.
#[derive(Clone, Copy, PartialEq)]
struct OrdF64(f64);

impl Eq for OrdF64 {}

impl PartialOrd for OrdF64 {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}

impl Ord for OrdF64 {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&o.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_matches_python_round() {
        // Python: round(0.0625, 3) == 0.062, round(0.9375, 3) == 0.938,
        // round(0.9005, 3) == 0.9 (0.9005 is stored just below), round(1.0, 3) == 1.0.
        assert_eq!(round3_milli(0.0625), 62);
        assert_eq!(round3_milli(0.9375), 938);
        assert_eq!(round3_milli(0.9005), 900);
        assert_eq!(round3_milli(1.0), 1000);
        assert_eq!(round3_milli(0.0), 0);
    }
}
