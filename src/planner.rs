//! The one planning service: a map's grid, a heuristic (with its model
//! sessions), reused search buffers and validated [`SearchSettings`].
//! `plan`, `upload`, the daemon and `replay` all plan through it, and every
//! route it returns has passed the independent checker ([`crate::check`]).

use crate::check::{check_legs, check_route};
use crate::grid::{Cell, RiskGrid};
use crate::heuristic::{Heuristic, HeuristicError};
use crate::mission::legs::{flown_length, straighten, Legs};
use crate::mission::waypoints::turning_points;
use crate::request::{PlanRequest, SearchSettings};
use crate::search::by_name_with;
use crate::search::{guarantee, SearchError, SearchStats, Solver, Threshold};

/// Why planning failed (not "no route": that is a [`Planned`] without one).
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// The heuristic could not be made or evaluated (a missing model).
    #[error(transparent)]
    Heuristic(#[from] HeuristicError),
    /// The search failed.
    #[error(transparent)]
    Search(#[from] SearchError),
    /// The search returned a route the checker refuses; it is discarded.
    #[error(
        "the {search} search with the {heuristic} heuristic returned a route that fails the independent check \
         ({why}); it was discarded. Use --search asd for an exact answer"
    )]
    Unchecked {
        /// The search algorithm's name.
        search: &'static str,
        /// The heuristic's name.
        heuristic: String,
        /// What the checker found.
        why: String,
    },
}

/// A route the independent checker accepted for the query it answers,
/// with the points it is flown through (its grid corners, or straight legs
/// the checker traced too). Only the [`Planner`] makes one.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedRoute {
    cells: Vec<Cell>,
    grid_safety: f64,
    points: Vec<Cell>,
    legs: Legs,
    margin: f64,
    safety: f64,
}

impl CheckedRoute {
    /// The grid route's cells, start first.
    pub fn cells(&self) -> &[Cell] {
        &self.cells
    }

    /// Grid moves (the optimum the search answers for).
    pub fn length(&self) -> usize {
        self.cells.len() - 1
    }

    /// The points flown through, start first, goal last: one waypoint each.
    pub fn points(&self) -> &[Cell] {
        &self.points
    }

    /// How the points are flown (`Grid` also when straight legs were asked
    /// for and none was shorter or safe enough).
    pub fn legs(&self) -> Legs {
        self.legs
    }

    /// The length flown through the points, in cells (at most [`Self::length`]).
    pub fn flown_length(&self) -> f64 {
        flown_length(&self.points)
    }

    /// Product of (1 - r) over the cells the flown route enters.
    pub fn safety(&self) -> f64 {
        self.safety
    }

    /// Product of (1 - r) over the grid route's entered cells.
    pub fn grid_safety(&self) -> f64 {
        self.grid_safety
    }

    /// Every cell the flight may cross: the grid route's cells and every
    /// cell its straight legs touch (with their margin), each once.
    pub fn flown_cells(&self) -> Vec<Cell> {
        let mut out = self.cells.clone();
        if self.legs != Legs::Grid {
            for pair in self.points.windows(2) {
                let touched = crate::grid::line::leg_cells(pair[0], pair[1], self.margin);
                out.extend(touched.into_iter().map(|(x, y)| Cell::new(x as u32, y as u32)));
            }
        }
        out.sort_by_key(|c| (c.y, c.x));
        out.dedup();
        out
    }
}

/// Why a query has no feasible route, in words that say what would help.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NoRoute {
    /// Blocked cells (and the map's edges) wall the goal off from the
    /// start: no route exists at any threshold.
    Walled,
    /// Routes exist, but the safest one keeps only `safest`, below the threshold.
    TooRisky {
        /// The safety of the safest route (product of `1 - r` over the cells it enters).
        safest: f64,
        /// The threshold it misses.
        threshold: Threshold,
    },
    /// The safest route meets the threshold, but the (inexact) search found none.
    Missed {
        /// The safest route's safety.
        safest: f64,
        /// The search that missed it.
        search: &'static str,
    },
}

