//! The learned heuristic through the real ONNX Runtime library (the PyPI
//! wheel in `.venv`, loaded by `ort`): the Rust output matches the golden
//! file written at export, routes found with it pass the checker, and a
//! map size without a model is a clear error.

use crate::util::{riskplan, root};
use riskplan::check::check_route;
use riskplan::grid::RiskGrid;
use riskplan::heuristic::learned::{riskmap2_file, Riskmap2Model, StateModel};
use riskplan::heuristic::onnx::RuntimeSettings;
use riskplan::mapgen::{map_seed, random_map, RandomParams};
use riskplan::search::{by_name, by_name_with};
use riskplan::search::{solve, Algorithm, SearchOptions};
use serde_json::Value;

fn read_json(rel: &str) -> Value {
    serde_json::from_str(&std::fs::read_to_string(root().join(rel)).unwrap()).unwrap()
}

fn floats(v: &Value) -> Vec<f32> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap() as f32).collect()
}

#[test]
fn rust_inference_matches_the_golden_files() {
    for (stem, n) in [("riskmap2-16", 16), ("riskmap2-24", 24), ("riskmap2-32", 32), ("riskmap2-city16", 16)] {
        let golden = read_json(&format!("models/{stem}.golden.json"));
        let mut model =
            Riskmap2Model::load(&RuntimeSettings::default(), &root().join(format!("models/{stem}.onnx")), n)
                .expect("ONNX Runtime from .venv (make setup)");
        for k in 0..2 {
            let risk = floats(&golden["risk"][k]);
            let classes = model
                .classes(&risk, golden["start"][k].as_i64().unwrap(), golden["goal"][k].as_i64().unwrap())
                .unwrap();
            let want: Vec<i64> = golden["classes"][k].as_array().unwrap().iter().map(|v| v.as_i64().unwrap()).collect();
            assert_eq!(classes, want, "{stem} golden input {k}");
            // The expected class value (riskmap2's decode) against PyTorch's
            // argmax: every model's head scores a cell's Manhattan distance m,
            // m + 4 or blocked, so it lies in [m, m + 4], and on the side of
            // m + 2 that the argmax picked.
            let expected = model
                .expected(&risk, golden["start"][k].as_i64().unwrap(), golden["goal"][k].as_i64().unwrap())
                .unwrap();
            let goal = golden["goal"][k].as_i64().unwrap() as usize;
            let blocked = *want.iter().max().unwrap();
            for (i, (&e, &c)) in expected.iter().zip(&want).enumerate() {
                let m = ((i % n).abs_diff(goal % n) + (i / n).abs_diff(goal / n)) as f64;
                assert!(e >= m - 1e-6 && e <= m + 4.0 + 1e-6, "{stem} input {k} cell {i}: {e} outside [{m}, {m} + 4]");
                if c == m as i64 {
                    assert!(e <= m + 2.0 + 1e-6, "{stem} input {k} cell {i}: argmax on the route, expected {e}");
                } else if c != blocked {
                    assert!(e >= m + 2.0 - 1e-6, "{stem} input {k} cell {i}: argmax off the route, expected {e}");
                }
            }
        }
    }
}

#[test]
fn state_model_matches_its_golden_file_through_the_cached_encoding() {
    let golden = read_json("models/riskmap-state.golden.json");
    let mut model = StateModel::load(&RuntimeSettings::default(), &root().join("models/riskmap-state"))
        .expect("ONNX Runtime from .venv");
    let goal = floats(&golden["goal"]);
    model.encode(floats(&golden["risk"]), [goal[0], goal[1]]).unwrap();
    let labels: Vec<[f32; 3]> = golden["labels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| {
            let l = floats(l);
            [l[0], l[1], l[2]]
        })
        .collect();
    let bounds = floats(&golden["bound"]);
    // Twice: the second call reuses the cached map encoding.
    for _ in 0..2 {
        let (cost, logit) = model.costs(&labels, &bounds).unwrap();
        for (got, want) in
            cost.iter().zip(floats(&golden["cost"])).chain(logit.iter().zip(floats(&golden["feasible_logit"])))
        {
            assert!((got - want).abs() <= 1e-4 * want.abs().max(1.0), "{got} vs {want}");
        }
        assert_eq!(cost.len(), labels.len());
    }
}

