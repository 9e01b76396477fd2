//! Property tests: every exact search mode returns the oracle's optimal
//! length on seeded random maps up to 12 x 12 under several recipes, and
//! every route it returns passes the independent checker; the FOCAL list
//! with bound w returns routes at most w times the oracle's length, with
//! any tie-break order.

use crate::util::oracle::optimal_length;
use proptest::prelude::*;
use riskplan::check::check_route;
use riskplan::grid::RiskGrid;
use riskplan::heuristic::lagrange::Lagrange;
use riskplan::heuristic::{DistanceTable, ExactDistance, Heuristic, HeuristicError, LabelRef, Properties, Query};
use riskplan::search::{by_name, solve, Algorithm, RiskTable, SearchOptions, Threshold};

/// How the cells of a test map are drawn.
#[derive(Debug, Clone, Copy)]
enum Recipe {
    /// The paper's thirds: safe, low risk U(0, low_max), blocked.
    Thirds(f64),
    /// Few blocked cells, risk U(0, 0.1) elsewhere: the constraint binds often.
    Continuous,
    /// A few discrete risk levels, so many labels tie.
    Levels,
    /// Wide risks U(0, 0.3): single cells can break the budget alone.
    Wide,
}

fn make_grid(w: usize, h: usize, recipe: Recipe, draws: &[(u8, f64)]) -> RiskGrid {
    let risk = draws[..w * h]
        .iter()
        .map(|&(k, u)| match recipe {
            Recipe::Thirds(m) => [0.0, u * m, 1.0][k as usize % 3],
            Recipe::Continuous => {
                if k % 10 == 0 {
                    1.0
                } else {
                    u * 0.1
                }
            }
            Recipe::Levels => [0.0, 0.0, 0.02, 0.03, 0.05, 1.0][k as usize % 6],
            Recipe::Wide => {
                if k % 4 == 0 {
                    0.0
                } else {
                    u * 0.3
                }
            }
        })
        .collect();
    RiskGrid::new(w, h, risk, "proptest").unwrap()
}

fn recipe() -> impl Strategy<Value = Recipe> {
    prop_oneof![
        Just(Recipe::Thirds(0.01)),
        Just(Recipe::Thirds(0.05)),
        Just(Recipe::Thirds(0.1)),
        Just(Recipe::Continuous),
        Just(Recipe::Levels),
        Just(Recipe::Wide),
    ]
}

/// The first free cell at or after `i` (wrapping), if any.
fn free_from(g: &RiskGrid, i: usize, not: Option<usize>) -> Option<usize> {
    (0..g.len()).map(|k| (i + k) % g.len()).find(|&c| !g.is_blocked(c) && Some(c) != not)
}

/// A drawn task's free start and a different free goal, if the grid has two.
fn endpoints(grid: &RiskGrid, si: usize, gi: usize) -> Option<(usize, usize)> {
    let start = free_from(grid, si % grid.len(), None)?;
    Some((start, free_from(grid, gi % grid.len(), Some(start))?))
}

fn exact_modes() -> Vec<(&'static str, SearchOptions)> {
    let d = SearchOptions::default();
    vec![
        ("exact", d),
        ("exact", SearchOptions { shortcut: false, ..d }),
        ("exact", SearchOptions { risk_bound: false, shortcut: false, ..d }),
        ("manhattan", d),
        ("manhattan", SearchOptions { risk_bound: false, ..d }),
        ("lagrange", d),
        ("lagrange", SearchOptions { shortcut: false, risk_bound: false, ..d }),
        ("lagrange-learned", d),
        ("lagrange-learned", SearchOptions { shortcut: false, risk_bound: false, ..d }),
    ]
}

/// Solves one query with `heur` and holds the answer to the oracle's
/// `expected` optimum: the same length and a route the checker passes, or
/// no route when none exists.
fn agrees_with_oracle(
    grid: &RiskGrid,
    (start, goal): (usize, usize),
    expected: Option<usize>,
    heur: &mut dyn Heuristic,
    opts: &SearchOptions,
    name: &str,
) -> Result<(), TestCaseError> {
    let res = solve(grid, start, goal, heur, Algorithm::Asd, opts).unwrap();
    match (&res.route, expected) {
        (None, None) => {}
        (Some(route), Some(len)) => {
            prop_assert_eq!(route.length(), len, "{} {:?}", name, opts);
            let cells = route.to_cells(grid);
            let v = check_route(grid, &cells, grid.cell(start), grid.cell(goal), opts.threshold.get());
            prop_assert!(v.ok(), "{} {:?}: {:?}", name, opts, v.violations);
        }
        (got, want) => prop_assert!(false, "{} {:?}: got {:?}, oracle says {:?}", name, opts, got, want),
    }
    Ok(())
}

