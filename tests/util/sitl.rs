//! Starting the Python mock autopilots (`sitl/`) as real processes on free
//! UDP ports or pseudo-terminals, and reading what they stored.

use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};

/// The Python that has `sitl/requirements.txt` installed: `$RISKPLAN_PYTHON`
/// or the project's `.venv` (which `make test` creates).
pub fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("RISKPLAN_PYTHON") {
        return PathBuf::from(p);
    }
    let p = super::root().join(".venv/bin/python");
    assert!(
        p.exists(),
        "{} is missing: run `make test` (or `make setup`), which creates .venv with sitl/requirements.txt",
        p.display()
    );
    p
}

/// A running mock autopilot; killed when dropped.
pub struct Sitl {
    child: Child,
    /// The address `riskplan --link` takes to reach it.
    pub link: String,
    /// Where it writes what it stores.
    pub store: PathBuf,
    _dir: tempfile::TempDir,
}

impl Sitl {
    /// Starts `sitl/<script>` with `args` and waits for its READY line.
    pub fn start(script: &str, args: &[&str]) -> Sitl {
        let dir = tempfile::tempdir().unwrap();
        let store = dir.path().join("store.json");
        let mut child = Command::new(python())
            .arg(super::root().join("sitl").join(script))
            .args(["--store", store.to_str().unwrap()])
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start the mock autopilot");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
        let line = line.trim();
        let link = if let Some(port) = line.strip_prefix("READY udp:") {
            format!("udpout:127.0.0.1:{port}")
        } else if let Some(port) = line.strip_prefix("READY tcp:") {
            format!("tcpout:127.0.0.1:{port}")
        } else if let Some(path) = line.strip_prefix("READY pty:") {
            format!("serial:{path}:115200")
        } else {
            let _ = child.kill();
            panic!("{script} did not start (it printed `{line}`)");
        };
        Sitl { child, link, store, _dir: dir }
    }

    /// The PX4 or ArduPilot mock with extra flags.
    pub fn mock(args: &[&str]) -> Sitl {
        Sitl::start("mock_autopilot.py", args)
    }

    /// Waits (up to 10 s) for the process to exit by itself.
    pub fn wait_exit(&mut self) {
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
        while self.child.try_wait().unwrap().is_none() {
            assert!(std::time::Instant::now() < deadline, "the SITL process did not exit");
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
    }

    /// What the autopilot stored (`mission`, `fence`, `rally`, `uploads`).
    pub fn stored(&self) -> Value {
        let text = std::fs::read_to_string(&self.store).unwrap_or_else(|_| "{}".into());
        serde_json::from_str(&text).unwrap_or(Value::Null)
    }
}

impl Drop for Sitl {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
