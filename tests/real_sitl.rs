//! End-to-end tests against the real autopilots: ArduPilot's ArduCopter
//! SITL and PX4's SIH SITL (`../shared/sitl/`, or `$ARDUPILOT_SITL` and
//! `$PX4_SITL`). They are ignored by `cargo test`; `make test-sitl` runs
//! them. Each test starts its own SITL instance (its own ports) and stops
//! it by its process id, so they run in parallel.
//!
//! What they show: `riskplan upload --fence` verifies on both; download,
//! clear and WPL refusal; the mocks' read-backs agree item by item with
//! the real ones (the differential test that keeps the mocks honest); the
//! daemon completes goals with and without a start; a flown mission stays
//! inside its route's cells at 5 m cells (20 m cells: the in-air tests'
//! first missions); each footprint row that the autopilots fly differently
//! from the straight legs (ArduCopter's loiter circle, PX4's acceptance
//! radius) holds the track, and what they cannot fly is refused; goals and
//! a map update arriving mid-flight keep the whole track in checked cells;
//! uploads through a faulty radio (`util/faulty.rs`) verify on both.

use crate::daemon::{wait_for, Daemon};
use crate::util::faulty::{Faults, FaultyLink};
use crate::util::real::{runtime, Kind, RealSitl, HOME};
use crate::util::sitl::{python, Sitl};
use crate::util::{cells_of, riskplan, root};
use riskplan::grid::{Cell, GeoRef, LatLon};
use riskplan::link::{ops, Link, LinkConfig, TransferConfig};
use riskplan::mission::footprint::{flown_path, Leg};
use riskplan::mission::{Flavour, FlightParams, MissionItem, MissionType, VehicleFix};
use serde_json::{json, Value};
use std::path::Path;
use std::process::Command;

const DEMO: &str = "maps/city/demo.json";

fn run_json(args: &[&str]) -> (i32, Value) {
    let out = riskplan(args);
    let text = String::from_utf8_lossy(&out.stdout);
    let v = serde_json::from_str(text.trim()).unwrap_or(Value::Null);
    assert!(out.status.code().is_some(), "riskplan {args:?} was killed: {}", String::from_utf8_lossy(&out.stderr));
    if v.is_null() || out.status.code() != Some(0) {
        eprintln!("riskplan {args:?}: stdout {text}, stderr {}", String::from_utf8_lossy(&out.stderr));
    }
    (out.status.code().unwrap(), v)
}

fn upload_demo(s: &RealSitl, extra: &[&str]) -> Value {
    let mut args =
        vec!["upload", "--link", &s.link, "--map", DEMO, "--from", "2,15", "--to", "11,7", "--fence", "--json"];
    args.extend_from_slice(extra);
    let (code, v) = run_json(&args);
    assert_eq!(code, 0, "{:?} upload {extra:?}: {v}", s.kind);
    assert_eq!(v["status"], "uploaded");
    assert_eq!(v["verified"], true, "{v}");
    assert_eq!(v["vehicle_state"], json!({"fence": "new", "mission": "new"}));
    v
}

fn plan_with_rally(dir: &Path) -> std::path::PathBuf {
    let p = dir.join("rally.plan");
    let plan = json!({
        "fileType": "Plan", "version": 1, "groundStation": "riskplan tests",
        "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 5, "hoverSpeed": 5,
            "plannedHomePosition": [HOME.0, HOME.1, HOME.2],
            "items": [
                {"type": "SimpleItem", "autoContinue": true, "command": 22, "doJumpId": 1, "frame": 3,
                 "params": [0, 0, 0, null, HOME.0, HOME.1, 30]},
                {"type": "SimpleItem", "autoContinue": true, "command": 16, "doJumpId": 2, "frame": 3,
                 "params": [0, 0, 0, null, HOME.0 + 0.0003, HOME.1, 30]}
            ]},
        "geoFence": {"version": 2, "circles": [], "polygons": []},
        "rallyPoints": {"version": 2, "points": [[HOME.0 + 0.0002, HOME.1, 40.0], [HOME.0 + 0.0001, HOME.1 - 0.0002, 35.0]]}
    });
    std::fs::write(&p, plan.to_string()).unwrap();
    p
}

