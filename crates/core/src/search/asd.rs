//! Exact ASD A*.
//!
//! Labels are (cell, g, risk) with risk = accumulated `-ln(1 - r)` in f64;
//! a label is feasible while risk <= budget = `-ln(threshold)`, which is
//! the product form `prod(1 - r) >= threshold` in log space. The open list
//! orders by f = g + h, then larger g (deepest first), then the heuristic's
//! tie-break (for `focal`, whether the transformer puts the cell on the
//! route: its FOCAL list at w = 1), then lower risk, then creation order,
//! so runs are deterministic. Deepest-first among equal f comes before the
//! learned order because it alone already walks a shortest route without
//! detours when the constraint does not bind (measured: the other order
//! expanded 66% more labels on city maps).
//!
//! Dominance: a label is dropped when an expanded label at the same cell
//! has no larger g and no larger risk. With a consistent heuristic labels
//! at one cell are expanded in order of g, so the least risk expanded so
//! far decides it in O(1); otherwise each cell keeps its Pareto set.
//!
//! FOCAL (`focal_w` = w > 1): the next label is the one the heuristic's
//! tie-break ranks first among open labels with f <= w * f_min, so the
//! learned order may pick a label of larger f; with an admissible
//! heuristic the route is at most w times optimal. Labels then no longer
//! pop in order of g at a cell, so dominance uses the Pareto sets.
//!
//! Set-up (the WC-A* recipe): if the heuristic brings an exact distance
//! table and its least-risk shortest route is feasible, that route is
//! optimal and the search ends before it starts. Otherwise the risk bound,
//! a backward Dijkstra on `-ln(1 - r)`, proves infeasibility when even the
//! least risky route breaks the budget, prunes labels that cannot finish
//! feasibly, and its least-risk route, when feasible, bounds the optimal
//! length from above (pruning labels whose f exceeds it when the heuristic
//! is admissible). Last, a heuristic may hand over a shorter feasible route
//! it met while preparing (the `exact` heuristic's tuned Lagrangian bound
//! does): it tightens that upper bound, and ends the search at once when
//! the start's estimate reaches its length.

use super::{route_risk, trace_back, RiskTable, Route, SearchError, SearchOptions, SearchResult, SearchStats};
use crate::grid::{RiskGrid, Stamps};
use crate::heuristic::{Heuristic, LabelRef, Query};
use std::cmp::Ordering;
use std::collections::{BTreeSet, BinaryHeap};
use std::time::Instant;

/// Slack on pruning tests that compare sums made in another order (the
/// risk bound is summed backwards): pruning slightly less is always safe;
/// acceptance uses the exact forward sum with no slack.
const PRUNE_SLACK: f64 = 1e-9;

#[derive(Clone, Copy)]
struct Label {
    cell: u32,
    g: u32,
    risk: f64,
    parent: u32,
}

#[derive(PartialEq)]
struct Entry {
    f: f64,
    /// The heuristic's order among equal f (the FOCAL list at w = 1).
    tie: f64,
    g: u32,
    risk: f64,
    id: u32,
}

impl Eq for Entry {}

impl Ord for Entry {
    // BinaryHeap is a max-heap: "greater" pops first.
    fn cmp(&self, o: &Self) -> Ordering {
        o.f.total_cmp(&self.f)
            .then(self.g.cmp(&o.g))
            .then(o.tie.total_cmp(&self.tie))
            .then(o.risk.total_cmp(&self.risk))
            .then(o.id.cmp(&self.id))
    }
}

impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

/// A FOCAL entry: the tie-break first, then the same order as [`Entry`].
#[derive(PartialEq, Eq)]
struct FocalEntry(Entry);

impl Ord for FocalEntry {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.tie.total_cmp(&self.0.tie).then_with(|| self.0.cmp(&o.0))
    }
}

impl PartialOrd for FocalEntry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

