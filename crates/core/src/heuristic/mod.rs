//! Heuristics for ASD A*: estimates of the remaining route length.
//!
//! A heuristic is prepared once per query (start, goal) and then asked for
//! estimates of whole batches of labels, so that a learned model can score
//! all successors of an expansion in one call. Cell-only heuristics ignore
//! the label's `g` and safety; label-aware ones use them. Each heuristic
//! states whether it is admissible and consistent: the search relies on
//! that for its optimality guarantee and its dominance test.

pub mod exact;
pub mod labels;
pub mod lagrange;
pub mod learned;
mod manhattan;
pub mod onnx;

pub use exact::{DistanceTable, ExactDistance};
pub use manhattan::Manhattan;

use crate::grid::RiskGrid;

/// One search label as a heuristic sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LabelRef {
    /// Flattened cell index.
    pub cell: usize,
    /// Moves from the start.
    pub g: u32,
    /// Accumulated `-ln(safety)` so far.
    pub risk: f64,
}

impl LabelRef {
    /// The label's accumulated safety, `exp(-risk)`.
    pub fn safety(&self) -> f64 {
        (-self.risk).exp()
    }
}

/// One query, as a heuristic is prepared for it.
#[derive(Debug, Clone, Copy)]
pub struct Query<'a> {
    /// The grid.
    pub grid: &'a RiskGrid,
    /// Start cell index.
    pub start: usize,
    /// Goal cell index.
    pub goal: usize,
    /// The risk budget, `-ln(threshold)` (infinite when not known).
    pub budget: f64,
    /// The length of a feasible route the search already knows (infinite
    /// before it knows one): labels whose estimate takes them past it are
    /// dropped, so a heuristic need not be exact beyond it.
    pub upper: f64,
    /// The risk of that route (infinite before the search knows one).
    pub upper_risk: f64,
}

/// What a heuristic guarantees.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Properties {
    /// Never overestimates the remaining length: A* returns optimal routes.
    pub admissible: bool,
    /// h(u) <= 1 + h(v) for neighbours: labels at a cell pop in order of g.
    pub consistent: bool,
}

/// Errors from preparing or evaluating a heuristic.
#[derive(Debug, thiserror::Error)]
pub enum HeuristicError {
    /// The name given is not a known heuristic.
    #[error("unknown heuristic `{name}` (available: {available})")]
    Unknown {
        /// What was asked for.
        name: String,
        /// The names there are.
        available: String,
    },
    /// What a learned heuristic needs is not there or does not fit: no
    /// model for the map's size, a model for another size, no ONNX Runtime
    /// library. The input or the installation is at fault (exit 2).
    #[error("heuristic `{name}` cannot run: {reason}")]
    Missing {
        /// Heuristic name.
        name: String,
        /// What is missing, and where it was looked for.
        reason: String,
    },
    /// The heuristic failed while evaluating (e.g. a model error).
    #[error("heuristic `{name}` failed: {reason}")]
    Failed {
        /// Heuristic name.
        name: String,
        /// Why.
        reason: String,
    },
}

/// A heuristic for ASD A*.
pub trait Heuristic: Send {
    /// The name used on the command line and in reports.
    fn name(&self) -> &str;
    /// Its guarantees. Whether it is consistent may change once
    /// [`Heuristic::begin_search`] has seen the query (the `exact`
    /// heuristic turns label-dependent only on long binding queries); the
    /// search asks again then.
    fn properties(&self) -> Properties;
    /// Loads what the heuristic needs for maps like `grid` (model
    /// sessions), so that no query pays for it; `prepare` loads it too when
    /// this was not called. Cheap when already loaded.
    fn load(&mut self, _grid: &RiskGrid) -> Result<(), HeuristicError> {
        Ok(())
    }
    /// Called once per query before any estimate.
    fn prepare(&mut self, query: &Query) -> Result<(), HeuristicError>;
    /// Appends one estimate per label to `out` (`f64::INFINITY`: the goal
    /// cannot be reached from there).
    fn estimate(&mut self, query: &Query, labels: &[LabelRef], out: &mut Vec<f64>) -> Result<(), HeuristicError>;
    /// Called once the set-up has not settled the query and labels are
    /// about to be searched: where a heuristic does work only the search
    /// needs (`focal`'s model call), so that queries the set-up settles
    /// never pay for it.
    fn begin_search(&mut self, _query: &Query) -> Result<(), HeuristicError> {
        Ok(())
    }
    /// After how many expanded labels the search should call
    /// [`Heuristic::retie`] (`None`: never). `focal` runs its model only
    /// once a search has grown big enough for the call to pay.
    fn retie_after(&self, _query: &Query) -> Option<u64> {
        None
    }
    /// Recomputes [`Heuristic::tiebreak`]; the search then reorders its
    /// open labels by the new values.
    fn retie(&mut self, _query: &Query) -> Result<(), HeuristicError> {
        Ok(())
    }
    /// The model file the last query used, for a learned heuristic that ran one.
    fn model(&self) -> Option<std::path::PathBuf> {
        None
    }
    /// Whether the search should time each [`Heuristic::estimate`] call
    /// into `heuristic_time`: true where an estimate does real work (a model
    /// call, a lazy table). Reading the clock twice costs more than an exact
    /// distance lookup (12% of a small binding query, measured), so cheap
    /// heuristics say false and their estimates count as search time.
    fn costly_estimates(&self) -> bool {
        true
    }
    /// Order among labels of equal f (lower first); 0 for most heuristics.
    /// `focal` puts the transformer's value here, so the search stays
    /// optimal and the model only decides among equally good labels.
    fn tiebreak(&self, _cell: usize) -> f64 {
        0.0
    }
    /// The exact distance table, for heuristics that compute one: lets the
    /// search settle a query in set-up when the shortest route is feasible.
    fn distance_table(&mut self) -> Option<&mut DistanceTable> {
        None
    }
    /// A feasible route (start first, within the budget by the exact
    /// forward sum) that [`Heuristic::begin_search`] found, taken once: the
    /// search prunes by its length, and returns it at once when the start's
    /// estimate reaches that length (it is then optimal).
    fn incumbent(&mut self) -> Option<Vec<usize>> {
        None
    }
}

// What kind of failure this is, for the exit code (`crate::error`).
impl crate::error::Kind for HeuristicError {
    fn kind(&self) -> crate::error::ErrorKind {
        match self {
            Self::Unknown { .. } | Self::Missing { .. } => crate::error::ErrorKind::Input,
            Self::Failed { .. } => crate::error::ErrorKind::Failure,
        }
    }
}
