//! riskplan-core: the planner of riskplan, usable as a library. Risk grids
//! and their geo-referencing ([`grid`]), ASD A* ([`search`]) with its
//! heuristics ([`heuristic`]: Manhattan, the exact risk-free distance, the
//! Lagrangian bounds and the paper's learned models through ONNX Runtime),
//! the independent route checker ([`check`]), the paper's map generators
//! ([`mapgen`]), training data ([`dataset`]) and pictures ([`render`]).
//! Nothing here speaks MAVLink or needs tokio: that side is the `riskplan`
//! crate on top, and the compiler keeps the arrows pointing down.
//!
//! A risk map is a grid; a cell's risk `r` is in [0, 1] (1 is blocked);
//! moves are 4-connected with unit cost; a route is feasible when the
//! product of `1 - r` over the cells it enters is at least the threshold.
//!
//! # The shortest feasible route
//!
//! A wall of risky cells across the middle row: going through costs
//! safety, going round costs moves.
//!
//! ```
//! use riskplan_core::grid::{Cell, RiskGrid};
//! use riskplan_core::heuristic::ExactDistance;
//! use riskplan_core::search::{Algorithm, SearchOptions, Solver, Threshold};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! // 5 x 3 cells, row by row; the middle row is risky except at its right end.
//! let risk = vec![
//!     0.0, 0.0, 0.0, 0.0, 0.0, //
//!     0.2, 0.2, 0.2, 0.2, 0.0, //
//!     0.0, 0.0, 0.0, 0.0, 0.0, //
//! ];
//! let grid = RiskGrid::new(5, 3, risk, "example")?;
//! let (start, goal) = (grid.index(Cell::new(0, 0)), grid.index(Cell::new(0, 2)));
//!
//! // Demanding 90% safety rules out the short way through a 0.2 cell.
//! let opts = SearchOptions { threshold: Threshold::new(0.9)?, ..SearchOptions::default() };
//! let mut solver = Solver::new();
//! let found = solver.solve(&grid, start, goal, &mut ExactDistance::default(), Algorithm::Asd, &opts)?;
//! let route = found.route.expect("a feasible route exists");
//! assert_eq!(route.length(), 10); // round the wall's open end
//! assert_eq!(route.safety, 1.0);
//!
//! // At 75% the two-move route through the wall is allowed and shortest.
//! let opts = SearchOptions { threshold: Threshold::new(0.75)?, ..opts };
//! let found = solver.solve(&grid, start, goal, &mut ExactDistance::default(), Algorithm::Asd, &opts)?;
//! assert_eq!(found.route.unwrap().length(), 2);
//! # Ok(())
//! # }
//! ```
//!
//! # Checking a route independently
//!
//! The checker knows nothing of the search: it walks the cells and
//! multiplies.
//!
//! ```
//! use riskplan_core::check::check_route;
//! use riskplan_core::grid::{Cell, RiskGrid};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let grid = RiskGrid::new(3, 1, vec![0.0, 0.5, 0.0], "example")?;
//! let route = [Cell::new(0, 0), Cell::new(1, 0), Cell::new(2, 0)];
//! let verdict = check_route(&grid, &route, route[0], route[2], 0.9);
//! assert!(!verdict.ok());
//! assert_eq!(verdict.safety, 0.5);
//! println!("{}", verdict.explain()); // the route's safety 0.500000 is below the threshold 0.9
//! # Ok(())
//! # }
//! ```
//!
//! # The paper's maps and Manhattan against the exact heuristic
//!
//! ```
//! use riskplan_core::heuristic::{ExactDistance, Manhattan};
//! use riskplan_core::mapgen::{random_map, RandomParams};
//! use riskplan_core::search::{Algorithm, SearchOptions, Solver};
//!
//! let grid = random_map(&RandomParams { size: 16, ..RandomParams::default() }, 7);
//! let free: Vec<usize> = (0..grid.len()).filter(|&i| !grid.is_blocked(i)).collect();
//! let (start, goal) = (free[0], free[free.len() - 1]);
//! let opts = SearchOptions::default(); // threshold 0.9, exact search
//! let mut solver = Solver::new();
//! let a = solver.solve(&grid, start, goal, &mut Manhattan::default(), Algorithm::Asd, &opts).unwrap();
//! let b = solver.solve(&grid, start, goal, &mut ExactDistance::default(), Algorithm::Asd, &opts).unwrap();
//! // Both are exact: the same length, or both find that none exists.
//! assert_eq!(a.route.map(|r| r.length()), b.route.map(|r| r.length()));
//! // The better heuristic expands no more labels.
//! assert!(b.stats.nodes_explored <= a.stats.nodes_explored);
//! ```

pub mod bounded;
pub mod check;
pub mod dataset;
pub mod error;
pub mod grid;
pub mod heuristic;
pub mod mapgen;
pub mod radix_heap;
pub mod render;
pub mod rng;
pub mod search;
pub mod strict_json;
