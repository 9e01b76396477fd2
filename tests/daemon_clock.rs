//! The daemon's timing logic in process, on tokio's paused clock: reconnect
//! back-off and the silence timeout run in virtual time, so these tests
//! take milliseconds and never depend on the machine's speed.

use crate::util::{autopilot_heartbeat, root};
use riskplan::daemon::{self, Config};
use serde_json::Value;
use std::path::Path;
use std::time::Duration;

/// A configuration over the demo map whose link is `udpout` to `peer`.
fn config(dir: &Path, peer: std::net::SocketAddr) -> Config {
    let text = format!(
        "[link]\naddress = \"udpout:{peer}\"\nsilence_timeout_ms = 3000\nreconnect_min_ms = 250\nreconnect_max_ms = 2000\n\
         [planner]\nmap = \"{}\"\n[goals]\ninbox = \"inbox\"\npoll_ms = 50\n[record]\ndir = \"logs\"\n",
        root().join("maps/city/demo.json").display()
    );
    let path = dir.join("riskplan.toml");
    std::fs::write(&path, text).unwrap();
    Config::load(&path).unwrap()
}

/// The daemon's events, in order.
fn events(dir: &Path) -> Vec<Value> {
    let logs = dir.join("logs");
    let jsonl = std::fs::read_dir(&logs)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "jsonl"))
        .unwrap();
    std::fs::read_to_string(jsonl).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

#[tokio::test(start_paused = true)]
async fn with_no_autopilot_the_daemon_retries_with_a_doubling_capped_backoff() {
    let dir = tempfile::tempdir().unwrap();
    let silent = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let cfg = config(dir.path(), silent.local_addr().unwrap());
    // 20 virtual seconds: each attempt waits 3 s for a heartbeat, then backs off.
    daemon::run(cfg, tokio::time::sleep(Duration::from_secs(20))).await.unwrap();
    let waits: Vec<u64> = events(dir.path())
        .iter()
        .filter(|e| e["event"] == "connect_failed")
        .map(|e| e["retry_ms"].as_u64().unwrap())
        .collect();
    // Attempts fail at 3, 6.25, 9.75, 13.75 and 17.75 s.
    assert_eq!(waits, vec![250, 500, 1000, 2000, 2000]);
}

#[tokio::test(start_paused = true)]
async fn an_autopilot_that_falls_silent_is_dropped_after_the_silence_timeout_and_reconnected() {
    let dir = tempfile::tempdir().unwrap();
    let ap = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let cfg = config(dir.path(), ap.local_addr().unwrap());
    // The autopilot heartbeats at 1 Hz to whoever wrote to it last (a
    // reconnect comes from a new port) for 5 s, goes quiet for 15 s, then
    // comes back.
    let ap = std::sync::Arc::new(ap);
    let peer = std::sync::Arc::new(std::sync::Mutex::new(None));
    let listen = {
        let (ap, peer) = (ap.clone(), peer.clone());
        tokio::spawn(async move {
            let mut buf = [0u8; 1024];
            while let Ok((_, from)) = ap.recv_from(&mut buf).await {
                *peer.lock().unwrap() = Some(from);
            }
        })
    };
    let fake = tokio::spawn(async move {
        let hb = autopilot_heartbeat(1);
        for k in 0.. {
            let to = *peer.lock().unwrap();
            if let Some(to) = to.filter(|_| !(5..20).contains(&k)) {
                ap.send_to(&hb, to).await.unwrap();
            }
            tokio::time::sleep(Duration::from_secs(1)).await;
        }
    });
    daemon::run(cfg, tokio::time::sleep(Duration::from_secs(30))).await.unwrap();
    fake.abort();
    listen.abort();
    let ev = events(dir.path());
    let names: Vec<&str> = ev.iter().map(|e| e["event"].as_str().unwrap()).collect();
    let lost = ev.iter().find(|e| e["event"] == "link_lost").expect("the silence must be noticed");
    let silent = lost["silent_ms"].as_u64().unwrap();
    // Noticed at the first poll (50 ms) after 3 s of silence.
    assert!((3000..=3100).contains(&silent), "silent for {silent} ms when dropped");
    let first_lost = names.iter().position(|n| *n == "link_lost").unwrap();
    assert_eq!(names.iter().filter(|n| **n == "connected").count(), 2, "{names:?}");
    assert!(names[..first_lost].contains(&"connected"), "{names:?}");
    assert!(names[first_lost..].contains(&"connect_failed"), "{names:?}");
    assert_eq!(names.last(), Some(&"stop"));
}
