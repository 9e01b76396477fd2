//! MAVLink end to end: `riskplan upload/download/clear` against real
//! pymavlink mock autopilots over UDP and a serial pty, under loss and
//! faults, and against MAVSDK's MissionRawServer.

use crate::util::faulty::{Faults, FaultyLink, Upstream};
use crate::util::sitl::Sitl;
use crate::util::{autopilot_heartbeat, frame_of, home_on, riskplan, root};
use riskplan::link::readback::expected_readback;
use riskplan::link::{ops, Link, LinkConfig, TransferConfig};
use riskplan::mission::{
    read_plan_file, Flavour, MissionItem, MissionType, CMD_NAV_WAYPOINT, FRAME_GLOBAL_RELATIVE_ALT_INT,
};
use serde_json::Value;
use std::time::Duration;

fn demo() -> String {
    root().join("maps/city/demo.json").display().to_string()
}

fn upload_demo(link: &str, extra: &[&str]) -> (i32, Value, String) {
    let map = demo();
    let mut args = vec!["upload", "--link", link, "--map", &map, "--from", "2,15", "--to", "11,7", "--json"];
    args.extend_from_slice(extra);
    let out = riskplan(&args);
    let v = serde_json::from_slice(&out.stdout).unwrap_or(Value::Null);
    (out.status.code().unwrap(), v, String::from_utf8_lossy(&out.stderr).into_owned())
}

/// The items the autopilot stored equal the items riskplan reported
/// sending, in the frame the autopilot's flavour stores them in.
fn assert_stored_matches(sent: &Value, stored: &Value, flavour: Flavour) {
    let sent = sent.as_array().unwrap();
    let stored = stored.as_array().unwrap();
    assert_eq!(sent.len(), stored.len());
    for (a, b) in sent.iter().zip(stored) {
        for k in ["seq", "command", "x", "y"] {
            assert_eq!(a[k], b[k], "{k}: {a} vs {b}");
        }
        let mut item = MissionItem::at(
            a["command"].as_u64().unwrap() as u16,
            a["frame"].as_u64().unwrap() as u8,
            0.0,
            0.0,
            0.0,
            MissionType::Mission,
        );
        item.seq = a["seq"].as_u64().unwrap() as u16;
        let frame =
            if flavour == Flavour::ArduPilot && item.seq == 0 { 0 } else { expected_readback(&item, flavour).frame };
        assert_eq!(b["frame"], frame, "frame: {a} vs {b}");
        assert!((a["z"].as_f64().unwrap() - b["z"].as_f64().unwrap()).abs() < 1e-6);
    }
}