impl std::fmt::Display for NoRoute {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            NoRoute::Walled => write!(f, "no route exists at any threshold: blocked cells wall the goal off from the start"),
            NoRoute::TooRisky { safest, threshold } => write!(
                f,
                "every route's safety is below the threshold {threshold}: the safest route keeps {safest:.6} \
                 (a threshold of at most {safest:.6} would allow it)"
            ),
            NoRoute::Missed { safest, search } => write!(
                f,
                "the {search} search found none, though the safest route keeps {safest:.6}; use --search asd for an exact answer"
            ),
        }
    }
}

impl NoRoute {
    /// Why `start` and `goal` of `grid` have no route at `threshold`: the
    /// safest route by an exact Dijkstra on `-ln(1 - r)` from the start,
    /// stopping at the goal (only run once a search has found none).
    pub fn of(grid: &RiskGrid, start: usize, goal: usize, threshold: Threshold, search: &'static str) -> NoRoute {
        // Costs are >= 0, so their bit patterns order as the numbers do. `best`
        // holds bits + 1 (0: not reached), so its zeroed pages are mapped only
        // where the Dijkstra goes (a 16384 x 16384 map would touch 2 GB).
        let mut best = vec![0u64; grid.len()];
        let mut heap = crate::radix_heap::RadixHeap::default();
        best[start] = 1;
        heap.push(0f64.to_bits(), start as u32);
        while let Some((bits, u)) = heap.pop() {
            let u = u as usize;
            if bits + 1 > best[u] {
                continue;
            }
            let d = f64::from_bits(bits);
            if u == goal {
                let safest = (-d).exp();
                return if safest >= threshold.get() {
                    NoRoute::Missed { safest, search }
                } else {
                    NoRoute::TooRisky { safest, threshold }
                };
            }
            for &v in &grid.open_neighbors(u) {
                let v = v as usize;
                let dv = (d + grid.costs()[v]).to_bits();
                if best[v] == 0 || dv + 1 < best[v] {
                    best[v] = dv + 1;
                    heap.push(dv, v as u32);
                }
            }
        }
        NoRoute::Walled
    }
}

/// The answer to one query.
#[derive(Debug)]
pub struct Planned {
    /// The checked route, or `None` when no route is feasible.
    pub route: Option<CheckedRoute>,
    /// Why there is none, when there is none.
    pub none: Option<NoRoute>,
    /// Search statistics.
    pub stats: SearchStats,
    /// Expanded cells in order (only when recorded).
    pub expansions: Vec<u32>,
}

/// Plans routes with one heuristic and one set of search settings.
pub struct Planner {
    settings: SearchSettings,
    solver: Solver,
    heuristic: Box<dyn Heuristic>,
}

impl Planner {
    /// Makes the heuristic (loading its model, for a learned one) once.
    pub fn new(settings: SearchSettings) -> Result<Self, PlanError> {
        let heuristic = by_name_with(settings.heuristic(), settings.runtime())?;
        Ok(Planner { settings, solver: Solver::new(), heuristic })
    }

    /// Loads what the heuristic needs for maps like `grid` (a learned
    /// one's model), so that the first query does not pay for it and a
    /// missing model is reported before any query.
    pub fn load(&mut self, grid: &RiskGrid) -> Result<(), PlanError> {
        Ok(self.heuristic.load(grid)?)
    }

    /// The settings.
    pub fn settings(&self) -> &SearchSettings {
        &self.settings
    }

    /// The model file the last query used (learned heuristics that ran one).
    pub fn model(&self) -> Option<std::path::PathBuf> {
        self.heuristic.model()
    }

    /// What the returned routes' lengths are guaranteed to be.
    pub fn guarantee(&self) -> String {
        guarantee(self.heuristic.properties(), self.settings.algorithm(), &self.settings.options(false))
    }

