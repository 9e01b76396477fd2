//! The real `riskplan` executable on real files: `plan` JSON and exit codes,
//! `.npy` maps as NumPy writes them, validation messages, geofences,
//! `gen-maps` determinism, `eval` JSON and PNG output.

use crate::util::oracle::optimal_length;
use crate::util::{cells_of, riskplan, root};
use riskplan::check::check_route;
use riskplan::grid::{load_map, Cell, LoadOptions};
use serde_json::Value;
use std::path::Path;

fn fixture(name: &str) -> String {
    root().join("tests/fixtures").join(name).display().to_string()
}

fn plan_json(map: &str, from: &str, to: &str, extra: &[&str]) -> (i32, Value) {
    let mut args = vec!["plan", "--map", map, "--from", from, "--to", to, "--json"];
    args.extend_from_slice(extra);
    let out = riskplan(&args);
    let v = serde_json::from_slice(&out.stdout).unwrap_or(Value::Null);
    (out.status.code().unwrap(), v)
}

fn stderr_of(args: &[&str]) -> (i32, String) {
    let out = riskplan(args);
    (out.status.code().unwrap(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn plan_json_has_exactly_the_documented_fields_and_an_optimal_checked_route() {
    let map = root().join("maps/city/demo.json").display().to_string();
    for (heur, search) in [("exact", "asd"), ("manhattan", "asd"), ("exact", "asd-paper")] {
        let (code, v) = plan_json(&map, "2,15", "11,7", &["--heuristic", heur, "--search", search]);
        assert_eq!(code, 0, "{v}");
        let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
        keys.sort();
        assert_eq!(
            keys,
            [
                "flown_m",
                "flown_safety",
                "focal_w",
                "grid_m",
                "guarantee",
                "heuristic",
                "heuristic_ms",
                "legs",
                "length",
                "model",
                "nodes_explored",
                "nodes_generated",
                "path",
                "safety",
                "search",
                "search_ms",
                "status",
                "waypoints"
            ]
        );
        assert_eq!(v["status"], "ok");
        assert_eq!((v["heuristic"].as_str(), v["search"].as_str()), (Some(heur), Some(search)));
        assert_eq!(v["focal_w"], 1.0);
        let want = if search == "asd" { "optimal" } else { "none (asd-paper rounds safety to 3 decimals)" };
        assert_eq!(v["guarantee"], want);
        let m = load_map(Path::new(&map), &LoadOptions::default()).unwrap();
        let path = cells_of(&v["path"]);
        let verdict = check_route(&m.grid, &path, Cell::new(2, 15), Cell::new(11, 7), 0.9);
        assert!(verdict.ok(), "{:?}", verdict.violations);
        assert_eq!(v["length"].as_u64().unwrap() as usize, path.len() - 1);
        assert!((v["safety"].as_f64().unwrap() - verdict.safety).abs() < 1e-12);
        // The legs flown: traced by the checker, as safe as the rules ask, never longer.
        let points = cells_of(&v["waypoints"]);
        let margin = riskplan::mission::legs::planning_margin_cells(m.georef.cell_size_m);
        let legs = riskplan::check::check_legs(&m.grid, &points, Cell::new(2, 15), Cell::new(11, 7), 0.9, margin);
        assert!(legs.ok(), "{:?}", legs.violations);
        assert!((v["flown_safety"].as_f64().unwrap() - legs.safety).abs() < 1e-12);
        assert_eq!(v["legs"], "straight");
        let (grid_m, flown_m) = (v["grid_m"].as_f64().unwrap(), v["flown_m"].as_f64().unwrap());
        assert_eq!(grid_m, (path.len() - 1) as f64 * m.georef.cell_size_m);
        assert!(flown_m < grid_m, "{flown_m} {grid_m}");
        if search == "asd" {
            let best = optimal_length(&m.grid, m.grid.index(Cell::new(2, 15)), m.grid.index(Cell::new(11, 7)), 0.9);
            assert_eq!(Some(path.len() - 1), best);
        }
    }
}

#[test]
fn infeasible_tasks_exit_3_with_status_infeasible() {
    let map = fixture("small.json");
    // Goal (5, 0) is reachable only through risky cells at a strict threshold.
    let (code, v) = plan_json(&map, "0,0", "3,0", &["--threshold", "0.99"]);
    assert_eq!(code, 3, "{v}");
    assert_eq!(v["status"], "infeasible");
    assert_eq!(v["path"], serde_json::json!([]));
    assert_eq!(optimal_length(&load_map(Path::new(&map), &LoadOptions::default()).unwrap().grid, 0, 3, 0.99), None);
}

#[test]
fn npy_maps_as_numpy_writes_them_plan_like_the_json_map() {
    let (code, want) = plan_json(&fixture("small.json"), "0,0", "3,0", &[]);
    assert_eq!(code, 0);
    for f in ["small-f8.npy", "small-f4.npy", "small-fortran.npy", "small-bigendian.npy"] {
        let (code, got) = plan_json(&fixture(f), "0,0", "3,0", &[]);
        assert_eq!(code, 0, "{f}");
        assert_eq!(got["path"], want["path"], "{f}");
    }
}

#[test]
fn bad_input_exits_2_naming_file_field_and_place() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    };
    let head = r#""width": 3, "height": 2, "cell_size_m": 10, "origin": {"lat": 47, "lon": 8}, "flight_alt_m": 30"#;
    let cases = [
        (write("ragged.json", &format!("{{{head}, \"risk\": [[0, 0, 0], [0, 0]]}}")), "row 1 has 2 values"),
        (write("range.json", &format!("{{{head}, \"risk\": [[0, 0, 0], [0, 1.5, 0]]}}")), "row 1, column 1 is 1.5"),
        (write("nan.json", &format!("{{{head}, \"risk\": [[0, NaN, 0], [0, 0, 0]]}}")), "no NaN"),
        (
            write("typo.json", &format!("{{{head}, \"risk\": [[0, 0, 0], [0, 0, 0]], \"geofense\": {{}}}}")),
            "`geofense`",
        ),
        (
            write(
                "nolat.json",
                r#"{"width": 1, "height": 1, "cell_size_m": 10, "origin": {"lon": 8}, "flight_alt_m": 30, "risk": [[0]]}"#,
            ),
            "origin.lat",
        ),
        (fixture("small-int.npy"), "float32 or float64"),
        (fixture("small-3d.npy"), "2-D"),
        (fixture("small-nan.npy"), "row 2, column 3 is NaN"),
    ];
    for (file, needle) in &cases {
        let (code, err) = stderr_of(&["plan", "--map", file, "--from", "0,0", "--to", "1,0"]);
        assert_eq!(code, 2, "{file}: {err}");
        assert!(err.contains(needle) && err.contains(file.as_str()), "{file}: expected `{needle}` in: {err}");
    }
    let small = fixture("small.json");
    let (code, err) = stderr_of(&["plan", "--map", &small, "--from", "0,0", "--to", "9,1"]);
    assert_eq!(code, 2);
    assert!(err.contains("goal cell 9,1 is outside the 6 x 5 grid"), "{err}");
    let (code, err) = stderr_of(&["plan", "--map", &small, "--from", "2,0", "--to", "0,0"]);
    assert_eq!(code, 2);
    assert!(err.contains("start cell 2,0 is blocked"), "{err}");
    let (code, err) = stderr_of(&["plan", "--map", &small, "--from", "0,0", "--to", "1,0", "--heuristic", "magic"]);
    assert_eq!(code, 2);
    assert!(err.contains("unknown heuristic `magic`") && err.contains("exact, manhattan"), "{err}");
    let (code, _) = stderr_of(&["plan", "--map", &small, "--from", "0;0", "--to", "1,0"]);
    assert_eq!(code, 2);
    let big = write(
        "big.json",
        r#"{"width": 20000, "height": 1, "cell_size_m": 1, "origin": {"lat": 0, "lon": 0}, "flight_alt_m": 1, "risk": []}"#,
    );
    let (code, err) = stderr_of(&["plan", "--map", &big, "--from", "0,0", "--to", "1,0"]);
    assert_eq!(code, 2);
    assert!(err.contains("20000 x 1") && err.contains("1 to 16384 cells"), "{err}");
}

#[test]
fn the_geofence_blocks_cells_and_routes_avoid_them() {
    let map = load_map(&root().join("maps/city/demo.json"), &LoadOptions::default()).unwrap();
    let fenced: Vec<usize> = (0..map.grid.len()).filter(|&i| map.fenced[i]).collect();
    // The stadium exclusion (x 6..=8, y 9..=11) and the cut north-east corner.
    for c in [Cell::new(7, 10), Cell::new(6, 9), Cell::new(8, 11), Cell::new(15, 0), Cell::new(12, 0)] {
        assert!(fenced.contains(&map.grid.index(c)), "{c} should be fenced");
    }
    assert!(!map.fenced[map.grid.index(Cell::new(5, 10))]);
    assert!(!map.fenced[map.grid.index(Cell::new(0, 15))], "the inclusion polygon lies outside the grid's edges");
    let (code, err) = stderr_of(&["plan", "--map", "maps/city/demo.json", "--from", "7,10", "--to", "0,0"]);
    assert_eq!(code, 2, "{err}");
}

#[test]
fn gen_maps_gives_the_same_bytes_for_the_same_seed() {
    let dir = tempfile::tempdir().unwrap();
    for (kind, sub) in [("random", "a"), ("random", "b"), ("city", "c"), ("city", "d")] {
        let out = dir.path().join(sub);
        let o = riskplan(&[
            "gen-maps",
            "--kind",
            kind,
            "--size",
            "16",
            "--count",
            "3",
            "--seed",
            "42",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let read = |sub: &str, f: &str| std::fs::read(dir.path().join(sub).join(f)).unwrap();
    for i in 0..3 {
        assert_eq!(read("a", &format!("random-16-{i:03}.json")), read("b", &format!("random-16-{i:03}.json")));
        assert_eq!(read("c", &format!("city-16-{i:03}.json")), read("d", &format!("city-16-{i:03}.json")));
    }
    // The bundled sets are what `make maps` makes: regenerate one and compare.
    let out = dir.path().join("r16");
    riskplan(&[
        "gen-maps",
        "--kind",
        "random",
        "--size",
        "16",
        "--count",
        "30",
        "--seed",
        "16",
        "--out",
        out.to_str().unwrap(),
    ]);
    let city = dir.path().join("c16");
    riskplan(&[
        "gen-maps",
        "--kind",
        "city",
        "--size",
        "16",
        "--count",
        "30",
        "--seed",
        "1016",
        "--out",
        city.to_str().unwrap(),
    ]);
    for i in [0, 17, 29] {
        let f = format!("random-16-{i:03}.json");
        assert_eq!(std::fs::read(out.join(&f)).unwrap(), std::fs::read(root().join("maps/random16").join(&f)).unwrap());
        let f = format!("city-16-{i:03}.json");
        assert_eq!(std::fs::read(city.join(&f)).unwrap(), std::fs::read(root().join("maps/city16").join(&f)).unwrap());
    }
}

#[test]
fn gen_maps_building_counts_must_be_whole_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("c");
    let args = ["gen-maps", "--kind", "city", "--size", "16", "--count", "1", "--out", out.to_str().unwrap()];
    let (code, err) = stderr_of(&[&args[..], &["--buildings", "2.5,4"]].concat());
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--buildings") && err.contains("`2.5`") && err.contains("a whole number"), "{err}");
    let (code, err) = stderr_of(&[&args[..], &["--buildings", "6,3"]].concat());
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("need MIN <= MAX"), "{err}");
    assert!(!out.exists(), "nothing written on bad input");
    let (code, err) = stderr_of(&[&args[..], &["--buildings", "3,6"]].concat());
    assert_eq!(code, 0, "{err}");
}

#[test]
fn eval_json_reports_exact_modes_as_optimal() {
    let out = riskplan(&[
        "eval",
        "--maps",
        &format!("{}/maps/city16/*.json", root().display()),
        "--tasks",
        "60",
        "--seed",
        "3",
        "--heuristic",
        "manhattan,exact",
        "--json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["tasks"], 60);
    let results = v["results"].as_array().unwrap();
    assert_eq!(results.len(), 2);
    let feasible = v["feasible_tasks"].as_u64().unwrap();
    for r in results {
        for key in [
            "heuristic",
            "search",
            "solved",
            "nodes_explored_mean",
            "search_ms_mean",
            "heuristic_ms_mean",
            "spl",
            "optimal_fraction",
        ] {
            assert!(r.get(key).is_some(), "missing {key}");
        }
        for key in ["tasks", "nodes_explored_mean", "search_ms_mean", "heuristic_ms_mean", "spl", "optimal_fraction"] {
            assert!(r["binding"].get(key).is_some(), "missing binding.{key}");
        }
        assert_eq!(r["solved"].as_u64().unwrap(), feasible);
        assert_eq!(r["spl"], 1.0);
        assert_eq!(r["optimal_fraction"], 1.0);
    }
    // The exact heuristic never expands more labels than Manhattan.
    assert!(results[1]["nodes_explored_mean"].as_f64() <= results[0]["nodes_explored_mean"].as_f64());
}

#[test]
fn png_pictures_are_real_pngs_of_the_grid() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("route.png");
    let o = riskplan(&[
        "plan",
        "--map",
        "maps/city/demo.json",
        "--from",
        "2,15",
        "--to",
        "11,7",
        "--png",
        png.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    let (w, h) =
        (u32::from_be_bytes(bytes[16..20].try_into().unwrap()), u32::from_be_bytes(bytes[20..24].try_into().unwrap()));
    // 16 cells of 40 px, with the coordinates above (16 px) and left (20 px) and the legend below (68 px).
    assert_eq!((w, h), (20 + 640 + 8, 16 + 640 + 68));
}

#[test]
fn datasets_are_npz_that_numpy_reads_and_the_same_bytes_for_the_same_seed() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.npz");
    let b = dir.path().join("b.npz");
    for (out, threads) in [(&a, "1"), (&b, "2")] {
        let o = riskplan(&[
            "dataset",
            "riskmap2",
            "--size",
            "8",
            "--maps",
            "12",
            "--tasks-per-map",
            "6",
            "--seed",
            "5",
            "--threads",
            threads,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap(), "independent of the thread count");
    let st = dir.path().join("s.npz");
    let o = riskplan(&[
        "dataset",
        "state",
        "--sizes",
        "8,12",
        "--maps",
        "4",
        "--labels-per-map",
        "10",
        "--out",
        st.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // numpy reads both, and the first label row follows the recipe.
    let script = r#"
import sys, numpy as np
d = np.load(sys.argv[1])
n, classes, blocked, penalty = (int(v) for v in d["meta"])
lab, m, g = d["labels"][0], d["maps"][d["map_index"][0]].reshape(-1), int(d["goal"][0])
gx, gy = g % n, g // n
for i in range(n * n):
    if m[i] >= 1.0:
        assert lab[i] == blocked, (i, lab[i])
    else:
        dist = abs(i % n - gx) + abs(i // n - gy)
        assert lab[i] in (dist, dist + penalty), (i, lab[i], dist)
on_route = sum(1 for i in range(n * n) if m[i] < 1.0 and lab[i] == abs(i % n - gx) + abs(i // n - gy))
assert on_route >= d["length"][0] + 1, "every route cell carries its plain distance"
s = np.load(sys.argv[2])
assert s["maps"].shape == (8, 12, 12) and (s["maps"][0][8:, :] == 1).all(), "8 x 8 maps padded with blocked cells"
assert ((s["target"] == -1) | (s["target"] >= 0)).all() and (s["safety"] >= 0.9).all()
print("ok", d["labels"].shape, s["x"].shape)
"#;
    let o = std::process::Command::new(crate::util::sitl::python())
        .args(["-c", script, a.to_str().unwrap(), st.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_closed_pipe_ends_the_output_with_a_message_not_a_panic() {
    use std::io::Read;
    use std::process::{Command, Stdio};
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("maps");
    let mut child = Command::new(env!("CARGO_BIN_EXE_riskplan"))
        .args(["gen-maps", "--kind", "random", "--size", "16", "--count", "300", "--seed", "1", "--out"])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Read one line, then close the pipe, as `| head -1` does.
    let mut stdout = child.stdout.take().unwrap();
    let mut first = [0u8; 16];
    stdout.read_exact(&mut first).unwrap();
    drop(stdout);
    let mut err = String::new();
    child.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(err.contains("cannot write the output") && !err.contains("panicked"), "{err}");
}

#[test]
fn a_file_that_is_not_a_tlog_and_a_bad_link_address_are_input_errors() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.tlog");
    std::fs::write(&junk, b"this is not MAVLink at all, just text\n".repeat(20)).unwrap();
    let o = riskplan(&["replay", junk.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a tlog"));
    let map = root().join("maps/city/demo.json");
    let o =
        riskplan(&["upload", "--link", "bogus:xx", "--map", map.to_str().unwrap(), "--from", "2,15", "--to", "11,7"]);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--link") && err.contains("bogus:xx") && err.contains("schemes"), "{err}");
}

#[test]
fn eval_runs_explicit_task_files_and_writes_one_line_per_task() {
    let dir = tempfile::tempdir().unwrap();
    // A task file beside its map (same stem), and one naming its map.
    std::fs::copy(root().join("tests/fixtures/small.json"), dir.path().join("small.json")).unwrap();
    std::fs::write(
        dir.path().join("small.tasks.jsonl"),
        "{\"start\": [0, 0], \"goal\": [5, 4], \"peer_us\": 1.5}\n{\"start\": [0, 4], \"goal\": [5, 0]}\n",
    )
    .unwrap();
    let demo = root().join("maps/city/demo.json");
    std::fs::write(
        dir.path().join("demo.jsonl"),
        format!("{{\"map\": \"{}\", \"start\": [2, 15], \"goal\": [11, 7]}}\n", demo.display()),
    )
    .unwrap();
    let per_task = dir.path().join("out.jsonl");
    let files = [dir.path().join("small.tasks.jsonl"), dir.path().join("demo.jsonl")];
    let out = riskplan(&[
        "eval",
        "--task-file",
        files[0].to_str().unwrap(),
        files[1].to_str().unwrap(),
        "--heuristic",
        "exact,manhattan",
        "--repeat",
        "3",
        "--per-task",
        per_task.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let lines: Vec<Value> =
        std::fs::read_to_string(&per_task).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 6, "3 tasks x 2 heuristics");
    for l in &lines {
        for k in ["map", "start", "goal", "heuristic", "time_us", "labels_expanded", "labels_generated", "verdict"] {
            assert!(!l[k].is_null(), "{k} missing in {l}");
        }
        // Both heuristics are exact: every feasible task is solved optimally.
        assert!(l["verdict"] == "optimal" || l["verdict"] == "infeasible", "{l}");
        assert_eq!(l["length"], l["optimal_length"]);
    }
    assert_eq!(lines[0]["task"]["peer_us"], 1.5, "the task file's own fields are kept");
    let demo_line = lines.iter().find(|l| l["start"] == serde_json::json!([2, 15])).unwrap();
    assert_eq!(demo_line["length"], 21, "the demo route, as `plan` finds it");
    // A task on a blocked cell names the file and the line.
    std::fs::write(
        dir.path().join("bad.jsonl"),
        format!("{{\"map\": \"{}\", \"start\": [14, 2], \"goal\": [11, 7]}}\n", demo.display()),
    )
    .unwrap();
    let (code, err) = stderr_of(&["eval", "--task-file", dir.path().join("bad.jsonl").to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(err.contains("bad.jsonl: line 1") && err.contains("blocked"), "{err}");
}

/// `make demo`'s live half (`sitl/demo.sh`) on the test binary: the daemon
/// flies the bundled goal against the PX4 mock and the replay agrees.
#[test]
fn the_demo_script_runs_to_a_verified_mission() {
    let dir = tempfile::tempdir().unwrap();
    let out = std::process::Command::new("bash")
        .arg(crate::util::root().join("sitl/demo.sh"))
        .current_dir(crate::util::root())
        .env("BIN", env!("CARGO_BIN_EXE_riskplan"))
        .env("OUT", dir.path())
        .env("MAP", "maps/city/demo.json")
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{said}{}", String::from_utf8_lossy(&out.stderr));
    assert!(said.contains("done: 21 moves") && said.contains("verified=True"), "{said}");
}

#[test]
fn an_installed_binary_finds_its_models_and_runtime_from_any_directory() {
    // The layout `make install` writes: PREFIX/bin/riskplan, PREFIX/share/riskplan/{models,lib}.
    let prefix = tempfile::tempdir().unwrap();
    let share = prefix.path().join("share/riskplan");
    std::fs::create_dir_all(prefix.path().join("bin")).unwrap();
    std::fs::create_dir_all(&share).unwrap();
    let bin = prefix.path().join("bin/riskplan");
    std::fs::copy(env!("CARGO_BIN_EXE_riskplan"), &bin).unwrap();
    let root = crate::util::root();
    std::os::unix::fs::symlink(root.join("models"), share.join("models")).unwrap();
    let capi = glob::glob(&format!("{}/.venv/lib/python3*/site-packages/onnxruntime/capi", root.display()))
        .unwrap()
        .find_map(Result::ok)
        .expect("make setup installs the onnxruntime wheel");
    std::os::unix::fs::symlink(capi, share.join("lib")).unwrap();
    let elsewhere = tempfile::tempdir().unwrap();
    let map = root.join("maps/city/demo.json");
    let out = std::process::Command::new(&bin)
        .args(["plan", "--map", map.to_str().unwrap(), "--from", "2,15", "--to", "11,7", "--heuristic", "focal"])
        .current_dir(elsewhere.path())
        .env_remove("RISKPLAN_MODELS")
        .env_remove("RISKPLAN_ORT_LIB")
        .env_remove("ORT_DYLIB_PATH")
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{said}{}", String::from_utf8_lossy(&out.stderr));
    assert!(said.contains("route: 21 moves") && said.contains("length guarantee: optimal"), "{said}");
}

#[test]
fn logs_are_plain_text_off_a_terminal_or_json_lines_when_asked() {
    // A city map of a size with no city model: riskmap2 warns that it uses the general one.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("maps");
    let made = riskplan(&[
        "gen-maps",
        "--kind",
        "city",
        "--size",
        "24",
        "--count",
        "1",
        "--seed",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(made.status.success(), "{}", String::from_utf8_lossy(&made.stderr));
    let map = out.join("city-24.json");
    let args = |json: bool| {
        let mut a =
            vec!["plan", "--map", map.to_str().unwrap(), "--from", "0,0", "--to", "5,5", "--heuristic", "riskmap2"];
        if json {
            a.splice(0..0, ["--log-format", "json"]);
        }
        a.into_iter().map(String::from).collect::<Vec<_>>()
    };
    let text = riskplan(&args(false).iter().map(String::as_str).collect::<Vec<_>>());
    let err = String::from_utf8_lossy(&text.stderr);
    assert!(err.contains("WARN") && err.contains("no city model"), "{err}");
    assert!(!err.contains('\u{1b}'), "no colour codes when stderr is not a terminal: {err:?}");
    let json = riskplan(&args(true).iter().map(String::as_str).collect::<Vec<_>>());
    let line = String::from_utf8_lossy(&json.stderr).lines().next().unwrap_or_default().to_string();
    let v: Value = serde_json::from_str(&line).unwrap_or_else(|e| panic!("{e}: {line}"));
    assert_eq!(v["level"], "WARN");
    assert!(v["fields"]["message"].as_str().unwrap().contains("no city model"), "{v}");
    let route =
        |o: &std::process::Output| String::from_utf8_lossy(&o.stdout).lines().next().unwrap_or_default().to_string();
    assert_eq!(route(&json), route(&text), "the format changes the log, not the answer");
}

#[test]
fn the_readme_picture_is_what_plan_draws_now() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("demo-route.png");
    let map = root().join("maps/city/demo.json");
    let o = riskplan(&[
        "plan",
        "--map",
        map.to_str().unwrap(),
        "--from",
        "2,15",
        "--to",
        "11,7",
        "--png",
        png.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let now = std::fs::read(&png).unwrap();
    let committed = std::fs::read(root().join("docs/demo-route.png")).unwrap();
    assert!(now == committed, "docs/demo-route.png is older than the drawing code: run `make docs` and commit it");
}

#[test]
fn long_jobs_report_progress_in_lines_off_a_terminal() {
    let run = |every_ms: &str| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_riskplan"))
            .args(["eval", "--maps", "maps/random16/*.json", "--tasks", "3", "--heuristic", "exact"])
            .current_dir(root())
            .env("RISKPLAN_PROGRESS_MS", every_ms)
            .output()
            .unwrap();
        assert!(out.status.success());
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let every = run("0");
    assert!(every.contains("eval 30 maps: 1/3 tasks (33%)") && every.contains("3/3 tasks (100%)"), "{every}");
    // Every few seconds: a job this short says only that it is done.
    let sparse = run("5000");
    assert_eq!(sparse.lines().filter(|l| l.contains("tasks (")).count(), 1, "{sparse}");
    assert!(sparse.contains("3/3 tasks (100%)"), "{sparse}");
}

/// `--legs shortest` end to end: the JSON says so, flies fewer metres than
/// the straight legs with the same grid route, its waypoints pass the
/// independent leg checker, and the mission file `plan --out` writes
/// (passed by the same gate as an upload) holds one waypoint per leg end.
#[test]
fn the_shortest_flight_flies_fewer_metres_and_passes_the_checker_and_the_gate() {
    use riskplan::check::check_legs;
    use riskplan::mission::legs::planning_margin_cells;
    let map = root().join("maps/city/demo.json").display().to_string();
    let (code, straight) = plan_json(&map, "2,15", "11,7", &[]);
    assert_eq!(code, 0);
    let (code, shortest) = plan_json(&map, "2,15", "11,7", &["--legs", "shortest"]);
    assert_eq!(code, 0);
    assert_eq!(shortest["legs"], "shortest");
    assert_eq!(shortest["path"], straight["path"], "the grid route, the query's optimum, is the same");
    let (s, f) = (straight["flown_m"].as_f64().unwrap(), shortest["flown_m"].as_f64().unwrap());
    assert!(f < s - 1.0, "shortest {f} m, straight {s} m");
    let m = load_map(Path::new(&map), &LoadOptions::default()).unwrap();
    let points = cells_of(&shortest["waypoints"]);
    let v = check_legs(
        &m.grid,
        &points,
        Cell::new(2, 15),
        Cell::new(11, 7),
        0.9,
        planning_margin_cells(m.georef.cell_size_m),
    );
    assert!(v.ok(), "{:?}", v.violations);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m.plan");
    let o = riskplan(&[
        "plan",
        "--map",
        &map,
        "--from",
        "2,15",
        "--to",
        "11,7",
        "--legs",
        "shortest",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let file = riskplan::mission::plan_file::read_plan_file(&out).unwrap();
    let waypoints = file.mission.iter().filter(|i| i.command == 16).count(); // MAV_CMD_NAV_WAYPOINT
    assert_eq!(waypoints, points.len() - 1, "one waypoint per leg end after the take-off");
}
