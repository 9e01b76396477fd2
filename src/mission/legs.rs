//! Straight legs: a grid route shortened by flying straight between cell
//! centres where that is as safe as the rules require.
//!
//! A 4-connected route flies a staircase. From each point the shortener
//! looks ahead along the route for the farthest cell it can fly to in a
//! straight line: every cell the leg touches ([`crate::grid::line`], with
//! the cross-track margin) must be on the map and free (not blocked, not
//! fenced: the grid has fenced cells blocked), and the safety of the whole
//! route flown so (the legs so far, this leg, then the rest of the grid
//! route) must stay at or above the threshold. A leg's safety counts every
//! cell it touches besides the one it starts from, so it is never less
//! conservative than the grid route it replaces. The result is checked
//! again by the independent checker ([`crate::check::check_legs`]).

pub use crate::grid::line::leg_risk;
use crate::grid::line::{leg_length, merge_collinear};
use crate::grid::{step_cost, Cell, RiskGrid};

/// How a route is flown.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Legs {
    /// The grid route's corners.
    Grid,
    /// Straight legs where they stay free and safe enough (fewer waypoints, shorter flight).
    #[default]
    Straight,
    /// The shortest flight: straight legs in any of 48 directions, found by an exact search held
    /// to the safety over every cell the legs touch; never longer than `straight`.
    Shortest,
}

impl Legs {
    /// Its command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Legs::Grid => "grid",
            Legs::Straight => "straight",
            Legs::Shortest => "shortest",
        }
    }
}

/// How far ahead along the route a leg may reach, in grid cells (keeps the
/// look-ahead linear on very long routes).
pub const MAX_LOOKAHEAD: usize = 1024;

/// The cross-track margin a mission's legs are checked with, in cells: the
/// acceptance radius the missions use (a quarter of a cell, at most 2 m),
/// since that is how far the vehicle is allowed to be off its track. The
/// mission gate and replay trace legs with it.
pub fn margin_cells(cell_size_m: f64) -> f64 {
    if cell_size_m > 0.0 && cell_size_m.is_finite() {
        (2.0 / cell_size_m).min(0.25)
    } else {
        0.25
    }
}

/// The margin the planner keeps, in cells: [`margin_cells`] and 5 cm more,
/// so that a leg it accepts still passes the gate's trace once its end
/// points are rounded to the 1e-7 degrees (about 1 cm) of a mission item.
pub fn planning_margin_cells(cell_size_m: f64) -> f64 {
    let extra = if cell_size_m > 0.0 && cell_size_m.is_finite() { 0.05 / cell_size_m } else { 0.0 };
    (margin_cells(cell_size_m) + extra).min(crate::grid::line::MAX_MARGIN)
}

/// The leg end points (start first, goal last) that fly `route` (a checked
/// 4-connected route) in straight legs within `threshold`.
pub fn straighten(grid: &RiskGrid, route: &[Cell], threshold: f64, margin: f64) -> Vec<Cell> {
    let n = route.len();
    if n < 3 {
        return route.to_vec();
    }
    // Keep a hair of the budget back so that the checker's own sums, in
    // another order, agree; the grid's own steps are always allowed.
    let budget = -threshold.ln() * (1.0 - 1e-9) - 1e-12;
    let enter = |k: usize| step_cost(grid.risk(grid.index(route[k])));
    // rest[k]: the risk of the grid route after cell k.
    let mut rest = vec![0.0; n];
    for k in (0..n - 1).rev() {
        rest[k] = rest[k + 1] + enter(k + 1);
    }
    let mut points = vec![route[0]];
    let (mut i, mut spent) = (0usize, 0.0f64);
    while i + 1 < n {
        let (mut best, mut best_risk) = (i + 1, enter(i + 1));
        for j in i + 2..n.min(i + 1 + MAX_LOOKAHEAD) {
            let Some(r) = leg_risk(grid, route[i], route[j], margin) else { break };
            if spent + r + rest[j] <= budget {
                (best, best_risk) = (j, r);
            }
        }
        points.push(route[best]);
        spent += best_risk;
        i = best;
    }
    // Points on one straight line between their neighbours say nothing.
    merge_collinear(&points, |a, p| leg_risk(grid, a, p, margin).is_some())
}