fn lists_round_trip(kind: Kind) {
    let s = RealSitl::start(kind, 1);
    upload_demo(&s, &[]);
    upload_demo(&s, &["--speed", "4", "--end", "rtl"]);
    let dir = tempfile::tempdir().unwrap();
    let plan = plan_with_rally(dir.path());
    let (code, v) = run_json(&["upload", "--link", &s.link, "--plan", plan.to_str().unwrap(), "--map", DEMO, "--json"]);
    assert_eq!(code, 0, "{v}");
    assert_eq!(v["rally_items"], 2);
    assert_eq!(v["vehicle_state"], json!({"rally": "new", "mission": "new"}));
    for (t, n) in [("mission", if kind == Kind::ArduPilot { 3 } else { 2 }), ("rally", 2)] {
        let out = dir.path().join(format!("{t}.plan"));
        let o = riskplan(&["download", "--link", &s.link, "--type", t, "--out", out.to_str().unwrap()]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let said = String::from_utf8_lossy(&o.stdout);
        assert!(said.contains(&format!("downloaded {n} {t} items")), "{said}");
    }
    let wpl = dir.path().join("f.waypoints");
    let o = riskplan(&["download", "--link", &s.link, "--type", "fence", "--out", wpl.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "a fence cannot be written as WPL");
    assert!(!wpl.exists());
    for t in ["mission", "fence", "rally"] {
        let o = riskplan(&["clear", "--link", &s.link, "--type", t]);
        assert!(o.status.success(), "clear {t}: {}", String::from_utf8_lossy(&o.stderr));
    }
    let rt = runtime();
    rt.block_on(async {
        let (link, ap) = Link::connect(&LinkConfig::new(&s.link)).await.unwrap();
        for t in [MissionType::Fence, MissionType::Rally] {
            let back = ops::download(&link, &ap, t, TransferConfig::default()).await.unwrap();
            assert!(back.is_empty(), "{t:?} cleared: {back:?}");
        }
    });
}

#[test]
#[ignore = "needs the real SITLs: make test-sitl"]
fn ardupilot_upload_download_clear_every_list() {
    lists_round_trip(Kind::ArduPilot);
}

#[test]
#[ignore = "needs the real SITLs: make test-sitl"]
fn px4_upload_download_clear_every_list() {
    lists_round_trip(Kind::Px4);
}

/// Every command and frame riskplan sends, in every list.
fn differential_lists(kind: Kind) -> Vec<(MissionType, Vec<MissionItem>)> {
    let at = |cmd: u16, frame: u8, dlat: f64, alt: f32, t: MissionType| {
        MissionItem::at(cmd, frame, HOME.0 + dlat, HOME.1, alt, t)
    };
    use MissionType::*;
    let mut mission = Vec::new();
    if kind == Kind::ArduPilot {
        mission.push(at(16, 0, 0.0, 0.0, Mission));
    }
    let mut takeoff = at(22, 6, 0.0, 30.0, Mission);
    takeoff.params[3] = f32::NAN; // yaw unset, as a plan file's null
    mission.push(takeoff);
    let mut speed = at(178, 2, 0.0, 0.0, Mission);
    (speed.x, speed.y, speed.params) = (0, 0, [1.0, 4.0, -1.0, 0.0]);
    mission.push(speed);
    let mut wp = at(16, 6, 2e-4, 30.0, Mission);
    wp.params[1] = 1.5; // acceptance radius
    mission.push(wp);
    mission.push(at(16, 3, 3e-4, 30.0, Mission));
    mission.push(at(16, 5, 4e-4, 50.0, Mission));
    mission.push(at(21, 6, 5e-4, 0.0, Mission));
    let mut rtl = at(20, 2, 0.0, 0.0, Mission);
    (rtl.x, rtl.y) = (0, 0);
    mission.push(rtl);
    let mut fence = Vec::new();
    for (k, (dlat, dlon)) in [(-1e-3, -1e-3), (1e-3, -1e-3), (1e-3, 1e-3), (-1e-3, 1e-3)].iter().enumerate() {
        let mut v = MissionItem::at(5001, if k == 0 { 0 } else { 5 }, HOME.0 + dlat, HOME.1 + dlon, 0.0, Fence);
        v.params[0] = 4.0;
        fence.push(v);
    }
    for (dlat, dlon) in [(2e-4, 2e-4), (3e-4, 2e-4), (3e-4, 3e-4)] {
        let mut v = MissionItem::at(5002, 0, HOME.0 + dlat, HOME.1 + dlon, 0.0, Fence);
        v.params[0] = 3.0;
        fence.push(v);
    }
    let rally = vec![at(5100, 0, 1e-4, 40.0, Rally), at(5100, 6, 2e-4, 40.0, Rally), at(5100, 3, 3e-4, 45.0, Rally)];
    let mut lists = vec![(Mission, mission), (Fence, fence), (Rally, rally)];
    for (_, l) in &mut lists {
        riskplan::mission::renumber(l);
    }
    lists
}

fn read_back(link_addr: &str, lists: &[(MissionType, Vec<MissionItem>)]) -> Vec<Vec<MissionItem>> {
    runtime().block_on(async {
        let (link, ap) = Link::connect(&LinkConfig::new(link_addr)).await.unwrap();
        let t = TransferConfig::default();
        let mut out = Vec::new();
        for (mt, items) in lists {
            let r = ops::upload_list(&link, &ap, items, *mt, false, t, &ops::Cancel::never()).await;
            assert!(r.is_ok(), "{link_addr} {mt:?}: {:?}", r.err());
            let back = ops::download(&link, &ap, *mt, t).await.unwrap();
            // And riskplan's own verification accepts it.
            ops::compare(items, &back, *mt, ap.flavour).unwrap_or_else(|e| panic!("{link_addr}: {e}"));
            out.push(back);
        }
        out
    })
}

fn differential(kind: Kind) {
    let real = RealSitl::start(kind, 1);
    let flavour = kind.name();
    let home = format!("{},{},{}", HOME.0, HOME.1, HOME.2);
    let mock = Sitl::mock(&["--flavour", flavour, "--home", &home]);
    let lists = differential_lists(kind);
    let from_real = read_back(&real.link, &lists);
    let from_mock = read_back(&mock.link, &lists);
    for (((t, _), r), m) in lists.iter().zip(&from_real).zip(&from_mock) {
        assert_eq!(r.len(), m.len(), "{kind:?} {t:?}");
        for (a, b) in r.iter().zip(m) {
            if kind == Kind::ArduPilot && *t == MissionType::Mission && a.seq == 0 {
                // Home: the real one is where the simulated GPS puts it.
                assert_eq!((a.command, a.frame), (b.command, b.frame), "home item");
                continue;
            }
            assert!(
                a.same_as(b) && a.current == b.current,
                "{kind:?} {t:?} item {}: the real SITL and the mock differ:\n real {a:?}\n mock {b:?}",
                a.seq
            );
        }
    }
}

#[test]
#[ignore = "needs the real SITLs: make test-sitl"]
fn ardupilot_mock_reads_back_as_the_real_one() {
    differential(Kind::ArduPilot);
}

#[test]
#[ignore = "needs the real SITLs: make test-sitl"]
fn px4_mock_reads_back_as_the_real_one() {
    differential(Kind::Px4);
}

#[test]
#[ignore = "needs the real SITLs: make test-sitl"]
fn a_fence_too_large_for_the_autopilot_is_merged_to_fit() {
    let s = RealSitl::ardupilot("", 1);
    // 54 blocked-cell rectangles on this map: 220 vertices, four times what ArduPilot stores.
    let map = "maps/random16/random-16-001.json";
    // The vehicle stands on the demo map's start, not on this map: it is said to be moved there.
    let args = [
        "upload",
        "--link",
        &s.link,
        "--map",
        map,
        "--from",
        "3,0",
        "--start-elsewhere",
        "--to",
        "12,15",
        "--fence",
        "--json",
    ];
    let out = riskplan(&args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["verified"], true);
    assert!(String::from_utf8_lossy(&out.stderr).contains("merged into"), "says what was merged");
}

/// The demo map at another cell size, georeferenced so that the start cell
/// (2, 15) is centred on the SITL's home; no geofence polygons (they are
/// drawn for 20 m cells).
fn demo_at(cell_m: f64, dir: &Path) -> std::path::PathBuf {
    let mut map: Value = serde_json::from_str(&std::fs::read_to_string(root().join(DEMO)).unwrap()).unwrap();
    let at_home = GeoRef { origin: LatLon { lat: HOME.0, lon: HOME.1 }, cell_size_m: cell_m };
    let origin = at_home.grid_to_latlon(-2.5, -15.5);
    map["cell_size_m"] = json!(cell_m);
    map["origin"] = json!({"lat": origin.lat, "lon": origin.lon});
    map["flight_alt_m"] = json!(if cell_m < 10.0 { 10.0 } else { 30.0 });
    map.as_object_mut().unwrap().remove("geofence");
    let p = dir.join(format!("demo-{cell_m}m.json"));
    std::fs::write(&p, map.to_string()).unwrap();
    p
}

/// The largest distance (m) of a tracked point from the route's cells (0 inside them).
fn distance_outside(georef: &GeoRef, route: &[Cell], p: LatLon) -> f64 {
    let (gx, gy) = georef.latlon_to_grid(p);
    route
        .iter()
        .map(|c| {
            let dx = (c.x as f64 - gx).max(gx - (c.x as f64 + 1.0)).max(0.0);
            let dy = (c.y as f64 - gy).max(gy - (c.y as f64 + 1.0)).max(0.0);
            dx.hypot(dy) * georef.cell_size_m
        })
        .fold(f64::INFINITY, f64::min)
}

/// The distance (m) of a tracked point from the route's centre line (cell centre to cell centre).
fn distance_from_centre_line(georef: &GeoRef, route: &[Cell], p: LatLon) -> f64 {
    let (gx, gy) = georef.latlon_to_grid(p);
    let centre = |c: &Cell| (c.x as f64 + 0.5, c.y as f64 + 0.5);
    route
        .windows(2)
        .map(|w| {
            let ((ax, ay), (bx, by)) = (centre(&w[0]), centre(&w[1]));
            let (dx, dy) = (bx - ax, by - ay);
            let t = (((gx - ax) * dx + (gy - ay) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
            (gx - ax - t * dx).hypot(gy - ay - t * dy) * georef.cell_size_m
        })
        .fold(f64::INFINITY, f64::min)
}

/// Flies `from` -> `to` on the demo map at `cell_m` m cells with `--legs legs`
/// (`from` must be the SITL's home cell, 2,15: the vehicle takes off where it
/// stands and flies from there to the first waypoint)
/// and checks that the track stays inside the cells the mission's legs cross
/// (for straight legs: every cell each leg touches with the planner's margin,
/// the cells the independent checker found free).
fn fly(kind: Kind, cell_m: f64, legs: &str, from: &str, to: &str) {
    // ArduCopter at 10x, PX4 at 5x (its lockstep simulation keeps up there on 2 cores).
    let s = RealSitl::start(kind, if kind == Kind::ArduPilot { 10 } else { 5 });
    let dir = tempfile::tempdir().unwrap();
    let map_path = demo_at(cell_m, dir.path());
    let map_arg = map_path.to_str().unwrap();
    let (code, plan) = run_json(&["plan", "--map", map_arg, "--from", from, "--to", to, "--legs", legs, "--json"]);
    assert_eq!(code, 0, "{plan}");
    let points = cells_of(&plan["waypoints"]);
    let mut route = cells_of(&plan["path"]);
    if legs == "straight" {
        assert!(points.iter().zip(&points[1..]).any(|(a, b)| a.x != b.x && a.y != b.y), "a diagonal leg: {plan}");
        let margin = riskplan::mission::legs::planning_margin_cells(cell_m);
        route = points
            .windows(2)
            .flat_map(|p| riskplan::grid::line::leg_cells(p[0], p[1], margin))
            .map(|(x, y)| Cell::new(x as u32, y as u32))
            .collect();
    }
    let track_path = dir.path().join("track.json");
    let (code, v) = run_json(&[
        "upload", "--link", &s.link, "--map", map_arg, "--from", from, "--to", to, "--legs", legs, "--fence", "--json",
    ]);
    assert_eq!(code, 0, "{v}");
    let py_link = s.link.replace("tcpout:", "tcp:");
    let st = Command::new(python())
        .arg(root().join("sitl/fly.py"))
        .args(["--link", &py_link, "--flavour", kind.name(), "--out", track_path.to_str().unwrap()])
        .status()
        .unwrap();
    assert!(st.success(), "the flight did not run: {}", s.log().lines().rev().take(20).collect::<Vec<_>>().join("\n"));
    let flight: Value = serde_json::from_str(&std::fs::read_to_string(&track_path).unwrap()).unwrap();
    assert_eq!(flight["landed"], true, "{kind:?} at {cell_m} m cells did not land and disarm");
    assert_eq!(flight["fence_breaches"], 0);
    let georef =
        GeoRef { origin: LatLon { lat: plan_origin(&map_path).0, lon: plan_origin(&map_path).1 }, cell_size_m: cell_m };
    let track = flight["track"].as_array().unwrap();
    let (mut worst, mut off_line) = (0.0f64, 0.0f64);
    for p in track {
        let (lat, lon, alt) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap(), p[2].as_f64().unwrap());
        if alt > 1.0 {
            worst = worst.max(distance_outside(&georef, &route, LatLon { lat, lon }));
            off_line = off_line.max(distance_from_centre_line(&georef, &points, LatLon { lat, lon }));
        }
    }
    let last = track.last().unwrap();
    let (gx, gy) = georef.latlon_to_grid(LatLon { lat: last[0].as_f64().unwrap(), lon: last[1].as_f64().unwrap() });
    eprintln!(
        "{kind:?}, {cell_m} m cells, {legs} legs: {} points, at most {off_line:.2} m from the centre line, {worst:.2} m outside the route's cells, landed at grid ({gx:.2}, {gy:.2}), {:.0} s",
        track.len(),
        flight["seconds"].as_f64().unwrap()
    );
    assert_eq!(worst, 0.0, "{kind:?} at {cell_m} m cells ({legs} legs) left the legs' cells by {worst:.2} m");
    let goal = to.split_once(',').map(|(x, y)| (x.parse::<f64>().unwrap(), y.parse::<f64>().unwrap())).unwrap();
    assert_eq!((gx.floor(), gy.floor()), goal, "landed on the goal cell");
}

fn plan_origin(map: &Path) -> (f64, f64) {
    let v: Value = serde_json::from_str(&std::fs::read_to_string(map).unwrap()).unwrap();
    (v["origin"]["lat"].as_f64().unwrap(), v["origin"]["lon"].as_f64().unwrap())
}

#[test]
#[ignore = "needs the real SITLs: make test-sitl"]
fn ardupilot_flies_inside_the_straight_legs_at_5_m_cells() {
    fly(Kind::ArduPilot, 5.0, "straight", "2,15", "9,1");
}

#[test]
#[ignore = "needs the real SITLs: make test-sitl"]
fn px4_flies_inside_the_grid_route_at_5_m_cells() {
    fly(Kind::Px4, 5.0, "grid", "2,15", "11,7");
}

fn daemon_goals(kind: Kind) {
    let mut s = RealSitl::start(kind, 5);
    let dir = tempfile::tempdir().unwrap();
    // fly.py speaks as system 246, a ground station the daemon is told to take goals from.
    Daemon::config(dir.path(), &s.link, &root().join(DEMO), "goal_systems = [246]");
    // Killed with -9 while it plans the first goal, then started again: the goal completes once.
    // (The planning delay exists only with --features test-hooks, which make test-sitl sets.)
    let mut d = Daemon::start(dir.path(), &[("RISKPLAN_TEST_PLAN_DELAY_MS", "3000")]);
    d.drop_goal("with-start.json", r#"{"id": "with-start", "goal": {"cell": [11, 7]}, "start": {"cell": [2, 15]}}"#);
    wait_for("the first goal planned", 30, || d.count("goal") >= 1);
    d.kill9();
    let mut d = Daemon::start(dir.path(), &[]);
    d.drop_goal("from-position.json", r#"{"id": "from-position", "goal": {"cell": [11, 7]}}"#);
    for id in ["with-start", "from-position"] {
        wait_for(id, 90, || d.result("done", id).is_some() || d.result("failed", id).is_some());
        let done = d.result("done", id).unwrap_or_else(|| panic!("{kind:?} {id}: {:?}", d.result("failed", id)));
        assert_eq!(done["upload"]["verified"], true, "{done}");
        assert_eq!(done["start"], json!([2, 15]), "{id}: the vehicle's home is the start cell");
    }
    assert_eq!(d.count("done"), 2, "each goal done exactly once");
    // A goal by MAVLink (COMMAND_INT DO_REPOSITION) from a ground station on
    // another port of the autopilot, which routes it to the daemon; the
    // daemon answers ACCEPTED once the mission is verified, and the ground
    // station flies it while the daemon records.
    let map = riskplan::grid::load_map(&root().join(DEMO), &Default::default()).unwrap();
    let to = map.georef.cell_center(Cell::new(11, 7));
    let track = dir.path().join("track.json");
    let flavour = kind.name();
    let st = Command::new(python())
        .arg(root().join("sitl/fly.py"))
        .args(["--link", &s.gcs(), "--flavour", flavour, "--out", track.to_str().unwrap()])
        .args(["--reposition", &format!("{},{}", to.lat, to.lon)])
        .status()
        .unwrap();
    assert!(st.success(), "the reposition goal or its flight failed");
    assert_eq!(d.count("done"), 3, "the reposition goal is done");
    // The autopilot restarts and has lost the mission. It goes up again only if the gate
    // passes it from where the vehicle stands after the restart: at the start cell (where
    // a SITL may put it back), yes; on the goal it flew to, no (a take-off at the start
    // from there would fly a stretch nobody checked).
    s.restart();
    wait_for("the daemon's answer to the restart", 90, || d.count("reupload_refused") + d.count("reuploaded") >= 1);
    let events = d.events();
    let answer = events.iter().find(|e| e["event"] == "reuploaded" || e["event"] == "reupload_refused");
    eprintln!("{kind:?} after the restart: {answer:?}");
    match answer {
        Some(e) if e["event"] == "reuploaded" => assert_eq!(e["ok"], true, "{e}"),
        Some(e) => assert!(e["reason"].as_str().unwrap().contains("NAV_TAKEOFF"), "{e}"),
        None => unreachable!(),
    }
    d.stop();
    {
        // The second daemon's recording (names are riskplan-<ms>.tlog).
        let tlog = std::fs::read_dir(dir.path().join("logs"))
            .unwrap()
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|e| e == "tlog"))
            .max()
            .expect("a recording");
        let (code, rep) = run_json(&["replay", tlog.to_str().unwrap(), "--map", DEMO, "--json"]);
        assert_eq!(code, 0, "{rep}");
        let flights: Vec<&Value> = rep["missions"].as_array().unwrap().iter().map(|m| &m["flight"]).collect();
        let flown =
            flights.iter().find(|f| f["airborne_points"].as_u64().unwrap() > 20).expect("the flight was recorded");
        assert!(flown["safety"].as_f64().unwrap() >= 0.9, "{flown}");
        for f in flights {
            assert_eq!(f["outside_route"], json!([]), "the flown track stayed in the mission's cells: {f}");
        }
    }
}

#[test]
#[ignore = "needs the real SITLs: make test-sitl"]
fn ardupilot_daemon_goals_kill_9_reposition_flight_restart_and_replay() {
    daemon_goals(Kind::ArduPilot);
}

#[test]
#[ignore = "needs the real SITLs: make test-sitl"]
fn px4_daemon_goals_kill_9_reposition_flight_restart_and_replay() {
    daemon_goals(Kind::Px4);
}

#[test]
#[ignore = "needs the real SITLs: make test-sitl"]
fn ardupilot_signing_after_setup_signing_on_serial1() {
    let s = RealSitl::ardupilot("", 1);
    let dir = tempfile::tempdir().unwrap();
    let key = [7u8; 32];
    let key_file = dir.path().join("key.bin");
    std::fs::write(&key_file, key).unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&key_file, std::fs::Permissions::from_mode(0o600)).unwrap();
    }
    let port: u16 = s.link.rsplit(':').next().unwrap().parse().unwrap();
    let serial1 = format!("tcpout:127.0.0.1:{}", port + 2);
    let demo_upload = ["upload", "--map", DEMO, "--from", "2,15", "--to", "11,7", "--json", "--link"];
    let (code, v) = run_json(&[&demo_upload[..], &[serial1.as_str()]].concat());
    assert_eq!(code, 0, "before signing is set, SERIAL1 takes unsigned uploads: {v}");
    // SETUP_SIGNING over SERIAL0, as a ground station on USB would send it.
    let serial0 = s.link.replace("tcpout:", "tcp:");
    let code = format!(
        "import os,time\nos.environ['MAVLINK20']='1'\nfrom pymavlink import mavutil\n\
         m=mavutil.mavlink_connection('{serial0}', source_system=250, source_component=190)\n\
         m.wait_heartbeat(timeout=20)\n\
         ts=int((time.time()-1420070400)*1e5)\n\
         for _ in range(3):\n    m.mav.setup_signing_send(m.target_system, 0, [7]*32, ts)\n    time.sleep(0.3)\n"
    );
    let out = Command::new(python()).args(["-c", &code]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let fast = ["--timeout-ms", "300", "--retries", "2"];
    let args = |signed: bool| {
        let mut a: Vec<String> =
            ["upload", "--link", &serial1, "--map", DEMO, "--from", "2,15", "--to", "11,7", "--json"]
                .iter()
                .map(|s| s.to_string())
                .collect();
        a.extend(fast.iter().map(|s| s.to_string()));
        if signed {
            a.extend(["--signing-key".to_string(), key_file.display().to_string()]);
        }
        a
    };
    let unsigned: Vec<String> = args(false);
    let (code, v) = run_json(&unsigned.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(code, 4, "unsigned traffic on SERIAL1 is ignored once signing is set: {v}");
    assert_eq!(v["vehicle_state"]["mission"], "previous", "{v}");
    let signed: Vec<String> = args(true);
    let (code, v) = run_json(&signed.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(code, 0, "signed upload on SERIAL1: {v}");
    assert_eq!(v["verified"], true);
}

/// Cells of the `checked_cells` of daemon results.
fn checked_cells(results: &[&Value]) -> Vec<Cell> {
    let mut cells: Vec<Cell> = results.iter().flat_map(|r| cells_of(&r["checked_cells"])).collect();
    cells.sort_by_key(|c| (c.y, c.x));
    cells.dedup();
    cells
}

/// A goal, then mid-flight a second goal and then a map update that
/// closes a cell ahead: the daemon plans each from where the vehicle is
/// (ArduCopter held in BRAKE while its items are replaced, PX4 swapped
/// at once) and the whole flown track stays inside the cells the gate
/// checked for the three missions.
fn goals_in_the_air(kind: Kind) {
    let s = RealSitl::start(kind, if kind == Kind::ArduPilot { 10 } else { 5 });
    let dir = tempfile::tempdir().unwrap();
    let map_path = dir.path().join("map.json");
    std::fs::copy(root().join(DEMO), &map_path).unwrap();
    Daemon::config(dir.path(), &s.link, &map_path, "");
    let mut d = Daemon::start(dir.path(), &[]);
    d.drop_goal("first.json", r#"{"id": "first", "goal": {"cell": [11, 7]}}"#);
    wait_for("the first goal", 60, || d.result("done", "first").is_some() || d.result("failed", "first").is_some());
    let first = d.result("done", "first").unwrap_or_else(|| panic!("{:?}", d.result("failed", "first")));
    let staged = dir.path().join("second.staged");
    std::fs::write(&staged, r#"{"id": "second", "goal": {"cell": [14, 14]}}"#).unwrap();
    let drop_second = format!("120:{}:{}", staged.display(), dir.path().join("inbox/second.json").display());
    let track_path = dir.path().join("track.json");
    let mut fly = Command::new(python())
        .arg(root().join("sitl/fly.py"))
        .args(["--link", &s.gcs(), "--flavour", kind.name()])
        .args(["--out", track_path.to_str().unwrap(), "--drop", &drop_second])
        .spawn()
        .unwrap();
    let flying = |fly: &mut std::process::Child| fly.try_wait().unwrap().is_none();
    wait_for("the second goal, mid-flight", 150, || {
        assert!(flying(&mut fly) || d.result("done", "second").is_some(), "the flight ended before the second goal");
        d.result("done", "second").is_some() || d.result("failed", "second").is_some()
    });
    let second = d.result("done", "second").unwrap_or_else(|| panic!("{:?}", d.result("failed", "second")));
    assert_eq!(second["vehicle"]["in_air"], true, "{second}");
    assert_eq!(second["upload"]["held"], kind == Kind::ArduPilot, "ArduCopter is held in BRAKE, PX4 is not");
    assert_eq!(second["upload"]["verified"], true);
    // The map update: a cell two thirds along the second route is closed.
    let path = cells_of(&second["route"]["path"]);
    let closed = path[path.len() * 2 / 3];
    let mut map: Value = serde_json::from_str(&std::fs::read_to_string(&map_path).unwrap()).unwrap();
    map["risk"][closed.y as usize][closed.x as usize] = json!(1.0);
    let new_map = dir.path().join("map.staged");
    std::fs::write(&new_map, map.to_string()).unwrap();
    std::fs::rename(&new_map, &map_path).unwrap();
    wait_for("the replan after the map update", 60, || d.count("replanned") + d.count("replan_failed") >= 1);
    let events = d.events();
    let replanned = events.iter().find(|e| e["event"] == "replanned").unwrap_or_else(|| panic!("{events:?}"));
    assert_eq!(replanned["upload"]["verified"], true);
    let st = fly.wait().unwrap();
    assert!(st.success(), "the flight failed: {}", s.log().lines().rev().take(20).collect::<Vec<_>>().join("\n"));
    let flight: Value = serde_json::from_str(&std::fs::read_to_string(&track_path).unwrap()).unwrap();
    assert_eq!(flight["landed"], true);
    assert_eq!(flight["fence_breaches"], 0);
    let checked = checked_cells(&[&first, &second, replanned]);
    let georef = riskplan::grid::load_map(&map_path, &Default::default()).unwrap().georef;
    let (mut worst, mut in_closed) = (0.0f64, 0usize);
    for p in flight["track"].as_array().unwrap() {
        let (lat, lon, alt) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap(), p[2].as_f64().unwrap());
        if alt > 1.0 {
            let at = LatLon { lat, lon };
            worst = worst.max(distance_outside(&georef, &checked, at));
            let (gx, gy) = georef.latlon_to_grid(at);
            in_closed += usize::from((gx.floor(), gy.floor()) == (closed.x as f64, closed.y as f64));
        }
    }
    let last = flight["track"].as_array().unwrap().last().unwrap().clone();
    let (gx, gy) = georef.latlon_to_grid(LatLon { lat: last[0].as_f64().unwrap(), lon: last[1].as_f64().unwrap() });
    eprintln!(
        "{kind:?}: goals in the air: {} points, {worst:.2} m outside the checked cells ({} cells), {in_closed} in the closed cell {closed}, landed at ({gx:.2}, {gy:.2}), second goal from {}, replan from {}",
        flight["track"].as_array().unwrap().len(),
        checked.len(),
        second["start"],
        replanned["start"]
    );
    assert_eq!(worst, 0.0, "{kind:?} left the checked cells by {worst:.2} m");
    assert_eq!(in_closed, 0, "{kind:?} flew into the cell the map update closed");
    assert_eq!((gx.floor(), gy.floor()), (14.0, 14.0), "landed on the second goal");
    // The recording, replayed on the map as it was at the start: each stretch of the
    // track stays in the cells of the mission it flew, traced from where the vehicle was.
    d.stop();
    let tlog = std::fs::read_dir(dir.path().join("logs"))
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|e| e == "tlog"))
        .expect("a recording");
    let (code, rep) = run_json(&["replay", tlog.to_str().unwrap(), "--map", DEMO, "--json"]);
    assert_eq!(code, 0, "{rep}");
    let missions = rep["missions"].as_array().unwrap();
    assert_eq!(missions.len(), 3, "three missions went up");
    for m in missions {
        assert_eq!(
            m["flight"]["outside_route"],
            json!([]),
            "{kind:?}: replay finds the track in its mission's cells: {m}"
        );
    }
}

#[test]
#[ignore = "needs the real SITLs: make test-sitl"]
fn ardupilot_goal_and_map_update_in_the_air_stay_in_checked_cells() {
    goals_in_the_air(Kind::ArduPilot);
}

#[test]
#[ignore = "needs the real SITLs: make test-sitl"]
fn px4_goal_and_map_update_in_the_air_stay_in_checked_cells() {
    goals_in_the_air(Kind::Px4);
}

/// A map of `n` x `n` free 20 m cells, but for `blocked`, with the SITL's
/// home at the centre of cell (8, 25).
fn open_map(dir: &Path, name: &str, n: usize, blocked: &[(usize, usize)]) -> (std::path::PathBuf, GeoRef) {
    let at_home = GeoRef { origin: LatLon { lat: HOME.0, lon: HOME.1 }, cell_size_m: 20.0 };
    let origin = at_home.grid_to_latlon(-8.5, -25.5);
    let mut risk = vec![vec![0.0f64; n]; n];
    for &(x, y) in blocked {
        risk[y][x] = 1.0;
    }
    let map = json!({"name": name, "width": n, "height": n, "cell_size_m": 20.0, "flight_alt_m": 30.0,
        "origin": {"lat": origin.lat, "lon": origin.lon}, "risk": risk});
    let p = dir.join(format!("{name}.json"));
    std::fs::write(&p, map.to_string()).unwrap();
    (p, GeoRef { origin, cell_size_m: 20.0 })
}

/// A plan file: take off at home to 30 m, then `items` as (command, param2,
/// param3, cell x, cell y) at 30 m relative; the last item is flown as given.
fn square_plan(dir: &Path, name: &str, georef: &GeoRef, items: &[(u16, f64, f64, f64, f64)]) -> std::path::PathBuf {
    let mut list = vec![json!({"type": "SimpleItem", "autoContinue": true, "command": 22, "doJumpId": 1, "frame": 3,
        "params": [0, 0, 0, null, HOME.0, HOME.1, 30]})];
    for (k, &(cmd, p2, p3, x, y)) in items.iter().enumerate() {
        let p = georef.grid_to_latlon(x, y);
        let p1 = if cmd == 18 { 1.0 } else { 0.0 };
        list.push(json!({"type": "SimpleItem", "autoContinue": true, "command": cmd, "doJumpId": k + 2, "frame": 3,
            "params": [p1, p2, p3, 0, p.lat, p.lon, 30]}));
    }
    let plan = json!({"fileType": "Plan", "version": 1, "groundStation": "riskplan tests",
        "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 5, "hoverSpeed": 5,
            "plannedHomePosition": [HOME.0, HOME.1, HOME.2], "items": list},
        "geoFence": {"version": 2, "circles": [], "polygons": []},
        "rallyPoints": {"version": 2, "points": []}});
    let p = dir.join(format!("{name}.plan"));
    std::fs::write(&p, plan.to_string()).unwrap();
    p
}

/// The mission the vehicle holds, read back.
fn held_mission(link: &str) -> Vec<MissionItem> {
    runtime().block_on(async {
        let (link, ap) = Link::connect(&LinkConfig::new(link)).await.unwrap();
        ops::download(&link, &ap, MissionType::Mission, TransferConfig::default()).await.unwrap()
    })
}

/// Flies the plan the vehicle holds (fly.py) and returns its airborne track.
fn fly_held(s: &RealSitl, dir: &Path) -> Vec<LatLon> {
    let track_path = dir.join("track.json");
    let st = Command::new(python())
        .arg(root().join("sitl/fly.py"))
        .args(["--link", &s.gcs(), "--flavour", s.kind.name(), "--out", track_path.to_str().unwrap()])
        .status()
        .unwrap();
    assert!(st.success(), "the flight failed: {}", s.log().lines().rev().take(20).collect::<Vec<_>>().join("\n"));
    let flight: Value = serde_json::from_str(&std::fs::read_to_string(&track_path).unwrap()).unwrap();
    assert_eq!(flight["landed"], true);
    flight["track"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p[2].as_f64().unwrap() > 1.0)
        .map(|p| LatLon { lat: p[0].as_f64().unwrap(), lon: p[1].as_f64().unwrap() })
        .collect()
}

/// Refused before anything is sent: exit 2, the message names `says`, the
/// vehicle holds what it held.
fn refused(s: &RealSitl, args: &[&str], says: &str) {
    let before = held_mission(&s.link);
    let mut all = vec!["upload", "--link", &s.link, "--json"];
    all.extend_from_slice(args);
    let out = riskplan(&all);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?} is refused: {err}");
    assert!(err.contains(says), "{args:?}: the refusal says `{says}`: {err}");
    let after = held_mission(&s.link);
    assert!(
        before.len() == after.len() && before.iter().zip(&after).all(|(a, b)| a.seq == 0 || a.same_as(b)),
        "the vehicle holds what it held"
    );
}

/// Uploads `plan` over `map`, flies it, and measures the track against the
/// footprint the gate predicted (and against the straight legs between the
/// items, to show what the footprint adds).
fn fly_footprint(s: &RealSitl, dir: &Path, plan: &Path, map: &Path, georef: &GeoRef) -> (f64, f64) {
    let (code, v) = run_json(&[
        "upload",
        "--link",
        &s.link,
        "--plan",
        plan.to_str().unwrap(),
        "--map",
        map.to_str().unwrap(),
        "--json",
    ]);
    if code != 0 {
        eprintln!("PLAN {}", std::fs::read_to_string(plan).unwrap());
        for f in ["px4.log", "sitl.log"] {
            if let Ok(t) = std::fs::read_to_string(s.dir.path().join(f)) {
                eprintln!("LOG {f}: {}", &t[t.len().saturating_sub(3000)..]);
            }
        }
    }
    assert_eq!(code, 0, "{v}");
    assert_eq!(v["verified"], true);
    let flavour = if s.kind == Kind::ArduPilot { Flavour::ArduPilot } else { Flavour::Px4 };
    let mission = riskplan::mission::read_plan_file(plan).unwrap().mission_for(flavour);
    let home = LatLon { lat: HOME.0, lon: HOME.1 };
    let vehicle = VehicleFix::parked(home);
    let params = FlightParams::defaults(flavour);
    let path = flown_path(&mission, flavour, &params, Some(&vehicle), None, georef).unwrap();
    let mut straight = path.clone();
    straight.transition.clear();
    for l in straight.legs.iter_mut() {
        (l.radius_m, l.on_top_of_margin) = (0.0, false);
    }
    straight.legs.insert(0, Leg { from: home, to: path.points[1].at, radius_m: 0.0, on_top_of_margin: false });
    let track = fly_held(s, dir);
    let outside = track.iter().map(|p| path.outside_m(georef, *p)).fold(0.0, f64::max);
    let off_legs = track.iter().map(|p| straight.outside_m(georef, *p)).fold(0.0, f64::max);
    (outside, off_legs)
}

/// An item of the footprint square: (command, param2, param3).
type Corner = (u16, f64, f64);

/// The 200 m square of the footprint tests (home at (8.5, 25.5)): `a` 200 m
/// north, `b` 200 m east of it, a landing 200 m south of `b`.
fn square(a: Corner, b: Corner) -> [(u16, f64, f64, f64, f64); 3] {
    [(a.0, a.1, a.2, 8.5, 15.5), (b.0, b.1, b.2, 18.5, 15.5), (21, 0.0, 0.0, 18.5, 25.5)]
}

/// One footprint row flown on a real SITL: `flown` is first refused over a
/// map with `blocked` (inside the footprint, off the straight legs), then
/// `unflyable` over the open map, then `flown` is flown over the open map
/// and its track held to the footprint; it must stray at least `min_off_m`
/// from the straight legs (the footprint matters).
struct FootprintCase {
    kind: Kind,
    speedup: u32,
    name: &'static str,
    flown: [(u16, f64, f64, f64, f64); 3],
    blocked: (usize, usize),
    unflyable: [(u16, f64, f64, f64, f64); 3],
    unflyable_says: &'static str,
    min_off_m: f64,
}

fn footprint_case(c: FootprintCase) {
    let s = RealSitl::start(c.kind, c.speedup);
    let dir = tempfile::tempdir().unwrap();
    let (map, georef) = open_map(dir.path(), "open", 40, &[]);
    let plan = square_plan(dir.path(), "flown", &georef, &c.flown);
    let (walled, _) = open_map(dir.path(), "walled", 40, &[c.blocked]);
    let says = format!("blocked cell {},{}", c.blocked.0, c.blocked.1);
    refused(&s, &["--plan", plan.to_str().unwrap(), "--map", walled.to_str().unwrap()], &says);
    let unflyable = square_plan(dir.path(), "unflyable", &georef, &c.unflyable);
    refused(&s, &["--plan", unflyable.to_str().unwrap(), "--map", map.to_str().unwrap()], c.unflyable_says);
    let (outside, off_legs) = fly_footprint(&s, dir.path(), &plan, &map, &georef);
    eprintln!("{}: {off_legs:.1} m off the straight legs, {outside:.2} m outside the footprint", c.name);
    assert!(off_legs > c.min_off_m, "{}: the footprint was flown ({off_legs:.1} m off the legs)", c.name);
    assert_eq!(outside, 0.0, "the track left the footprint by {outside:.2} m");
}

#[test]
#[ignore = "needs the real SITLs: make test-sitl"]
fn ardupilot_flies_a_loiter_circle_inside_its_footprint_and_a_spline_is_refused() {
    footprint_case(FootprintCase {
        kind: Kind::ArduPilot,
        speedup: 10,
        name: "ArduCopter LOITER_TURNS r 50 m",
        flown: square((16, 0.0, 0.0), (18, 0.0, 50.0)),
        // 45 m from B, 10 m off the straight legs, inside the circle flown.
        blocked: (16, 16),
        unflyable: square((16, 0.0, 0.0), (82, 0.0, 0.0)),
        unflyable_says: "spline waypoints are refused",
        min_off_m: 30.0,
    });
}

#[test]
#[ignore = "needs the real SITLs: make test-sitl"]
fn px4_flies_an_acceptance_radius_inside_its_footprint_and_a_loiter_is_refused() {
    footprint_case(FootprintCase {
        kind: Kind::Px4,
        speedup: 5,
        name: "PX4 NAV_WAYPOINT acceptance 100 m",
        // A and B with a 100 m acceptance radius: PX4 cuts their corners.
        flown: square((16, 100.0, 0.0), (16, 100.0, 0.0)),
        // Inside A's corner, 40 m from both straight legs.
        blocked: (10, 17),
        unflyable: square((16, 0.0, 0.0), (18, 0.0, 50.0)),
        unflyable_says: "PX4 refuses NAV_LOITER_TURNS",
        min_off_m: 20.0,
    });
}

/// What the autopilot at `addr` holds as its mission, compared with `sent` as riskplan verifies.
fn holds_over(addr: &str, sent: &[MissionItem]) -> bool {
    let (addr, sent) = (addr.to_string(), sent.to_vec());
    std::thread::spawn(move || {
        runtime().block_on(async {
            let (link, ap) = Link::connect(&LinkConfig::new(&addr)).await.unwrap();
            let back = ops::download(&link, &ap, MissionType::Mission, TransferConfig::default()).await.unwrap();
            ops::compare(&sent, &back, MissionType::Mission, ap.flavour).is_ok()
        })
    })
    .join()
    .unwrap()
}

/// The fault harness between riskplan and a real autopilot: `n` uploads of
/// `len` items through `faults`, each checked over a clean port where the
/// autopilot has one (ArduPilot's SERIAL1), the last one over the companion
/// port itself once the faulty link is gone.
fn real_fault_run(kind: Kind, name: &str, faults: Faults, n: usize, len: usize) {
    if std::env::var_os("RISKPLAN_TEST_LOG").is_some() {
        let _ = tracing_subscriber::fmt().with_env_filter("riskplan=debug").with_writer(std::io::stderr).try_init();
    }
    let s = RealSitl::start(kind, 1);
    let last = std::sync::Mutex::new(Vec::new());
    let radio = FaultyLink::start(s.upstream(), faults);
    let (verified, wrong, median, worst) = crate::link::uploads_through(&radio.link, n, len, |items| {
        *last.lock().unwrap() = items.to_vec();
        s.second_link().is_none_or(|clean| holds_over(&clean, items))
    });
    let what = radio.summary();
    drop(radio);
    let last = last.into_inner().unwrap();
    let last_held = last.is_empty() || holds_over(&s.link, &last);
    eprintln!(
        "{kind:?}, {name}: {verified}/{n} verified, {wrong} wrong, median {median:.1} s, worst {worst:.1} s ({what})"
    );
    assert_eq!(wrong, 0, "never a wrong \"verified\"");
    assert!(last_held, "the last verified upload is what the autopilot holds");
    assert_eq!(verified, n, "{name}");
}

#[test]
#[ignore = "needs the real SITLs: make test-sitl"]
fn ardupilot_uploads_verify_through_outages_on_a_faulty_link() {
    let faults = Faults {
        burst: Some((8.0, 2.0)),
        one_way: std::time::Duration::from_millis(25),
        seed: 31,
        ..Faults::default()
    };
    real_fault_run(Kind::ArduPilot, "outages of mean 2 s every 10 s (20%), 50 ms round trip", faults, 3, 50);
}

#[test]
#[ignore = "needs the real SITLs: make test-sitl"]
fn px4_uploads_verify_over_a_slow_radio_shared_with_its_telemetry() {
    let (name, faults, len, n) = crate::link::radio_faults()[0];
    real_fault_run(Kind::Px4, name, faults, n, len);
}