/// The open list: a heap by f (w = 1), or OPEN by f with a FOCAL heap by
/// tie-break over the labels with f <= w * f_min.
#[derive(Default)]
struct OpenList {
    w: f64,
    heap: BinaryHeap<Entry>,
    /// OPEN for w > 1: (f bits, id), f >= 0 so the bits order as f.
    by_f: BTreeSet<(u64, u32)>,
    focal: BinaryHeap<FocalEntry>,
    /// Open labels not yet in FOCAL, by id.
    entries: Vec<Option<Entry>>,
    f_min: f64,
}

impl OpenList {
    fn reset(&mut self, w: f64) {
        self.w = w;
        self.heap.clear();
        self.by_f.clear();
        self.focal.clear();
        self.entries.clear();
        self.f_min = f64::NEG_INFINITY;
    }

    fn push(&mut self, e: Entry) {
        if self.w <= 1.0 {
            self.heap.push(e);
            return;
        }
        let id = e.id as usize;
        if self.entries.len() <= id {
            self.entries.resize_with(id + 1, || None);
        }
        self.by_f.insert((e.f.max(0.0).to_bits(), e.id));
        if e.f <= self.w * self.f_min {
            self.focal.push(FocalEntry(e));
        } else {
            self.entries[id] = Some(e);
        }
    }

    fn pop(&mut self) -> Option<Entry> {
        if self.w <= 1.0 {
            return self.heap.pop();
        }
        let &(bits, _) = self.by_f.first()?;
        let f_min = f64::from_bits(bits);
        if f_min > self.f_min {
            self.f_min = f_min;
            let limit = (self.w * f_min).to_bits();
            for &(_, id) in self.by_f.range(..=(limit, u32::MAX)) {
                if let Some(e) = self.entries[id as usize].take() {
                    self.focal.push(FocalEntry(e));
                }
            }
        }
        let FocalEntry(e) = self.focal.pop()?;
        self.by_f.remove(&(e.f.max(0.0).to_bits(), e.id));
        Some(e)
    }

    /// Gives every open label the tie-break `tie(id)` and reorders.
    fn retie(&mut self, tie: impl Fn(u32) -> f64) {
        if self.w <= 1.0 {
            let mut v = std::mem::take(&mut self.heap).into_vec();
            for e in &mut v {
                e.tie = tie(e.id);
            }
            self.heap = BinaryHeap::from(v);
            return;
        }
        for FocalEntry(e) in std::mem::take(&mut self.focal).into_vec() {
            let id = e.id as usize;
            self.entries[id] = Some(e);
        }
        for e in self.entries.iter_mut().flatten() {
            e.tie = tie(e.id);
        }
        // The next pop moves the labels within the bound back into FOCAL.
        self.f_min = f64::NEG_INFINITY;
    }
}

/// Expanded labels per cell, for the dominance test. Per-cell values are
/// the current query's where `seen` is stamped, so a query clears nothing.
enum Frontier<'a> {
    /// Consistent heuristic: least risk expanded at each cell.
    LeastRisk(&'a mut Vec<f64>, &'a mut Stamps),
    /// Otherwise: the Pareto set (g, risk) of expanded labels at each cell.
    Pareto(&'a mut Vec<Vec<(u32, f64)>>, &'a mut Stamps),
}

impl Frontier<'_> {
    fn dominated(&self, cell: usize, g: u32, risk: f64) -> bool {
        match self {
            Frontier::LeastRisk(best, seen) => seen.has(cell) && risk >= best[cell],
            Frontier::Pareto(sets, seen) => seen.has(cell) && sets[cell].iter().any(|&(g2, r2)| g2 <= g && r2 <= risk),
        }
    }

    fn insert(&mut self, cell: usize, g: u32, risk: f64) {
        match self {
            Frontier::LeastRisk(best, seen) => {
                seen.set(cell);
                best[cell] = risk;
            }
            Frontier::Pareto(sets, seen) => {
                let set = &mut sets[cell];
                if !seen.has(cell) {
                    seen.set(cell);
                    set.clear();
                }
                set.retain(|&(g2, r2)| !(g <= g2 && risk <= r2));
                set.push((g, risk));
            }
        }
    }
}

