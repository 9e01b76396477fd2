//! Goal file to verified mission, end to end on loopback: the daemon (with
//! its default 50 ms inbox poll) against the pymavlink PX4 mock, on the
//! bundled 16 x 16 city map, mission and fence uploaded and verified. Also
//! the daemon's resident memory while idle and while working.
//! `cargo bench --bench daemon` (needs `make setup`).

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn rss_kb(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmRSS:")).and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
        })
        .unwrap_or(0)
}

fn main() {
    if std::env::args().any(|a| a == "--test" || a == "--list") {
        return;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let python = root.join(".venv/bin/python");
    assert!(python.exists(), "run `make setup` first");
    let dir = tempfile::tempdir().unwrap();
    let mut mock = Command::new(&python)
        .arg(root.join("sitl/mock_autopilot.py"))
        .args(["--home", "32.7129047,-117.1605667,20"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(mock.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let port = line.trim().trim_start_matches("READY udp:").to_string();
    let cfg = dir.path().join("daemon.toml");
    std::fs::write(
        &cfg,
        format!(
            "[link]\naddress = \"udpout:127.0.0.1:{port}\"\n[planner]\nmap = \"{}\"\n[goals]\ninbox = \"inbox\"\n[record]\ndir = \"logs\"\n",
            root.join("maps/city/demo.json").display()
        ),
    )
    .unwrap();
    let mut daemon = Command::new(env!("CARGO_BIN_EXE_riskplan"))
        .args(["daemon", "--config", cfg.to_str().unwrap()])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let inbox = dir.path().join("inbox");
    let wait = |p: &Path| {
        let t = Instant::now();
        while !p.exists() {
            assert!(t.elapsed() < Duration::from_secs(20), "no result for {}", p.display());
            std::thread::sleep(Duration::from_micros(200));
        }
    };
    // Warm up: connect and finish one goal.
    std::fs::create_dir_all(&inbox).unwrap();
    std::fs::write(inbox.join("warm.json"), r#"{"id": "warm", "goal": {"cell": [11, 7]}}"#).unwrap();
    wait(&inbox.join("done/warm.json"));
    std::thread::sleep(Duration::from_millis(500));
    let idle = rss_kb(daemon.id());
    let goals = [[11, 7], [14, 14], [0, 0], [9, 3], [6, 2]];
    let mut ms = Vec::new();
    let mut peak = idle;
    for k in 0..30 {
        let g = goals[k % goals.len()];
        let id = format!("g{k}");
        let tmp = dir.path().join(format!("{id}.tmp"));
        std::fs::write(
            &tmp,
            format!(r#"{{"id": "{id}", "goal": {{"cell": [{}, {}]}}, "start": {{"cell": [2, 15]}}}}"#, g[0], g[1]),
        )
        .unwrap();
        let t0 = Instant::now();
        std::fs::rename(&tmp, inbox.join(format!("{id}.json"))).unwrap();
        let done = inbox.join(format!("done/{id}.json"));
        let failed = inbox.join(format!("failed/{id}.json"));
        while !done.exists() && !failed.exists() {
            peak = peak.max(rss_kb(daemon.id()));
            std::thread::sleep(Duration::from_micros(200));
        }
        if done.exists() {
            ms.push(t0.elapsed().as_secs_f64() * 1e3);
        }
    }
    ms.sort_by(f64::total_cmp);
    let mean = ms.iter().sum::<f64>() / ms.len() as f64;
    println!(
        "\nGoal file to verified mission (mission + fence, read back), {} goals on the 16 x 16 city map:",
        ms.len()
    );
    println!(
        "  median {:.1} ms, mean {mean:.1} ms, min {:.1} ms, max {:.1} ms (inbox polled every 50 ms)",
        ms[ms.len() / 2],
        ms[0],
        ms[ms.len() - 1]
    );
    println!(
        "Daemon resident memory: {:.1} MB idle, {:.1} MB peak while working",
        idle as f64 / 1024.0,
        peak as f64 / 1024.0
    );
    let _ = Command::new("kill").args(["-TERM", &daemon.id().to_string()]).status();
    let _ = daemon.wait();
    let _ = mock.kill();
    let _ = mock.wait();
}