    /// Answers `req` on `grid`; `record` keeps the expansion order.
    pub fn plan(&mut self, grid: &RiskGrid, req: &PlanRequest, record: bool) -> Result<Planned, PlanError> {
        let (start, goal) = (req.start(), req.goal());
        // Cheap once loaded; a size without a model is refused before any search.
        self.heuristic.load(grid)?;
        let opts = self.settings.options(record);
        let alg = self.settings.algorithm();
        let res = self.solver.solve(grid, grid.index(start), grid.index(goal), self.heuristic.as_mut(), alg, &opts)?;
        let route = match res.route {
            None => None,
            Some(r) => {
                let cells = r.to_cells(grid);
                let verdict = check_route(grid, &cells, start, goal, opts.threshold.get());
                if !verdict.ok() {
                    return Err(PlanError::Unchecked {
                        search: alg.name(),
                        heuristic: self.heuristic.name().into(),
                        why: verdict.explain(),
                    });
                }
                let on_grid = CheckedRoute {
                    points: turning_points(&cells),
                    cells,
                    grid_safety: verdict.safety,
                    legs: Legs::Grid,
                    margin: req.margin(),
                    safety: verdict.safety,
                };
                Some(match self.settings.legs() {
                    Legs::Grid => on_grid,
                    Legs::Straight => straight_legs(grid, on_grid, req, opts.threshold.get()),
                    Legs::Shortest => {
                        let straight = straight_legs(grid, on_grid, req, opts.threshold.get());
                        shortest_flight(grid, straight, req, opts.threshold)
                    }
                })
            }
        };
        let none =
            route.is_none().then(|| NoRoute::of(grid, grid.index(start), grid.index(goal), opts.threshold, alg.name()));
        Ok(Planned { route, none, stats: res.stats, expansions: res.expansions })
    }
}

/// Straight legs for the checked grid route `cells` (whose corners are
/// `corners`), with their safety: only when they are shorter or need fewer
/// waypoints than the corners and the independent checker accepts them.
pub fn checked_straight_legs(
    grid: &RiskGrid,
    cells: &[Cell],
    corners: &[Cell],
    threshold: f64,
    margin: f64,
) -> Option<(Vec<Cell>, f64)> {
    let points = straighten(grid, cells, threshold, margin);
    if !(flown_length(&points) < flown_length(corners) - 1e-9 || points.len() < corners.len()) {
        return None;
    }
    let (start, goal) = (*cells.first()?, *cells.last()?);
    let verdict = check_legs(grid, &points, start, goal, threshold, margin);
    if !verdict.ok() {
        tracing::warn!(why = %verdict.explain(), "straight legs failed the independent check; flying the grid route");
        return None;
    }
    Some((points, verdict.safety))
}

/// `route` flown in straight legs where [`checked_straight_legs`] gives
/// them; else `route` as it is.
fn straight_legs(grid: &RiskGrid, route: CheckedRoute, req: &PlanRequest, threshold: f64) -> CheckedRoute {
    match checked_straight_legs(grid, &route.cells, &route.points, threshold, req.margin()) {
        Some((points, safety)) => CheckedRoute { points, legs: Legs::Straight, safety, ..route },
        None => route,
    }
}

/// The shortest flight ([`riskplan_core::search::flight`]) from `start` to
/// `goal` shorter than `upper` cells, with its safety, when the independent
/// checker accepts its legs; `Ok(None)` when nothing is shorter, `Err(why)`
/// when the search gave up or the checker refused (fly what you had).
pub fn checked_shortest_flight(
    grid: &RiskGrid,
    (start, goal): (Cell, Cell),
    threshold: Threshold,
    margin: f64,
    upper: f64,
) -> Result<Option<(Vec<Cell>, f64)>, String> {
    use crate::search::flight::{self, FlightOptions, NoFlight};
    let opts = FlightOptions { threshold, margin, reach: flight::REACH, upper, max_labels: flight::MAX_LABELS };
    match flight::shortest_flight(grid, grid.index(start), grid.index(goal), &opts) {
        Ok(f) => {
            let verdict = check_legs(grid, &f.points, start, goal, threshold.get(), margin);
            if verdict.ok() {
                Ok(Some((f.points, verdict.safety)))
            } else {
                Err(format!("the shortest flight failed the independent check ({})", verdict.explain()))
            }
        }
        Err(NoFlight::NoneShorter) => Ok(None),
        Err(NoFlight::GaveUp(n)) => Err(format!("the shortest-flight search gave up after {n} labels")),
    }
}

/// `route` flown as the [`checked_shortest_flight`] when there is one; else
/// `route` as it is (saying why when the search gave up or failed the check).
fn shortest_flight(grid: &RiskGrid, route: CheckedRoute, req: &PlanRequest, threshold: Threshold) -> CheckedRoute {
    let ends = (route.cells[0], route.cells[route.cells.len() - 1]);
    match checked_shortest_flight(grid, ends, threshold, req.margin(), route.flown_length()) {
        Ok(Some((points, safety))) => CheckedRoute { points, legs: Legs::Shortest, safety, ..route },
        Ok(None) => route,
        Err(why) => {
            tracing::warn!("{why}; flying {} legs", route.legs.name());
            route
        }
    }
}