#[test]
fn learned_routes_are_feasible_on_seeded_maps() {
    for (name, size) in [("riskmap2", 16), ("riskmap2", 24), ("riskmap2", 32), ("state", 16), ("state", 64)] {
        learned_routes_are_feasible(name, size);
    }
}

fn learned_routes_are_feasible(name: &str, size: usize) {
    let mut h = by_name(name).unwrap();
    let p = RandomParams { size, ..RandomParams::default() };
    let (mut found, mut tried) = (0, 0);
    let maps = if size > 32 { 4 } else { 12 };
    for i in 0..maps {
        let g: RiskGrid = random_map(&p, map_seed(77, i));
        let free: Vec<usize> = (0..g.len()).filter(|&c| !g.is_blocked(c)).collect();
        // Corner to corner of the first 16 x 16 block: long enough to need a search.
        let far = 15 * size + 15;
        let (start, goal) = (free[0], *free.iter().rev().find(|&&c| c <= far).unwrap());
        for alg in [Algorithm::Asd, Algorithm::AsdPaper] {
            tried += 1;
            let res = solve(&g, start, goal, h.as_mut(), alg, &SearchOptions::default()).unwrap();
            if let Some(route) = res.route {
                let cells = route.to_cells(&g);
                let v = check_route(&g, &cells, g.cell(start), g.cell(goal), 0.9);
                // The paper's search may return routes that fail in exact arithmetic; ours never does.
                assert!(v.ok() || alg == Algorithm::AsdPaper, "{name} {size}: {:?}", v.violations);
                found += 1;
            }
        }
    }
    assert!(found > 0 && tried == 2 * maps, "{name} {size}: {found} routes");
    assert!(!h.properties().admissible);
}

/// `riskplan plan --heuristic riskmap2` on `map` from `from` to `to` with
/// `extra` flags; it must fail with exit code 2 (a model that is not there
/// or does not fit is the input's or the installation's fault): its message.
fn riskmap2_plan_error(map: &str, from: &str, to: &str, extra: &[&str]) -> String {
    learned_plan_error("riskmap2", map, from, to, extra)
}

/// Like [`riskmap2_plan_error`] with `--heuristic heuristic`.
fn learned_plan_error(heuristic: &str, map: &str, from: &str, to: &str, extra: &[&str]) -> String {
    let mut args = vec!["plan", "--map", map, "--from", from, "--to", to, "--heuristic", heuristic];
    args.extend_from_slice(extra);
    let out = riskplan(&args);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(2), "{err}");
    err
}

#[test]
fn a_size_without_a_model_is_a_clear_error() {
    let err = riskmap2_plan_error("maps/random64/random-64-000.json", "0,0", "63,63", &[]);
    assert!(
        err.contains("no model for 64 x 64 maps") && err.contains("models holds models for 16, 24, 32, city16"),
        "{err}"
    );
}

#[test]
fn outside_a_checkout_without_models_the_error_says_where_it_looked_and_what_to_do() {
    let dir = tempfile::tempdir().unwrap();
    let map = root().join("maps/random16/random-16-000.json");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_riskplan"))
        .args(["plan", "--map", map.to_str().unwrap(), "--from", "0,0", "--to", "15,15", "--heuristic", "riskmap2"])
        .current_dir(dir.path())
        .env_remove("RISKPLAN_MODELS")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("does not exist") && err.contains("make install") && err.contains("--models"), "{err}");
}

#[test]
fn a_model_of_another_size_is_refused_at_load() {
    // focal's model failing is focal's error, not riskmap2's.
    for heuristic in ["riskmap2", "focal"] {
        let err = learned_plan_error(
            heuristic,
            "maps/random24/random-24-000.json",
            "3,0",
            "23,23",
            &["--model", "models/riskmap2-16.onnx"],
        );
        assert!(err.contains("is a model for 16 x 16 maps (256 cells), this map is 24 x 24"), "{err}");
        assert!(err.contains(&format!("heuristic `{heuristic}` cannot run")), "{err}");
    }
}

