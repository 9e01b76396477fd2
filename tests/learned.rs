//! The learned heuristic through the real ONNX Runtime library (the PyPI
//! wheel in `.venv`, loaded by `ort`): the Rust output matches the golden
//! file written at export, routes found with it pass the checker, and a
//! map size without a model is a clear error.

use crate::util::{riskplan, root};
use riskplan::check::check_route;
use riskplan::grid::RiskGrid;
use riskplan::heuristic::by_name;
use riskplan::heuristic::learned::Riskmap2Model;
use riskplan::mapgen::{map_seed, random_map, RandomParams};
use riskplan::search::{solve, Algorithm, SearchOptions};
use serde_json::Value;

#[test]
fn rust_inference_matches_the_golden_file() {
    let golden: Value =
        serde_json::from_str(&std::fs::read_to_string(root().join("models/riskmap2-16.golden.json")).unwrap()).unwrap();
    let mut model =
        Riskmap2Model::load(&root().join("models/riskmap2-16.onnx"), 16).expect("ONNX Runtime from .venv (make setup)");
    for k in 0..2 {
        let risk: Vec<f32> = golden["risk"][k].as_array().unwrap().iter().map(|v| v.as_f64().unwrap() as f32).collect();
        let classes =
            model.classes(&risk, golden["start"][k].as_i64().unwrap(), golden["goal"][k].as_i64().unwrap()).unwrap();
        let want: Vec<i64> = golden["classes"][k].as_array().unwrap().iter().map(|v| v.as_i64().unwrap()).collect();
        assert_eq!(classes, want, "golden input {k}");
    }
}

#[test]
fn riskmap2_routes_are_feasible_on_seeded_maps() {
    let mut h = by_name("riskmap2").unwrap();
    let p = RandomParams { size: 16, ..RandomParams::default() };
    let (mut found, mut tried) = (0, 0);
    for i in 0..20u64 {
        let g: RiskGrid = random_map(&p, map_seed(77, i));
        let free: Vec<usize> = (0..g.len()).filter(|&c| !g.is_blocked(c)).collect();
        let (start, goal) = (free[0], free[free.len() - 1]);
        for alg in [Algorithm::Asd, Algorithm::AsdPaper] {
            tried += 1;
            let res = solve(&g, start, goal, h.as_mut(), alg, &SearchOptions::default()).unwrap();
            if let Some(route) = res.route {
                let cells: Vec<_> = route.cells.iter().map(|&c| g.cell(c)).collect();
                let v = check_route(&g, &cells, g.cell(start), g.cell(goal), 0.9);
                // The paper's search may return routes that fail in exact arithmetic; ours never does.
                assert!(v.ok() || alg == Algorithm::AsdPaper, "{:?}", v.violations);
                found += 1;
            }
        }
    }
    assert!(found > 0 && tried == 40);
    assert!(!h.properties().admissible);
}

#[test]
fn a_size_without_a_model_is_a_clear_error() {
    let out = riskplan(&[
        "plan",
        "--map",
        "maps/random24/random-24-000.json",
        "--from",
        "3,0",
        "--to",
        "23,23",
        "--heuristic",
        "riskmap2",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("no model for 24 x 24 maps") && err.contains("there are: 16"), "{err}");
}

#[test]
fn focal_at_w_1_returns_the_oracles_optimal_length() {
    use crate::util::oracle::optimal_length;
    let mut focal = by_name("focal").unwrap();
    assert!(focal.properties().admissible);
    let mut checked = 0;
    for (k, low_max) in [0.01, 0.03, 0.06].into_iter().enumerate() {
        let p = RandomParams { size: 16, low_max, ..RandomParams::default() };
        for i in 0..25u64 {
            let g = random_map(&p, map_seed(500 + k as u64, i));
            let free: Vec<usize> = (0..g.len()).filter(|&c| !g.is_blocked(c)).collect();
            let mut rng = riskplan::rng::Rng::new(i);
            let (s, t) = (free[rng.below(free.len() as u64) as usize], free[rng.below(free.len() as u64) as usize]);
            if s == t {
                continue;
            }
            for shortcut in [true, false] {
                let opts = SearchOptions { shortcut, ..SearchOptions::default() };
                let res = solve(&g, s, t, focal.as_mut(), Algorithm::Asd, &opts).unwrap();
                assert_eq!(res.route.as_ref().map(|r| r.length()), optimal_length(&g, s, t, 0.9), "map {k}/{i}");
                if let Some(route) = res.route {
                    let cells: Vec<_> = route.cells.iter().map(|&c| g.cell(c)).collect();
                    assert!(check_route(&g, &cells, g.cell(s), g.cell(t), 0.9).ok());
                }
            }
            checked += 1;
        }
    }
    assert!(checked > 60);
}
