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
//! Each `D_lambda` is a backward search from the goal, lazy and resumable
//! like the exact distance (Reverse Resumable A*): a cell's value is
//! settled only when asked for, so queries the set-up settles never pay
//! for it, and cells are settled in order of `D_lambda` plus their
//! Manhattan distance to the start (consistent, as every move costs at
//! least 1), so the search grows towards the labels that ask, not around
//! the goal. A settled cell's value is exact whichever cell asked.
//!
//! `lagrange` (and `focal`, which adds the transformer's tie-breaks) uses
//! three fixed multipliers ([`LAMBDAS`]). `lagrange-learned` asks a small model
//! (`models/lagrange-lambda.onnx`, trained by `models/train/train_lambda.py`)
//! for one multiplier per query from a few numbers the set-up already
//! knows ([`query_features`]): one backward Dijkstra instead of three. Any
//! multiplier gives a lower bound, so the search stays exact whatever the
//! model says. Measured, it expands more labels than the three fixed
//! multipliers and saves no time (the model call costs what the two
//! Dijkstras it saves cost): an experiment, kept with its numbers.

use super::exact::UNREACHABLE;
use super::{DistanceTable, ExactDistance, Heuristic, HeuristicError, LabelRef, Properties, Query};
use crate::grid::RiskGrid;
use crate::radix_heap::RadixHeap;
use std::path::PathBuf;

/// The multipliers, in moves per unit of `-ln(safety)`: a route that
/// spends the whole 0.9 budget (0.105) "costs" 10, 30 or 100 moves.
pub const LAMBDAS: [f64; 3] = [95.0, 285.0, 950.0];

/// Least `moves + lambda * risk` to the goal, settled on demand.
/// One cell of a [`LagrangeTable`], in one place so that a relaxation
/// touches one cache line: the value, the next cell towards the goal, and
/// the stamp that says whether both are this query's (`2 * epoch`: seen,
/// `2 * epoch + 1`: settled).
#[derive(Debug, Default, Clone, Copy)]
struct Slot {
    dist: f64,
    next: u32,
    stamp: u32,
}

#[derive(Debug, Default, Clone)]
struct LagrangeTable {
    lambda: f64,
    slots: Vec<Slot>,
    epoch: u32,
    /// By `D_lambda` plus the Manhattan distance to the start.
    heap: RadixHeap,
    /// The query's start cell, column and row.
    toward: (i64, i64),
    width: usize,
    /// Values beyond this are not needed exactly (see [`LagrangeTable::start`]).
    cap: f64,
}

impl LagrangeTable {
    /// Starts the table for a query. A label at v has made at least
    /// `to_start(v)` moves, so when `D_lambda(v) + to_start(v)` exceeds
    /// `upper + lambda * budget` its f passes `upper` whatever its remaining
    /// budget, and it is dropped: cells beyond that cap (on the key the
    /// table orders by) are not settled, and their value is reported as the
    /// cap less `to_start(v)`, still a lower bound and still past `upper`.
    fn start(&mut self, grid: &RiskGrid, goal: usize, start: usize, upper: f64, budget: f64) {
        let n = grid.len();
        let c = grid.cell(start);
        self.toward = (i64::from(c.x), i64::from(c.y));
        self.width = grid.width();
        self.cap = upper + self.lambda * budget + 1.0;
        if !self.cap.is_finite() {
            self.cap = f64::INFINITY;
        }
        if self.slots.len() != n || self.epoch >= u32::MAX / 2 - 1 {
            // Zeroed (lazily mapped) memory: stamps of 0 belong to no query.
            self.slots = vec![Slot::default(); n];
            self.epoch = 0;
        }
        self.epoch += 1;
        self.heap.clear();
        self.slots[goal] = Slot { dist: 0.0, next: u32::MAX, stamp: self.seen_stamp() };
        let key = self.to_start(goal);
        self.heap.push(key.to_bits(), goal as u32);
    }