#[test]
fn focal_without_a_model_for_the_size_is_lagrange_and_stays_optimal() {
    use crate::util::oracle::optimal_length;
    let mut focal = by_name("focal").unwrap();
    let p = RandomParams { size: 64, low_max: 0.03, ..RandomParams::default() };
    let mut checked = 0;
    for i in 0..6u64 {
        let g = random_map(&p, map_seed(900, i));
        focal.load(&g).expect("no 64 x 64 model is not an error for focal");
        let free: Vec<usize> = (0..g.len()).filter(|&c| !g.is_blocked(c)).collect();
        let mut rng = riskplan::rng::Rng::new(i);
        for _ in 0..5 {
            let (s, t) = (free[rng.below(free.len() as u64) as usize], free[rng.below(free.len() as u64) as usize]);
            let opts = SearchOptions { shortcut: false, ..SearchOptions::default() };
            let res = solve(&g, s, t, focal.as_mut(), Algorithm::Asd, &opts).unwrap();
            assert_eq!(res.route.as_ref().map(|r| r.length()), optimal_length(&g, s, t, 0.9), "map {i}");
            assert!(focal.model().is_none());
            checked += 1;
        }
    }
    assert_eq!(checked, 30);
}

#[test]
fn the_multiplier_model_matches_its_golden_file() {
    let golden = read_json("models/lagrange-lambda.golden.json");
    let mut m = riskplan::heuristic::lagrange::LambdaModel::load(&RuntimeSettings::default()).unwrap();
    let cases = golden.as_array().unwrap();
    assert!(cases.len() >= 4);
    for (k, c) in cases.iter().enumerate() {
        let f: Vec<f32> = floats(&c["features"]);
        let f: [f32; riskplan::heuristic::lagrange::FEATURES] = f.try_into().unwrap();
        assert_eq!(m.predict(&f).unwrap(), c["lambda"].as_f64().unwrap(), "golden input {k}");
    }
}

#[test]
fn focal_at_w_1_returns_the_oracles_optimal_length() {
    // The default (model after 4 labels per cell), and the model from the first label on.
    let lazy = focal_matches_the_oracle(by_name("focal").unwrap().as_mut());
    let eager = focal_matches_the_oracle(&mut riskplan::heuristic::learned::Focal::default().with_model_after(0));
    assert!(eager > 0 && lazy < eager, "model calls: {lazy} by default, {eager} from the first label");
}

/// Checks `focal` on 75 tasks; returns how many searches ran the model.
fn focal_matches_the_oracle(focal: &mut dyn riskplan::heuristic::Heuristic) -> usize {
    use crate::util::oracle::optimal_length;
    assert!(focal.properties().admissible);
    let (mut checked, mut model_calls) = (0, 0);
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
                let res = solve(&g, s, t, focal, Algorithm::Asd, &opts).unwrap();
                model_calls += usize::from(focal.model().is_some());
                assert_eq!(res.route.as_ref().map(|r| r.length()), optimal_length(&g, s, t, 0.9), "map {k}/{i}");
                if let Some(route) = res.route {
                    let cells = route.to_cells(&g);
                    assert!(check_route(&g, &cells, g.cell(s), g.cell(t), 0.9).ok());
                }
            }
            checked += 1;
        }
    }
    assert!(checked > 60);
    model_calls
}

#[test]
fn a_missing_runtime_library_is_a_clear_error() {
    let err = riskmap2_plan_error(
        "maps/random16/random-16-000.json",
        "0,0",
        "5,5",
        &["--ort-lib", "/nonexistent/libonnxruntime.so"],
    );
    assert!(err.contains("cannot load /nonexistent/libonnxruntime.so"), "{err}");
}

#[test]
fn the_model_is_chosen_by_size_and_kind() {
    let dir = root().join("models");
    let name = |n, kind| riskmap2_file(&dir, n, kind).file_name().unwrap().to_string_lossy().to_string();
    assert_eq!(name(16, Some("city")), "riskmap2-city16.onnx");
    assert_eq!(name(16, Some("random")), "riskmap2-16.onnx");
    assert_eq!(name(16, None), "riskmap2-16.onnx");
    assert_eq!(name(24, Some("city")), "riskmap2-24.onnx", "no city model at 24: the size's model");
    // And the map files say their kind.
    let map = riskplan::grid::load_map(&root().join("maps/city16/city-16-000.json"), &Default::default()).unwrap();
    assert_eq!(map.grid.kind(), Some("city"));
}