/// The exact distance with an arbitrary (seeded, adversarial) FOCAL order,
/// standing in for a learned one.
struct ScrambledFocal {
    exact: ExactDistance,
    seed: u64,
    /// After this many expansions the order changes (as `focal`'s does
    /// when its model runs), so the search must reorder its open list.
    retie_at: Option<u64>,
}

impl Heuristic for ScrambledFocal {
    fn name(&self) -> &str {
        "scrambled"
    }
    fn properties(&self) -> Properties {
        self.exact.properties()
    }
    fn prepare(&mut self, q: &Query) -> Result<(), HeuristicError> {
        self.exact.prepare(q)
    }
    fn estimate(&mut self, q: &Query, labels: &[LabelRef], out: &mut Vec<f64>) -> Result<(), HeuristicError> {
        self.exact.estimate(q, labels, out)
    }
    fn retie_after(&self, _q: &Query) -> Option<u64> {
        self.retie_at
    }
    fn retie(&mut self, _q: &Query) -> Result<(), HeuristicError> {
        self.seed = self.seed.rotate_left(17) ^ 0x5555;
        Ok(())
    }
    fn tiebreak(&self, cell: usize) -> f64 {
        let x = (cell as u64 ^ self.seed).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        (x >> 11) as f64
    }
    fn distance_table(&mut self) -> Option<&mut DistanceTable> {
        self.exact.distance_table()
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 600, ..ProptestConfig::default() })]

    #[test]
    fn focal_routes_stay_within_w_of_the_oracle(
        w in 1usize..=12,
        h in 1usize..=12,
        recipe in recipe(),
        bound in prop_oneof![Just(1.0), Just(1.2), Just(1.5), Just(3.0)],
        seed in any::<u64>(),
        retie_at in prop::option::of(1u64..40),
        draws in prop::collection::vec((any::<u8>(), 0.0f64..1.0), 144),
        si in 0usize..144,
        gi in 0usize..144,
    ) {
        let grid = make_grid(w, h, recipe, &draws);
        let ends = endpoints(&grid, si, gi);
        prop_assume!(ends.is_some());
        let (start, goal) = ends.unwrap();
        let expected = optimal_length(&grid, start, goal, 0.9);
        let mut heur = ScrambledFocal { exact: ExactDistance::default(), seed, retie_at };
        for shortcut in [true, false] {
            let opts = SearchOptions { focal_w: bound, shortcut, ..SearchOptions::default() };
            let res = solve(&grid, start, goal, &mut heur, Algorithm::Asd, &opts).unwrap();
            match (&res.route, expected) {
                (None, None) => {}
                (Some(route), Some(len)) => {
                    prop_assert!(route.length() as f64 <= bound * len as f64 + 1e-9,
                        "w {}: length {} vs optimal {}", bound, route.length(), len);
                    if bound == 1.0 {
                        prop_assert_eq!(route.length(), len);
                    }
                    let cells = route.to_cells(&grid);
                    prop_assert!(check_route(&grid, &cells, grid.cell(start), grid.cell(goal), 0.9).ok());
                }
                (got, want) => prop_assert!(false, "w {}: got {:?}, oracle says {:?}", bound, got, want),
            }
        }
    }

    #[test]
    fn exact_modes_match_the_oracle(
        w in 1usize..=12,
        h in 1usize..=12,
        recipe in recipe(),
        threshold in prop_oneof![Just(0.9), Just(0.8), Just(0.95)],
        draws in prop::collection::vec((any::<u8>(), 0.0f64..1.0), 144),
        si in 0usize..144,
        gi in 0usize..144,
    ) {
        let grid = make_grid(w, h, recipe, &draws);
        let ends = endpoints(&grid, si, gi);
        prop_assume!(ends.is_some());
        let (start, goal) = ends.unwrap();
        let expected = optimal_length(&grid, start, goal, threshold);
        for (name, opts) in exact_modes() {
            let opts = SearchOptions { threshold: Threshold::new(threshold).unwrap(), ..opts };
            let mut heur: Box<dyn Heuristic> = by_name(name).unwrap();
            agrees_with_oracle(&grid, (start, goal), expected, heur.as_mut(), &opts, name)?;
        }
    }

    #[test]
    fn paper_search_finds_valid_routes_when_rounding_cannot_matter(
        w in 2usize..=12,
        h in 2usize..=12,
        draws in prop::collection::vec((any::<u8>(), 0.0f64..1.0), 144),
    ) {
        // Only risks 0 and 1: safety stays exactly 1, so rounding and the
        // strict threshold change nothing. The authors' dominance test still
        // refuses a label with equal safety and lower f (a cell's first label
        // wins), so routes may be longer than optimal, never shorter, and
        // always valid; a route exists exactly when the oracle finds one.
        let risk: Vec<f64> = draws[..w * h].iter().map(|&(k, _)| if k % 3 == 0 { 1.0 } else { 0.0 }).collect();
        let grid = RiskGrid::new(w, h, risk, "p").unwrap();
        let start = free_from(&grid, 0, None);
        prop_assume!(start.is_some());
        let goal = free_from(&grid, grid.len() - 1, start);
        prop_assume!(goal.is_some());
        let (start, goal) = (start.unwrap(), goal.unwrap());
        let mut heur = by_name("manhattan").unwrap();
        let res = solve(&grid, start, goal, heur.as_mut(), Algorithm::AsdPaper, &SearchOptions::default()).unwrap();
        match (res.route, optimal_length(&grid, start, goal, 0.9)) {
            (None, None) => {}
            (Some(route), Some(best)) => {
                prop_assert!(route.length() >= best);
                let cells = route.to_cells(&grid);
                prop_assert!(check_route(&grid, &cells, grid.cell(start), grid.cell(goal), 0.9).ok());
            }
            (got, want) => prop_assert!(false, "paper search {:?}, oracle {:?}", got, want),
        }
    }
}

