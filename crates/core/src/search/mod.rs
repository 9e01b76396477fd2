//! Constrained shortest-path search over labels (cell, g, safety).
//!
//! Two algorithms share one interface:
//! - [`Algorithm::Asd`], exact ASD A* (the default): safety accumulated as
//!   `-ln(1 - r)` in f64, per-cell Pareto dominance, pruning by a lower
//!   bound on the remaining risk, deterministic tie-breaking. With an
//!   admissible heuristic it returns an optimal route or proves none
//!   exists.
//! - [`Algorithm::AsdPaper`], a reproduction of the authors' public code,
//!   kept as the baseline for the paper's table, never the default.
//!
//! Statistics follow the paper: `nodes_explored` counts labels expanded,
//! not the final goal pop.

mod asd;
mod bound;
pub mod flight;
pub mod oracle;
mod paper;
mod registry;

pub use bound::RiskTable;
pub use registry::{by_name, by_name_with, HEURISTIC_NAMES};

use crate::grid::{Cell, RiskGrid};
use crate::heuristic::{Heuristic, HeuristicError, Properties};
use std::time::Duration;

/// Which search runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Algorithm {
    /// Exact ASD A* (optimal, or proves no route exists).
    Asd,
    /// The authors' code: 3-decimal safety, strict threshold, FIFO ties (reproduction baseline only).
    AsdPaper,
}

impl Algorithm {
    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::Asd => "asd",
            Algorithm::AsdPaper => "asd-paper",
        }
    }
}

/// A safety threshold in (0, 1]: the least product of `1 - r` over the
/// cells a route enters. The one place a threshold is checked; searches,
/// the checker's callers and the mission gate take it as it is.
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd)]
pub struct Threshold(f64);

/// A threshold outside (0, 1].
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("{0} is not in (0, 1]")]
pub struct BadThreshold(pub f64);

impl Threshold {
    /// `v` if it lies in (0, 1].
    pub fn new(v: f64) -> Result<Self, BadThreshold> {
        if v > 0.0 && v <= 1.0 {
            Ok(Threshold(v))
        } else {
            Err(BadThreshold(v))
        }
    }

    /// The value.
    pub fn get(self) -> f64 {
        self.0
    }

    /// The risk budget `-ln(threshold)`, in [0, inf).
    pub fn budget(self) -> f64 {
        -self.0.ln()
    }

    /// The threshold that holds a flight of `hours` to a target level of
    /// safety of `tls` fatalities per flight hour
    /// ([`crate::grid::ground_risk::threshold_for`]), never below the
    /// smallest positive number (no constraint at all); `None` unless both
    /// are positive and finite.
    pub fn from_target(tls: f64, hours: f64) -> Option<Threshold> {
        crate::grid::ground_risk::threshold_for(tls, hours).map(|v| Threshold(v.max(f64::MIN_POSITIVE)))
    }

    /// What the rest of a route must keep once it has kept `safety` (in
    /// [threshold, 1]) so far: `threshold / safety`, at most 1.
    pub fn after(self, safety: f64) -> Threshold {
        Threshold((self.0 / safety.max(self.0)).min(1.0))
    }
}

impl Default for Threshold {
    /// The paper's epsilon, 0.9.
    fn default() -> Self {
        Threshold(0.9)
    }
}

impl std::str::FromStr for Threshold {
    type Err = String;

    /// A number in (0, 1], as a flag gives it.
    fn from_str(s: &str) -> Result<Self, String> {
        let v: f64 = s.trim().parse().map_err(|_| format!("`{s}` is not a number"))?;
        Threshold::new(v).map_err(|e| e.to_string())
    }
}

impl std::fmt::Display for Threshold {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

/// Search settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchOptions {
    /// Minimum accumulated safety.
    pub threshold: Threshold,
    /// Prune labels that cannot reach the goal within the risk budget
    /// (backward Dijkstra on `-ln(1 - r)`). Exact search only.
    pub risk_bound: bool,
    /// Settle the query in set-up when the heuristic's least-risk shortest
    /// route is already feasible (it is then optimal). Exact search only.
    pub shortcut: bool,
    /// Count expansions per cell (for pictures).
    pub record_expansions: bool,
    /// FOCAL bound w >= 1 (exact search): the next label is the one the
    /// heuristic's tie-break ranks first among open labels with
    /// f <= w * f_min. With an admissible heuristic the route is at most w
    /// times the optimal length; w = 1 keeps it optimal.
    pub focal_w: f64,
}

impl Default for SearchOptions {
    fn default() -> Self {
        SearchOptions {
            threshold: Threshold::default(),
            risk_bound: true,
            shortcut: true,
            record_expansions: false,
            focal_w: 1.0,
        }
    }
}

impl SearchOptions {
    /// The risk budget `-ln(threshold)`.
    pub fn budget(&self) -> f64 {
        self.threshold.budget()
    }
}