// What kind of failure this is, for the exit code (`crate::error`).
impl crate::error::Kind for PlanError {
    fn kind(&self) -> crate::error::ErrorKind {
        match self {
            Self::Heuristic(e) => crate::error::Kind::kind(e),
            Self::Search(e) => crate::error::Kind::kind(e),
            Self::Unchecked { .. } => crate::error::ErrorKind::Failure,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::RiskMap;
    use crate::request::{Names, RawSearch, Threshold};

    fn map(rows: &[&[f64]]) -> RiskMap {
        let (w, h) = (rows[0].len(), rows.len());
        let cells: Vec<f64> = rows.iter().flat_map(|r| r.iter().copied()).collect();
        RiskMap::new(RiskGrid::new(w, h, cells, "test").unwrap(), Default::default(), 30.0, "test")
    }

    #[test]
    fn no_route_says_whether_any_threshold_would_help() {
        // A wall of blocked cells: no threshold helps.
        let walled = map(&[&[0.0, 1.0, 0.0], &[0.0, 1.0, 0.0]]);
        let req = PlanRequest::new(&walled, Cell::new(0, 0), Cell::new(2, 1)).unwrap();
        let mut p = Planner::new(SearchSettings::default()).unwrap();
        let planned = p.plan(&walled.grid, &req, false).unwrap();
        assert!(planned.route.is_none());
        assert_eq!(planned.none, Some(NoRoute::Walled));
        assert!(NoRoute::Walled.to_string().contains("at any threshold"));
        // Risky cells only: the safest routes (0.6 then 0.3, or 0.2, 0.5, 0.3) keep 0.28.
        let risky = map(&[&[0.0, 0.2, 0.5], &[0.0, 0.6, 0.3], &[0.0, 0.9, 0.0]]);
        let req = PlanRequest::new(&risky, Cell::new(0, 0), Cell::new(2, 2)).unwrap();
        let planned = p.plan(&risky.grid, &req, false).unwrap();
        let Some(NoRoute::TooRisky { safest, threshold }) = planned.none else { panic!("{:?}", planned.none) };
        assert!((safest - 0.28).abs() < 1e-12 && threshold.get() == 0.9, "{safest}");
        // And that threshold does find it.
        let mut p = Planner::new(SearchSettings::exact(Threshold::new(safest).unwrap())).unwrap();
        let found = p.plan(&risky.grid, &req, false).unwrap().route.expect("the safest route meets its own safety");
        assert!((found.safety() - safest).abs() < 1e-12);
    }

    #[test]
    fn every_option_reaches_the_search_and_routes_are_checked() {
        let m = map(&[&[0.0, 0.0, 0.0], &[0.0, 1.0, 0.0], &[0.0, 0.04, 0.0]]);
        let req = PlanRequest::new(&m, Cell::new(0, 0), Cell::new(2, 2)).unwrap();
        use crate::search::Algorithm;
        for (h, search) in
            [("exact", Algorithm::Asd), ("manhattan", Algorithm::Asd), ("manhattan", Algorithm::AsdPaper)]
        {
            let raw = RawSearch { heuristic: h.into(), search, ..RawSearch::default() };
            let mut p = Planner::new(SearchSettings::new(&raw, Names::Section("test")).unwrap()).unwrap();
            let r = p.plan(&m.grid, &req, true).unwrap().route.unwrap();
            assert_eq!(r.length(), 4, "{h} {search:?}");
            assert_eq!(r.cells().first(), Some(&Cell::new(0, 0)));
        }
        // At 0.99 only the risk-free way round is feasible; at 1.0 also.
        let mut p = Planner::new(SearchSettings::exact(Threshold::new(1.0).unwrap())).unwrap();
        let r = p.plan(&m.grid, &req, false).unwrap().route.unwrap();
        assert_eq!(r.safety(), 1.0);
        // Blocked goal: refused before any search.
        assert!(PlanRequest::new(&m, Cell::new(0, 0), Cell::new(1, 1)).is_err());
        assert!(PlanRequest::new(&m, Cell::new(0, 0), Cell::new(3, 0)).is_err());
    }
}