    fn seen_stamp(&self) -> u32 {
        2 * self.epoch
    }

    fn done(&self, v: usize) -> bool {
        self.slots[v].stamp == self.seen_stamp() + 1
    }

    /// Manhattan distance from `v` to the start: a consistent lower bound
    /// on the rest of a backward route to it.
    fn to_start(&self, v: usize) -> f64 {
        let (x, y) = ((v % self.width) as i64, (v / self.width) as i64);
        ((x - self.toward.0).abs() + (y - self.toward.1).abs()) as f64
    }

    /// `D_lambda(v)`, or a lower bound on it when that is past the cap
    /// (infinite when the goal cannot be reached at all).
    fn value(&mut self, grid: &RiskGrid, v: usize) -> f64 {
        let cost = grid.costs();
        let (seen, width) = (self.seen_stamp(), self.width);
        while !self.done(v) {
            let Some((_, u)) = self.heap.pop() else { return self.cap - self.to_start(v) };
            let u = u as usize;
            if self.done(u) {
                continue;
            }
            self.slots[u].stamp = seen + 1;
            // Entering u from a neighbour costs one move and lambda * cost[u].
            let d = self.slots[u].dist + 1.0 + self.lambda * cost[u];
            // The neighbours' Manhattan distances to the start, from u's coordinates.
            let (dx, dy) = ((u % width) as i64 - self.toward.0, (u / width) as i64 - self.toward.1);
            let bits = grid.open_bits(u);
            let near = [
                (u.wrapping_sub(width), dx.abs() + (dy - 1).abs()),
                (u + 1, (dx + 1).abs() + dy.abs()),
                (u + width, dx.abs() + (dy + 1).abs()),
                (u.wrapping_sub(1), (dx - 1).abs() + dy.abs()),
            ];
            for (k, &(w, m)) in near.iter().enumerate() {
                if bits >> k & 1 == 0 {
                    continue;
                }
                let key = d + m as f64;
                let slot = &mut self.slots[w];
                if key <= self.cap && (slot.stamp < seen || d < slot.dist) {
                    *slot = Slot { dist: d, next: u as u32, stamp: seen };
                    self.heap.push(key.to_bits(), w as u32);
                }
            }
        }
        self.slots[v].dist
    }

    /// A least `moves + lambda * risk` route from `v` to the goal, `v`
    /// first, when `v` is within the cap.
    fn route_from(&mut self, grid: &RiskGrid, goal: usize, v: usize) -> Option<Vec<usize>> {
        self.value(grid, v);
        if !self.done(v) {
            return None;
        }
        let mut route = vec![v];
        let mut c = v;
        while c != goal {
            c = self.slots[c].next as usize;
            route.push(c);
        }
        Some(route)
    }
}

/// How many numbers [`query_features`] gives.
pub const FEATURES: usize = 6;

/// What the multiplier model sees of a query, all known after the set-up:
/// the shortest distance `d` (log), the least risk among the shortest
/// routes over the budget, that distance over the Manhattan distance (the
/// detour blocked cells force), the mean entry cost of the free cells in
/// the start-goal box times `d` over the budget, the box's blocked share,
/// and the budget (log). Sampled on at most 64 x 64 cells of the box.
pub fn query_features(
    grid: &RiskGrid,
    table: &mut DistanceTable,
    start: usize,
    goal: usize,
    budget: f64,
) -> [f32; FEATURES] {
    let d = table.distance(grid, start);
    let d = if d == UNREACHABLE { 0.0 } else { f64::from(d) };
    let budget = if budget.is_finite() && budget > 0.0 { budget } else { 1e-9 };
    let sp = (table.risk_to_go(grid, start) / budget).min(100.0);
    let (a, b) = (grid.cell(start), grid.cell(goal));
    let manhattan = f64::from(a.x.abs_diff(b.x) + a.y.abs_diff(b.y)).max(1.0);
    let (x0, x1) = (a.x.min(b.x) as usize, a.x.max(b.x) as usize);
    let (y0, y1) = (a.y.min(b.y) as usize, a.y.max(b.y) as usize);
    let (sx, sy) = ((x1 - x0) / 64 + 1, (y1 - y0) / 64 + 1);
    let (mut cost, mut free, mut all) = (0.0f64, 0usize, 0usize);
    for y in (y0..=y1).step_by(sy) {
        for x in (x0..=x1).step_by(sx) {
            let i = y * grid.width() + x;
            all += 1;
            if !grid.is_blocked(i) {
                free += 1;
                cost += grid.costs()[i];
            }
        }
    }
    let mean_cost = if free > 0 { cost / free as f64 } else { 0.0 };
    [
        (d + 1.0).ln() as f32,
        sp as f32,
        (d / manhattan) as f32,
        (mean_cost * d / budget).min(100.0) as f32,
        (1.0 - free as f64 / all.max(1) as f64) as f32,
        budget.ln() as f32,
    ]
}

