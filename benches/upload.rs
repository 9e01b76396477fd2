//! Upload-plus-verification time on loopback against the pymavlink mock
//! autopilot (PX4 flavour), for 10, 50 and 200 items at 0% and 20% loss
//! each way. `cargo bench --bench upload` (needs `make setup` for the
//! Python mock). Prints median and mean over repeated uploads.
//!
//! With `RISKPLAN_BENCH_LINK=ADDRESS` it times the same uploads against
//! the autopilot at that address instead (a real SITL, for example
//! `tcpout:127.0.0.1:5760` for ArduCopter or `udpin:127.0.0.1:14540` for
//! PX4; see the README's "Tested autopilots").

use riskplan::link::{ops, Link, LinkConfig, TransferConfig};
use riskplan::mission::{MissionItem, MissionType, CMD_NAV_WAYPOINT, FRAME_GLOBAL_RELATIVE_ALT_INT};
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

fn items(n: usize) -> Vec<MissionItem> {
    (0..n)
        .map(|i| {
            let mut it = MissionItem::at(
                CMD_NAV_WAYPOINT,
                FRAME_GLOBAL_RELATIVE_ALT_INT,
                32.7 + i as f64 * 1e-5,
                -117.16,
                30.0,
                MissionType::Mission,
            );
            it.seq = i as u16;
            it
        })
        .collect()
}

fn main() {
    if std::env::args().any(|a| a == "--test" || a == "--list") {
        return; // `cargo test --benches` runs benches in test mode: nothing to check here
    }
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let python = root.join(".venv/bin/python");
    if !python.exists() {
        eprintln!("{} is missing: run `make setup` first", python.display());
        std::process::exit(1);
    }
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    if let Ok(addr) = std::env::var("RISKPLAN_BENCH_LINK") {
        return real(&rt, &addr);
    }
    println!("\nUpload + read-back verification on loopback (PX4 mock), milliseconds");
    println!("{:>6} {:>6} {:>6} {:>10} {:>10}", "loss", "items", "runs", "median", "mean");
    for loss in ["0", "0.2"] {
        let mut child = Command::new(&python)
            .arg(root.join("sitl/mock_autopilot.py"))
            .args(["--drop-in", loss, "--drop-out", loss, "--rerequest-ms", "50"])
            .stdout(Stdio::piped())
            .spawn()
            .expect("start the mock");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
        let port = line.trim().strip_prefix("READY udp:").expect("READY line").to_string();
        rt.block_on(async {
            let mut cfg = LinkConfig::new(&format!("udpout:127.0.0.1:{port}"));
            cfg.discover_timeout = Duration::from_secs(20);
            let (link, ap) = Link::connect(&cfg).await.expect("autopilot");
            let t = if loss == "0" {
                TransferConfig::default()
            } else {
                TransferConfig {
                    timeout: Duration::from_millis(100),
                    item_timeout: Duration::from_millis(20),
                    retries: 40,
                }
            };
            for n in [10usize, 50, 200] {
                let runs = if loss == "0" { 30 } else { 5 };
                let list = items(n);
                let mut ms = Vec::new();
                for _ in 0..runs {
                    let r = ops::upload(&link, &ap, ops::Lists::mission(&list), true, t, &ops::Cancel::never())
                        .await
                        .expect("upload");
                    ms.push(r.duration.as_secs_f64() * 1e3);
                }
                report(&format!("{}%", (loss.parse::<f64>().unwrap() * 100.0) as u32), n, &mut ms);
            }
        });
        let _ = child.kill();
        let _ = child.wait();
    }
}

fn report(label: &str, n: usize, ms: &mut [f64]) {
    ms.sort_by(f64::total_cmp);
    let mean = ms.iter().sum::<f64>() / ms.len() as f64;
    println!("{label:>6} {n:>6} {:>6} {:>10.1} {:>10.1}", ms.len(), ms[ms.len() / 2], mean);
}

/// Upload + verify of 10, 50 and 200 items to the autopilot at `addr`.
fn real(rt: &tokio::runtime::Runtime, addr: &str) {
    rt.block_on(async {
        let mut cfg = LinkConfig::new(addr);
        cfg.discover_timeout = Duration::from_secs(20);
        let (link, ap) = Link::connect(&cfg).await.expect("an autopilot at RISKPLAN_BENCH_LINK");
        println!("\nUpload + read-back verification to {addr} ({:?}), milliseconds", ap.flavour);
        println!("{:>6} {:>6} {:>6} {:>10} {:>10}", "link", "items", "runs", "median", "mean");
        for n in [10usize, 50, 200] {
            let list = items(n);
            let mut ms = Vec::new();
            for _ in 0..10 {
                let r = ops::upload(
                    &link,
                    &ap,
                    ops::Lists::mission(&list),
                    true,
                    TransferConfig::default(),
                    &ops::Cancel::never(),
                )
                .await
                .expect("upload");
                ms.push(r.duration.as_secs_f64() * 1e3);
            }
            report("real", n, &mut ms);
        }
    });
}
