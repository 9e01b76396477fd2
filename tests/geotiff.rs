//! GeoTIFF maps written by GDAL (the `rasterio` wheel in the test venv):
//! every resampled cell checked against GDAL/PROJ's own transforms
//! (`tests/geotiff_oracle.py`), in EPSG:4326 and UTM north and south, with
//! nodata and a population-density band; `import` plans the same routes as
//! the GeoTIFF; GeoTIFF maps upload to the mock and run in the daemon;
//! unusable rasters are refused with their reason.

use crate::daemon::{wait_for, Daemon};
use crate::util::sitl::{python, Sitl};
use crate::util::{home_on, riskplan, root};
use serde_json::Value;
use std::path::Path;
use std::process::Command;

const DENSITY: &str = "density:area=20,failure=0.01";

fn oracle(args: &[&str]) -> (bool, String) {
    let out = Command::new(python()).arg(root().join("tests/geotiff_oracle.py")).args(args).output().unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    (out.status.success(), text)
}

fn rasters(dir: &Path) {
    let (ok, text) = oracle(&["write", dir.to_str().unwrap()]);
    assert!(ok, "rasterio wrote no GeoTIFFs: {text}");
}

fn run(args: &[&str]) -> (i32, String, String) {
    let out = riskplan(args);
    (
        out.status.code().unwrap(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Free cells near the north-west and south-east corners of an imported map
/// (the rasters keep those corners risk-free).
fn corners(json: &Path) -> (String, String) {
    let m: Value = serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap();
    let (w, h) = (m["width"].as_u64().unwrap(), m["height"].as_u64().unwrap());
    let free = |x: u64, y: u64| m["risk"][y as usize][x as usize].as_f64().unwrap() < 1.0;
    let pick = |xs: Vec<u64>, ys: Vec<u64>| {
        for &y in &ys {
            for &x in &xs {
                if free(x, y) {
                    return format!("{x},{y}");
                }
            }
        }
        panic!("no free corner cell in {}", json.display())
    };
    (pick((1..4).collect(), (1..4).collect()), pick((w - 4..w - 1).rev().collect(), (h - 4..h - 1).rev().collect()))
}

#[test]
fn every_cell_of_gdal_written_geotiffs_matches_gdals_own_transforms() {
    let dir = tempfile::tempdir().unwrap();
    rasters(dir.path());
    let cases: &[(&str, &[&str])] = &[
        ("wgs84", &[]),
        ("utm", &[]),
        ("utm_south", &[]),
        ("density", &["--risk-model", DENSITY]),
        // nodata 1e30 in a float32 band: GDAL compares it as a float32 (so must riskplan).
        ("density_f32", &["--risk-model", DENSITY]),
        ("utm", &["--cell-size", "25"]),
        // Past 180°E: the pixels east of the antimeridian are read, not blocked.
        ("antimeridian", &[]),
    ];
    for (k, (name, extra)) in cases.iter().enumerate() {
        let tif = dir.path().join(format!("{name}.tif"));
        let json = dir.path().join(format!("{name}-{k}.json"));
        let mut args = vec!["import", tif.to_str().unwrap(), "--out", json.to_str().unwrap()];
        args.extend_from_slice(extra);
        let (code, out, err) = run(&args);
        assert_eq!(code, 0, "{name}: {out}{err}");
        let mut check = vec!["check", tif.to_str().unwrap(), json.to_str().unwrap()];
        if let Some(i) = extra.iter().position(|a| *a == "--risk-model") {
            check.extend_from_slice(&["--risk-model", extra[i + 1]]);
        }
        let (ok, text) = oracle(&check);
        assert!(ok, "{name} {extra:?}: {text}");
        assert!(text.contains(", 0 differ"), "{text}");
        let m: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        let blocked = m["risk"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|r| r.as_array().unwrap())
            .filter(|v| v.as_f64() == Some(1.0))
            .count();
        assert!(blocked > 0, "{name}: nodata and the rasters' blocked pixels block cells");
        assert_eq!(m["generator"]["kind"], "geotiff");
        // The cell size defaults to the raster's pixel (UTM: 10 m, 20 m, 25 m).
        let c = m["cell_size_m"].as_f64().unwrap();
        let want = match (*name, extra.is_empty()) {
            ("utm", true) => Some(10.0),
            ("utm_south", _) => Some(20.0),
            ("density" | "density_f32", _) => Some(25.0),
            ("utm", false) => Some(25.0),
            _ => None,
        };
        if let Some(want) = want {
            assert!((c - want).abs() / want < 0.002, "{name}: cell {c} m, pixel {want} m");
        }
    }
}

#[test]
fn a_geotiff_plans_the_same_routes_as_its_import_and_uploads() {
    let dir = tempfile::tempdir().unwrap();
    rasters(dir.path());
    for (name, model) in [("wgs84", "direct"), ("utm", "direct"), ("utm_south", "direct"), ("density", DENSITY)] {
        let tif = dir.path().join(format!("{name}.tif"));
        let json = dir.path().join(format!("{name}.json"));
        let (code, out, err) =
            run(&["import", tif.to_str().unwrap(), "--out", json.to_str().unwrap(), "--risk-model", model]);
        assert_eq!(code, 0, "{out}{err}");
        let (from, to) = corners(&json);
        let plan = |map: &Path| {
            let (code, out, err) = run(&[
                "plan",
                "--map",
                map.to_str().unwrap(),
                "--risk-model",
                model,
                "--from",
                &from,
                "--to",
                &to,
                "--json",
            ]);
            assert_eq!(code, 0, "{name} {}: {out}{err}", map.display());
            serde_json::from_str::<Value>(&out).unwrap()
        };
        let (a, b) = (plan(&tif), plan(&json));
        assert_eq!(a["path"], b["path"], "{name}: the import plans the same route");
        assert_eq!(a["waypoints"], b["waypoints"]);
        assert_eq!(a["length"], b["length"]);
    }
    // A GeoTIFF map uploads (PX4 mock), checked and verified like any map.
    let tif = dir.path().join("utm.tif");
    let (from, to) = corners(&dir.path().join("utm.json"));
    let ap = Sitl::mock(&["--home", &home_on(&dir.path().join("utm.json"), &from, &Default::default())]);
    let (code, out, err) =
        run(&["upload", "--link", &ap.link, "--map", tif.to_str().unwrap(), "--from", &from, "--to", &to, "--json"]);
    assert_eq!(code, 0, "{out}{err}");
    let v: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["status"], "uploaded");
    assert_eq!(v["verified"], true);
    assert_eq!(ap.stored()["mission"].as_array().unwrap().len(), v["items"].as_array().unwrap().len());
}

#[test]
fn the_daemon_flies_goals_on_a_geotiff_map() {
    let dir = tempfile::tempdir().unwrap();
    rasters(dir.path());
    let tif = dir.path().join("density.tif");
    let json = dir.path().join("density.json");
    let (code, out, err) =
        run(&["import", tif.to_str().unwrap(), "--out", json.to_str().unwrap(), "--risk-model", DENSITY]);
    assert_eq!(code, 0, "{out}{err}");
    let (from, to) = corners(&json);
    let ap = Sitl::mock(&["--home", &home_on(&json, &from, &Default::default())]);
    let extra = format!("||risk_model = \"{DENSITY}\"");
    let cfg = Daemon::config(dir.path(), &ap.link, &tif, &extra);
    let (code, out, err) = run(&["daemon", "--config", cfg.to_str().unwrap(), "--check"]);
    assert_eq!(code, 0, "{out}{err}");
    let mut d = Daemon::start(dir.path(), &[]);
    let cell = |s: &str| s.replace(',', ", ");
    d.drop_goal(
        "t.json",
        &format!(r#"{{"id": "t", "goal": {{"cell": [{}]}}, "start": {{"cell": [{}]}}}}"#, cell(&to), cell(&from)),
    );
    wait_for("the goal on the GeoTIFF map", 30, || {
        d.result("done", "t").is_some() || d.result("failed", "t").is_some()
    });
    let done = d.result("done", "t").unwrap_or_else(|| panic!("{:?}", d.result("failed", "t")));
    assert_eq!(done["upload"]["verified"], true, "{done}");
    d.stop();
    // A bad risk model in the configuration is refused by name.
    let bad = Daemon::config(dir.path(), &ap.link, &tif, "||risk_model = \"density:area=-1\"");
    let (code, _, err) = run(&["daemon", "--config", bad.to_str().unwrap(), "--check"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("planner.risk_model"), "{err}");
}

#[test]
fn unusable_geotiffs_are_refused_with_their_reason() {
    let dir = tempfile::tempdir().unwrap();
    rasters(dir.path());
    let p = |n: &str| dir.path().join(n).display().to_string();
    let out = p("x.json");
    for (args, words) in [
        (vec!["import", &p("rgb.tif"), "--out", &out], "3 bands"),
        (vec!["import", &p("mercator.tif"), "--out", &out], "EPSG:3857"),
        (vec!["import", &p("density.tif"), "--out", &out], "--risk-model density"),
        (vec!["import", &p("utm.tif"), "--out", &out, "--risk-model", "density:shelter=1"], "shelter"),
        (vec!["plan", "--map", &p("utm.tif"), "--origin", "47,8", "--from", "1,1", "--to", "2,2"], "--origin"),
    ] {
        let (code, o, err) = run(&args);
        assert_eq!(code, 2, "{args:?}: {o}{err}");
        assert!(err.contains(words), "{args:?}: {err}");
        assert!(!Path::new(&out).exists(), "nothing written");
    }
    std::fs::write(p("junk.tif"), b"II*\0not a tiff at all").unwrap();
    let (code, _, err) = run(&["import", &p("junk.tif"), "--out", &out]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("junk.tif") && err.contains("TIFF"), "{err}");
}