/// The multiplier model: `features` float32 [1, FEATURES] -> `lambda` float32 [1].
pub struct LambdaModel {
    session: ort::session::Session,
    path: PathBuf,
}

impl LambdaModel {
    /// Loads `lagrange-lambda.onnx` from `runtime`'s model directory.
    pub fn load(runtime: &super::onnx::RuntimeSettings) -> Result<Self, HeuristicError> {
        let path = runtime.model_dir().join("lagrange-lambda.onnx");
        let session = runtime.session(&path, "lagrange-learned")?;
        Ok(LambdaModel { session, path })
    }

    /// The multiplier for a query with these features.
    pub fn predict(&mut self, f: &[f32; FEATURES]) -> Result<f64, HeuristicError> {
        let err = |e: ort::Error| HeuristicError::Failed {
            name: "lagrange-learned".into(),
            reason: format!("model {}: {e}", self.path.display()),
        };
        let input = ort::value::TensorRef::from_array_view(([1usize, FEATURES], &f[..])).map_err(err)?;
        let out = self.session.run(ort::inputs!["features" => input]).map_err(err)?;
        let (_, v) = out["lambda"].try_extract_tensor::<f32>().map_err(err)?;
        Ok(f64::from(v[0]).max(0.0))
    }
}

/// Where a query's multipliers come from.
enum Multipliers {
    /// The query's own: the Lagrangian dual's best multiplier, found by
    /// walking the hull of routes ([`Lagrange::tune`]).
    Tuned,
    /// The same ones for every query.
    Fixed(Vec<f64>),
    /// One per query from the multiplier model (loaded on first use by the runtime).
    Learned(super::onnx::RuntimeSettings, Option<LambdaModel>),
}

/// The exact distance, tightened by Lagrangian bounds on the remaining budget.
pub struct Lagrange {
    exact: ExactDistance,
    tables: Vec<LagrangeTable>,
    budget: f64,
    multipliers: Multipliers,
    /// The shortest feasible route the tuning met, start first.
    incumbent: Option<Vec<usize>>,
    /// Multipliers the last query tried while tuning.
    tried: usize,
    /// How many of `tables` this query reads (the tables are kept across
    /// queries for their memory).
    live: usize,
    /// Tuned: the least shortest distance that tunes.
    tune_from: u32,
}

impl Default for Lagrange {
    /// The fixed [`LAMBDAS`].
    fn default() -> Self {
        Lagrange::with_lambdas(LAMBDAS.to_vec())
    }
}

/// Queries whose shortest route is at least this many moves tune their
/// multiplier; shorter ones search with the exact distance alone, whose
/// labels are cheaper than a tuning pass (measured on the shared thirds
/// maps: the tuned bound halves the labels of 32 to 256 binding tasks and
/// costs 1.4 to 1.7 times their time).
pub const TUNE_FROM_MOVES: u32 = 400;