#[test]
fn a_focal_bound_below_one_is_refused() {
    let grid = RiskGrid::new(2, 1, vec![0.0, 0.0], "t").unwrap();
    let mut heur = by_name("exact").unwrap();
    let opts = SearchOptions { focal_w: 0.5, ..SearchOptions::default() };
    let err = solve(&grid, 0, 1, heur.as_mut(), Algorithm::Asd, &opts).unwrap_err();
    assert!(err.to_string().contains("FOCAL bound w = 0.5"), "{err}");
}

#[test]
fn the_papers_two_by_two_example() {
    // Fig. 2: risk (0, 0) = 0.1, (0, 1) = (1, 1) = 0.05, from (1, 0) to (0, 1).
    // Via (0, 0): safety 0.9 * 0.95 = 0.855 < 0.9, invalid. Via (1, 1): 0.95 * 0.95 = 0.9025.
    let grid = RiskGrid::new(2, 2, vec![0.1, 0.0, 0.05, 0.05], "fig2").unwrap();
    let (start, goal) = (grid.index(riskplan::grid::Cell::new(1, 0)), grid.index(riskplan::grid::Cell::new(0, 1)));
    for alg in [Algorithm::Asd, Algorithm::AsdPaper] {
        let mut h = by_name("manhattan").unwrap();
        let res = solve(&grid, start, goal, h.as_mut(), alg, &SearchOptions::default()).unwrap();
        let route = res.route.expect("feasible");
        assert_eq!(route.cells, vec![1, 3, 2], "{alg:?}");
        assert!((route.safety - 0.9025).abs() < 1e-12);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// One solver and one heuristic reused over a sequence of maps of
    /// different sizes and queries: the lazy, stamped set-up must give the
    /// oracle's answer every time (nothing leaks from one query to the next).
    #[test]
    fn a_reused_solver_matches_the_oracle_query_after_query(
        maps in prop::collection::vec((1usize..=12, 1usize..=12, recipe(),
            prop::collection::vec((any::<u8>(), 0.0f64..1.0), 144), 0usize..144, 0usize..144), 1..6),
    ) {
        let mut solver = riskplan::search::Solver::new();
        let mut heur = ExactDistance::default();
        for (w, h, recipe, draws, si, gi) in maps {
            let grid = make_grid(w, h, recipe, &draws);
            let Some((start, goal)) = endpoints(&grid, si, gi) else { continue };
            let expected = optimal_length(&grid, start, goal, 0.9);
            for shortcut in [true, false] {
                let opts = SearchOptions { shortcut, ..SearchOptions::default() };
                let res = solver.solve(&grid, start, goal, &mut heur, Algorithm::Asd, &opts).unwrap();
                prop_assert_eq!(res.route.map(|r| r.length()), expected);
            }
        }
    }

    /// The lazy tables answer as the full ones: distances in any order equal
    /// those of the whole BFS, and the lazy risk bound decides every limit
    /// as the whole Dijkstra does.
    #[test]
    fn lazy_set_up_equals_the_full_one(
        w in 1usize..=12,
        h in 1usize..=12,
        recipe in recipe(),
        draws in prop::collection::vec((any::<u8>(), 0.0f64..1.0), 144),
        order in prop::collection::vec(0usize..144, 1..40),
        gi in 0usize..144,
    ) {
        let grid = make_grid(w, h, recipe, &draws);
        let goal = gi % grid.len();
        prop_assume!(!grid.is_blocked(goal));
        let q = Query { grid: &grid, start: goal, goal, budget: f64::INFINITY, upper: f64::INFINITY, upper_risk: f64::INFINITY };
        let (mut lazy, mut full) = (DistanceTable::default(), DistanceTable::default());
        lazy.start(&q);
        full.start(&q);
        full.finish(&grid);
        for &v in &order {
            let v = v % grid.len();
            prop_assert_eq!(lazy.distance(&grid, v), full.distance(&grid, v), "cell {}", v);
        }
        let budget = -(0.9f64).ln();
        let (mut lazy, mut full) = (RiskTable::default(), RiskTable::default());
        lazy.start(&grid, goal, budget);
        full.start(&grid, goal, budget);
        let all: Vec<f64> = (0..grid.len()).map(|v| full.min_risk(&grid, v)).collect();
        for (k, &v) in order.iter().enumerate() {
            let v = v % grid.len();
            let limit = budget * (k % 5) as f64 / 4.0;
            prop_assert_eq!(lazy.exceeds(&grid, v, limit), all[v] > limit, "cell {} limit {}", v, limit);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    /// The tuned Lagrangian bound (what `exact` uses on long binding
    /// queries), made to tune on every query of a small map, against the
    /// label-setting oracle: the same optimal length, a route the checker
    /// passes, and the same verdict when none exists.
    #[test]
    fn the_tuned_bound_matches_the_oracle_on_every_query(
        w in 1usize..=12,
        h in 1usize..=12,
        recipe in recipe(),
        threshold in prop_oneof![Just(0.9), Just(0.8), Just(0.95)],
        draws in prop::collection::vec((any::<u8>(), 0.0f64..1.0), 144),
        si in 0usize..144,
        gi in 0usize..144,
    ) {
        let grid = make_grid(w, h, recipe, &draws);
        let ends = endpoints(&grid, si, gi);
        prop_assume!(ends.is_some());
        let (start, goal) = ends.unwrap();
        let expected = optimal_length(&grid, start, goal, threshold);
        let opts = SearchOptions { threshold: Threshold::new(threshold).unwrap(), ..SearchOptions::default() };
        for o in [opts, SearchOptions { shortcut: false, ..opts }] {
            agrees_with_oracle(&grid, (start, goal), expected, &mut Lagrange::tuned_from(0), &o, "tuned")?;
        }
    }
}

/// On long binding queries of a low-risk map (the regime `exact` tunes
/// in), the tuned bound returns routes as long as the plain exact
/// distance's (itself held to the oracle above), passes the checker, and
/// expands fewer labels in all.
#[test]
fn the_tuned_bound_keeps_long_routes_optimal_with_fewer_labels() {
    use riskplan::mapgen::{random_map, RandomParams};
    let (mut tuned_labels, mut plain_labels, mut binding) = (0u64, 0u64, 0);
    for seed in 0..6u64 {
        let grid = random_map(&RandomParams { size: 96, low_max: 0.004, ..RandomParams::default() }, seed);
        let free: Vec<usize> = (0..grid.len()).filter(|&c| !grid.is_blocked(c)).collect();
        for k in 0..8usize {
            let (start, goal) =
                (free[(k * 131 + seed as usize * 17) % free.len()], free[free.len() - 1 - (k * 97) % free.len()]);
            let opts = SearchOptions::default();
            let plain = solve(&grid, start, goal, &mut ExactDistance::default(), Algorithm::Asd, &opts).unwrap();
            let mut heur = Lagrange::tuned_from(60);
            let tuned = solve(&grid, start, goal, &mut heur, Algorithm::Asd, &opts).unwrap();
            assert_eq!(
                tuned.route.as_ref().map(|r| r.length()),
                plain.route.as_ref().map(|r| r.length()),
                "seed {seed} task {k}"
            );
            if let Some(route) = &tuned.route {
                assert!(check_route(&grid, &route.to_cells(&grid), grid.cell(start), grid.cell(goal), 0.9).ok());
            }
            if heur.tried() > 0 {
                binding += 1;
                tuned_labels += tuned.stats.nodes_explored;
                plain_labels += plain.stats.nodes_explored;
            }
        }
    }
    assert!(binding >= 5, "only {binding} queries tuned: the test maps no longer bind");
    assert!(tuned_labels < plain_labels, "tuned {tuned_labels} labels, plain {plain_labels}");
}
