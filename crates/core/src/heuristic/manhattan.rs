//! Manhattan distance to the goal: admissible and consistent on a
//! 4-connected unit-cost grid, and what the paper compares against.

use super::{Heuristic, HeuristicError, LabelRef, Properties, Query};

/// |dx| + |dy| to the goal.
#[derive(Debug, Default, Clone)]
pub struct Manhattan {
    width: usize,
    goal: (i64, i64),
}

impl Heuristic for Manhattan {
    fn costly_estimates(&self) -> bool {
        false
    }

    fn name(&self) -> &str {
        "manhattan"
    }

    fn properties(&self) -> Properties {
        Properties { admissible: true, consistent: true }
    }

    fn prepare(&mut self, q: &Query) -> Result<(), HeuristicError> {
        self.width = q.grid.width();
        self.goal = ((q.goal % self.width) as i64, (q.goal / self.width) as i64);
        Ok(())
    }

    fn estimate(&mut self, _q: &Query, labels: &[LabelRef], out: &mut Vec<f64>) -> Result<(), HeuristicError> {
        let w = self.width;
        out.extend(labels.iter().map(|l| {
            let (x, y) = ((l.cell % w) as i64, (l.cell / w) as i64);
            ((x - self.goal.0).abs() + (y - self.goal.1).abs()) as f64
        }));
        Ok(())
    }
}
