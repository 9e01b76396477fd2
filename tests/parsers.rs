//! Property tests of every parser: random bytes and random mutations of
//! valid files (map JSON, `.npy`, GeoJSON, `.plan`, WPL, the daemon's TOML,
//! goal JSON, tlogs, signing keys) must give a value or an error, never a
//! panic; and inputs that declare huge sizes fail fast without allocating
//! what they declare.

use crate::util::root;
use proptest::prelude::*;
use riskplan::daemon::inbox::parse_goal;
use riskplan::daemon::Config;
use riskplan::grid::{load_map, Geofence, LoadOptions};
use riskplan::link::tlog::{read_tlog_contents, TlogWriter};
use riskplan::link::SigningKey;
use riskplan::mission::read_plan_file;
use riskplan::replay::reconstruct;
use std::path::Path;

/// One edit: replace, insert or delete a byte at a position (taken modulo the length).
#[derive(Debug, Clone)]
enum Edit {
    Set(usize, u8),
    Insert(usize, u8),
    Delete(usize),
}

fn edits() -> impl Strategy<Value = Vec<Edit>> {
    let edit = prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Edit::Set(i, b)),
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Edit::Insert(i, b)),
        any::<usize>().prop_map(Edit::Delete),
    ];
    prop::collection::vec(edit, 1..12)
}

fn mutate(mut bytes: Vec<u8>, edits: &[Edit]) -> Vec<u8> {
    for e in edits {
        let n = bytes.len().max(1);
        match *e {
            Edit::Set(i, b) if !bytes.is_empty() => bytes[i % n] = b,
            Edit::Insert(i, b) => bytes.insert(i % (bytes.len() + 1), b),
            Edit::Delete(i) if !bytes.is_empty() => {
                bytes.remove(i % n);
            }
            _ => {}
        }
    }
    bytes
}

/// Digits and JSON punctuation make mutations reach deeper than random bytes.
fn json_edits() -> impl Strategy<Value = Vec<Edit>> {
    let byte = prop::sample::select(b"0123456789-.,:[]{}\"eE nul".to_vec());
    let edit = prop_oneof![
        (any::<usize>(), byte.clone()).prop_map(|(i, b)| Edit::Set(i, b)),
        (any::<usize>(), byte).prop_map(|(i, b)| Edit::Insert(i, b)),
        any::<usize>().prop_map(Edit::Delete),
    ];
    prop::collection::vec(edit, 1..8)
}

fn with_file<T>(name: &str, bytes: &[u8], f: impl FnOnce(&Path) -> T) -> T {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    std::fs::write(&path, bytes).unwrap();
    f(&path)
}

fn valid(path: &str) -> Vec<u8> {
    std::fs::read(root().join(path)).unwrap()
}

fn valid_plan() -> Vec<u8> {
    use riskplan::grid::Cell;
    use riskplan::mission::{route_to_mission, write_plan_file, EndAction, Flavour, MissionOptions, PlanFile};
    let map = load_map(&root().join("maps/city/demo.json"), &LoadOptions::default()).unwrap();
    let route: Vec<Cell> = (2..=11).map(|x| Cell::new(x, 7)).collect();
    let opts = MissionOptions {
        altitude_m: 30.0,
        end: EndAction::Land,
        speed_mps: Some(5.0),
        flavour: Flavour::Px4,
        home: None,
    };
    let mission = route_to_mission(&route, &map.georef, &opts).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("v.plan");
    write_plan_file(&PlanFile::from_wire(&mission, Flavour::Px4), &p, Flavour::Px4).unwrap();
    std::fs::read(p).unwrap()
}

fn valid_tlog() -> Vec<u8> {
    use mavlink::dialects::ardupilotmega::*;
    let mut out = Vec::new();
    let msgs = [
        MavMessage::HEARTBEAT(HEARTBEAT_DATA { autopilot: MavAutopilot::MAV_AUTOPILOT_PX4, ..Default::default() }),
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA { count: 2, target_system: 1, ..Default::default() }),
        MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            seq: 0,
            x: 327_143_474,
            y: -1_171_586_467,
            z: 30.0,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            target_system: 1,
            ..Default::default()
        }),
        MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            lat: 327_143_474,
            lon: -1_171_586_467,
            relative_alt: 30_000,
            ..Default::default()
        }),
    ];
    let mut w = TlogWriter::new(&mut out);
    for (k, m) in msgs.iter().enumerate() {
        let mut frame = Vec::new();
        let header = mavlink::MavHeader { system_id: 1, component_id: 1, sequence: k as u8 };
        mavlink::write_versioned_msg(&mut frame, mavlink::MavlinkVersion::V2, header, m).unwrap();
        w.write_frame_at(k as u64, &frame).unwrap();
    }
    out
}