#[test]
fn model_picks_the_riskmap2_file_and_the_json_names_it() {
    let map = root().join("maps/random16/random-16-001.json").display().to_string();
    let city = root().join("models/riskmap2-city16.onnx").display().to_string();
    let plan = |extra: &[&str]| {
        let mut args =
            vec!["plan", "--map", &map, "--from", "3,0", "--to", "12,15", "--heuristic", "riskmap2", "--json"];
        args.extend_from_slice(extra);
        let out = riskplan(&args);
        (out.status.code().unwrap(), serde_json::from_slice::<Value>(&out.stdout).unwrap_or(Value::Null), out.stderr)
    };
    let (code, v, err) = plan(&[]);
    assert!(code == 0 || code == 3, "{}", String::from_utf8_lossy(&err));
    assert!(v["model"].as_str().unwrap().ends_with("riskmap2-16.onnx"), "by size: {v}");
    let (code, v, err) = plan(&["--model", &city]);
    assert!(code == 0 || code == 3, "{}", String::from_utf8_lossy(&err));
    assert_eq!(v["model"].as_str().unwrap(), city, "as named: {v}");
    let (code, _, err) = plan(&["--model", "no-such.onnx"]);
    assert_eq!(code, 2);
    assert!(String::from_utf8_lossy(&err).contains("--model no-such.onnx"));
}

#[test]
fn each_heuristic_finds_its_models_by_its_own_settings() {
    // Two heuristics in one process, one pointed at an empty model
    // directory: no global decides for both.
    let empty = tempfile::tempdir().unwrap();
    let elsewhere = RuntimeSettings { models: Some(empty.path().to_path_buf()), ..RuntimeSettings::default() };
    let here = RuntimeSettings { models: Some(root().join("models")), ..RuntimeSettings::default() };
    let g = random_map(&RandomParams::default(), map_seed(7, 0));
    let free: Vec<usize> = (0..g.len()).filter(|&c| !g.is_blocked(c)).collect();
    let (s, t) = (free[0], free[free.len() - 1]);
    let mut lost = by_name_with("riskmap2", &elsewhere).unwrap();
    let mut found = by_name_with("riskmap2", &here).unwrap();
    let err = solve(&g, s, t, lost.as_mut(), Algorithm::Asd, &SearchOptions::default()).unwrap_err().to_string();
    assert!(err.contains(&empty.path().display().to_string()) && err.contains("no model for 16 x 16"), "{err}");
    solve(&g, s, t, found.as_mut(), Algorithm::Asd, &SearchOptions::default()).unwrap();
    assert_eq!(found.model(), Some(root().join("models/riskmap2-16.onnx")));
}

#[test]
fn the_off_route_weight_scales_only_the_models_part() {
    // Weight 0 leaves the Manhattan distance: riskmap2 then searches exactly
    // as manhattan does. The default (2) and 1 use the model, and differ.
    use riskplan::heuristic::onnx::OffRouteWeight;
    let with = |w: f64| RuntimeSettings {
        off_route_weight: Some(OffRouteWeight::new(w).unwrap()),
        ..RuntimeSettings::default()
    };
    let p = RandomParams { size: 16, ..RandomParams::default() };
    let (mut manhattan, mut zero, mut one, mut two) = (
        by_name("manhattan").unwrap(),
        by_name_with("riskmap2", &with(0.0)).unwrap(),
        by_name_with("riskmap2", &with(1.0)).unwrap(),
        by_name("riskmap2").unwrap(),
    );
    let (mut differ, mut searched) = (0, 0);
    for i in 0..20 {
        let g: RiskGrid = random_map(&p, map_seed(91, i));
        let free: Vec<usize> = (0..g.len()).filter(|&c| !g.is_blocked(c)).collect();
        let (s, t) = (free[0], free[free.len() - 1]);
        let labels = |h: &mut dyn riskplan::heuristic::Heuristic| {
            solve(&g, s, t, h, Algorithm::AsdPaper, &SearchOptions::default()).unwrap().stats.nodes_explored
        };
        let m = labels(manhattan.as_mut());
        let z = labels(zero.as_mut());
        assert_eq!(z, m, "map {i}: weight 0 is Manhattan");
        let (a, b) = (labels(one.as_mut()), labels(two.as_mut()));
        differ += usize::from(a != b);
        searched += usize::from(m > 1);
    }
    assert!(searched > 5 && differ > 0, "{searched} searched, {differ} differ");
}
