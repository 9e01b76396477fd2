//! ASD A* as the authors' public code runs it (the reproduction baseline
//! for the paper's Table I; never the default).
//!
//! What it reproduces, from the last version of `aStarSearch` in their
//! repository (Xiaoshan-jun/riskmap, `include/astarastar.py`):
//! - labels (cell, safety), safety rounded to 3 decimals after every step
//!   as Python's `round(x, 3)`, kept only if strictly above the threshold;
//! - per cell, the labels seen so far in insertion order; a new label is
//!   dropped as soon as one of them has f no larger and safety no smaller,
//!   accepted if it beats each of them in f or in safety, and an old label
//!   beaten in both is taken out of the open list (an equal-safety label
//!   with lower f alone is not accepted, as in the original);
//! - the open list is a sorted list: a new label goes before the first one
//!   with a strictly larger f, so ties are first-in-first-out; successors
//!   are tried east, north, south, west; the goal test is on pop; the start
//!   has safety 1.
//!
//! The rounding makes it return routes that are longer than optimal,
//! infeasible in exact arithmetic, or a false "no path" on about 1% of
//! queries; [`crate::check`] catches the infeasible ones.

use super::{route_risk, trace_back, Route, SearchError, SearchOptions, SearchResult, SearchStats};
use crate::grid::RiskGrid;
use crate::heuristic::{Heuristic, LabelRef, Query};
use std::collections::{HashMap, VecDeque};
use std::time::Instant;

/// Python's `round(x, 3)` for x in [0, 1], as thousandths: correctly
/// rounded from the exact binary value, ties to even (Rust's `{:.3}` does
/// the same).
pub fn round3_milli(x: f64) -> u32 {
    let s = format!("{x:.3}");
    s.bytes().filter(u8::is_ascii_digit).fold(0u32, |acc, d| acc * 10 + (d - b'0') as u32)
}

/// The current node stored under one (cell, safety) key.
#[derive(Clone, Copy)]
struct Slot {
    cell: u32,
    milli: u32,
    g: u32,
    f: f64,
    /// Index into the arena of (cell, parent) records, for the route.
    arena: u32,
}

/// The authors' sorted-list open list, over slot ids.
struct OpenList {
    queue: VecDeque<u32>,
}

impl OpenList {
    fn insert(&mut self, slot: u32, slots: &[Slot]) {
        let f = slots[slot as usize].f;
        match self.queue.iter().position(|&q| slots[q as usize].f > f) {
            Some(i) => self.queue.insert(i, slot),
            None => self.queue.push_back(slot),
        }
    }

    fn remove(&mut self, slot: u32) {
        if let Some(i) = self.queue.iter().position(|&q| q == slot) {
            self.queue.remove(i);
        }
    }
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
    let query = Query { grid, start, goal, budget: opts.budget(), upper: f64::INFINITY, upper_risk: f64::INFINITY };
    h.prepare(&query)?;
    h.begin_search(&query)?;
    stats.heuristic_time += th.elapsed();

    let (w, hgt) = (grid.width() as i64, grid.height() as i64);
    let mut arena: Vec<(u32, u32)> = Vec::new();
    let mut slots: Vec<Slot> = Vec::new();
    let mut slot_of: HashMap<(u32, u32), u32> = HashMap::new();
    let mut per_cell: Vec<Vec<u32>> = vec![Vec::new(); grid.len()];
    let mut open = OpenList { queue: VecDeque::new() };
    let mut hs = Vec::with_capacity(4);
    let mut batch = Vec::with_capacity(4);
    let mut keys = Vec::with_capacity(4);

    let th = Instant::now();
    h.estimate(&query, &[LabelRef { cell: start, g: 0, risk: 0.0 }], &mut hs)?;
    stats.heuristic_time += th.elapsed();
    arena.push((start as u32, u32::MAX));
    slots.push(Slot { cell: start as u32, milli: 1000, g: 0, f: hs[0], arena: 0 });
    slot_of.insert((start as u32, 1000), 0);
    per_cell[start].push(0);
    open.insert(0, &slots);
    stats.nodes_generated += 1;

    let mut found = None;
    while let Some(sid) = open.queue.pop_front() {
        let cur = slots[sid as usize];
        let c = cur.cell as usize;
        if c == goal {
            found = Some(cur.arena);
            break;
        }
        stats.nodes_explored += 1;
        if opts.record_expansions {
            expansions[c] += 1;
        }
        let safety = cur.milli as f64 / 1000.0;
        let (x, y) = ((c as i64) % w, (c as i64) / w);
        batch.clear();
        keys.clear();
        for (dx, dy) in [(1i64, 0i64), (0, -1), (0, 1), (-1, 0)] {
            let (nx, ny) = (x + dx, y + dy);
            if nx < 0 || ny < 0 || nx >= w || ny >= hgt {
                continue;
            }
            let n = (ny * w + nx) as usize;
            let milli = round3_milli(safety * (1.0 - grid.risk(n)));
            if milli as f64 / 1000.0 <= opts.threshold.get() {
                continue;
            }
            keys.push((n as u32, milli));
            batch.push(LabelRef { cell: n, g: cur.g + 1, risk: -(milli as f64 / 1000.0).ln() });
        }
        if batch.is_empty() {
            continue;
        }
        hs.clear();
        let th = Instant::now();
        h.estimate(&query, &batch, &mut hs)?;
        stats.heuristic_time += th.elapsed();
        for (&(n, milli), &hv) in keys.iter().zip(&hs) {
            let f = (cur.g + 1) as f64 + hv;
            let approved = per_cell[n as usize].is_empty() || {
                let mut approved = false;
                for &old in &per_cell[n as usize] {
                    let o = slots[old as usize];
                    if f < o.f && o.milli < milli {
                        open.remove(old);
                        approved = true;
                    } else if (f >= o.f && o.milli < milli) || (f < o.f && o.milli > milli) {
                        approved = true;
                    } else if f >= o.f && o.milli >= milli {
                        approved = false;
                        break;
                    }
                }
                approved
            };
            if !approved {
                continue;
            }
            arena.push((n, cur.arena));
            let node = Slot { cell: n, milli, g: cur.g + 1, f, arena: arena.len() as u32 - 1 };
            let id = match slot_of.get(&(n, milli)) {
                // The dict entry is overwritten in place; a queued copy keeps its place.
                Some(&id) => {
                    slots[id as usize] = node;
                    id
                }
                None => {
                    let id = slots.len() as u32;
                    slots.push(node);
                    slot_of.insert((n, milli), id);
                    per_cell[n as usize].push(id);
                    id
                }
            };
            open.insert(id, &slots);
            stats.nodes_generated += 1;
        }
    }
    let route = found.map(|id| {
        let cells = trace_back(id, |id| arena[id as usize]);
        Route { safety: (-route_risk(grid, &cells)).exp(), cells }
    });
    stats.total_time = t0.elapsed();
    Ok(SearchResult { route, stats, expansions })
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
