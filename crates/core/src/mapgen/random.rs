//! The paper's random risk maps: equal shares of safe (r = 0), low-risk
//! (r ~ U(0, low_max)) and high-risk (r = 1) cells, shuffled.
//!
//! The paper says low risk is in [0, 0.1]; at epsilon 0.9 that makes most
//! tasks infeasible (one cell at 0.1 uses the whole budget), and the
//! authors' code used U(0, 0.01), so 0.01 is the default.

use crate::grid::RiskGrid;
use crate::rng::Rng;

/// Recipe for a random map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RandomParams {
    /// Width and height in cells.
    pub size: usize,
    /// Share of safe cells (r = 0).
    pub safe_share: f64,
    /// Share of blocked cells (r = 1); the rest are low-risk.
    pub high_share: f64,
    /// Low-risk cells draw r from U(0, low_max).
    pub low_max: f64,
}

impl Default for RandomParams {
    fn default() -> Self {
        RandomParams { size: 16, safe_share: 1.0 / 3.0, high_share: 1.0 / 3.0, low_max: 0.01 }
    }
}

/// One random map from `seed`.
pub fn random_map(p: &RandomParams, seed: u64) -> RiskGrid {
    let n = p.size * p.size;
    let n_safe = (n as f64 * p.safe_share).round() as usize;
    let n_high = ((n as f64 * p.high_share).round() as usize).min(n - n_safe);
    let mut rng = Rng::new(seed);
    let mut risk = Vec::with_capacity(n);
    risk.extend(std::iter::repeat_n(0.0, n_safe));
    risk.extend(std::iter::repeat_n(1.0, n_high));
    while risk.len() < n {
        risk.push(rng.uniform(0.0, p.low_max));
    }
    rng.shuffle(&mut risk);
    RiskGrid::new(p.size, p.size, risk, "generated").expect("generated risks are valid").with_kind(Some("random"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thirds_are_thirds_and_seeded() {
        let p = RandomParams { size: 24, ..Default::default() };
        let g = random_map(&p, 5);
        let safe = g.risks().iter().filter(|&&r| r == 0.0).count();
        let high = g.risks().iter().filter(|&&r| r == 1.0).count();
        assert_eq!((safe, high), (192, 192));
        assert!(g.risks().iter().all(|&r| r == 0.0 || r == 1.0 || (0.0..0.01).contains(&r)));
        assert_eq!(g, random_map(&p, 5));
        assert_ne!(g, random_map(&p, 6));
    }
}
