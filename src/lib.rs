//! riskplan: risk-constrained shortest-path planning for drones.
//!
//! A risk map is a grid of cells with risk in [0, 1]; a route is feasible
//! when the product of `1 - r` over the cells it enters is at least the
//! safety threshold (0.9 by default). [`search`] finds the shortest feasible
//! route with ASD A* (Xiang & Chen), guided by a [`heuristic`]; [`check`]
//! verifies any route independently of the search that found it.

// The planner core (no tokio, no MAVLink), re-exported so that `riskplan::grid` and
// `crate::grid` name the same module on both sides of the crate boundary.
pub use riskplan_core::{
    bounded, check, dataset, error, grid, heuristic, mapgen, radix_heap, render, rng, search, strict_json,
};

pub mod cli;
pub mod daemon;
pub mod delivery;
pub mod eval;
pub mod link;
pub mod mission;
pub mod planner;
pub mod replay;
pub mod request;
