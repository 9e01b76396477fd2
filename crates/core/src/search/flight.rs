//! The shortest flight: the fewest metres flown, not the fewest grid moves.
//!
//! A route is a chain of straight legs between cell centres. Each leg is a
//! step in one of the directions whose step fits a square of `2 * reach +
//! 1` cells (`reach` 4: 48 directions, 1.8 to 14 degrees apart), and costs
//! its Euclidean length. The constraint is the one the mission's legs are
//! held to: every cell a leg touches (with the cross-track margin,
//! [`crate::grid::line::leg_cells`]) is free and on the map, and the sum of
//! `-ln(1 - r)` over the cells each leg touches, its own start cell left
//! out, stays within the budget; a cell two legs touch counts twice, so the
//! search is never less conservative than the legs it returns, merged or
//! not (merging collinear steps only drops counted cells).
//!
//! Exact label-setting A* over labels (cell, metres, risk): the straight
//! line to the goal is a consistent heuristic, so labels at a cell pop in
//! order of length and the least risk expanded there decides dominance in
//! O(1); the risk bound ([`super::RiskTable`], least risk over 4-connected
//! moves) prunes labels that cannot finish within the budget, since the
//! cells any leg touches hold a 4-connected path between its ends. Labels
//! past `upper` (the flight the caller already has) are dropped, so the
//! search answers only "is there a shorter one, and which".

use super::{RiskTable, Threshold};
use crate::grid::line::{leg_cells, merge_collinear};
use crate::grid::{Cell, RiskGrid};
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// What [`shortest_flight`] searches with.
#[derive(Debug, Clone, Copy)]
pub struct FlightOptions {
    /// The least product of `1 - r` over the cells the legs touch.
    pub threshold: Threshold,
    /// Cross-track margin, cells (`crate::grid::line::MAX_MARGIN` at most).
    pub margin: f64,
    /// Steps fit a square of `2 * reach + 1` cells (1 is 8-connected).
    pub reach: u32,
    /// Only flights shorter than this many cells are of interest.
    pub upper: f64,
    /// Give up after expanding this many labels, or creating 8 times as many.
    pub max_labels: u64,
}

/// The default reach: 48 directions.
pub const REACH: u32 = 4;

/// The default label limit: well under a second, and at most 8 times as
/// many labels created (about 90 MB with the open list, for a companion
/// board). Long routes whose constraint binds (a 1243-move route on a 1024
/// x 1024 map, risks up to 0.001) pass it; the planner then flies the
/// straight legs and says so.
pub const MAX_LABELS: u64 = 200_000;

/// A flight found.
#[derive(Debug, Clone, PartialEq)]
pub struct Flight {
    /// Leg end points, start first, goal last; collinear steps merged.
    pub points: Vec<Cell>,
    /// Length flown, cells.
    pub length: f64,
    /// Labels expanded.
    pub labels: u64,
}

/// Why no flight came back.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoFlight {
    /// None shorter than `upper` keeps the safety.
    NoneShorter,
    /// The search expanded `max_labels` labels without an answer.
    GaveUp(u64),
}

/// One direction: its step and the cells a leg of that step touches,
/// relative to its start, the start itself left out.
struct Step {
    dx: i64,
    dy: i64,
    length: f64,
    touched: Vec<(i64, i64)>,
}

fn gcd(a: i64, b: i64) -> i64 {
    if b == 0 {
        a.abs()
    } else {
        gcd(b, a % b)
    }
}

fn steps(reach: u32, margin: f64) -> Vec<Step> {
    let r = i64::from(reach.max(1));
    let mut out = Vec::new();
    for dy in -r..=r {
        for dx in -r..=r {
            if (dx, dy) == (0, 0) || gcd(dx, dy) != 1 {
                continue;
            }
            // Leg cells are translation invariant: measure from a cell far from any edge.
            let o = 1 << 20;
            let (a, b) = (Cell::new(o, o), Cell::new((o as i64 + dx) as u32, (o as i64 + dy) as u32));
            let touched = leg_cells(a, b, margin)
                .into_iter()
                .map(|(x, y)| (x - i64::from(o), y - i64::from(o)))
                .filter(|&c| c != (0, 0))
                .collect();
            out.push(Step { dx, dy, length: (dx as f64).hypot(dy as f64), touched });
        }
    }
    out
}

#[derive(Clone, Copy)]
struct Label {
    cell: u32,
    g: f64,
    risk: f64,
    parent: u32,
}