/// At most this many multipliers are tried per query while tuning; each is
/// one backward search, aimed at the start. Measured on the 30 hard 1024
/// tasks of `make bench-peers` (three rounds, interleaved): two passes take
/// 0.65 to 0.8x the time of walking the hull to its end (labels 22,716
/// against 19,765 a task), one pass lets the labels grow to 73,145.
pub const TUNE_STEPS: usize = 2;

/// Tuning stops once the bound at the start is within this share of the
/// incumbent's length: the passes that would close the rest cost more than
/// the labels they would save.
pub const TUNE_GAP: f64 = 0.01;

/// A route's moves and risk.
#[derive(Debug, Clone, Copy)]
struct Point {
    moves: f64,
    risk: f64,
}

impl std::fmt::Debug for Lagrange {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.multipliers {
            Multipliers::Tuned => f.debug_struct("Lagrange").field("tuned", &true).finish(),
            Multipliers::Fixed(l) => f.debug_struct("Lagrange").field("lambdas", l).finish(),
            Multipliers::Learned(..) => f.debug_struct("Lagrange").field("learned", &true).finish(),
        }
    }
}

impl Lagrange {
    /// With these fixed multipliers.
    pub fn with_lambdas(lambdas: Vec<f64>) -> Self {
        Lagrange {
            exact: ExactDistance::default(),
            tables: Vec::new(),
            budget: 0.0,
            multipliers: Multipliers::Fixed(lambdas),
            incumbent: None,
            tried: 0,
            live: 0,
            tune_from: TUNE_FROM_MOVES,
        }
    }

    /// How many multipliers the last query tried while tuning (0 when it
    /// did not tune).
    pub fn tried(&self) -> usize {
        self.tried
    }

    /// Tunes the multiplier to the query: the best lower bound at the start
    /// of the form `D_lambda(start) - lambda * budget` is the Lagrangian
    /// dual, whose optimum lies where the lower convex hull of the routes'
    /// (moves, risk) points crosses the budget. It walks that hull (Handler
    /// and Zang's method): from two routes on either side of the budget,
    /// the least-risk shortest one (over it) and a feasible one, the next
    /// multiplier is the slope between them; the least `moves + lambda *
    /// risk` route either lies below that line, and replaces the end on its
    /// side of the budget, or proves the multiplier optimal. Each step is
    /// one backward search aimed at the start ([`LagrangeTable`]), and the
    /// table of the pass with the best bound at the start is what the search
    /// reads (`tables[0]`). Feasible routes met on the way become the
    /// incumbent, whose length bounds the optimum.
    ///
    /// Returns `false` (nothing to tune) when no feasible route or no
    /// binding constraint is known, or no pass finished: `tables[0]` then
    /// holds nothing this query may read.
    fn tune(&mut self, q: &Query) -> bool {
        let budget = q.budget;
        if !(budget.is_finite() && q.upper.is_finite() && q.upper_risk <= budget) {
            return false;
        }
        let Some(table) = self.exact.distance_table() else { return false };
        let moves = table.distance(q.grid, q.start);
        if moves == UNREACHABLE {
            return false;
        }
        if moves < self.tune_from {
            return false;
        }
        let mut lo = Point { moves: f64::from(moves), risk: table.risk_to_go(q.grid, q.start) };
        let mut hi = Point { moves: q.upper, risk: q.upper_risk };
        if lo.risk <= budget {
            return false; // the shortest route is feasible: nothing binds
        }
        // tables[0] keeps the pass with the best bound at the start, tables[1] is the next pass.
        self.tables.resize_with(self.tables.len().max(2), Default::default);
        let mut best = f64::NEG_INFINITY;
        for _ in 0..TUNE_STEPS {
            let lambda = (hi.moves - lo.moves) / (lo.risk - hi.risk);
            if !(lambda.is_finite() && lambda > 0.0) {
                break;
            }
            self.tried += 1;
            let t = &mut self.tables[1];
            t.lambda = lambda;
            // Started with an upper bound no shorter than the final incumbent,
            // so its cap prunes nothing the search will need.
            t.start(q.grid, q.goal, q.start, hi.moves, budget);
            let Some(route) = t.route_from(q.grid, q.goal, q.start) else { break };
            let value = t.value(q.grid, q.start);
            let p = Point { moves: route.len() as f64 - 1.0, risk: q.grid.route_risk(&route) };
            if value - lambda * budget > best {
                best = value - lambda * budget;
                self.tables.swap(0, 1);
            }
            let line = lo.moves + lambda * lo.risk;
            if p.moves + lambda * p.risk >= line - 1e-9 * (1.0 + line.abs()) {
                break; // nothing below the line: lambda is the dual's optimum
            }
            if p.risk <= budget {
                hi = p;
                self.incumbent = Some(route);
            } else {
                lo = p;
            }
            if hi.moves - best <= TUNE_GAP * hi.moves {
                break; // close enough: the search closes the rest
            }
        }
        best.is_finite()
    }

