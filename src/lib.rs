//! riskplan: risk-constrained shortest-path planning for drones.
//!
//! A risk map is a grid of cells with risk in [0, 1]; a route is feasible
//! when the product of `1 - r` over the cells it enters is at least the
//! safety threshold (0.9 by default). [`search`] finds the shortest feasible
//! route with ASD A* (Xiang & Chen), guided by a [`heuristic`]; [`check`]
//! verifies any route independently of the search that found it.

pub mod bounded;
pub mod check;
pub mod cli;
pub mod daemon;
pub mod dataset;
pub mod delivery;
pub mod error;
pub mod eval;
pub mod grid;
pub mod heuristic;
pub mod link;
pub mod mapgen;
pub mod mission;
pub mod planner;
pub mod render;
pub mod replay;
pub mod request;
pub mod rng;
pub mod search;
pub mod strict_json;
