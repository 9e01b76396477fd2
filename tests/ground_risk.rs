//! The ground-risk numbers against the `casex` package (PyPI; the JARUS
//! SORA Annex F tables and critical-area models, by the Annex's authors):
//! the critical area of each Annex F class and of other aircraft at other
//! impact angles, and the threshold `--tls` gives.

use crate::util::{riskplan, root};
use riskplan::grid::ground_risk::{threshold_for, Aircraft, CLASSES};
use serde_json::Value;

/// casex's `CriticalAreaModels.critical_area` (JARUS model, inert, Annex
/// F's friction and restitution) for each (width, mass, cruise speed, angle).
fn casex_areas(cases: &[(f64, f64, f64, f64)]) -> Vec<f64> {
    let script = r#"
import json, sys, warnings
warnings.simplefilter("ignore")
import casex
out = []
for w, m, v, a in json.loads(sys.argv[1]):
    ac = casex.AircraftSpecs(casex.enums.AircraftType.GENERIC, w, m)
    ac.set_friction_coefficient(0.65)
    ac.set_coefficient_of_restitution(0.8 if w <= 1 else casex.AnnexFParms.CoR_from_impact_angle(a))
    out.append(float(casex.CriticalAreaModels().critical_area(ac, 0.65 * v, a)[0]))
print(json.dumps(out))
"#;
    let args = serde_json::to_string(&cases.iter().map(|c| [c.0, c.1, c.2, c.3]).collect::<Vec<_>>()).unwrap();
    let out = std::process::Command::new(root().join(".venv/bin/python"))
        .args(["-c", script, &args])
        .output()
        .expect("the test venv's python (make setup)");
    assert!(out.status.success(), "casex: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice::<Vec<f64>>(&out.stdout).unwrap()
}

#[test]
fn the_critical_area_is_casexs() {
    let mut cases: Vec<(f64, f64, f64, f64)> = CLASSES.iter().map(|&(w, m, v)| (w, m, v, 35.0)).collect();
    cases.extend([
        (2.0, 10.0, 20.0, 35.0),
        (2.0, 10.0, 20.0, 60.0),
        (5.0, 200.0, 40.0, 20.0),
        (0.8, 2.0, 15.0, 10.0),
        (12.0, 1500.0, 60.0, 45.0),
        (3.0, 50.0, 35.0, 80.0),
        (1.5, 4.0, 18.0, 35.0),
    ]);
    let theirs = casex_areas(&cases);
    for (&(w, m, v, a), want) in cases.iter().zip(&theirs) {
        let ours = Aircraft { width_m: w, mass_kg: m, cruise_mps: v, impact_angle_deg: a }.critical_area_m2();
        assert!(
            (ours - want).abs() <= 1e-9 * want.max(1.0),
            "{w} m, {m} kg, {v} m/s, {a}°: {ours} m² vs casex {want} m²"
        );
    }
}

#[test]
fn a_target_level_of_safety_sets_the_threshold_and_the_density_model_reads_the_aircraft() {
    let map = root().join("maps/city/demo.json");
    let plan = |extra: &[&str]| {
        let mut args = vec!["plan", "--map", map.to_str().unwrap(), "--from", "2,15", "--to", "11,7"];
        args.extend_from_slice(extra);
        riskplan(&args)
    };
    // The demo map's risks are far above what a TLS of 1e-6 allows: no route, at that threshold.
    let o = plan(&["--tls", "1e-6", "--flight-hours", "0.5"]);
    let said = String::from_utf8_lossy(&o.stdout);
    let t = threshold_for(1e-6, 0.5).unwrap();
    assert_eq!(o.status.code(), Some(3), "{said}");
    assert!(said.contains(&format!("below the threshold {t}")), "{said}");
    // A TLS loose enough over a long enough flight allows the route.
    let o = plan(&["--tls", "0.02", "--flight-hours", "10"]);
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && said.contains(&format!("(threshold {})", threshold_for(0.02, 10.0).unwrap())),
        "{said}"
    );
    // Either, not both; and both halves.
    assert_eq!(plan(&["--tls", "1e-6", "--flight-hours", "0.5", "--threshold", "0.9"]).status.code(), Some(2));
    assert_eq!(plan(&["--tls", "1e-6"]).status.code(), Some(2));
    assert_eq!(plan(&["--tls", "-1", "--flight-hours", "1"]).status.code(), Some(2));
    // The density model with an aircraft: its critical area, named back in the description.
    let m = riskplan::grid::geotiff::RiskModel::parse("density:aircraft=3m,rate=1e-4,shelter=0.5").unwrap();
    let area = Aircraft::class(3.0).unwrap().critical_area_m2();
    let riskplan::grid::geotiff::RiskModel::Density { area_m2, failure_per_m, .. } = m else { panic!("{m:?}") };
    assert_eq!(area_m2, area);
    assert!((failure_per_m.unwrap() - 1e-4 / (35.0 * 3600.0)).abs() < 1e-20);
    let at_25 = m.at_cell_size(25.0);
    let v: Value = serde_json::json!(at_25.describe());
    assert!(v.as_str().unwrap().starts_with(&format!("density:area={area}")), "{v}");
}
