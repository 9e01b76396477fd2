//! Every heuristic by its command-line name: the one registry the planner,
//! `eval` and the request validation share. It lives above the heuristics
//! because one of them, `riskmap2-oracle`, runs a search of its own.

use crate::heuristic;

/// Names accepted by [`by_name`].
pub const HEURISTIC_NAMES: &[&str] = &[
    "exact",
    "manhattan",
    "riskmap2",
    "riskmap2-argmax",
    "state",
    "focal",
    "lagrange",
    "lagrange-learned",
    "riskmap2-oracle",
];

/// Builds a heuristic from its command-line name.
pub fn by_name(name: &str) -> Result<Box<dyn heuristic::Heuristic>, heuristic::HeuristicError> {
    match name {
        "exact" => Ok(Box::new(heuristic::ExactDistance::default())),
        "manhattan" => Ok(Box::new(heuristic::Manhattan::default())),
        "riskmap2" => Ok(Box::new(heuristic::learned::Riskmap2::default())),
        "riskmap2-argmax" => {
            Ok(Box::new(heuristic::learned::Riskmap2::with_decode(heuristic::learned::Decode::Argmax)))
        }
        "state" => Ok(Box::new(heuristic::learned::State::default())),
        "focal" => Ok(Box::new(heuristic::learned::Focal::default())),
        "lagrange" => Ok(Box::new(heuristic::lagrange::Lagrange::default())),
        "lagrange-learned" => Ok(Box::new(heuristic::lagrange::Lagrange::learned())),
        "riskmap2-oracle" => Ok(Box::new(super::oracle::Riskmap2Oracle::default())),
        _ => Err(heuristic::HeuristicError::Unknown { name: name.into(), available: HEURISTIC_NAMES.join(", ") }),
    }
}
