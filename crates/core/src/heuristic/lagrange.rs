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
use crate::grid::{RiskGrid, Stamps};
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::path::PathBuf;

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
    /// By `D_lambda` plus the Manhattan distance to `toward`.
    heap: BinaryHeap<Reverse<(u64, u32)>>,
    /// The query's start cell.
    toward: crate::grid::Cell,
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
        self.toward = grid.cell(start);
        self.cap = upper + self.lambda * budget + 1.0;
        if !self.cap.is_finite() {
            self.cap = f64::INFINITY;
        }
        if self.seen.next_query(n) {
            self.dist = vec![0.0; n];
        }
        self.done.next_query(n);
        self.heap.clear();
        self.seen.set(goal);
        self.dist[goal] = 0.0;
        let key = self.to_start(grid, goal);
        self.heap.push(Reverse((key.to_bits(), goal as u32)));
    }

    /// Manhattan distance from `v` to the start: a consistent lower bound
    /// on the rest of a backward route to it.
    fn to_start(&self, grid: &RiskGrid, v: usize) -> f64 {
        let c = grid.cell(v);
        f64::from(c.x.abs_diff(self.toward.x) + c.y.abs_diff(self.toward.y))
    }

    /// `D_lambda(v)`, or a lower bound on it when that is past the cap
    /// (infinite when the goal cannot be reached at all).
    fn value(&mut self, grid: &RiskGrid, v: usize) -> f64 {
        let cost = grid.costs();
        while !self.done.has(v) {
            let Some(Reverse((_, u))) = self.heap.pop() else { return self.cap - self.to_start(grid, v) };
            let u = u as usize;
            if self.done.has(u) {
                continue;
            }
            self.done.set(u);
            // Entering u from a neighbour costs one move and lambda * cost[u].
            let step = 1.0 + self.lambda * cost[u];
            let d = self.dist[u] + step;
            for &w in grid.open_neighbors(u) {
                let w = w as usize;
                let key = d + self.to_start(grid, w);
                if key <= self.cap && (!self.seen.has(w) || d < self.dist[w]) {
                    self.seen.set(w);
                    self.dist[w] = d;
                    self.heap.push(Reverse((key.to_bits(), w as u32)));
                }
            }
        }
        self.dist[v]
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
}

impl Default for Lagrange {
    /// The fixed [`LAMBDAS`].
    fn default() -> Self {
        Lagrange::with_lambdas(LAMBDAS.to_vec())
    }
}

impl std::fmt::Debug for Lagrange {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.multipliers {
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
        }
    }

    /// With one multiplier per query from the multiplier model, found and run by `runtime`.
    pub fn learned(runtime: super::onnx::RuntimeSettings) -> Self {
        Lagrange { multipliers: Multipliers::Learned(runtime, None), ..Lagrange::with_lambdas(Vec::new()) }
    }
}

impl Heuristic for Lagrange {
    fn name(&self) -> &str {
        match self.multipliers {
            Multipliers::Fixed(_) => "lagrange",
            Multipliers::Learned(..) => "lagrange-learned",
        }
    }

    fn properties(&self) -> Properties {
        // Admissible; not consistent (the value depends on the label's risk).
        Properties { admissible: true, consistent: false }
    }

    fn load(&mut self, _grid: &RiskGrid) -> Result<(), HeuristicError> {
        if let Multipliers::Learned(runtime, model @ None) = &mut self.multipliers {
            *model = Some(LambdaModel::load(runtime)?);
        }
        Ok(())
    }

    fn prepare(&mut self, q: &Query) -> Result<(), HeuristicError> {
        self.budget = q.budget;
        self.exact.prepare(q)
    }

    fn begin_search(&mut self, q: &Query) -> Result<(), HeuristicError> {
        let predicted;
        let lambdas: &[f64] = match &mut self.multipliers {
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
        for (t, &lambda) in self.tables.iter_mut().zip(lambdas) {
            t.lambda = lambda;
            t.start(q.grid, q.goal, q.start, q.upper, q.budget);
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
            for &w in grid.open_neighbors(u) {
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
