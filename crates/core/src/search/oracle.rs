//! `riskmap2-oracle`: the Riskmap2.0 heuristic with a perfect model.
//!
//! It solves the query exactly first and gives every cell the class the
//! dataset would (Manhattan distance, plus the penalty off the optimal
//! route, as in [`crate::heuristic::labels::riskmap2_labels`]). No model can predict
//! better labels than these, so its labels expanded are the ceiling of
//! what training Riskmap2.0 can reach under the paper's labelling: a
//! research tool for `eval`, not a planner mode (it pays a full exact search
//! per query). Not admissible, like the model it stands for.

use super::{Algorithm, SearchOptions, Solver, Threshold};
use crate::heuristic::labels::{riskmap2_classes, riskmap2_labels};
use crate::heuristic::{ExactDistance, Heuristic, HeuristicError, LabelRef, Properties, Query};

/// The penalty the bundled models were trained with.
pub const PENALTY: u32 = 4;

/// Riskmap2.0 labels from the exact route.
#[derive(Default)]
pub struct Riskmap2Oracle {
    solver: Solver,
    exact: ExactDistance,
    values: Vec<f64>,
}

impl Heuristic for Riskmap2Oracle {
    fn name(&self) -> &str {
        "riskmap2-oracle"
    }

    fn properties(&self) -> Properties {
        Properties { admissible: false, consistent: false }
    }

    fn prepare(&mut self, q: &Query) -> Result<(), HeuristicError> {
        let g = q.grid;
        let failed = |reason: String| HeuristicError::Failed { name: "riskmap2-oracle".into(), reason };
        let threshold = if q.budget.is_finite() { (-q.budget).exp() } else { 0.9 };
        let threshold = Threshold::new(threshold).map_err(|e| failed(format!("the threshold {e}")))?;
        let opts = SearchOptions { threshold, ..SearchOptions::default() };
        let res = self
            .solver
            .solve(g, q.start, q.goal, &mut self.exact, Algorithm::Asd, &opts)
            .map_err(|e| failed(e.to_string()))?;
        let route = res.route.map(|r| r.cells).unwrap_or_default();
        let n = g.width().max(g.height());
        let blocked = (riskmap2_classes(n, PENALTY) - 1) as u8;
        let classes = riskmap2_labels(g, q.goal, &route, PENALTY, blocked);
        crate::heuristic::learned::class_values(g, |i| f64::from(classes[i]), &mut self.values);
        Ok(())
    }

    fn estimate(&mut self, _q: &Query, labels: &[LabelRef], out: &mut Vec<f64>) -> Result<(), HeuristicError> {
        out.extend(labels.iter().map(|l| self.values[l.cell]));
        Ok(())
    }
}