#[derive(PartialEq)]
struct Entry {
    f: f64,
    g: f64,
    id: u32,
}

impl Eq for Entry {}

impl Ord for Entry {
    fn cmp(&self, o: &Self) -> Ordering {
        o.f.total_cmp(&self.f).then(self.g.total_cmp(&o.g)).then(o.id.cmp(&self.id))
    }
}

impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

/// The shortest flight from `start` to `goal` (flattened indices of free
/// cells) shorter than `opts.upper`, or why there is none.
pub fn shortest_flight(grid: &RiskGrid, start: usize, goal: usize, opts: &FlightOptions) -> Result<Flight, NoFlight> {
    // A hair of the budget kept back, as the straight legs do, so that the
    // checker's sums in another order agree.
    let budget = opts.threshold.budget() * (1.0 - 1e-9) - 1e-12;
    let steps = steps(opts.reach, opts.margin.clamp(0.0, crate::grid::line::MAX_MARGIN));
    let (w, h) = (grid.width() as i64, grid.height() as i64);
    let cost = grid.costs();
    let goal_cell = grid.cell(goal);
    let to_goal = |c: usize| {
        let p = grid.cell(c);
        (p.x as f64 - goal_cell.x as f64).hypot(p.y as f64 - goal_cell.y as f64)
    };
    let mut bound = RiskTable::default();
    bound.start(grid, goal, opts.threshold.budget());
    // The least risk expanded at each cell, where `seen` is set (zeroed pages: mapped where the search goes).
    let mut least = vec![0.0f64; grid.len()];
    let mut seen = crate::grid::Stamps::default();
    seen.next_query(grid.len());
    let mut labels = vec![Label { cell: start as u32, g: 0.0, risk: 0.0, parent: u32::MAX }];
    let mut open = BinaryHeap::new();
    if to_goal(start) < opts.upper - 1e-9 {
        open.push(Entry { f: to_goal(start), g: 0.0, id: 0 });
    }
    let mut expanded = 0u64;
    while let Some(e) = open.pop() {
        let l = labels[e.id as usize];
        let c = l.cell as usize;
        if c == goal {
            let mut cells = Vec::new();
            let mut id = e.id;
            while id != u32::MAX {
                cells.push(grid.cell(labels[id as usize].cell as usize));
                id = labels[id as usize].parent;
            }
            cells.reverse();
            return Ok(Flight { points: merge_collinear(&cells, |_, _| true), length: l.g, labels: expanded });
        }
        if seen.has(c) && l.risk >= least[c] {
            continue; // an expanded label here was no longer and no riskier
        }
        seen.set(c);
        least[c] = l.risk;
        expanded += 1;
        if expanded > opts.max_labels || labels.len() as u64 > 8 * opts.max_labels {
            return Err(NoFlight::GaveUp(expanded - 1));
        }
        let (x, y) = (c as i64 % w, c as i64 / w);
        'step: for s in &steps {
            let (nx, ny) = (x + s.dx, y + s.dy);
            if nx < 0 || ny < 0 || nx >= w || ny >= h {
                continue;
            }
            let g = l.g + s.length;
            let n = (ny * w + nx) as usize;
            let f = g + to_goal(n);
            if f >= opts.upper - 1e-9 {
                continue;
            }
            let mut risk = l.risk;
            for &(ox, oy) in &s.touched {
                let (tx, ty) = (x + ox, y + oy);
                if tx < 0 || ty < 0 || tx >= w || ty >= h {
                    continue 'step;
                }
                risk += cost[(ty * w + tx) as usize]; // infinite when blocked
            }
            if risk > budget || (seen.has(n) && risk >= least[n]) || bound.exceeds(grid, n, budget + 1e-9 - risk) {
                continue;
            }
            let id = labels.len() as u32;
            labels.push(Label { cell: n as u32, g, risk, parent: e.id });
            open.push(Entry { f, g, id });
        }
    }
    Err(NoFlight::NoneShorter)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts(upper: f64) -> FlightOptions {
        FlightOptions { threshold: Threshold::default(), margin: 0.1, reach: REACH, upper, max_labels: MAX_LABELS }
    }

    #[test]
    fn an_open_map_flies_the_straight_line_when_a_step_points_at_the_goal() {
        let g = RiskGrid::new(20, 20, vec![0.0; 400], "t").unwrap();
        let f =
            shortest_flight(&g, g.index(Cell::new(1, 1)), g.index(Cell::new(13, 10)), &opts(f64::INFINITY)).unwrap();
        assert_eq!(f.points, vec![Cell::new(1, 1), Cell::new(13, 10)]);
        assert!((f.length - 15.0).abs() < 1e-9);
    }

    #[test]
    fn a_wall_is_flown_round_and_risk_counts_every_touched_cell() {
        // A blocked column with a gap at the bottom.
        let mut r = vec![0.0; 100];
        for y in 0..9 {
            r[y * 10 + 5] = 1.0;
        }
        let g = RiskGrid::new(10, 10, r, "t").unwrap();
        let f = shortest_flight(&g, g.index(Cell::new(1, 1)), g.index(Cell::new(8, 1)), &opts(f64::INFINITY)).unwrap();
        assert!(f.points.len() >= 3, "{:?}", f.points);
        let v = crate::check::check_legs(&g, &f.points, Cell::new(1, 1), Cell::new(8, 1), 0.9, 0.1);
        assert!(v.ok(), "{:?}", v.violations);
        // Nothing shorter than itself.
        let none = shortest_flight(&g, g.index(Cell::new(1, 1)), g.index(Cell::new(8, 1)), &opts(f.length));
        assert_eq!(none, Err(NoFlight::NoneShorter));
    }

    /// Without risk the search is a shortest-path problem on the
    /// 48-direction graph: a plain Dijkstra over it, each leg's legality
    /// taken from [`crate::grid::line::leg_risk`] (not the search's own
    /// precomputed steps), gives the same lengths on random maps.
    #[test]
    fn without_risk_it_matches_a_plain_dijkstra_on_the_same_graph() {
        use std::cmp::Reverse;
        for seed in 0..30u64 {
            let mut rng = crate::rng::Rng::new(seed);
            let n = 14;
            let r: Vec<f64> = (0..n * n).map(|_| if rng.below(4) == 0 { 1.0 } else { 0.0 }).collect();
            let g = RiskGrid::new(n, n, r, "t").unwrap();
            let free: Vec<usize> = (0..g.len()).filter(|&c| !g.is_blocked(c)).collect();
            let (s, t) = (free[0], free[free.len() - 1]);
            let mut dist = vec![f64::INFINITY; g.len()];
            let mut heap = BinaryHeap::new();
            dist[s] = 0.0;
            heap.push(Reverse((0f64.to_bits(), s)));
            while let Some(Reverse((bits, u))) = heap.pop() {
                let d = f64::from_bits(bits);
                if d > dist[u] {
                    continue;
                }
                let a = g.cell(u);
                for dy in -4i64..=4 {
                    for dx in -4i64..=4 {
                        let (x, y) = (a.x as i64 + dx, a.y as i64 + dy);
                        if (dx, dy) == (0, 0) || gcd(dx, dy) != 1 || x < 0 || y < 0 || x >= n as i64 || y >= n as i64 {
                            continue;
                        }
                        let b = Cell::new(x as u32, y as u32);
                        if crate::grid::line::leg_risk(&g, a, b, 0.1).is_none() {
                            continue;
                        }
                        let nd = d + (dx as f64).hypot(dy as f64);
                        let v = g.index(b);
                        if nd < dist[v] - 1e-12 {
                            dist[v] = nd;
                            heap.push(Reverse((nd.to_bits(), v)));
                        }
                    }
                }
            }
            let got = shortest_flight(&g, s, t, &opts(f64::INFINITY));
            match got {
                Ok(f) => {
                    assert!((f.length - dist[t]).abs() < 1e-9, "seed {seed}: {} vs {}", f.length, dist[t]);
                    assert!(crate::check::check_legs(&g, &f.points, g.cell(s), g.cell(t), 0.9, 0.1).ok());
                }
                Err(e) => assert!(dist[t].is_infinite(), "seed {seed}: {e:?} but Dijkstra says {}", dist[t]),
            }
        }
    }

    #[test]
    fn collinear_points_merge_only_going_on() {
        let c = |x, y| Cell::new(x, y);
        let any = |_, _| true;
        assert_eq!(merge_collinear(&[c(0, 0), c(1, 1), c(2, 2), c(3, 2)], any), vec![c(0, 0), c(2, 2), c(3, 2)]);
        assert_eq!(merge_collinear(&[c(0, 0), c(2, 0), c(1, 0)], any), vec![c(0, 0), c(2, 0), c(1, 0)]);
        assert_eq!(merge_collinear(&[c(0, 0), c(1, 1), c(2, 2)], |_, _| false), vec![c(0, 0), c(1, 1), c(2, 2)]);
    }
}