    /// The `exact` heuristic: the exact distance, and on long queries where
    /// the constraint binds the Lagrangian bound with the query's own
    /// multiplier ([`Lagrange::tune`]) and the feasible routes tuning meets.
    pub fn tuned() -> Self {
        Lagrange::tuned_from(TUNE_FROM_MOVES)
    }

    /// Like [`Lagrange::tuned`], tuning queries whose shortest route has at
    /// least `moves` moves (tests tune small maps with it).
    pub fn tuned_from(moves: u32) -> Self {
        Lagrange { multipliers: Multipliers::Tuned, tune_from: moves, ..Lagrange::with_lambdas(Vec::new()) }
    }

    /// With one multiplier per query from the multiplier model, found and run by `runtime`.
    pub fn learned(runtime: super::onnx::RuntimeSettings) -> Self {
        Lagrange { multipliers: Multipliers::Learned(runtime, None), ..Lagrange::with_lambdas(Vec::new()) }
    }
}

impl Heuristic for Lagrange {
    fn costly_estimates(&self) -> bool {
        self.live > 0 // the tables settle cells while estimating
    }

    fn name(&self) -> &str {
        match self.multipliers {
            Multipliers::Tuned => "exact",
            Multipliers::Fixed(_) => "lagrange",
            Multipliers::Learned(..) => "lagrange-learned",
        }
    }

    fn properties(&self) -> Properties {
        // Admissible; not consistent where a bound depends on the label's
        // risk (tuned: only once a query has tuned).
        let consistent = matches!(self.multipliers, Multipliers::Tuned) && self.live == 0;
        Properties { admissible: true, consistent }
    }

    fn load(&mut self, _grid: &RiskGrid) -> Result<(), HeuristicError> {
        if let Multipliers::Learned(runtime, model @ None) = &mut self.multipliers {
            *model = Some(LambdaModel::load(runtime)?);
        }
        Ok(())
    }

    fn prepare(&mut self, q: &Query) -> Result<(), HeuristicError> {
        self.budget = q.budget;
        self.live = 0; // consistent until this query tunes
        self.incumbent = None;
        self.exact.prepare(q)
    }

    fn begin_search(&mut self, q: &Query) -> Result<(), HeuristicError> {
        self.incumbent = None;
        self.tried = 0;
        let predicted;
        let lambdas: &[f64] = match &mut self.multipliers {
            Multipliers::Tuned => {
                self.live = usize::from(self.tune(q));
                return Ok(());
            }
            Multipliers::Fixed(l) => l,
            Multipliers::Learned(runtime, model) => {
                let model = match model {
                    Some(m) => m,
                    None => model.insert(LambdaModel::load(runtime)?),
                };
                let table = self.exact.distance_table().expect("the exact heuristic has a table");
                predicted = [model.predict(&query_features(q.grid, table, q.start, q.goal, q.budget))?];
                &predicted
            }
        };
        self.tables.resize_with(lambdas.len(), Default::default);
        self.live = lambdas.len();
        for (t, &lambda) in self.tables.iter_mut().zip(lambdas) {
            t.lambda = lambda;
            t.start(q.grid, q.goal, q.start, q.upper, q.budget);
        }
        Ok(())
    }

