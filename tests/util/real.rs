//! The real autopilots: ArduPilot's ArduCopter SITL and PX4's SIH SITL,
//! built from their own source (`../shared/sitl/`), each started as its
//! own instance (its own ports) in its own directory, ready when it
//! accepts a mission, and stopped by its process id when dropped.

use riskplan::link::{ops, Link, LinkConfig, TransferConfig};
use riskplan::mission::{MissionItem, MissionType, CMD_NAV_TAKEOFF, CMD_NAV_WAYPOINT, FRAME_GLOBAL_RELATIVE_ALT_INT};
use std::net::{TcpListener, TcpStream, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Home of every SITL here: the centre of the demo map's start cell (2, 15).
pub const HOME: (f64, f64, f64) = (32.7129047, -117.1605667, 20.0);

/// Which real autopilot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// ArduCopter SITL.
    ArduPilot,
    /// PX4 SITL with SIH.
    Px4,
}

impl Kind {
    /// The flavour's name as the mock and `sitl/fly.py` take it.
    pub fn name(self) -> &'static str {
        match self {
            Kind::ArduPilot => "ardupilot",
            Kind::Px4 => "px4",
        }
    }
}

fn binary(var: &str, default: &str) -> PathBuf {
    let p = std::env::var_os(var).map(PathBuf::from).unwrap_or_else(|| super::root().join(default));
    assert!(
        p.exists(),
        "{} is missing (set ${var}): the real SITL builds live in ../shared/sitl/ (see their READMEs); `make test-sitl` needs them",
        p.display()
    );
    p
}

/// `$ARDUPILOT_SITL`, or `../shared/sitl/ardupilot/arducopter`.
pub fn arducopter() -> PathBuf {
    binary("ARDUPILOT_SITL", "../shared/sitl/ardupilot/arducopter")
}

/// `$PX4_SITL`, or `../shared/sitl/px4/px4-sitl`.
pub fn px4_sitl() -> PathBuf {
    binary("PX4_SITL", "../shared/sitl/px4/px4-sitl")
}

fn tcp_free(port: u16) -> bool {
    TcpListener::bind(("127.0.0.1", port)).is_ok() && TcpListener::bind(("0.0.0.0", port)).is_ok()
}

fn udp_free(port: u16) -> bool {
    UdpSocket::bind(("0.0.0.0", port)).is_ok()
}

/// An instance number whose ports are all free, distinct across the tests
/// of this process (the autopilots shift every port by the instance; PX4's
/// start-up script computes some ports wrongly from instance 10 on).
fn instance(kind: Kind) -> u16 {
    use std::sync::atomic::{AtomicU16, Ordering};
    static NEXT_AP: AtomicU16 = AtomicU16::new(1);
    static NEXT_PX4: AtomicU16 = AtomicU16::new(1);
    let (next, max) = match kind {
        Kind::ArduPilot => (&NEXT_AP, 200),
        Kind::Px4 => (&NEXT_PX4, 10),
    };
    loop {
        let n = next.fetch_add(1, Ordering::SeqCst);
        assert!(n < max, "no free {kind:?} SITL instance");
        let free = match kind {
            Kind::ArduPilot => {
                (0..4).all(|k| tcp_free(5760 + 10 * n + k)) && (0..3).all(|k| udp_free(5501 + 10 * n + k))
            }
            Kind::Px4 => [14540 + n, 14580 + n, 18570 + n, 19410 + n].iter().all(|&p| udp_free(p)),
        };
        if free {
            return n;
        }
    }
}

/// A running real SITL; stopped by its process id when dropped.
pub struct RealSitl {
    /// Which autopilot.
    pub kind: Kind,
    child: Child,
    /// The address `riskplan --link` takes to reach its companion port.
    pub link: String,
    instance: u16,
    /// Its working directory (logs, parameters).
    pub dir: tempfile::TempDir,
}

impl RealSitl {
    /// Starts the autopilot of `kind` with default parameters, `speedup` times real time.
    pub fn start(kind: Kind, speedup: u32) -> RealSitl {
        match kind {
            Kind::ArduPilot => Self::ardupilot("", speedup),
            Kind::Px4 => Self::px4_at(speedup),
        }
    }