#[test]
fn px4_round_trip_over_udp_with_fence_and_plan_files() {
    let ap = Sitl::mock(&["--flavour", "px4"]);
    let (code, v, err) = upload_demo(&ap.link, &["--fence", "--end", "rtl"]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("warning: RETURN_TO_LAUNCH flies straight home"), "{err}");
    assert_eq!(v["status"], "uploaded");
    assert_eq!(v["verified"], true);
    assert_eq!(v["target_system"], 1);
    let stored = ap.stored();
    assert_stored_matches(&v["items"], &stored["mission"], Flavour::Px4);
    assert_eq!(stored["fence"].as_array().unwrap().len() as u64, v["fence_items"].as_u64().unwrap());
    assert_eq!(v["items"][0]["command"], 22, "takeoff first");
    assert_eq!(v["items"].as_array().unwrap().last().unwrap()["command"], 20, "RTL last");

    let dir = tempfile::tempdir().unwrap();
    for ext in ["plan", "waypoints"] {
        let out = dir.path().join(format!("back.{ext}"));
        let o = riskplan(&["download", "--link", &ap.link, "--out", out.to_str().unwrap()]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let plan = read_plan_file(&out).unwrap();
        let xs: Vec<i64> = plan.mission.iter().map(|i| i.x as i64).collect();
        let want: Vec<i64> = v["items"].as_array().unwrap().iter().map(|i| i["x"].as_i64().unwrap()).collect();
        assert_eq!(xs, want, "{ext}");
    }
    // The downloaded .plan uploads again unchanged, and clear empties the list.
    let plan = dir.path().join("back.plan");
    let o = riskplan(&["upload", "--link", &ap.link, "--plan", plan.to_str().unwrap(), "--map", &demo(), "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let again: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(again["items"], v["items"]);
    let o = riskplan(&["clear", "--link", &ap.link]);
    assert!(o.status.success());
    assert_eq!(ap.stored()["mission"], serde_json::json!([]));
}

#[test]
fn ardupilot_round_trip_with_home_at_seq_zero_and_legacy_requests() {
    let ap = Sitl::mock(&["--flavour", "ardupilot"]);
    let (code, v, err) = upload_demo(&ap.link, &["--end", "land"]);
    assert_eq!(code, 0, "{err}");
    let items = v["items"].as_array().unwrap();
    assert_eq!(items[0]["command"], 16, "ArduPilot: home at seq 0");
    assert_eq!(items[1]["command"], 22);
    assert_eq!(items.last().unwrap()["command"], 21, "LAND last");
    assert_stored_matches(&v["items"], &ap.stored()["mission"], Flavour::ArduPilot);
    assert_eq!(v["verified"], true, "verified although ArduPilot rewrites its home item");
}

#[test]
fn upload_over_a_serial_pty() {
    let ap = Sitl::mock(&["--pty"]);
    assert!(ap.link.starts_with("serial:/dev/"), "{}", ap.link);
    let (code, v, err) = upload_demo(&ap.link, &["--fence"]);
    assert_eq!(code, 0, "{err}");
    assert_stored_matches(&v["items"], &ap.stored()["mission"], Flavour::Px4);
    let fence = ap.stored()["fence"].as_array().map_or(0, Vec::len);
    assert_eq!(fence as u64, v["fence_items"].as_u64().unwrap());
}

#[test]
fn mavlink1_only_and_legacy_request_autopilots() {
    for flags in [&["--mavlink1"][..], &["--legacy-request"][..]] {
        let ap = Sitl::mock(flags);
        let (code, v, err) = upload_demo(&ap.link, &[]);
        assert_eq!(code, 0, "{flags:?}: {err}");
        assert_stored_matches(&v["items"], &ap.stored()["mission"], Flavour::Px4);
    }
    // A fence cannot go to a MAVLink-1-only autopilot: refused before the
    // first byte, and the mission it holds stays.
    let ap = Sitl::mock(&["--mavlink1"]);
    assert_eq!(upload_demo(&ap.link, &[]).0, 0);
    let before = ap.stored();
    let (code, v, err) = upload_demo(&ap.link, &["--fence"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("MAVLink 1") && err.contains("fence") && err.contains("nothing was sent"), "{err}");
    assert_eq!(v["status"], "failed");
    assert_eq!(ap.stored()["mission"], before["mission"]);
    assert_eq!(ap.stored()["fence"], before["fence"]);
    assert_eq!(ap.stored()["uploads"], before["uploads"], "no transfer was started");
}

fn fifty_items(k: usize) -> Vec<MissionItem> {
    (0..50)
        .map(|i| {
            let mut it = MissionItem::at(
                CMD_NAV_WAYPOINT,
                FRAME_GLOBAL_RELATIVE_ALT_INT,
                32.7 + (k * 50 + i) as f64 * 1e-5,
                -117.16,
                30.0 + i as f32,
                MissionType::Mission,
            );
            it.seq = i as u16;
            it
        })
        .collect()
}

#[test]
fn twenty_uploads_of_fifty_items_survive_twenty_percent_loss_each_way() {
    let ap = Sitl::mock(&["--drop-in", "0.2", "--drop-out", "0.2", "--rerequest-ms", "15", "--seed", "7"]);
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    rt.block_on(async {
        let mut cfg = LinkConfig::new(&ap.link);
        cfg.discover_timeout = Duration::from_secs(20);
        cfg.heartbeat = Duration::from_millis(200);
        let (link, autopilot) = Link::connect(&cfg).await.expect("autopilot found");
        // At 20% loss each way a request-and-answer fails 36% of the time, so
        // the spec's 5 retries lose about one item in 460. Short timeouts keep
        // the test quick on loopback; many retries keep it patient (0.6 s per
        // item) when the machine is busy.
        let t = TransferConfig {
            timeout: Duration::from_millis(100),
            item_timeout: Duration::from_millis(15),
            retries: 40,
        };
        for k in 0..20 {
            let items = fifty_items(k);
            let report = ops::upload(&link, &autopilot, ops::Lists::mission(&items), true, t, &ops::Cancel::never())
                .await
                .unwrap_or_else(|e| panic!("upload {k}: {e}"));
            assert!(report.verified);
            let stored = ap.stored();
            let xs: Vec<i64> = stored["mission"].as_array().unwrap().iter().map(|i| i["x"].as_i64().unwrap()).collect();
            assert_eq!(xs, items.iter().map(|i| i.x as i64).collect::<Vec<_>>(), "upload {k}");
        }
    });
}

#[test]
fn a_nack_or_silent_autopilot_exits_4_and_reports_the_previous_mission_held_and_a_reboot_is_uploaded_again() {
    let fast = ["--timeout-ms", "200", "--retries", "2", "--discover-timeout-ms", "3000"];
    // An autopilot that reboots midway stops asking; the upload starts again from the count and verifies.
    let rebooting = Sitl::mock(&["--reboot-at", "2"]);
    let (code, v, err) = upload_demo(&rebooting.link, &fast);
    assert_eq!(code, 0, "{err}");
    assert_eq!(v["verified"], true, "{v}");
    let cases: [(&[&str], &str); 3] = [
        (&["--nack", "4", "--nack-at", "-1"], "MAV_MISSION_NO_SPACE"),
        (&["--nack", "4", "--nack-at", "2"], "no room for this many items"),
        (&["--silent"], "no answer from the autopilot"),
    ];
    for (flags, needle) in cases {
        let ap = Sitl::mock(flags);
        let (code, v, err) = upload_demo(&ap.link, &fast);
        assert_eq!(code, 4, "{flags:?}: {err}");
        assert_eq!(v["status"], "failed", "{flags:?}: nothing printed as uploaded");
        assert_eq!(v["vehicle_state"], serde_json::json!({"mission": "previous"}), "{flags:?}");
        assert!(err.contains("the autopilot holds its previous mission"), "{flags:?}: {err}");
        assert!(err.contains(needle), "{flags:?}: expected `{needle}` in {err}");
        assert_eq!(ap.stored()["mission"], serde_json::json!([]), "{flags:?}");
    }
    // Nobody there at all: a socket of ours that never answers, on a free port.
    let mute = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = format!("udpout:{}", mute.local_addr().unwrap());
    let o = riskplan(&["clear", "--link", &addr, "--discover-timeout-ms", "300"]);
    assert_eq!(o.status.code(), Some(4));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no autopilot heartbeat"));
}

#[test]
fn mavsdk_mission_raw_server_accepts_and_returns_our_mission_and_fence() {
    let ap = Sitl::start("mavsdk_autopilot.py", &[]);
    // MAVSDK's mission server sends no position: the vehicle is said to be moved to the start.
    let (code, v, err) = upload_demo(&ap.link, &["--fence", "--start-elsewhere"]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(v["verified"], true, "MAVSDK returned the same mission and fence on download");
    assert!(v["fence_items"].as_u64().unwrap() > 4);
    // MAVSDK reports the mission it received to its own subscriber.
    let deadline = std::time::Instant::now() + Duration::from_secs(5);
    let empty = |list: &str| ap.stored()[list].as_array().is_none_or(|m| m.is_empty());
    while empty("fence") || empty("mission") {
        assert!(std::time::Instant::now() < deadline, "MAVSDK never reported the mission");
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_stored_matches(&v["items"], &ap.stored()["mission"], Flavour::Px4);
    let fence = ap.stored()["fence"].as_array().map_or(0, Vec::len);
    assert_eq!(fence as u64, v["fence_items"].as_u64().unwrap());
}

#[test]
fn signing_mock_accepts_signed_uploads_and_ignores_unsigned_ones() {
    let dir = tempfile::tempdir().unwrap();
    let key = dir.path().join("key.bin");
    std::fs::write(&key, (0u8..32).map(|b| b.wrapping_mul(37)).collect::<Vec<_>>()).unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).unwrap();
    }
    let k = key.to_str().unwrap();
    let ap = Sitl::mock(&["--signing-key", k]);
    let (code, v, err) = upload_demo(&ap.link, &["--signing-key", k]);
    assert_eq!(code, 0, "{err}");
    assert!(!err.contains("readable by other users"), "{err}");
    assert_stored_matches(&v["items"], &ap.stored()["mission"], Flavour::Px4);

    // Unsigned: the autopilot ignores us, nothing is stored anew.
    let before = ap.stored()["uploads"].clone();
    let (code, _, err) = upload_demo(&ap.link, &["--timeout-ms", "200", "--retries", "1"]);
    assert_eq!(code, 4, "{err}");
    assert_eq!(ap.stored()["uploads"], before);

    // Signed client, unsigned autopilot: its heartbeats are ignored.
    let plain = Sitl::mock(&[]);
    let (code, _, err) = upload_demo(&plain.link, &["--signing-key", k, "--discover-timeout-ms", "1500"]);
    assert_eq!(code, 4, "{err}");
    assert!(err.contains("no autopilot heartbeat"), "{err}");
}

#[test]
fn duplicates_reordering_and_delay_do_not_break_the_transfer() {
    let ap = Sitl::mock(&["--dup", "0.3", "--reorder", "0.2", "--delay-ms", "5", "--seed", "3"]);
    let (code, v, err) = upload_demo(&ap.link, &["--fence", "--set-current", "1"]);
    assert_eq!(code, 0, "{err}");
    assert_stored_matches(&v["items"], &ap.stored()["mission"], Flavour::Px4);
    assert_eq!(ap.stored()["current"], 1, "--set-current reached the autopilot");
}

#[test]
fn a_plan_file_that_breaks_the_map_is_refused_before_upload() {
    let dir = tempfile::tempdir().unwrap();
    let map = riskplan::grid::load_map(std::path::Path::new(&demo()), &Default::default()).unwrap();
    // The planned route's turning points, and a straight cut north through two buildings.
    let pts = [(2u32, 15u32), (2, 13), (0, 13), (0, 7), (11, 7)];
    let bad = [(2u32, 15u32), (2, 7), (11, 7)];
    let mk = |cells: &[(u32, u32)]| {
        let mission: Vec<MissionItem> = cells
            .iter()
            .enumerate()
            .map(|(k, &(x, y))| {
                let p = map.georef.cell_center(riskplan::grid::Cell::new(x, y));
                let cmd = if k == 0 { 22 } else { CMD_NAV_WAYPOINT };
                let mut it =
                    MissionItem::at(cmd, FRAME_GLOBAL_RELATIVE_ALT_INT, p.lat, p.lon, 30.0, MissionType::Mission);
                it.seq = k as u16;
                // PX4 turns within param2 of a waypoint (0: NAV_ACC_RAD, 10 m, half a cell here).
                it.params[1] = 2.0;
                it
            })
            .collect();
        riskplan::mission::PlanFile { mission, ..Default::default() }
    };
    let ap = Sitl::mock(&[]);
    let good_path = dir.path().join("good.plan");
    riskplan::mission::write_plan_file(&mk(&pts), &good_path, riskplan::mission::Flavour::Px4).unwrap();
    let o = riskplan(&["upload", "--link", &ap.link, "--plan", good_path.to_str().unwrap(), "--map", &demo()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let before = ap.stored()["uploads"].clone();
    let bad_path = dir.path().join("bad.plan");
    riskplan::mission::write_plan_file(&mk(&bad), &bad_path, riskplan::mission::Flavour::Px4).unwrap();
    let o = riskplan(&["upload", "--link", &ap.link, "--plan", bad_path.to_str().unwrap(), "--map", &demo()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("crosses blocked cell 2,12") && err.contains("nothing uploaded"), "{err}");
    assert_eq!(ap.stored()["uploads"], before, "nothing reached the autopilot");
    // The same legs as loiters are traced the same way; splines and the terrain frame are refused.
    for (command, frame, words) in [
        (82u16, 6u8, "spline waypoints are refused"),
        (17, 6, "crosses blocked cell 2,12"),
        (CMD_NAV_WAYPOINT, 10, "above terrain"),
    ] {
        let mut plan = mk(&bad);
        for it in plan.mission.iter_mut().skip(1) {
            (it.command, it.frame) = (command, frame);
        }
        riskplan::mission::write_plan_file(&plan, &bad_path, riskplan::mission::Flavour::Px4).unwrap();
        let o = riskplan(&["upload", "--link", &ap.link, "--plan", bad_path.to_str().unwrap(), "--map", &demo()]);
        assert_eq!(o.status.code(), Some(2), "command {command} frame {frame}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(words), "command {command} frame {frame}: {err}");
        assert_eq!(ap.stored()["uploads"], before, "nothing reached the autopilot");
    }
    // Without a map a plan cannot be checked: refused unless the operator says so.
    let o = riskplan(&["upload", "--link", &ap.link, "--plan", good_path.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no map was given"));
    assert_eq!(ap.stored()["uploads"], before);
}

#[test]
fn cancelling_an_upload_tells_the_autopilot_operation_cancelled() {
    let ap = Sitl::mock(&["--rerequest-ms", "5000"]);
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    rt.block_on(async {
        let (link, autopilot) = Link::connect(&LinkConfig::new(&ap.link)).await.unwrap();
        let (trigger, cancel) = ops::Cancel::new();
        trigger.cancel();
        let r = ops::upload(
            &link,
            &autopilot,
            ops::Lists::mission(&fifty_items(0)),
            true,
            TransferConfig::default(),
            &cancel,
        )
        .await;
        let err = r.expect_err("cancelled").to_string();
        assert!(err.contains("cancelled"), "{err}");
    });
    let deadline = std::time::Instant::now() + Duration::from_secs(5);
    while ap.stored()["cancelled"] != 1 {
        assert!(std::time::Instant::now() < deadline, "the mock never saw OPERATION_CANCELLED: {}", ap.stored());
        std::thread::sleep(Duration::from_millis(10));
    }
    assert_eq!(ap.stored()["mission"], serde_json::json!([]));
}

#[test]
fn replay_reads_a_tlog_written_by_pymavlinks_own_logger() {
    let dir = tempfile::tempdir().unwrap();
    let tlog = dir.path().join("pymavlink.tlog");
    let mut ap = Sitl::start("pymavlink_logger.py", &["--tlog", tlog.to_str().unwrap()]);
    assert!(ap.link.starts_with("tcpout:"), "{}", ap.link);
    let (code, v, err) = upload_demo(&ap.link, &["--no-verify", "--start-elsewhere"]);
    assert_eq!(code, 0, "{err}");
    ap.wait_exit(); // the logger exits after one upload, closing its file
    let out = riskplan(&["replay", tlog.to_str().unwrap(), "--map", &demo(), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rep: Value = serde_json::from_slice(&out.stdout).unwrap();
    let m = &rep["missions"][0];
    let xs: Vec<&Value> = m["items"].as_array().unwrap().iter().map(|i| &i["x"]).collect();
    let want: Vec<&Value> = v["items"].as_array().unwrap().iter().map(|i| &i["x"]).collect();
    assert_eq!(xs, want, "the replay found the uploaded mission");
    let (recorded, flown) = (m["recorded_m"].as_f64().unwrap(), v["route"]["flown_m"].as_f64().unwrap());
    assert!((recorded - flown).abs() < 0.05, "recorded {recorded} m, uploaded {flown} m");
    assert_eq!(m["replanned_length"], 21);
    assert_eq!(m["violations"], serde_json::json!([]));
}

#[test]
fn a_map_without_georeference_is_never_flown() {
    let ap = Sitl::mock(&[]);
    let npy = root().join("tests/fixtures/small-f4.npy");
    let npy = npy.to_str().unwrap();
    let o = riskplan(&["upload", "--link", &ap.link, "--map", npy, "--from", "0,0", "--to", "3,0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("has no georeference"));
    assert_eq!(ap.stored()["uploads"], 0, "nothing reached the autopilot");
    let args =
        ["upload", "--link", &ap.link, "--map", npy, "--from", "0,0", "--to", "3,0", "--origin", "32.7157,-117.1611"];
    let o = riskplan(&[&args[..], &["--cell-size", "10", "--json", "--start-elsewhere"]].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    let lat = v["items"][0]["x"].as_f64().unwrap() / 1e7;
    assert!((lat - 32.7157).abs() < 0.001, "flown where --origin says: {lat}");
}

#[test]
fn a_fence_too_big_for_the_autopilot_is_merged_to_fit_or_refused_before_sending() {
    let map = root().join("maps/random16/random-16-001.json");
    let map = map.to_str().unwrap();
    for flavour in ["ardupilot", "px4"] {
        let home = home_on(std::path::Path::new(map), "3,0", &Default::default());
        let ap = Sitl::mock(&["--flavour", flavour, "--home", &home]);
        let args = ["upload", "--link", &ap.link, "--map", map, "--from", "3,0", "--to", "12,15", "--fence", "--json"];
        let o = riskplan(&args);
        assert!(o.status.success(), "{flavour}: {}", String::from_utf8_lossy(&o.stderr));
        assert!(String::from_utf8_lossy(&o.stderr).contains("merged into"), "{flavour}: says what was merged");
        let v: Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v["verified"], true);
        let stored = ap.stored()["fence"].as_array().unwrap().len();
        assert!(stored <= 64, "{flavour}: {stored} fence items stored");
        // Even merged, 20 vertices cannot hold it: refused before anything is sent.
        let before = ap.stored()["uploads"].clone();
        let o = riskplan(&[&args[..], &["--fence-max-vertices", "20"]].concat());
        assert_eq!(o.status.code(), Some(2), "{flavour}");
        assert!(String::from_utf8_lossy(&o.stderr).contains("does not fit"), "{flavour}");
        let v: Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!((v["status"].as_str(), v["vehicle_changed"].as_bool()), (Some("refused"), Some(false)));
        assert_eq!(ap.stored()["uploads"], before, "{flavour}: nothing sent");
    }
}

#[tokio::test]
async fn a_udpout_link_takes_datagrams_only_from_the_address_it_sends_to() {
    let ap = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let stranger = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let mut cfg = LinkConfig::new(&format!("udpout:{}", ap.local_addr().unwrap()));
    cfg.discover_timeout = Duration::from_millis(1500);
    let connecting = tokio::spawn(async move { Link::connect(&cfg).await.map(|(_, ap)| ap) });
    // Our first heartbeat says which port we send from; the stranger then
    // poses as an autopilot there while the real one stays silent.
    let mut buf = [0u8; 512];
    let (_, ours) = ap.recv_from(&mut buf).await.unwrap();
    let hb = autopilot_heartbeat(9);
    while !connecting.is_finished() {
        stranger.send_to(&hb, ours).await.unwrap();
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let r = connecting.await.unwrap();
    assert!(matches!(r, Err(riskplan::link::LinkError::NoAutopilot { .. })), "{r:?}");
}

#[tokio::test]
async fn a_udpin_link_with_an_allow_list_takes_only_the_listed_peers() {
    let port = std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let ap = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let stranger = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let mut cfg = LinkConfig::new(&format!("udpin:127.0.0.1:{port}"));
    cfg.allow_peers = vec![riskplan::link::Peer::Socket(ap.local_addr().unwrap())];
    cfg.discover_timeout = Duration::from_secs(10);
    let connecting = tokio::spawn(async move { Link::connect(&cfg).await });
    let target = format!("127.0.0.1:{port}");
    // The stranger's heartbeats come first and keep coming; only the
    // listed peer's may be taken.
    for _ in 0..5 {
        stranger.send_to(&autopilot_heartbeat(9), &target).await.unwrap();
    }
    let (hb_ap, hb_stranger) = (autopilot_heartbeat(1), autopilot_heartbeat(9));
    while !connecting.is_finished() {
        stranger.send_to(&hb_stranger, &target).await.unwrap();
        ap.send_to(&hb_ap, &target).await.unwrap();
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let (_link, found) = connecting.await.unwrap().unwrap();
    assert_eq!(found.endpoint.system, 1, "the autopilot found must be the listed peer");
    // Our heartbeats go to the listed peer.
    let mut buf = [0u8; 512];
    let (_, from) = tokio::time::timeout(Duration::from_secs(5), ap.recv_from(&mut buf)).await.unwrap().unwrap();
    assert_eq!(from.port(), port);
}

#[tokio::test]
async fn a_udpin_link_takes_commands_only_from_the_address_the_autopilot_speaks_from() {
    use mavlink::dialects::ardupilotmega::{MavCmd, MavFrame, MavMessage, COMMAND_INT_DATA};
    let port = std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let ap = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let stranger = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let mut cfg = LinkConfig::new(&format!("udpin:127.0.0.1:{port}"));
    cfg.discover_timeout = Duration::from_secs(10);
    let connecting = tokio::spawn(async move { Link::connect(&cfg).await });
    let target = format!("127.0.0.1:{port}");
    // Before the autopilot is heard, the stranger's chatter is not an autopilot's heartbeat.
    stranger.send_to(b"not mavlink", &target).await.unwrap();
    let hb = autopilot_heartbeat(1);
    while !connecting.is_finished() {
        ap.send_to(&hb, &target).await.unwrap();
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let (link, found) = connecting.await.unwrap().unwrap();
    assert_eq!(found.endpoint.system, 1);
    let mut commands = link.subscribe_commands();
    // The same DO_REPOSITION, claiming system 1, from the stranger and then from the autopilot's address.
    let reposition = |lat: i32| {
        frame_of(
            1,
            &MavMessage::COMMAND_INT(COMMAND_INT_DATA {
                target_system: 245,
                target_component: 191,
                frame: MavFrame::MAV_FRAME_GLOBAL,
                command: MavCmd::MAV_CMD_DO_REPOSITION,
                x: lat,
                y: -1_171_605_667,
                ..Default::default()
            }),
        )
    };
    for _ in 0..5 {
        stranger.send_to(&reposition(1), &target).await.unwrap();
        stranger.send_to(&autopilot_heartbeat(1), &target).await.unwrap();
    }
    ap.send_to(&reposition(2), &target).await.unwrap();
    let got = tokio::time::timeout(Duration::from_secs(5), commands.recv()).await.unwrap().unwrap();
    let MavMessage::COMMAND_INT(c) = &got.msg else { panic!("{:?}", got.msg) };
    assert_eq!(c.x, 2, "the first command taken is the autopilot's, not the stranger's");
    // And our traffic still goes to the autopilot, not to the stranger who spoke last.
    let mut buf = [0u8; 512];
    let (_, from) = tokio::time::timeout(Duration::from_secs(5), ap.recv_from(&mut buf)).await.unwrap().unwrap();
    assert_eq!(from.port(), port);
    assert!(tokio::time::timeout(Duration::from_millis(1500), stranger.recv_from(&mut buf)).await.is_err());
}

#[tokio::test]
async fn what_a_udpin_link_sends_just_before_it_closes_still_goes_out() {
    // A final ACK sent as the link closes must reach the autopilot (PX4 otherwise
    // stays busy with the transfer and refuses the next upload with MAV_MISSION_ERROR).
    use mavlink::dialects::ardupilotmega::{MavMessage, MISSION_ACK_DATA};
    let port = std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let ap = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let mut cfg = LinkConfig::new(&format!("udpin:127.0.0.1:{port}"));
    cfg.heartbeat = Duration::from_secs(3600); // nothing else from us but the ACK
    let connecting = tokio::spawn(async move { Link::connect(&cfg).await });
    let hb = autopilot_heartbeat(1);
    while !connecting.is_finished() {
        ap.send_to(&hb, ("127.0.0.1", port)).await.unwrap();
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let (link, _) = connecting.await.unwrap().unwrap();
    link.send(&MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: 1,
        target_component: 1,
        ..Default::default()
    }))
    .await
    .unwrap();
    drop(link);
    // Heartbeats may come first; the ACK must come.
    let mut buf = [0u8; 512];
    let got_ack = tokio::time::timeout(Duration::from_secs(2), async {
        loop {
            let (n, _) = ap.recv_from(&mut buf).await.unwrap();
            let msg = riskplan::link::frame::split(&buf[..n]).and_then(|f| f.message());
            if matches!(msg, Some(MavMessage::MISSION_ACK(_))) {
                return;
            }
        }
    })
    .await;
    assert!(got_ack.is_ok(), "the ACK sent before the link closed never came");
}

/// Uploads `items` to `ap` with the default transfer settings but short
/// timeouts (loopback), returning the result.
fn upload_to(ap: &Sitl, items: &[MissionItem]) -> Result<ops::UploadReport, riskplan::link::UploadError> {
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    rt.block_on(async {
        let (link, autopilot) = Link::connect(&LinkConfig::new(&ap.link)).await.expect("autopilot found");
        let t = TransferConfig {
            timeout: Duration::from_millis(300),
            item_timeout: Duration::from_millis(100),
            retries: 5,
        };
        ops::upload(&link, &autopilot, ops::Lists::mission(items), true, t, &ops::Cancel::never()).await
    })
}

#[test]
fn a_lost_final_ack_is_settled_by_reading_the_list_back() {
    // MAVSDK's server never answers a repeated last item: the ACK is gone for good.
    let ap = Sitl::mock(&["--lose-final-ack"]);
    let items = fifty_items(1);
    let report = upload_to(&ap, &items).unwrap_or_else(|e| panic!("the read-back settles it: {e}"));
    assert!(report.verified);
    assert_eq!(ap.stored()["mission"].as_array().unwrap().len(), 50);
    // And through the command line: exit 0, verified, and the lost ACK is said.
    let (code, v, err) = upload_demo(&ap.link, &[]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(v["verified"], true);
    assert!(err.contains("without its final ACK"), "{err}");
}

#[test]
fn a_read_back_that_differs_is_read_once_more_and_a_second_difference_is_reported() {
    // One stray item 1 (another list's, as a radio's late copy brings it): the second read-back verifies.
    let ap = Sitl::mock(&["--stray-reads", "1"]);
    let items = fifty_items(3);
    let report = upload_to(&ap, &items).unwrap_or_else(|e| panic!("the second read-back settles it: {e}"));
    assert!(report.verified);
    assert_eq!(stored_xs(&ap), xs(&items));
    let ap = Sitl::mock(&["--stray-reads", "1"]);
    let (code, v, err) = upload_demo(&ap.link, &[]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(v["verified"], true);
    assert!(err.contains("a second read-back matches every item sent"), "{err}");
    // Two: the vehicle holds the new list, but it is not verified; nothing says otherwise.
    let ap = Sitl::mock(&["--stray-reads", "2"]);
    let (code, v, err) = upload_demo(&ap.link, &[]);
    assert_ne!(code, 0, "{v}");
    assert!(err.contains("differs at item 1"), "{err}");
    assert!(err.contains("accepted"), "{err}");
    assert_ne!(v["verified"], true, "{v}");
}

#[test]
fn ardupilot_answering_a_duplicate_with_invalid_sequence_does_not_end_the_upload() {
    // Every request sent twice: each second copy of an item is answered INVALID_SEQUENCE, as ArduPilot does.
    let ap = Sitl::mock(&["--flavour", "ardupilot", "--dup", "1.0", "--rerequest-ms", "100"]);
    let mut items = fifty_items(2);
    items.insert(0, items[0]);
    riskplan::mission::renumber(&mut items);
    let report = upload_to(&ap, &items).unwrap_or_else(|e| panic!("{e}"));
    assert!(report.verified);
}

/// `n` uploads of fifty items through a mock with `faults`, with the
/// default transfer settings: (verified, wrong "verified", median s, worst s).
fn fault_run(faults: &[&str], n: usize) -> (usize, usize, f64, f64) {
    let ap = Sitl::mock(faults);
    uploads_through(&ap.link, n, 50, |items| stored_xs(&ap) == xs(items))
}

/// The items' `x`, as the mock stores them.
fn xs(items: &[MissionItem]) -> Vec<i64> {
    items.iter().map(|i| i.x as i64).collect()
}

fn stored_xs(ap: &Sitl) -> Vec<i64> {
    ap.stored()["mission"].as_array().unwrap().iter().map(|i| i["x"].as_i64().unwrap()).collect()
}

/// `n` uploads of `len` items over `link` with the default transfer
/// settings, each verified one checked by `holds` (does the autopilot hold
/// exactly these items?): (verified, wrong "verified", median s, worst s).
pub(crate) fn uploads_through(
    link: &str,
    n: usize,
    len: usize,
    holds: impl Fn(&[MissionItem]) -> bool,
) -> (usize, usize, f64, f64) {
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    rt.block_on(async {
        let mut cfg = LinkConfig::new(link);
        cfg.discover_timeout = Duration::from_secs(30);
        let (link, autopilot) = Link::connect(&cfg).await.expect("autopilot found");
        let (mut verified, mut wrong, mut times) = (0, 0, Vec::new());
        for k in 0..n {
            let items = &fifty_items(k)[..len];
            let t0 = std::time::Instant::now();
            let r = ops::upload(
                &link,
                &autopilot,
                ops::Lists::mission(items),
                true,
                TransferConfig::default(),
                &ops::Cancel::never(),
            )
            .await;
            times.push(t0.elapsed().as_secs_f64());
            match r {
                Ok(rep) if rep.verified => {
                    verified += 1;
                    wrong += usize::from(!holds(items));
                }
                Ok(_) => eprintln!("upload {k}: not verified"),
                Err(e) => eprintln!("upload {k}: {e}"),
            }
        }
        times.sort_by(f64::total_cmp);
        (verified, wrong, times[times.len() / 2], *times.last().unwrap())
    })
}

/// `n` uploads of `len` items through the faulty link in front of a mock.
fn proxied_run(faults: Faults, n: usize, len: usize) -> (usize, usize, f64, f64, String) {
    let ap = Sitl::mock(&[]);
    let port = ap.link.rsplit(':').next().unwrap().parse::<u16>().unwrap();
    let radio = FaultyLink::start(Upstream::Udp(([127, 0, 0, 1], port).into()), faults);
    let (v, w, m, x) = uploads_through(&radio.link, n, len, |items| stored_xs(&ap) == xs(items));
    (v, w, m, x, radio.summary())
}

/// The faulty link's models of the README's table: (name, faults, items
/// per upload, uploads in `make test`). Every item costs a round trip each
/// way (the upload, then the read-back): 2 s round trips make them few.
pub(crate) fn radio_faults() -> [(&'static str, Faults, usize, usize); 2] {
    [
        (
            "2 s round trip, 57600-baud half-duplex radio shared with telemetry (2 KB buffer), 5% loss",
            Faults {
                one_way: Duration::from_secs(1),
                baud: Some(57_600),
                buffer: 2048,
                loss: 0.05,
                seed: 21,
                ..Faults::default()
            },
            5,
            1,
        ),
        (
            "late copies: 20% of frames arrive again 3 s later (in the next transfer), 10% loss, 100 ms round trip",
            Faults {
                late: Some((0.2, Duration::from_secs(3))),
                loss: 0.1,
                one_way: Duration::from_millis(50),
                seed: 22,
                ..Faults::default()
            },
            20,
            2,
        ),
    ]
}

/// The fault models of the README's table (the mock's delay is on what it sends).
const FAULTS: [(&str, &[&str]); 3] = [
    ("30% random loss each way", &["--drop-in", "0.3", "--drop-out", "0.3", "--seed", "11"]),
    (
        "outages of mean 2 s every 10 s (20%, Gilbert-Elliott), 50 ms delay",
        &["--burst", "8:2", "--delay-ms", "50", "--seed", "12"],
    ),
    (
        "10% loss, 20% duplicated, 20% reordered, 50 ms delay",
        &[
            "--drop-in",
            "0.1",
            "--drop-out",
            "0.1",
            "--dup",
            "0.2",
            "--reorder",
            "0.2",
            "--delay-ms",
            "50",
            "--seed",
            "13",
        ],
    ),
];

#[test]
fn uploads_verify_through_heavy_loss_bursts_duplicates_and_delay() {
    // Two uploads per model here; `fault_table` (ignored) runs twenty for the README.
    for (name, faults) in FAULTS {
        let (verified, wrong, median, worst) = fault_run(faults, 2);
        eprintln!("{name}: {verified}/2 verified, {wrong} wrong, median {median:.1} s, worst {worst:.1} s");
        assert_eq!(wrong, 0, "{name}: never a wrong \"verified\"");
        assert_eq!(verified, 2, "{name}");
    }
}

#[test]
fn uploads_verify_over_a_slow_shared_radio_and_with_late_frames_of_earlier_transfers() {
    for (name, faults, len, n) in radio_faults() {
        let (verified, wrong, median, worst, what) = proxied_run(faults, n, len);
        eprintln!("{name}: {verified}/{n} verified, {wrong} wrong, median {median:.1} s, worst {worst:.1} s ({what})");
        assert_eq!(wrong, 0, "{name}: never a wrong \"verified\"");
        assert_eq!(verified, n, "{name}");
    }
}

#[test]
#[ignore = "the README's fault table, 20 uploads per model (several minutes): cargo test --release --features test-hooks --test tests fault_table -- --ignored --nocapture"]
fn fault_table() {
    println!("| fault model | uploads x items | verified | wrong \"verified\" | median s | worst s |\n|---|---|---|---|---|---|");
    // RISKPLAN_FAULTS=WORD runs only the models whose name holds WORD.
    let only = std::env::var("RISKPLAN_FAULTS").unwrap_or_default();
    for (name, faults) in FAULTS.into_iter().filter(|(n, _)| n.contains(&only)) {
        let (verified, wrong, median, worst) = fault_run(faults, 20);
        println!("| {name} | 20 x 50 | {verified} | {wrong} | {median:.1} | {worst:.1} |");
    }
    for (name, faults, len, _) in radio_faults().into_iter().filter(|(n, ..)| n.contains(&only)) {
        let (verified, wrong, median, worst, what) = proxied_run(faults, 20, len);
        println!("| {name} ({what}) | 20 x {len} | {verified} | {wrong} | {median:.1} | {worst:.1} |");
    }
}

#[test]
fn a_route_across_a_400_km_map_of_1000_m_cells_passes_the_gate_and_uploads() {
    // The gate converts the items' lat/lon back to cells: on a map this
    // large that must be the exact inverse of the planner's cell centres.
    let (w, h) = (400usize, 400usize);
    let mut risk = vec![vec![0.0f64; w]; h];
    for row in risk.iter_mut().take(390) {
        row[200] = 1.0; // a wall with a gap at the bottom
    }
    let map = serde_json::json!({
        "width": w, "height": h, "cell_size_m": 1000.0,
        "origin": {"lat": 47.0, "lon": 6.0}, "flight_alt_m": 30.0, "risk": risk,
    });
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("big.json");
    std::fs::write(&path, map.to_string()).unwrap();
    let home = home_on(&path, "0,0", &riskplan::grid::LoadOptions::default());
    let ap = Sitl::mock(&["--home", &home]);
    let out = riskplan(&[
        "upload",
        "--link",
        &ap.link,
        "--map",
        path.to_str().unwrap(),
        "--from",
        "0,0",
        "--to",
        "399,0",
        "--json",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["verified"], true, "{err}");
}

/// `plan --out` writes, without a vehicle, the mission an upload sends from
/// a vehicle parked on the start cell: the same items, the same fence; the
/// file uploads as it is; GeoJSON and KML hold the flown legs.
#[test]
fn a_mission_file_written_without_a_vehicle_is_what_an_upload_sends() {
    let dir = tempfile::tempdir().unwrap();
    let path = |name: &str| dir.path().join(name).display().to_string();
    let (plan, geo, kml, sent) = (path("m.plan"), path("r.geojson"), path("r.kml"), path("sent.plan"));
    let route = ["--map", &demo(), "--from", "2,15", "--to", "11,7"];
    let mut args = vec!["plan", "--fence", "--json", "--out", &plan, "--out", &geo, "--out", &kml];
    args.extend_from_slice(&route);
    let o = riskplan(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let planned: Value = serde_json::from_slice(&o.stdout).unwrap();

    let ap = Sitl::mock(&[]);
    let (code, v, err) = upload_demo(&ap.link, &["--fence", "--mission-out", &sent]);
    assert_eq!(code, 0, "{err}");
    let file = read_plan_file(std::path::Path::new(&plan)).unwrap();
    let key = |i: &MissionItem| (i.command, i.x, i.y);
    let want: Vec<(u16, i32, i32)> = v["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| {
            (i["command"].as_u64().unwrap() as u16, i["x"].as_i64().unwrap() as i32, i["y"].as_i64().unwrap() as i32)
        })
        .collect();
    assert_eq!(file.mission.iter().map(key).collect::<Vec<_>>(), want, "the file holds what an upload sends");
    assert_eq!(file.fence.len() as u64, v["fence_items"].as_u64().unwrap());
    let what_went_up = read_plan_file(std::path::Path::new(&sent)).unwrap();
    assert_eq!(what_went_up.mission.iter().map(key).collect::<Vec<_>>(), want, "--mission-out");
    assert_eq!(what_went_up.fence.len(), file.fence.len());
    // The written file uploads through the gate as it is.
    let o = riskplan(&["upload", "--link", &ap.link, "--plan", &plan, "--map", &demo(), "--fence", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let again: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(again["verified"], true);
    assert_eq!(again["items"], v["items"]);

    // GeoJSON: the flown legs through the cell centres of the waypoints, with their length.
    let map = riskplan::grid::load_map(std::path::Path::new(&demo()), &Default::default()).unwrap();
    let g: Value = serde_json::from_str(&std::fs::read_to_string(&geo).unwrap()).unwrap();
    assert_eq!(g["type"], "FeatureCollection");
    let legs = &g["features"][0];
    assert_eq!(legs["properties"]["name"], "flown legs");
    let coords = legs["geometry"]["coordinates"].as_array().unwrap();
    let waypoints = planned["waypoints"].as_array().unwrap();
    assert_eq!(coords.len(), waypoints.len());
    for (c, w) in coords.iter().zip(waypoints) {
        let p = map
            .georef
            .cell_center(riskplan::grid::Cell::new(w[0].as_u64().unwrap() as u32, w[1].as_u64().unwrap() as u32));
        assert!((c[0].as_f64().unwrap() - p.lon).abs() < 1e-9 && (c[1].as_f64().unwrap() - p.lat).abs() < 1e-9, "{c}");
    }
    assert!((legs["properties"]["length_m"].as_f64().unwrap() - planned["flown_m"].as_f64().unwrap()).abs() < 1e-9);
    let k = std::fs::read_to_string(&kml).unwrap();
    assert_eq!(k.matches("<LineString>").count(), 2, "{k}");
    assert!(k.contains(&format!("{} waypoints", waypoints.len())), "{k}");

    // A .waypoints file with a fence cannot be: refused before planning, nothing written.
    let wp = path("m.waypoints");
    let mut args = vec!["plan", "--fence", "--out", &wp];
    args.extend_from_slice(&route);
    let o = riskplan(&args);
    assert_eq!(o.status.code(), Some(2));
    assert!(!std::path::Path::new(&wp).exists());
    // ArduPilot's WPL file: home (line 0) at the start cell, as Mission Planner writes it.
    let mut args = vec!["plan", "--flavour", "ardupilot", "--out", &wp];
    args.extend_from_slice(&route);
    assert!(riskplan(&args).status.success());
    let text = std::fs::read_to_string(&wp).unwrap();
    let home: Vec<&str> = text.lines().nth(1).unwrap().split('\t').collect();
    let start = map.georef.cell_center(riskplan::grid::Cell::new(2, 15));
    assert!((home[8].parse::<f64>().unwrap() - start.lat).abs() < 1e-6, "{text}");
}

/// Every command that talks to a vehicle answers `--json` with one object,
/// on success and on failure alike.
#[test]
fn vehicle_commands_answer_json_on_success_and_failure() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m.plan").display().to_string();
    // Nobody there: the vehicle holds what it held.
    let silent = "udpout:127.0.0.1:9";
    for args in [
        vec!["upload", "--link", silent, "--map", &demo(), "--to", "11,7"],
        vec!["download", "--link", silent, "--out", &out],
        vec!["clear", "--link", silent],
    ] {
        let mut args = args.clone();
        args.extend(["--discover-timeout-ms", "300", "--json"]);
        let o = riskplan(&args);
        assert_eq!(o.status.code(), Some(4), "{args:?}");
        let v: Value = serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{args:?}: {e}"));
        assert_eq!(v["status"], "failed", "{v}");
        assert_eq!(v["exit_code"], 4);
        assert_eq!(v["vehicle_changed"], false);
        assert_eq!(v["vehicle_state"], "previous");
        assert!(v["error"].as_str().unwrap().contains("no autopilot heartbeat"), "{v}");
    }
    // Bad input: refused before the link opens.
    let o = riskplan(&["upload", "--link", silent, "--map", &demo(), "--to", "7,10", "--json"]);
    assert_eq!(o.status.code(), Some(2));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["status"], "refused", "{v}");
    // A mock PX4: the answers.
    let ap = Sitl::mock(&[]);
    let (code, _, err) = upload_demo(&ap.link, &[]);
    assert_eq!(code, 0, "{err}");
    let o = riskplan(&["download", "--link", &ap.link, "--out", &out, "--json"]);
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        (v["status"].as_str(), v["type"].as_str(), v["autopilot"].as_str()),
        (Some("downloaded"), Some("mission"), Some("px4"))
    );
    assert_eq!(v["items"], 5);
    let o = riskplan(&["clear", "--link", &ap.link, "--json"]);
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["status"], "cleared");
    assert_eq!(ap.stored()["mission"], serde_json::json!([]));
}