/// Buffers reused from one query to the next (a query on a small map is
/// a few microseconds, so allocation would dominate).
#[derive(Default)]
pub(super) struct Workspace {
    bound: RiskTable,
    least_risk: Vec<f64>,
    pareto: Vec<Vec<(u32, f64)>>,
    expanded: Stamps,
    labels: Vec<Label>,
    open: OpenList,
    /// The labels of one expansion and their estimates.
    batch: Vec<LabelRef>,
    hs: Vec<f64>,
}

pub(super) fn search(
    ws: &mut Workspace,
    grid: &RiskGrid,
    start: usize,
    goal: usize,
    h: &mut dyn Heuristic,
    opts: &SearchOptions,
) -> Result<SearchResult, SearchError> {
    let t0 = Instant::now();
    let budget = opts.budget();
    let cost = grid.costs();
    let mut stats = SearchStats::default();
    let mut expansions = if opts.record_expansions { vec![0u32; grid.len()] } else { Vec::new() };
    let props = h.properties();

    let finish = |route: Option<Vec<usize>>, mut stats: SearchStats, expansions: Vec<u32>| {
        stats.total_time = t0.elapsed();
        let route = route.map(|cells| Route { safety: (-route_risk(grid, &cells)).exp(), cells });
        Ok(SearchResult { route, stats, expansions })
    };

    // Set-up 1: the heuristic.
    let mut query = Query { grid, start, goal, budget, upper: f64::INFINITY, upper_risk: f64::INFINITY };
    let th = Instant::now();
    h.prepare(&query)?;
    stats.heuristic_time += th.elapsed();

    // Set-up 2 and 3: the risk bound proves infeasibility (a start beyond the
    // budget), and the least-risk shortest route, if feasible, is optimal
    // (the shortcut). Both backward searches are lazy; when both are asked
    // for, they advance in turns, so a far infeasible start is proved by the
    // Dijkstra without the BFS expanding every cell nearer than it, and a
    // near feasible one settled by the BFS without the Dijkstra's work.
    let Workspace { bound, least_risk, pareto, expanded, labels, open, batch, hs } = ws;
    if opts.risk_bound {
        bound.start(grid, goal, budget);
    }
    if opts.shortcut {
        if let Some(table) = h.distance_table() {
            if opts.risk_bound {
                // The BFS step is the cheaper one, and most starts are feasible: it gets longer turns.
                const BFS_TURN: usize = 2048;
                const RISK_TURN: usize = 256;
                while !table.settle_within(grid, start, BFS_TURN) {
                    if bound.settle_within(grid, start, RISK_TURN) && bound.exceeds(grid, start, budget + PRUNE_SLACK) {
                        return finish(None, stats, expansions);
                    }
                }
            }
            match table.route_from(grid, start) {
                None => return finish(None, stats, expansions),
                Some(route) if route_risk(grid, &route) <= budget => return finish(Some(route), stats, expansions),
                Some(_) => {}
            }
        }
    }
    if opts.risk_bound && bound.exceeds(grid, start, budget + PRUNE_SLACK) {
        return finish(None, stats, expansions);
    }

    // Set-up 4: a feasible least-risk route bounds the optimal length.
    let mut upper = f64::INFINITY;
    if opts.risk_bound && props.admissible {
        if let Some(route) = bound.route_from(grid, start) {
            let risk = route_risk(grid, &route);
            if risk <= budget {
                upper = route.len() as f64 - 1.0;
                query.upper_risk = risk;
            }
        }
    }

    query.upper = upper;
    labels.clear();
    open.reset(opts.focal_w);
    batch.clear();
    hs.clear();

    batch.push(LabelRef { cell: start, g: 0, risk: 0.0 });
    let th = Instant::now();
    h.begin_search(&query)?;
    h.estimate(&query, batch, hs)?;
    let retie_at = h.retie_after(&query);
    // Set-up 5: a shorter feasible route the heuristic met (the tuned
    // Lagrangian bound's) bounds the optimum tighter, and is optimal when
    // the start's estimate reaches its length.
    // Only a route within the budget by the exact forward sum is taken.
    let incumbent = if props.admissible { h.incumbent() } else { None }
        .filter(|r| r.first() == Some(&start) && r.last() == Some(&goal) && route_risk(grid, r) <= budget);
    stats.heuristic_time += th.elapsed();
    if let Some(route) = &incumbent {
        let len = route.len() as f64 - 1.0;
        if hs[0] >= len - 1e-9 {
            return finish(incumbent, stats, expansions);
        }
        upper = upper.min(len);
        query.upper = upper;
    }

    let timed = h.costly_estimates();
    // Whether the heuristic is consistent may depend on the query (the
    // tuned bound is label-dependent only where it tuned): asked again now.
    let n = grid.len();
    expanded.next_query(n);
    let mut frontier = if h.properties().consistent && opts.focal_w <= 1.0 {
        if least_risk.len() != n {
            *least_risk = vec![0.0; n]; // read only where stamped
        }
        Frontier::LeastRisk(least_risk, expanded)
    } else {
        pareto.resize_with(n, Vec::new);
        Frontier::Pareto(pareto, expanded)
    };
    if hs[0].is_finite() {
        labels.push(Label { cell: start as u32, g: 0, risk: 0.0, parent: u32::MAX });
        open.push(Entry { f: hs[0], tie: h.tiebreak(start), g: 0, risk: 0.0, id: 0 });
        stats.nodes_generated += 1;
    }

    while let Some(e) = open.pop() {
        let l = labels[e.id as usize];
        let c = l.cell as usize;
        if c == goal {
            let route = trace_back(e.id, |id| (labels[id as usize].cell, labels[id as usize].parent));
            return finish(Some(route), stats, expansions);
        }
        if frontier.dominated(c, l.g, l.risk) {
            continue;
        }
        frontier.insert(c, l.g, l.risk);
        stats.nodes_explored += 1;
        if retie_at == Some(stats.nodes_explored) {
            let th = Instant::now();
            h.retie(&query)?;
            open.retie(|id| h.tiebreak(labels[id as usize].cell as usize));
            stats.heuristic_time += th.elapsed();
        }
        if opts.record_expansions {
            expansions[c] += 1;
        }
        let g = l.g + 1;
        batch.clear();
        for &n in &grid.open_neighbors(c) {
            let n = n as usize;
            let risk = l.risk + cost[n];
            if risk > budget {
                continue; // infeasible already
            }
            if opts.risk_bound && bound.exceeds(grid, n, budget + PRUNE_SLACK - risk) {
                continue;
            }
            if frontier.dominated(n, g, risk) {
                continue;
            }
            batch.push(LabelRef { cell: n, g, risk });
        }
        if batch.is_empty() {
            continue;
        }
        hs.clear();
        if timed {
            let th = Instant::now();
            h.estimate(&query, batch, hs)?;
            stats.heuristic_time += th.elapsed();
        } else {
            h.estimate(&query, batch, hs)?;
        }
        for (b, &hv) in batch.iter().zip(hs.iter()) {
            let f = g as f64 + hv;
            if !f.is_finite() || f > upper + 1e-9 {
                continue;
            }
            let id = labels.len() as u32;
            labels.push(Label { cell: b.cell as u32, g, risk: b.risk, parent: e.id });
            open.push(Entry { f, tie: h.tiebreak(b.cell), g, risk: b.risk, id });
            stats.nodes_generated += 1;
        }
    }
    // Unreachable with an admissible heuristic (the incumbent's labels stay
    // within the bound), but never lose a feasible route.
    finish(incumbent, stats, expansions)
}