/// What a search with this heuristic guarantees about the route's length,
/// for reports: `optimal`, `at most w x optimal`, or `none` with why.
pub fn guarantee(props: Properties, algorithm: Algorithm, opts: &SearchOptions) -> String {
    match (algorithm, props.admissible) {
        (Algorithm::AsdPaper, _) => "none (asd-paper rounds safety to 3 decimals)".into(),
        (Algorithm::Asd, false) => "none (heuristic not admissible)".into(),
        (Algorithm::Asd, true) if opts.focal_w <= 1.0 => "optimal".into(),
        (Algorithm::Asd, true) => format!("at most {} x optimal", opts.focal_w),
    }
}

/// A route found by a search.
#[derive(Debug, Clone, PartialEq)]
pub struct Route {
    /// Flattened cell indices from start to goal inclusive.
    pub cells: Vec<usize>,
    /// Product of (1 - r) over the cells entered, as the search computed it.
    pub safety: f64,
}

impl Route {
    /// Number of moves.
    pub fn length(&self) -> usize {
        self.cells.len() - 1
    }

    /// The route as grid cells (x, y), start first: what the checker and
    /// the mission builder take.
    pub fn to_cells(&self, grid: &RiskGrid) -> Vec<Cell> {
        self.cells.iter().map(|&c| grid.cell(c)).collect()
    }
}

/// Counters and timings of one search.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SearchStats {
    /// Labels expanded (the final goal pop is not counted).
    pub nodes_explored: u64,
    /// Labels created, the start label included.
    pub nodes_generated: u64,
    /// Wall time of the whole query: set-up, heuristic and search.
    pub total_time: Duration,
    /// Time spent preparing and evaluating the heuristic (part of `total_time`).
    pub heuristic_time: Duration,
}

/// The outcome of one query.
#[derive(Debug, Clone)]
pub struct SearchResult {
    /// The route, or `None` when the search found no feasible route.
    pub route: Option<Route>,
    /// Counters and timings.
    pub stats: SearchStats,
    /// Expansions per cell, when asked for.
    pub expansions: Vec<u32>,
}

/// Errors from a search.
#[derive(Debug, thiserror::Error)]
pub enum SearchError {
    /// The FOCAL bound is below 1 or not finite.
    #[error("FOCAL bound w = {0} must be a finite number >= 1 (1 keeps the route optimal)")]
    BadFocalW(f64),
    /// The heuristic failed.
    #[error(transparent)]
    Heuristic(#[from] HeuristicError),
}

/// Solves queries, reusing its buffers from one to the next.
#[derive(Default)]
pub struct Solver {
    asd: asd::Workspace,
}

impl Solver {
    /// A solver with empty buffers.
    pub fn new() -> Self {
        Self::default()
    }

    /// Solves one query from `start` to `goal` (flattened indices of
    /// non-blocked cells).
    pub fn solve(
        &mut self,
        grid: &RiskGrid,
        start: usize,
        goal: usize,
        heuristic: &mut dyn Heuristic,
        algorithm: Algorithm,
        opts: &SearchOptions,
    ) -> Result<SearchResult, SearchError> {
        if !(opts.focal_w >= 1.0 && opts.focal_w.is_finite()) {
            return Err(SearchError::BadFocalW(opts.focal_w));
        }
        match algorithm {
            Algorithm::Asd => asd::search(&mut self.asd, grid, start, goal, heuristic, opts),
            Algorithm::AsdPaper => paper::search(grid, start, goal, heuristic, opts),
        }
    }
}

/// Solves one query with fresh buffers (see [`Solver`] to solve many).
pub fn solve(
    grid: &RiskGrid,
    start: usize,
    goal: usize,
    heuristic: &mut dyn Heuristic,
    algorithm: Algorithm,
    opts: &SearchOptions,
) -> Result<SearchResult, SearchError> {
    Solver::new().solve(grid, start, goal, heuristic, algorithm, opts)
}

/// The route to label `id`, start first, following `node(id) = (cell,
/// parent)` back to the root (whose parent is `u32::MAX`).
fn trace_back(mut id: u32, node: impl Fn(u32) -> (u32, u32)) -> Vec<usize> {
    let mut cells = Vec::new();
    while id != u32::MAX {
        let (cell, parent) = node(id);
        cells.push(cell as usize);
        id = parent;
    }
    cells.reverse();
    cells
}

/// Sum of `-ln(1 - r)` over the cells a route enters, in route order. This
/// is the quantity every exact component compares with the budget, summed
/// in the same order, so they agree to the last bit.
pub fn route_risk(grid: &RiskGrid, cells: &[usize]) -> f64 {
    grid.route_risk(cells)
}

// What kind of failure this is, for the exit code (`crate::error`).
impl crate::error::Kind for SearchError {
    fn kind(&self) -> crate::error::ErrorKind {
        match self {
            Self::BadFocalW(_) => crate::error::ErrorKind::Input,
            Self::Heuristic(e) => crate::error::Kind::kind(e),
        }
    }
}
