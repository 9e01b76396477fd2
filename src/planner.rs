//! The one planning service: a map's grid, a heuristic (with its model
//! sessions), reused search buffers and validated [`SearchSettings`].
//! `plan`, `upload`, the daemon and `replay` all plan through it, and every
//! route it returns has passed the independent checker ([`crate::check`]).

use crate::check::check_route;
use crate::grid::{Cell, RiskGrid};
use crate::heuristic::{by_name, Heuristic, HeuristicError};
use crate::request::{PlanRequest, SearchSettings};
use crate::search::{guarantee, SearchError, SearchStats, Solver};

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

/// A route the independent checker accepted for the query it answers.
/// Only the [`Planner`] makes one.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedRoute {
    cells: Vec<Cell>,
    safety: f64,
}

impl CheckedRoute {
    /// The cells, start first.
    pub fn cells(&self) -> &[Cell] {
        &self.cells
    }

    /// Moves.
    pub fn length(&self) -> usize {
        self.cells.len() - 1
    }

    /// Product of (1 - r) over the entered cells.
    pub fn safety(&self) -> f64 {
        self.safety
    }
}

/// The answer to one query.
#[derive(Debug)]
pub struct Planned {
    /// The checked route, or `None` when no route is feasible.
    pub route: Option<CheckedRoute>,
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
        let heuristic = by_name(settings.heuristic())?;
        Ok(Planner { settings, solver: Solver::new(), heuristic })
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
        let opts = self.settings.options(record);
        let alg = self.settings.algorithm();
        let res = self.solver.solve(grid, grid.index(start), grid.index(goal), self.heuristic.as_mut(), alg, &opts)?;
        let route = match res.route {
            None => None,
            Some(r) => {
                let cells = r.to_cells(grid);
                let verdict = check_route(grid, &cells, start, goal, opts.threshold);
                if !verdict.ok() {
                    return Err(PlanError::Unchecked {
                        search: alg.name(),
                        heuristic: self.heuristic.name().into(),
                        why: verdict.explain(),
                    });
                }
                Some(CheckedRoute { cells, safety: verdict.safety })
            }
        };
        Ok(Planned { route, stats: res.stats, expansions: res.expansions })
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
    fn every_option_reaches_the_search_and_routes_are_checked() {
        let m = map(&[&[0.0, 0.0, 0.0], &[0.0, 1.0, 0.0], &[0.0, 0.04, 0.0]]);
        let req = PlanRequest::new(&m, Cell::new(0, 0), Cell::new(2, 2)).unwrap();
        for (h, search) in [("exact", "asd"), ("manhattan", "asd"), ("manhattan", "asd-paper")] {
            let raw = RawSearch { heuristic: h.into(), search: search.into(), ..RawSearch::default() };
            let mut p = Planner::new(SearchSettings::new(&raw, Names::Flags).unwrap()).unwrap();
            let r = p.plan(&m.grid, &req, true).unwrap().route.unwrap();
            assert_eq!(r.length(), 4, "{h} {search}");
            assert_eq!(r.cells().first(), Some(&Cell::new(0, 0)));
        }
        // At 0.99 only the risk-free way round is feasible; at 1.0 also.
        let mut p = Planner::new(SearchSettings::exact(Threshold::new(1.0, Names::Flags).unwrap())).unwrap();
        let r = p.plan(&m.grid, &req, false).unwrap().route.unwrap();
        assert_eq!(r.safety(), 1.0);
        // Blocked goal: refused before any search.
        assert!(PlanRequest::new(&m, Cell::new(0, 0), Cell::new(1, 1)).is_err());
        assert!(PlanRequest::new(&m, Cell::new(0, 0), Cell::new(3, 0)).is_err());
    }
}