    /// Starts ArduCopter with extra parameters (`NAME VALUE` lines) at `speedup`.
    pub fn ardupilot(extra_params: &str, speedup: u32) -> RealSitl {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("extra.parm"), format!("ARMING_CHECK 0\nFENCE_TYPE 4\n{extra_params}\n"))
            .unwrap();
        std::fs::write(dir.path().join("speedup"), speedup.to_string()).unwrap();
        let n = instance(Kind::ArduPilot);
        let child = Self::spawn_arducopter(dir.path(), n);
        let port = 5760 + 10 * n;
        let mut s =
            RealSitl { kind: Kind::ArduPilot, child, link: format!("tcpout:127.0.0.1:{port}"), instance: n, dir };
        s.wait_until(|| TcpStream::connect(("127.0.0.1", port)).is_ok(), "its TCP port");
        s.wait_ready();
        s
    }

    fn spawn_arducopter(dir: &Path, n: u16) -> Child {
        let bin = arducopter();
        let defaults = bin.parent().unwrap().join("copter.parm");
        let speedup = std::fs::read_to_string(dir.join("speedup")).unwrap();
        let log = std::fs::OpenOptions::new().create(true).append(true).open(dir.join("sitl.log")).unwrap();
        Command::new(&bin)
            .args(["--model", "+", "--speedup", &speedup, "-w", "-I", &n.to_string()])
            .arg("--defaults")
            .arg(format!("{},{}", defaults.display(), dir.join("extra.parm").display()))
            .arg("--home")
            .arg(format!("{},{},{},0", HOME.0, HOME.1, HOME.2))
            .args(["--serial0", "tcp:0"])
            .current_dir(dir)
            .stdout(Stdio::from(log.try_clone().unwrap()))
            .stderr(Stdio::from(log))
            .spawn()
            .expect("start arducopter")
    }

    /// Kills the SITL and starts it again on the same ports with its
    /// storage wiped, as a vehicle that rebooted and lost its mission.
    pub fn restart(&mut self) {
        self.stop();
        match self.kind {
            Kind::ArduPilot => {
                self.child = Self::spawn_arducopter(self.dir.path(), self.instance);
                let port = 5760 + 10 * self.instance;
                self.wait_until(|| TcpStream::connect(("127.0.0.1", port)).is_ok(), "its TCP port after the restart");
            }
            Kind::Px4 => {
                let _ = std::fs::remove_dir_all(self.dir.path().join("work"));
                self.child = Self::spawn_px4(self.dir.path(), self.instance);
                self.wait_px4_started();
            }
        }
    }

    /// A ground station's pymavlink address on another port of the same
    /// autopilot: ArduPilot's SERIAL1, PX4's GCS link.
    pub fn gcs(&self) -> String {
        match self.kind {
            Kind::ArduPilot => format!("tcp:127.0.0.1:{}", 5762 + 10 * self.instance),
            Kind::Px4 => format!("udpout:127.0.0.1:{}", 18570 + self.instance),
        }
    }

    /// Where a proxy in front of the companion port finds the autopilot
    /// (the port riskplan's `link` would use, free while riskplan is not connected).
    pub fn upstream(&self) -> super::faulty::Upstream {
        match self.kind {
            Kind::ArduPilot => super::faulty::Upstream::Tcp(([127, 0, 0, 1], 5760 + 10 * self.instance).into()),
            Kind::Px4 => super::faulty::Upstream::UdpIn(14540 + self.instance),
        }
    }

    /// ArduPilot only: riskplan's address of SERIAL1, a second clean port to read the vehicle from.
    pub fn second_link(&self) -> Option<String> {
        (self.kind == Kind::ArduPilot).then(|| format!("tcpout:127.0.0.1:{}", 5762 + 10 * self.instance))
    }

    /// Starts PX4 (SIH), its simulation `speedup` times faster than real time.
    pub fn px4_at(speedup: u32) -> RealSitl {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("speedup"), speedup.to_string()).unwrap();
        let n = instance(Kind::Px4);
        let child = Self::spawn_px4(dir.path(), n);
        let mut s =
            RealSitl { kind: Kind::Px4, child, link: format!("udpin:127.0.0.1:{}", 14540 + n), instance: n, dir };
        s.wait_px4_started();
        s.wait_ready();
        s
    }

    fn spawn_px4(dir: &Path, n: u16) -> Child {
        let speedup = std::fs::read_to_string(dir.join("speedup")).unwrap();
        let log = std::fs::File::create(dir.join("px4.log")).unwrap();
        Command::new(px4_sitl())
            .arg(dir.join("work"))
            .arg(n.to_string())
            .env("PX4_HOME_LAT", HOME.0.to_string())
            .env("PX4_HOME_LON", HOME.1.to_string())
            .env("PX4_HOME_ALT", HOME.2.to_string())
            .env("PX4_SIM_SPEED_FACTOR", speedup)
            .stdin(Stdio::null())
            .stdout(Stdio::from(log.try_clone().unwrap()))
            .stderr(Stdio::from(log))
            .process_group(0)
            .spawn()
            .expect("start px4-sitl")
    }

    fn wait_px4_started(&mut self) {
        let log_path = self.dir.path().join("px4.log");
        self.wait_until(
            || std::fs::read_to_string(&log_path).is_ok_and(|t| t.contains("Startup script returned successfully")),
            "its start-up script",
        );
    }

    fn wait_until(&mut self, mut ok: impl FnMut() -> bool, what: &str) {
        let deadline = Instant::now() + Duration::from_secs(60);
        while !ok() {
            if let Ok(Some(status)) = self.child.try_wait() {
                panic!("the {:?} SITL exited ({status}) before {what} was ready: see {}", self.kind, self.log());
            }
            assert!(
                Instant::now() < deadline,
                "the {:?} SITL: {what} not ready in 60 s; log:\n{}",
                self.kind,
                self.log()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// The SITL's log so far.
    pub fn log(&self) -> String {
        let name = if self.kind == Kind::Px4 { "px4.log" } else { "sitl.log" };
        std::fs::read_to_string(self.dir.path().join(name)).unwrap_or_default()
    }

    /// Ready when it accepts a mission: ArduPilot answers NO_SPACE for a
    /// moment after boot. The probe mission is cleared again.
    fn wait_ready(&mut self) {
        let link = self.link.clone();
        let rt = runtime();
        let probe = probe_mission(self.kind);
        let accepts = || {
            rt.block_on(async {
                let Ok((l, ap)) = Link::connect(&LinkConfig::new(&link)).await else { return false };
                let t = TransferConfig::default();
                let up = ops::upload(&l, &ap, ops::Lists::mission(&probe), false, t, &ops::Cancel::never()).await;
                up.is_ok() && ops::clear(&l, &ap, MissionType::Mission, t).await.is_ok()
            })
        };
        self.wait_until(accepts, "a mission upload");
    }

    /// Stops it (kill by process id, the process group for PX4) and waits.
    pub fn stop(&mut self) {
        if self.kind == Kind::Px4 {
            let _ = Command::new("kill").args(["-KILL", "--", &format!("-{}", self.child.id())]).status();
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
        if self.kind == Kind::Px4 {
            for f in px4_leftovers(self.instance) {
                let _ = std::fs::remove_file(f);
            }
        }
    }
}

/// PX4's own files for an instance, in the system temp directory.
fn px4_leftovers(n: u16) -> [PathBuf; 2] {
    let tmp = std::env::temp_dir();
    [tmp.join(format!("px4_lock-{n}")), tmp.join(format!("px4-sock-{n}"))]
}

impl Drop for RealSitl {
    fn drop(&mut self) {
        self.stop();
    }
}

use std::os::unix::process::CommandExt;

/// A current-thread tokio runtime.
pub fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap()
}

fn probe_mission(kind: Kind) -> Vec<MissionItem> {
    let mut items = Vec::new();
    if kind == Kind::ArduPilot {
        items.push(MissionItem::at(CMD_NAV_WAYPOINT, 0, HOME.0, HOME.1, 0.0, MissionType::Mission));
    }
    items.push(MissionItem::at(
        CMD_NAV_TAKEOFF,
        FRAME_GLOBAL_RELATIVE_ALT_INT,
        HOME.0,
        HOME.1,
        10.0,
        MissionType::Mission,
    ));
    items.push(MissionItem::at(
        CMD_NAV_WAYPOINT,
        FRAME_GLOBAL_RELATIVE_ALT_INT,
        HOME.0 + 1e-4,
        HOME.1,
        10.0,
        MissionType::Mission,
    ));
    riskplan::mission::renumber(&mut items);
    items
}