/// The length flown along `points`, in cells.
pub fn flown_length(points: &[Cell]) -> f64 {
    // A fold from +0: an empty `sum()` of floats is -0, which prints as "-0 m".
    points.windows(2).map(|p| leg_length(p[0], p[1])).fold(0.0, |a, b| a + b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::check::{check_legs, check_route};
    use crate::heuristic::ExactDistance;
    use crate::search::{Algorithm, SearchOptions, Solver, Threshold};
    use proptest::prelude::*;

    #[test]
    fn a_staircase_on_an_open_map_becomes_one_leg() {
        let g = RiskGrid::new(6, 6, vec![0.0; 36], "t").unwrap();
        let route: Vec<Cell> =
            (0..5).flat_map(|k| [Cell::new(k, k), Cell::new(k + 1, k)]).chain([Cell::new(5, 5)]).collect();
        assert!(check_route(&g, &route, route[0], Cell::new(5, 5), 0.9).ok());
        let p = straighten(&g, &route, 0.9, 0.1);
        assert_eq!(p, vec![Cell::new(0, 0), Cell::new(5, 5)]);
        assert!((flown_length(&p) - 50f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn a_leg_never_cuts_a_blocked_corner() {
        // Blocked (1, 0): the diagonal (0, 1) -> (2, 0)... touches it; the route goes round.
        let mut r = vec![0.0; 9];
        r[1] = 1.0;
        let g = RiskGrid::new(3, 3, r, "t").unwrap();
        let route = [Cell::new(0, 0), Cell::new(0, 1), Cell::new(1, 1), Cell::new(2, 1), Cell::new(2, 0)];
        let p = straighten(&g, &route, 0.9, 0.0);
        assert!(check_legs(&g, &p, route[0], route[4], 0.9, 0.0).ok(), "{p:?}");
        assert!(p.len() >= 3);
    }

    fn arb_map() -> impl Strategy<Value = (usize, Vec<f64>, f64, u64)> {
        (6usize..18).prop_flat_map(|n| {
            let cell = prop_oneof![4 => 0.0f64..0.02, 1 => Just(1.0), 1 => 0.02f64..0.08];
            (Just(n), proptest::collection::vec(cell, n * n), 0.75f64..0.98, any::<u64>())
        })
    }

    /// The map drawn, its task (start and goal freed) and the exact
    /// search's optimal route, if any.
    fn planned(n: usize, mut risk: Vec<f64>, threshold: f64, seed: u64) -> (RiskGrid, usize, usize, Option<Vec<Cell>>) {
        let (s, t) = ((seed as usize) % (n * n), (seed as usize / 7) % (n * n));
        risk[s] = 0.0;
        risk[t] = 0.0;
        let g = RiskGrid::new(n, n, risk, "t").unwrap();
        let opts = SearchOptions { threshold: Threshold::new(threshold).unwrap(), ..SearchOptions::default() };
        let res = Solver::new().solve(&g, s, t, &mut ExactDistance::default(), Algorithm::Asd, &opts).unwrap();
        let cells = res.route.map(|r| r.to_cells(&g));
        (g, s, t, cells)
    }

    /// What the mission gate's trace (supercover, no margin) finds wrong with
    /// a PX4 mission through `points` at `cell_m` metres a cell.
    fn gate_violations(g: &RiskGrid, points: &[Cell], cell_m: f64, threshold: f64) -> Vec<String> {
        let georef = crate::grid::GeoRef { origin: crate::grid::LatLon { lat: 47.0, lon: 8.0 }, cell_size_m: cell_m };
        let map = crate::grid::RiskMap::new(g.clone(), georef, 30.0, "t");
        let opts = crate::mission::MissionOptions {
            altitude_m: 30.0,
            end: crate::mission::EndAction::None,
            speed_mps: None,
            flavour: crate::mission::Flavour::Px4,
            home: None,
        };
        match crate::mission::route_to_mission(points, &map.georef, &opts) {
            Ok(m) => crate::mission::trace_mission(&m, crate::mission::Flavour::Px4, &map, threshold)
                .violations
                .iter()
                .map(|v| format!("{v:?}"))
                .collect(),
            Err(_) => Vec::new(),
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        /// The shortest flight is never longer than the straight legs, and
        /// its legs pass the independent checker and the gate's trace.
        #[test]
        fn the_shortest_flight_passes_the_checker_and_beats_straight_legs((n, risk, threshold, seed) in arb_map(), cell_m in prop_oneof![Just(1.0f64), Just(10.0), Just(200.0)]) {
            use crate::search::flight::{shortest_flight, FlightOptions, NoFlight};
            let margin = planning_margin_cells(cell_m);
            let (g, s, t, route) = planned(n, risk, threshold, seed);
            if let Some(cells) = route {
                let straight = flown_length(&straighten(&g, &cells, threshold, margin));
                let fo = FlightOptions { threshold: Threshold::new(threshold).unwrap(), margin, reach: 4, upper: straight, max_labels: 1_000_000 };
                match shortest_flight(&g, s, t, &fo) {
                    Ok(f) => {
                        prop_assert!(f.length < straight && (flown_length(&f.points) - f.length).abs() < 1e-9);
                        let v = check_legs(&g, &f.points, g.cell(s), g.cell(t), threshold, margin);
                        prop_assert!(v.ok(), "{:?} for {:?}", v.violations, f.points);
                        let trace = gate_violations(&g, &f.points, cell_m, threshold);
                        prop_assert!(trace.is_empty(), "{:?}", trace);
                    }
                    Err(NoFlight::NoneShorter) => {}
                    Err(e) => prop_assert!(false, "{:?}", e),
                }
            }
        }

        /// Straight legs are never less safe than the threshold: on random
        /// maps, every shortened route passes the independent checker and
        /// the mission gate's own trace, and is never longer than the grid route.
        #[test]
        fn straight_legs_pass_the_independent_checker((n, risk, threshold, seed) in arb_map(), cell_m in prop_oneof![Just(1.0f64), Just(5.0), Just(10.0), Just(25.0), Just(200.0)]) {
            let margin = planning_margin_cells(cell_m);
            let (g, s, t, route) = planned(n, risk, threshold, seed);
            if let Some(cells) = route {
                let p = straighten(&g, &cells, threshold, margin);
                let v = check_legs(&g, &p, g.cell(s), g.cell(t), threshold, margin);
                prop_assert!(v.ok(), "{:?} for {:?}", v.violations, p);
                prop_assert!(flown_length(&p) <= (cells.len() - 1) as f64 + 1e-9);
                let trace = gate_violations(&g, &p, cell_m, threshold);
                prop_assert!(trace.is_empty(), "{:?}", trace);
            }
        }
    }
}