const CONFIG: &str = "[link]\naddress = \"udpout:127.0.0.1:14550\"\n[planner]\nmap = \"MAP\"\nthreshold = 0.9\n\
                      [goals]\ninbox = \"inbox\"\n[record]\ndir = \"logs\"\n";

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn map_json_never_panics(e in json_edits(), raw in prop::collection::vec(any::<u8>(), 0..64)) {
        let good = valid("tests/fixtures/small.json");
        let _ = with_file("m.json", &mutate(good, &e), |p| load_map(p, &LoadOptions::default()));
        let _ = with_file("m.json", &raw, |p| load_map(p, &LoadOptions::default()));
    }

    #[test]
    fn npy_never_panics(e in edits(), raw in prop::collection::vec(any::<u8>(), 0..160)) {
        for f in ["small-f8.npy", "small-f4.npy", "small-fortran.npy"] {
            let good = valid(&format!("tests/fixtures/{f}"));
            let _ = with_file("m.npy", &mutate(good, &e), |p| load_map(p, &LoadOptions::default()));
        }
        let _ = with_file("m.npy", &raw, |p| load_map(p, &LoadOptions::default()));
    }

    #[test]
    fn geotiff_never_panics(e in edits(), raw in prop::collection::vec(any::<u8>(), 0..160)) {
        let good = valid("tests/fixtures/small-utm.tif");
        let _ = with_file("m.tif", &mutate(good, &e), |p| load_map(p, &LoadOptions::default()));
        let _ = with_file("m.tif", &raw, |p| load_map(p, &LoadOptions::default()));
    }

    #[test]
    fn geojson_never_panics(e in json_edits()) {
        let good = valid("maps/city/demo-fence.geojson");
        let _ = with_file("f.geojson", &mutate(good, &e), Geofence::read);
    }

    #[test]
    fn plan_files_never_panic(e in json_edits(), raw in prop::collection::vec(any::<u8>(), 0..64)) {
        let _ = with_file("p.plan", &mutate(valid_plan(), &e), read_plan_file);
        let wpl = b"QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t32.71\t-117.16\t20\t1\n1\t0\t3\t16\t0\t0\t0\t0\t32.714\t-117.158\t30\t1\n".to_vec();
        let _ = with_file("p.waypoints", &mutate(wpl, &e), read_plan_file);
        let _ = with_file("p.plan", &raw, read_plan_file);
    }

    #[test]
    fn daemon_config_never_panics(e in edits()) {
        let dir = tempfile::tempdir().unwrap();
        let text = CONFIG.replace("MAP", root().join("maps/city/demo.json").to_str().unwrap());
        let path = dir.path().join("riskplan.toml");
        std::fs::write(&path, mutate(text.into_bytes(), &e)).unwrap();
        let _ = Config::load(&path);
    }

    #[test]
    fn goal_json_never_panics(e in json_edits()) {
        let good = br#"{"id": "g-1", "start": {"cell": [2, 15]}, "goal": {"lat": 32.7143, "lon": -117.1586}}"#.to_vec();
        let text = String::from_utf8_lossy(&mutate(good, &e)).into_owned();
        let _ = parse_goal(&text);
    }

    #[test]
    fn tlogs_never_panic(e in edits(), raw in prop::collection::vec(any::<u8>(), 0..256)) {
        for bytes in [mutate(valid_tlog(), &e), raw] {
            if let Ok(c) = read_tlog_contents(&bytes[..]) {
                let rec = reconstruct(&c.records);
                let _ = riskplan::replay::report(&rec, None, Default::default());
            }
        }
    }

    #[test]
    fn signing_keys_never_panic(raw in prop::collection::vec(any::<u8>(), 0..80)) {
        let _ = with_file("k", &raw, SigningKey::from_file);
    }
}

#[test]
fn declared_sizes_are_not_allocated_before_the_data_is_there() {
    // An .npy header declaring 2^31 x 2^31 float64 values over 8 bytes of data.
    let header = "{'descr': '<f8', 'fortran_order': True, 'shape': (2147483648, 2147483648), }";
    let mut npy = b"\x93NUMPY\x01\x00".to_vec();
    let padded = format!("{header:<117}\n");
    npy.extend_from_slice(&(padded.len() as u16).to_le_bytes());
    npy.extend_from_slice(padded.as_bytes());
    npy.extend_from_slice(&[0; 8]);
    let e = with_file("m.npy", &npy, |p| load_map(p, &LoadOptions::default())).unwrap_err().to_string();
    assert!(e.contains("truncated") || e.contains("overflows"), "{e}");
    // A JSON map declaring 4096 x 4096 cells with one row.
    let json = br#"{"width": 4096, "height": 4096, "cell_size_m": 10, "origin": {"lat": 47, "lon": 8}, "flight_alt_m": 30, "risk": [[0]]}"#;
    let e = with_file("m.json", json, |p| load_map(p, &LoadOptions::default())).unwrap_err().to_string();
    assert!(e.contains("rows"), "{e}");
}
