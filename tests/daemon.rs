//! The companion daemon end to end, against the pymavlink mock autopilot:
//! goals from the inbox become verified missions exactly once, across
//! kill -9 and link loss; bad goals fail with their reason; a map change
//! triggers a replan; MAVLink goals; signing; replay of the recording.

use crate::util::sitl::Sitl;
use crate::util::{home_on, riskplan, root};
use riskplan::grid::{load_map, Cell, LoadOptions};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub(crate) fn wait_for(what: &str, secs: u64, mut cond: impl FnMut() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(secs);
    while !cond() {
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The home position the mock reports: the centre of `cell` on the demo map.
fn home_at(cell: Cell) -> String {
    let map = load_map(&root().join("maps/city/demo.json"), &LoadOptions::default()).unwrap();
    let p = map.georef.cell_center(cell);
    format!("{},{},20", p.lat, p.lon)
}

pub(crate) struct Daemon {
    child: Option<Child>,
    dir: PathBuf,
}

impl Daemon {
    pub(crate) fn config(dir: &Path, link: &str, map: &Path, extra: &str) -> PathBuf {
        let cfg = dir.join("daemon.toml");
        let text = format!(
            "[link]\naddress = \"{link}\"\ntimeout_ms = 300\nretries = 3\nsilence_timeout_ms = 1500\n{}\n\
             [planner]\nmap = \"{}\"\nheuristic = \"exact\"\n{}\n\
             [goals]\ninbox = \"inbox\"\npoll_ms = 20\n\n[record]\ndir = \"logs\"\n",
            extra.split("||").next().unwrap_or(""),
            map.display(),
            extra.split("||").nth(1).unwrap_or("")
        );
        std::fs::write(&cfg, text).unwrap();
        cfg
    }

    pub(crate) fn start(dir: &Path, env: &[(&str, &str)]) -> Daemon {
        let log = std::fs::OpenOptions::new().create(true).append(true).open(dir.join("daemon.log")).unwrap();
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_riskplan"));
        cmd.args(["daemon", "--config", dir.join("daemon.toml").to_str().unwrap()]).stdout(Stdio::null()).stderr(log);
        for (k, v) in env {
            cmd.env(k, v);
        }
        Daemon { child: Some(cmd.spawn().unwrap()), dir: dir.into() }
    }

    pub(crate) fn kill9(&mut self) {
        let mut c = self.child.take().unwrap();
        c.kill().unwrap(); // SIGKILL
        c.wait().unwrap();
    }

    pub(crate) fn stop(&mut self) {
        let mut c = self.child.take().unwrap();
        Command::new("kill").args(["-TERM", &c.id().to_string()]).status().unwrap();
        let status = c.wait().unwrap();
        assert!(status.success(), "the daemon exits 0 on SIGTERM: {status}");
    }

    pub(crate) fn drop_goal(&self, name: &str, text: &str) {
        let tmp = self.dir.join(format!(".{name}"));
        std::fs::create_dir_all(self.dir.join("inbox")).unwrap();
        std::fs::write(&tmp, text).unwrap();
        std::fs::rename(&tmp, self.dir.join("inbox").join(name)).unwrap();
    }

    pub(crate) fn result(&self, kind: &str, id: &str) -> Option<Value> {
        let text = std::fs::read_to_string(self.dir.join("inbox").join(kind).join(format!("{id}.json"))).ok()?;
        serde_json::from_str(&text).ok()
    }

    pub(crate) fn events(&self) -> Vec<Value> {
        let mut out = Vec::new();
        let mut files: Vec<PathBuf> = std::fs::read_dir(self.dir.join("logs"))
            .map(|d| d.filter_map(Result::ok).map(|e| e.path()).collect())
            .unwrap_or_default();
        files.sort();
        for f in files.iter().filter(|f| f.extension().is_some_and(|e| e == "jsonl")) {
            for line in std::fs::read_to_string(f).unwrap_or_default().lines() {
                if let Ok(v) = serde_json::from_str(line) {
                    out.push(v);
                }
            }
        }
        out
    }

    pub(crate) fn count(&self, event: &str) -> usize {
        self.events().iter().filter(|e| e["event"] == event).count()
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The DO_REPOSITION answers the mock's ground station got, IN_PROGRESS (5) left out.
fn final_acks(ap: &Sitl) -> Vec<i64> {
    let acks = ap.stored()["command_acks"].as_array().cloned().unwrap_or_default();
    acks.iter().filter(|a| a["command"] == 192 && a["result"] != 5).map(|a| a["result"].as_i64().unwrap()).collect()
}

/// A daemon on the demo map, its inbox in a fresh directory, flying for a
/// PX4 mock whose vehicle stands on the start cell 2,15.
fn daemon_on_demo_mock() -> (tempfile::TempDir, Sitl, Daemon) {
    let dir = tempfile::tempdir().unwrap();
    let ap = Sitl::mock(&["--home", &home_at(Cell::new(2, 15))]);
    Daemon::config(dir.path(), &ap.link, &demo_map(), "");
    let d = Daemon::start(dir.path(), &[]);
    (dir, ap, d)
}

fn demo_map() -> PathBuf {
    root().join("maps/city/demo.json")
}

fn stored_xs(ap: &Sitl) -> Vec<i64> {
    ap.stored()["mission"].as_array().map(|m| m.iter().map(|i| i["x"].as_i64().unwrap()).collect()).unwrap_or_default()
}

fn waypoint_xs(done: &Value) -> Vec<i64> {
    done["items"].as_array().unwrap().iter().map(|i| i["x"].as_i64().unwrap()).collect()
}

#[test]
fn a_goal_from_the_vehicle_position_ends_as_a_verified_mission_and_replays_the_same() {
    let (dir, ap, mut d) = daemon_on_demo_mock();
    d.drop_goal("g1.json", r#"{"id": "g1", "goal": {"cell": [11, 7]}}"#);
    wait_for("done/g1.json", 20, || d.result("done", "g1").is_some());
    let done = d.result("done", "g1").unwrap();
    assert_eq!(done["status"], "done");
    assert_eq!(done["start"], serde_json::json!([2, 15]), "planned from GLOBAL_POSITION_INT");
    assert_eq!(done["route"]["length"], 21);
    assert_eq!(done["upload"]["verified"], true);
    assert_eq!(stored_xs(&ap), waypoint_xs(&done));
    assert!(ap.stored()["fence"].as_array().unwrap().len() > 4, "the fence went up too");
    d.stop();
    assert_eq!(d.count("stop"), 1, "a clean stop is recorded");
    // Its log, written to a file, says what it did in plain text: no colour codes.
    let log = std::fs::read_to_string(dir.path().join("daemon.log")).unwrap();
    assert!(log.contains("INFO") && !log.contains('\u{1b}'), "{log}");
    // A log is not a recording: refused at once, without a warning that it is cut.
    let o = riskplan(&["replay", dir.path().join("daemon.log").to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("not a tlog") && !err.contains("is cut"), "{err}");

    let tlog = std::fs::read_dir(dir.path().join("logs"))
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|e| e == "tlog"))
        .unwrap();
    let map = demo_map();
    let args = ["replay", tlog.to_str().unwrap(), "--map", map.to_str().unwrap(), "--json"];
    let first = riskplan(&args);
    assert!(first.status.success(), "{}", String::from_utf8_lossy(&first.stderr));
    let rep: Value = serde_json::from_slice(&first.stdout).unwrap();
    let m = &rep["missions"][0];
    // The recorded mission flies the planned legs: the same length, no violation.
    let (recorded, flown) = (m["recorded_m"].as_f64().unwrap(), done["route"]["flown_m"].as_f64().unwrap());
    assert!((recorded - flown).abs() < 0.05, "recorded {recorded} m, planned {flown} m");
    assert!(flown < done["route"]["grid_m"].as_f64().unwrap(), "straight legs by default: shorter than the grid route");
    assert_eq!(done["route"]["legs"], "straight");
    assert_eq!(m["replanned_length"], 21);
    assert_eq!(m["violations"], serde_json::json!([]));
    assert!(rep["track_points"].as_u64().unwrap() > 0);
    assert_eq!(riskplan(&args).stdout, first.stdout, "the same input gives the same output");
    // Checked at a stricter threshold the same mission breaks it: its own exit code.
    let strict = riskplan(&["replay", tlog.to_str().unwrap(), "--map", map.to_str().unwrap(), "--threshold", "0.95"]);
    assert_eq!(strict.status.code(), Some(6), "{}", String::from_utf8_lossy(&strict.stdout));
    // A recording cut mid-record (a crash, a full disk) replays up to the cut and says so.
    let bytes = std::fs::read(&tlog).unwrap();
    let cut = dir.path().join("cut.tlog");
    std::fs::write(&cut, &bytes[..bytes.len() - 5]).unwrap();
    let o = riskplan(&["replay", cut.to_str().unwrap(), "--map", map.to_str().unwrap(), "--json"]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("is cut"), "{}", String::from_utf8_lossy(&o.stderr));
    let rep: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(rep["missions"][0]["cells"], m["cells"], "read up to the cut");
}

#[test]
fn bad_goals_fail_with_their_reason_and_nothing_is_uploaded() {
    let dir = tempfile::tempdir().unwrap();
    let small = root().join("tests/fixtures/small.json");
    let ap = Sitl::mock(&["--home", &home_on(&small, "0,0", &Default::default())]);
    Daemon::config(dir.path(), &ap.link, &small, "||threshold = 0.99\nfence = false");
    std::fs::write(
        dir.path().join("daemon.toml"),
        std::fs::read_to_string(dir.path().join("daemon.toml"))
            .unwrap()
            .replace("poll_ms = 20", "poll_ms = 20\nmax_file_bytes = 300"),
    )
    .unwrap();
    let d = Daemon::start(dir.path(), &[]);
    let big =
        format!(r#"{{"id": "big", "goal": {{"cell": [1, 1]}}, "start": {{"cell": [0, 0]}} {}}}"#, " ".repeat(400));
    let cases = [
        ("malformed", "{not json".to_string(), "not a valid goal file"),
        (
            "outside",
            r#"{"id": "outside", "goal": {"cell": [9, 9]}, "start": {"cell": [0, 0]}}"#.into(),
            "outside the 6 x 5 grid",
        ),
        ("blocked", r#"{"id": "blocked", "goal": {"cell": [2, 0]}, "start": {"cell": [0, 0]}}"#.into(), "is blocked"),
        (
            "infeasible",
            r#"{"id": "infeasible", "goal": {"cell": [3, 0]}, "start": {"cell": [0, 0]}}"#.into(),
            "no feasible route",
        ),
        (
            "far",
            r#"{"id": "far", "goal": {"lat": 10.0, "lon": 10.0}, "start": {"cell": [0, 0]}}"#.into(),
            "outside the map",
        ),
        ("badid", r#"{"id": "../../etc", "goal": {"cell": [1, 1]}}"#.into(), "`id`"),
        ("big", big, "more than the 300"),
    ];
    for (name, text, _) in &cases {
        d.drop_goal(&format!("{name}.json"), text);
    }
    for (name, _, reason) in &cases {
        wait_for(&format!("failed/{name}.json"), 20, || d.result("failed", name).is_some());
        let r = d.result("failed", name).unwrap();
        assert!(r["reason"].as_str().unwrap().contains(reason), "{name}: {r}");
    }
    assert_eq!(ap.stored()["uploads"], 0, "nothing reached the autopilot");
    // And the daemon goes on: a good goal still completes.
    d.drop_goal("ok.json", r#"{"id": "ok", "goal": {"cell": [0, 2]}, "start": {"cell": [0, 0]}}"#);
    wait_for("done/ok.json", 20, || d.result("done", "ok").is_some());
}

#[test]
#[cfg_attr(not(feature = "test-hooks"), ignore = "needs the planning delay of --features test-hooks (make test)")]
fn kill_9_during_planning_and_during_upload_completes_each_goal_exactly_once() {
    // During planning: the planner is held for 3 s by a test hook.
    let dir = tempfile::tempdir().unwrap();
    let ap = Sitl::mock(&[]);
    Daemon::config(dir.path(), &ap.link, &demo_map(), "");
    let mut d = Daemon::start(dir.path(), &[("RISKPLAN_TEST_PLAN_DELAY_MS", "3000")]);
    d.drop_goal("p.json", r#"{"id": "p", "goal": {"cell": [11, 7]}, "start": {"cell": [2, 15]}}"#);
    wait_for("the goal claimed", 20, || dir.path().join("inbox/processing/p.json").exists());
    wait_for("planning to start", 20, || d.count("goal") == 1);
    d.kill9();
    assert!(d.result("done", "p").is_none());
    let mut d = Daemon::start(dir.path(), &[]);
    wait_for("done/p.json after the restart", 20, || d.result("done", "p").is_some());
    assert_eq!(stored_xs(&ap), waypoint_xs(&d.result("done", "p").unwrap()));
    d.stop();
    assert_eq!(d.count("done"), 1, "completed exactly once");
    assert!(!dir.path().join("inbox/processing/p.json").exists());

    // During upload: a slow autopilot (every message delayed 150 ms).
    let dir = tempfile::tempdir().unwrap();
    let slow = Sitl::mock(&["--delay-ms", "150"]);
    Daemon::config(dir.path(), &slow.link, &demo_map(), "");
    let mut d = Daemon::start(dir.path(), &[]);
    d.drop_goal("u.json", r#"{"id": "u", "goal": {"cell": [11, 7]}, "start": {"cell": [2, 15]}}"#);
    wait_for("the upload to start", 20, || d.count("uploading") == 1);
    d.kill9();
    assert!(d.result("done", "u").is_none(), "killed before the upload finished");
    let mut d = Daemon::start(dir.path(), &[]);
    wait_for("done/u.json after the restart", 30, || d.result("done", "u").is_some());
    assert_eq!(stored_xs(&slow), waypoint_xs(&d.result("done", "u").unwrap()));
    d.stop();
    assert_eq!(d.count("done"), 1, "completed exactly once");
}

#[test]
fn losing_the_link_mid_upload_reconnects_and_completes() {
    let dir = tempfile::tempdir().unwrap();
    let first = Sitl::mock(&["--delay-ms", "150"]);
    let port = first.link.rsplit(':').next().unwrap().to_string();
    Daemon::config(dir.path(), &first.link, &demo_map(), "");
    let d = Daemon::start(dir.path(), &[]);
    d.drop_goal("l.json", r#"{"id": "l", "goal": {"cell": [11, 7]}, "start": {"cell": [2, 15]}}"#);
    wait_for("the upload to start", 20, || d.count("uploading") == 1);
    drop(first); // the autopilot vanishes mid-upload...
                 // ...and stays away for 3 s, longer than the transfer's retries (4 x 300 ms)
                 // and the silence timeout (1.5 s), so the daemon must give up the link.
                 // (A shorter outage is bridged by the mission protocol's own resends.)
    std::thread::sleep(Duration::from_secs(3));
    let second = Sitl::mock(&["--port", &port]);
    wait_for("done/l.json after reconnecting", 40, || d.result("done", "l").is_some());
    assert!(d.count("connected") >= 2, "it reconnected: {:?}", d.events());
    assert_eq!(stored_xs(&second), waypoint_xs(&d.result("done", "l").unwrap()));
}

#[test]
fn a_map_change_that_breaks_the_active_mission_triggers_a_replan() {
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("map.json");
    std::fs::copy(demo_map(), &map).unwrap();
    let ap = Sitl::mock(&["--home", &home_at(Cell::new(2, 15))]);
    Daemon::config(dir.path(), &ap.link, &map, "");
    let d = Daemon::start(dir.path(), &[]);
    d.drop_goal("m.json", r#"{"id": "m", "goal": {"cell": [11, 7]}}"#);
    wait_for("done/m.json", 20, || d.result("done", "m").is_some());
    let done = d.result("done", "m").unwrap();
    assert!(done["route"]["path"].as_array().unwrap().contains(&serde_json::json!([5, 7])));
    // A new obstacle at (5, 7), on the route: written atomically.
    let mut v: Value = serde_json::from_str(&std::fs::read_to_string(&map).unwrap()).unwrap();
    v["risk"][7][5] = serde_json::json!(1);
    std::fs::write(dir.path().join("map.tmp"), serde_json::to_string(&v).unwrap()).unwrap();
    std::fs::rename(dir.path().join("map.tmp"), &map).unwrap();
    wait_for("the replan", 20, || d.count("replanned") == 1);
    let new_map = load_map(&map, &LoadOptions::default()).unwrap();
    let replanned = d.events().into_iter().find(|e| e["event"] == "replanned").unwrap();
    assert!(!replanned["route"]["path"].as_array().unwrap().contains(&serde_json::json!([5, 7])));
    assert_eq!(stored_xs(&ap), waypoint_xs(&replanned), "the new mission is on the autopilot");
    let items: Vec<riskplan::mission::MissionItem> = serde_json::from_value(ap.stored()["mission"].clone())
        .map(|v: Vec<Value>| {
            v.iter()
                .map(|i| {
                    let mut it = riskplan::mission::MissionItem::at(
                        i["command"].as_u64().unwrap() as u16,
                        i["frame"].as_u64().unwrap() as u8,
                        i["x"].as_f64().unwrap() / 1e7,
                        i["y"].as_f64().unwrap() / 1e7,
                        i["z"].as_f64().unwrap() as f32,
                        riskplan::mission::MissionType::Mission,
                    );
                    it.seq = i["seq"].as_u64().unwrap() as u16;
                    it.params = ["param1", "param2", "param3", "param4"].map(|k| i[k].as_f64().unwrap_or(0.0) as f32);
                    it
                })
                .collect()
        })
        .unwrap();
    let t = riskplan::mission::trace_mission(&items, riskplan::mission::Flavour::Px4, &new_map, 0.9);
    assert!(t.violations.is_empty(), "{:?}", t.violations);
}

#[test]
fn mavlink_reposition_goals_and_signing() {
    let dir = tempfile::tempdir().unwrap();
    let key = dir.path().join("key.hex");
    std::fs::write(&key, "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff\n").unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).unwrap();
    }
    let map = load_map(&demo_map(), &LoadOptions::default()).unwrap();
    let goal = map.georef.cell_center(Cell::new(11, 7));
    let ap = Sitl::mock(&[
        "--home",
        &home_at(Cell::new(2, 15)),
        "--signing-key",
        key.to_str().unwrap(),
        "--reposition",
        &format!("{},{}", goal.lat, goal.lon),
    ]);
    Daemon::config(dir.path(), &ap.link, &demo_map(), &format!("signing_key = \"{}\"", key.display()));
    let d = Daemon::start(dir.path(), &[]);
    wait_for("the COMMAND_ACK", 20, || !final_acks(&ap).is_empty());
    assert_eq!(final_acks(&ap), vec![0], "{:?}", d.events());
    let done = d.events().into_iter().find(|e| e["event"] == "done").expect("a done event");
    assert_eq!(done["goal"], serde_json::json!([11, 7]));
    assert_eq!(stored_xs(&ap), waypoint_xs(&done), "uploaded over a signed link");
}

#[test]
fn on_an_ardupilot_that_streams_nothing_the_daemon_asks_for_its_position() {
    let dir = tempfile::tempdir().unwrap();
    let ap = Sitl::mock(&["--flavour", "ardupilot", "--home", &home_at(Cell::new(2, 15))]);
    Daemon::config(dir.path(), &ap.link, &demo_map(), "");
    let mut d = Daemon::start(dir.path(), &[]);
    d.drop_goal("g1.json", r#"{"id": "g1", "goal": {"cell": [11, 7]}}"#);
    wait_for("a result for g1", 30, || d.result("done", "g1").is_some() || d.result("failed", "g1").is_some());
    let done = d.result("done", "g1").unwrap_or_else(|| panic!("{:?}", d.result("failed", "g1")));
    assert_eq!(done["start"], serde_json::json!([2, 15]), "planned from the position it asked for");
    let asked = || -> Vec<u64> {
        ap.stored()["interval_requests"].as_array().unwrap().iter().map(|r| r["message"].as_u64().unwrap()).collect()
    };
    assert!(asked().contains(&33), "the goal asked for GLOBAL_POSITION_INT: {:?}", asked());
    // HOME_POSITION and MISSION_CURRENT after their grace period.
    wait_for("SET_MESSAGE_INTERVAL for 242 and 42", 10, || [242, 42].iter().all(|id| asked().contains(id)));
    d.stop();
}

#[test]
fn a_reused_id_fails_on_its_own_and_dot_files_wait_until_renamed() {
    let (dir, _ap, mut d) = daemon_on_demo_mock();
    d.drop_goal("first.json", r#"{"id": "same", "goal": {"cell": [11, 7]}}"#);
    wait_for("done/same.json", 20, || d.result("done", "same").is_some());
    let first = d.result("done", "same").unwrap();
    // A file still being written under a dot name is not claimed.
    let inbox = dir.path().join("inbox");
    std::fs::write(inbox.join(".second.json"), r#"{"id": "same", "goal": {"cell": [5, 7]}}"#).unwrap();
    std::thread::sleep(std::time::Duration::from_millis(200)); // several polls of 20 ms
    assert!(inbox.join(".second.json").exists(), "a dot-file is left alone");
    std::fs::rename(inbox.join(".second.json"), inbox.join("second.json")).unwrap();
    let failed_dup = || {
        std::fs::read_dir(inbox.join("failed"))
            .unwrap()
            .filter_map(Result::ok)
            .map(|e| e.path())
            .find(|p| p.file_name().unwrap().to_string_lossy().starts_with("same.dup-second-"))
    };
    wait_for("the duplicate's failure", 20, || failed_dup().is_some());
    let dup: Value = serde_json::from_str(&std::fs::read_to_string(failed_dup().unwrap()).unwrap()).unwrap();
    assert!(dup["reason"].as_str().unwrap().contains("already used"), "{dup}");
    assert_eq!(d.result("done", "same").unwrap(), first, "the first goal's result is kept");
    assert_eq!(d.count("done"), 1);
    d.stop();
}

#[test]
fn reposition_goals_are_taken_only_from_the_autopilot_or_listed_ground_stations() {
    let map = load_map(&demo_map(), &LoadOptions::default()).unwrap();
    let goal = map.georef.cell_center(Cell::new(11, 7));
    let to = format!("{},{}", goal.lat, goal.lon);
    for (allowed, extra) in [(false, ""), (true, "goal_systems = [77]")] {
        let dir = tempfile::tempdir().unwrap();
        let ap = Sitl::mock(&["--home", &home_at(Cell::new(2, 15)), "--reposition", &to, "--reposition-sysid", "77"]);
        Daemon::config(dir.path(), &ap.link, &demo_map(), extra);
        let mut d = Daemon::start(dir.path(), &[]);
        wait_for("the COMMAND_ACK", 20, || !final_acks(&ap).is_empty());
        // MAV_RESULT_ACCEPTED 0, MAV_RESULT_DENIED 2.
        let want = if allowed { 0 } else { 2 };
        assert_eq!(final_acks(&ap), vec![want], "{extra}");
        assert_eq!(d.count("done"), usize::from(allowed), "{extra}");
        assert_eq!(ap.stored()["uploads"].as_u64().unwrap() > 0, allowed, "{extra}");
        d.stop();
    }
}

#[test]
fn a_second_daemon_on_the_same_inbox_refuses_to_start_and_names_the_first() {
    let (dir, _ap, mut first) = daemon_on_demo_mock();
    wait_for("the first daemon connected", 20, || first.count("connected") >= 1);
    let out = Command::new(env!("CARGO_BIN_EXE_riskplan"))
        .args(["daemon", "--config", dir.path().join("daemon.toml").to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    let pid = first.child.as_ref().unwrap().id();
    assert!(err.contains(&format!("another riskplan daemon (pid {pid})")), "{err}");
    // One goal, one upload: the first daemon alone works on it.
    first.drop_goal("g1.json", r#"{"id": "g1", "goal": {"cell": [11, 7]}}"#);
    wait_for("done/g1.json", 20, || first.result("done", "g1").is_some());
    assert_eq!(first.count("uploading"), 1);
    first.stop();
}

#[test]
fn a_result_is_never_overwritten() {
    let (dir, _ap, mut d) = daemon_on_demo_mock();
    // Two malformed files whose results take the same name (their stem): both are kept.
    d.drop_goal("g1.json", "{not json");
    wait_for("failed/g1.json", 20, || d.result("failed", "g1").is_some());
    d.drop_goal("g1.json", r#"{"id": 5}"#);
    wait_for("the second result", 20, || dir.path().join("inbox/failed/g1.1.json").exists());
    let first = d.result("failed", "g1").unwrap();
    assert!(first["reason"].is_string(), "{first}");
    assert_ne!(first, d.result("failed", "g1.1").unwrap(), "the first result is kept as it was");
    d.stop();
}

#[test]
fn a_retransmitted_reposition_is_one_goal_answered_each_time() {
    let map = load_map(&demo_map(), &LoadOptions::default()).unwrap();
    let goal = map.georef.cell_center(Cell::new(11, 7));
    let to = format!("{},{}", goal.lat, goal.lon);
    let dir = tempfile::tempdir().unwrap();
    let ap = Sitl::mock(&[
        "--home",
        &home_at(Cell::new(2, 15)),
        "--reposition",
        &to,
        "--reposition-sysid",
        "77",
        "--reposition-copies",
        "3",
    ]);
    Daemon::config(dir.path(), &ap.link, &demo_map(), "goal_systems = [77]");
    // Planning takes 2 s: the copies arrive while the first is flown.
    let mut d = Daemon::start(dir.path(), &[("RISKPLAN_TEST_PLAN_DELAY_MS", "2000")]);
    wait_for("the goal's answer", 30, || !final_acks(&ap).is_empty());
    assert_eq!(final_acks(&ap), vec![0], "one ACCEPTED, for the goal flown");
    let acks: Vec<i64> =
        ap.stored()["command_acks"].as_array().unwrap().iter().map(|a| a["result"].as_i64().unwrap()).collect();
    assert_eq!(acks, vec![5, 5, 5, 0], "each copy answered IN_PROGRESS at once, then ACCEPTED");
    assert_eq!(d.count("done"), 1, "one command, one goal");
    assert_eq!(ap.stored()["uploads"].as_u64(), Some(2), "one fence and one mission upload");
    d.stop();
}

#[test]
fn a_command_that_arrives_while_a_goal_runs_is_answered_temporarily_rejected_and_not_flown() {
    let map = load_map(&demo_map(), &LoadOptions::default()).unwrap();
    let (first, second) = (map.georef.cell_center(Cell::new(11, 7)), map.georef.cell_center(Cell::new(3, 3)));
    let dir = tempfile::tempdir().unwrap();
    let ap = Sitl::mock(&[
        "--home",
        &home_at(Cell::new(2, 15)),
        "--reposition",
        &format!("{},{}", first.lat, first.lon),
        "--reposition-then",
        &format!("{},{}", second.lat, second.lon),
        "--reposition-sysid",
        "77",
    ]);
    Daemon::config(dir.path(), &ap.link, &demo_map(), "goal_systems = [77]");
    let mut d = Daemon::start(dir.path(), &[("RISKPLAN_TEST_PLAN_DELAY_MS", "2000")]);
    wait_for("the first goal's answer", 30, || final_acks(&ap).contains(&0));
    let acks: Vec<i64> =
        ap.stored()["command_acks"].as_array().unwrap().iter().map(|a| a["result"].as_i64().unwrap()).collect();
    assert_eq!(acks, vec![5, 1, 0], "IN_PROGRESS, the second TEMPORARILY_REJECTED at once, the first ACCEPTED");
    assert_eq!(d.count("goal"), 1, "the rejected command is never flown");
    assert_eq!(ap.stored()["uploads"].as_u64(), Some(2));
    d.stop();
}
