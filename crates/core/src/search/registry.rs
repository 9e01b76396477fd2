//! Every heuristic by its command-line name: the one registry the planner,
//! `eval` and the request validation share. It lives above the heuristics
//! because one of them, `riskmap2-oracle`, runs a search of its own.

use crate::heuristic;
use crate::heuristic::onnx::RuntimeSettings;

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

/// Builds a heuristic from its command-line name; learned ones find their
/// models and runtime by the default order ([`heuristic::onnx`]).
pub fn by_name(name: &str) -> Result<Box<dyn heuristic::Heuristic>, heuristic::HeuristicError> {
    by_name_with(name, &RuntimeSettings::default())
}

/// Builds a heuristic from its command-line name; learned ones find their
/// models and runtime by `runtime`.
pub fn by_name_with(
    name: &str,
    runtime: &RuntimeSettings,
) -> Result<Box<dyn heuristic::Heuristic>, heuristic::HeuristicError> {
    use heuristic::learned::{Decode, Focal, Riskmap2, State};
    let rt = || runtime.clone();
    match name {
        "exact" => Ok(Box::new(heuristic::lagrange::Lagrange::tuned())),
        "manhattan" => Ok(Box::new(heuristic::Manhattan::default())),
        "riskmap2" => Ok(Box::new(Riskmap2::new(rt(), Decode::Expected))),
        "riskmap2-argmax" => Ok(Box::new(Riskmap2::new(rt(), Decode::Argmax))),
        "state" => Ok(Box::new(State::new(rt()))),
        "focal" => Ok(Box::new(Focal::new(rt()))),
        "lagrange" => Ok(Box::new(heuristic::lagrange::Lagrange::default())),
        "lagrange-learned" => Ok(Box::new(heuristic::lagrange::Lagrange::learned(rt()))),
        "riskmap2-oracle" => Ok(Box::new(super::oracle::Riskmap2Oracle::default())),
        _ => Err(heuristic::HeuristicError::Unknown { name: name.into(), available: HEURISTIC_NAMES.join(", ") }),
    }
}