    fn estimate(&mut self, q: &Query, labels: &[LabelRef], out: &mut Vec<f64>) -> Result<(), HeuristicError> {
        let start = out.len();
        self.exact.estimate(q, labels, out)?;
        if !self.budget.is_finite() || self.live == 0 {
            return Ok(());
        }
        for (k, l) in labels.iter().enumerate() {
            let remaining = (self.budget - l.risk).max(0.0);
            let mut h = out[start + k];
            if h.is_infinite() {
                continue;
            }
            for t in &mut self.tables[..self.live] {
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

    fn incumbent(&mut self) -> Option<Vec<usize>> {
        self.incumbent.take()
    }

    /// The multiplier model's file, for a learned one that ran.
    fn model(&self) -> Option<PathBuf> {
        match &self.multipliers {
            Multipliers::Learned(_, Some(m)) => Some(m.path.clone()),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapgen::{random_map, RandomParams};
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;

    /// Plain Dijkstra on `moves + lambda * risk` to the goal.
    fn full(grid: &RiskGrid, goal: usize, lambda: f64) -> Vec<f64> {
        let mut d = vec![f64::INFINITY; grid.len()];
        d[goal] = 0.0;
        let mut heap = BinaryHeap::new();
        heap.push(Reverse((0f64.to_bits(), goal)));
        while let Some(Reverse((bits, u))) = heap.pop() {
            let du = f64::from_bits(bits);
            if du > d[u] {
                continue;
            }
            for &w in &grid.open_neighbors(u) {
                let nd = du + 1.0 + lambda * grid.costs()[u];
                if nd < d[w as usize] {
                    d[w as usize] = nd;
                    heap.push(Reverse((nd.to_bits(), w as usize)));
                }
            }
        }
        d
    }

    #[test]
    fn tables_aimed_at_the_start_settle_exact_values_and_cap_the_rest() {
        for seed in 0..40u64 {
            let g = random_map(&RandomParams { size: 24, low_max: 0.05, ..RandomParams::default() }, seed);
            let free: Vec<usize> = (0..g.len()).filter(|&c| !g.is_blocked(c)).collect();
            let (s, t) = (free[(seed as usize * 7) % free.len()], free[(seed as usize * 13 + 5) % free.len()]);
            for lambda in LAMBDAS {
                let want = full(&g, t, lambda);
                for upper in [f64::INFINITY, 20.0] {
                    let mut table = LagrangeTable { lambda, ..Default::default() };
                    table.start(&g, t, s, upper, 0.1);
                    let cap = upper + lambda * 0.1 + 1.0;
                    for &v in &free {
                        let got = table.value(&g, v);
                        let (a, b) = (g.cell(v), g.cell(s));
                        // Every label at v has made at least this many moves.
                        let moves = f64::from(a.x.abs_diff(b.x) + a.y.abs_diff(b.y));
                        if want[v].is_infinite() {
                            assert!(got >= cap - moves, "seed {seed} lambda {lambda} cell {v}: unreachable, got {got}");
                        } else if want[v] + moves <= cap {
                            assert!(
                                (got - want[v]).abs() < 1e-9,
                                "seed {seed} lambda {lambda} cell {v}: {got} vs {}",
                                want[v]
                            );
                        } else {
                            assert!(got <= want[v], "seed {seed} lambda {lambda} cell {v}: {got} above {}", want[v]);
                            assert!(got >= cap - moves, "seed {seed} lambda {lambda} cell {v}: {got} too low to prune");
                        }
                    }
                }
            }
        }
    }
}
