//! The companion daemon: goals in, verified missions out.
//!
//! `run(config, shutdown)` connects to the autopilot (reconnecting with
//! backoff when the link dies or the autopilot falls silent), watches the
//! goal inbox and the map file, and for each goal plans off the async
//! threads, checks the route independently, builds the mission and fence,
//! uploads, verifies by read-back and sets the current item. Every frame
//! is recorded as a `.tlog` and every goal, plan and result as JSON lines.
//! Shutdown cancels a transfer in flight with OPERATION_CANCELLED and
//! leaves its goal in `processing/` for the next start.

pub mod config;
mod desk;
pub mod inbox;
pub mod streams;
mod worker;

pub use config::{Config, ConfigError};

use crate::grid::{load_map, RiskMap};
use crate::link::conn::Recorder;
use crate::link::ops::Cancel;
use crate::link::tlog::TlogWriter;
use crate::link::{Link, LinkConfig, TransferConfig};
use crate::planner::Planner;
use inbox::Inbox;
use mavlink::dialects::ardupilotmega::MavMessage;
use serde_json::{json, Value};
use std::future::Future;
use std::io::Write;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, SystemTime, UNIX_EPOCH};
use streams::Streams;
use tokio::sync::broadcast::error::TryRecvError;
use tracing::{info, warn};
use worker::{ActiveMission, GoalOutcome, Session};

/// How long a wanted telemetry message may be missing before the daemon asks for it.
const STREAM_GRACE: Duration = Duration::from_millis(1500);

/// Why the daemon could not run.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The map could not be loaded at start.
    #[error(transparent)]
    Map(#[from] crate::grid::GridError),
    /// A directory or file could not be created.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The inbox cannot be opened, or another daemon has it.
    #[error(transparent)]
    Inbox(#[from] inbox::OpenError),
    /// The supervisor task crashed (a bug: please report it with the recordings).
    #[error("the daemon's supervisor crashed: {0}")]
    Crashed(String),
    /// A goal file is malformed or cannot be flown on the map.
    #[error("{file}: {reason}")]
    Goal {
        /// The goal file.
        file: String,
        /// Why.
        reason: String,
    },
}

/// The planner, made once; a learned heuristic loads its model for the
/// map here, so a missing or wrong model stops the start, not the first goal.
fn make_planner(cfg: &Config, grid: &crate::grid::RiskGrid) -> Result<Planner, DaemonError> {
    let mut planner = Planner::new(cfg.search.clone()).map_err(|e| {
        let reason = e.to_string();
        DaemonError::Config(ConfigError::Invalid { file: "config".into(), key: "planner.heuristic".into(), reason })
    })?;
    planner.load(grid).map_err(|e| {
        let key = if cfg.planner.model.is_some() { "planner.model" } else { "planner.heuristic" };
        DaemonError::Config(ConfigError::Invalid { file: "config".into(), key: key.into(), reason: e.to_string() })
    })?;
    Ok(planner)
}

/// `riskplan daemon --check`: everything the daemon validates at start (the
/// configuration, the map and its georeference, the heuristic and its
/// model, the signing key), and a goal file if one is given, without
/// opening the link. Returns what would be done.
pub fn check(cfg: &Config, goal: Option<&std::path::Path>) -> Result<String, DaemonError> {
    let map = load_map(&cfg.planner.map, &cfg.load)?;
    map.require_georeference()?;
    let mut planner = make_planner(cfg, &map.grid)?;
    let mut said = format!(
        "configuration ok: map {} ({} x {} cells), {} heuristic, {} search, threshold {}",
        map.source,
        map.grid.width(),
        map.grid.height(),
        cfg.search.heuristic(),
        cfg.search.algorithm().name(),
        cfg.search.threshold().get()
    );
    let Some(path) = goal else { return Ok(said) };
    let file = path.display().to_string();
    let bad = |reason: String| DaemonError::Goal { file: file.clone(), reason };
    let g = inbox::read_goal_file(path, cfg.goals.max_file_bytes).map_err(bad)?;
    let target = worker::resolve(&map, g.goal, "goal").map_err(bad)?;
    said.push_str(&format!("\ngoal {}: cell {target}", g.id));
    if let Some(start) = g.start {
        let start = worker::resolve(&map, start, "start").map_err(bad)?;
        let req = crate::request::PlanRequest::new(&map, start, target)?;
        let planned = planner.plan(&map.grid, &req, false).map_err(|e| bad(e.to_string()))?;
        match planned.route {
            Some(r) => said.push_str(&format!(" from {start}: {} moves, safety {:.6}", r.length(), r.safety())),
            None => {
                let why = planned.none.map_or_else(|| "none at the threshold".to_string(), |w| w.to_string());
                return Err(bad(format!("no feasible route from {start} to {target}: {why}")));
            }
        }
    } else {
        said.push_str(" (the start is the vehicle's position at the time)");
    }
    Ok(said)
}

/// Reconnect delays: `min`, doubling up to `max`, back to `min` once connected.
#[derive(Debug, Clone)]
pub(crate) struct Backoff {
    min: Duration,
    max: Duration,
    next: Duration,
}

impl Backoff {
    pub(crate) fn new(min: Duration, max: Duration) -> Self {
        Backoff { min, max, next: min }
    }

    /// The wait before the next attempt.
    pub(crate) fn next(&mut self) -> Duration {
        let wait = self.next;
        self.next = (self.next * 2).min(self.max);
        wait
    }

    /// Connected: start again from `min`.
    pub(crate) fn reset(&mut self) {
        self.next = self.min;
    }
}

fn now_ms() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_millis() as u64)
}

/// The JSON-lines record of goals, plans and results.
pub(crate) struct Events {
    out: Mutex<std::io::BufWriter<std::fs::File>>,
}

impl Events {
    pub(crate) fn write(&self, event: &str, mut fields: Value) {
        if let Value::Object(m) = &mut fields {
            m.insert("t_ms".into(), json!(now_ms()));
            m.insert("event".into(), json!(event));
        }
        if let Ok(mut w) = self.out.lock() {
            let _ = writeln!(w, "{fields}");
            let _ = w.flush();
        }
    }
}

/// State shared by the supervisor and the goal worker.
pub(crate) struct State {
    pub(crate) cfg: Config,
    /// Shared with the planner threads without copying.
    pub(crate) map: Arc<RiskMap>,
    pub(crate) map_stamp: Option<(SystemTime, u64)>,
    pub(crate) inbox: Inbox,
    pub(crate) events: Events,
    /// The vehicle's last fix and when it came (on this connection only).
    pub(crate) position: Option<(crate::mission::VehicleFix, tokio::time::Instant)>,
    pub(crate) boot_ms: Option<u32>,
    pub(crate) active: Option<ActiveMission>,
    pub(crate) attempts: std::collections::HashMap<String, u32>,
    pub(crate) mavlink_goals: u32,
    /// The last MAVLink goal: its command's key, when it finished and its answer,
    /// so that a retransmission is answered again instead of flown twice.
    pub(crate) last_mavlink_goal: Option<worker::LastCommand>,
    /// The search buffers and the heuristic (with its model sessions),
    /// made once and reused by every goal on the planner thread.
    pub(crate) planner: Arc<Mutex<Planner>>,
    /// Held by every task and planner thread; `run` waits until all are dropped.
    pub(crate) done: Option<tokio::sync::mpsc::Sender<()>>,
}

fn map_stamp(p: &std::path::Path) -> Option<(SystemTime, u64)> {
    let m = std::fs::metadata(p).ok()?;
    Some((m.modified().ok()?, m.len()))
}

fn link_config(cfg: &Config) -> (LinkConfig, TransferConfig) {
    let settings = cfg.link_settings();
    if let Some(p) = settings.exposed_key() {
        warn!(key = %p.display(), "the signing key file is readable by other users; chmod 600 it");
    }
    (settings.link().clone(), settings.transfer())
}

/// Runs the daemon until `shutdown` resolves, as tasks (after mini-redis):
/// the supervisor (link, telemetry, goals), a task that turns `shutdown`
/// into the cancel signal every transfer and wait listens to, and the
/// planner threads. Each holds a completion sender; once shut down, `run`
/// waits until every one has finished (a plan in flight completes, the
/// recordings are flushed) and reports a crashed supervisor as an error
/// instead of a panic.
pub async fn run(cfg: Config, shutdown: impl Future<Output = ()> + Send + 'static) -> Result<(), DaemonError> {
    let (st, link_cfg, tcfg, recorder) = start(cfg)?;
    let (trigger, cancel) = Cancel::new();
    let (done, mut all_done) = tokio::sync::mpsc::channel::<()>(1);
    let signal = {
        let done = done.clone();
        tokio::spawn(async move {
            shutdown.await;
            trigger.cancel();
            drop(done);
        })
    };
    let supervisor = tokio::spawn(supervise(st, link_cfg, tcfg, recorder, cancel, done));
    let ended = supervisor.await;
    signal.abort();
    // Every sender dropped: every task and planner thread has finished.
    let _ = all_done.recv().await;
    ended.map_err(|e| DaemonError::Crashed(e.to_string()))
}

type Started = (State, LinkConfig, TransferConfig, Recorder);

/// Everything checked and opened before the first connection: errors here
/// are the configuration's or the environment's (exit 2 or 1).
fn start(cfg: Config) -> Result<Started, DaemonError> {
    let io = |path: &std::path::Path| {
        let path = path.display().to_string();
        move |source| DaemonError::Io { path, source }
    };
    let map = load_map(&cfg.planner.map, &cfg.load)?;
    map.require_georeference()?;
    let inbox = Inbox::open(&cfg.goals.inbox, cfg.goals.max_file_bytes)?;
    std::fs::create_dir_all(&cfg.record.dir).map_err(io(&cfg.record.dir))?;
    let stamp = format!("riskplan-{}", now_ms());
    let tlog_path: PathBuf = cfg.record.dir.join(format!("{stamp}.tlog"));
    let jsonl_path: PathBuf = cfg.record.dir.join(format!("{stamp}.jsonl"));
    let tlog = std::fs::File::create(&tlog_path).map_err(io(&tlog_path))?;
    let recorder: Recorder = Arc::new(Mutex::new(TlogWriter::new(std::io::BufWriter::new(tlog))));
    let jsonl = std::fs::File::create(&jsonl_path).map_err(io(&jsonl_path))?;
    let events = Events { out: Mutex::new(std::io::BufWriter::new(jsonl)) };
    let (link_cfg, tcfg) = link_config(&cfg);
    // Validated in Config::load; made here once, not per goal.
    let planner = make_planner(&cfg, &map.grid)?;
    events.write("start", json!({"map": cfg.planner.map.display().to_string(), "link": cfg.link.address, "tlog": tlog_path.display().to_string()}));
    info!(map = %cfg.planner.map.display(), link = %cfg.link.address, tlog = %tlog_path.display(), "daemon started");
    let map_stamp = map_stamp(&cfg.planner.map);
    let st = State {
        cfg,
        map: Arc::new(map),
        map_stamp,
        inbox,
        events,
        position: None,
        boot_ms: None,
        active: None,
        attempts: Default::default(),
        mavlink_goals: 0,
        last_mavlink_goal: None,
        planner: Arc::new(Mutex::new(planner)),
        done: None,
    };
    Ok((st, link_cfg, tcfg, recorder))
}

/// The supervisor: connects (with back-off), follows the telemetry, works
/// on goals, reconnects when the link is lost, until `cancel` fires.
async fn supervise(
    mut st: State,
    link_cfg: LinkConfig,
    tcfg: TransferConfig,
    recorder: Recorder,
    cancel: Cancel,
    done: tokio::sync::mpsc::Sender<()>,
) {
    st.done = Some(done);
    let stop = cancel.clone();
    let mut recording_reported = false;
    let poll = Duration::from_millis(st.cfg.goals.poll_ms.max(10));
    let mut backoff = Backoff::new(
        Duration::from_millis(st.cfg.link.reconnect_min_ms),
        Duration::from_millis(st.cfg.link.reconnect_max_ms),
    );
    'connect: loop {
        let connected = tokio::select! {
            r = Link::connect_recorded(&link_cfg, Some(recorder.clone())) => r,
            _ = stop.cancelled() => break 'connect,
        };
        let (link, ap) = match connected {
            Ok(x) => x,
            Err(e) => {
                let wait = backoff.next();
                warn!(cause = %e, retry_ms = wait.as_millis() as u64, "no autopilot; retrying");
                st.events
                    .write("connect_failed", json!({"reason": e.to_string(), "retry_ms": wait.as_millis() as u64}));
                tokio::select! {
                    _ = tokio::time::sleep(wait) => {}
                    _ = stop.cancelled() => break 'connect,
                }
                continue;
            }
        };
        backoff.reset();
        info!(system = ap.endpoint.system, flavour = ?ap.flavour, mavlink1 = ap.mavlink1, "autopilot connected");
        st.events.write("connected", json!({"system": ap.endpoint.system, "flavour": ap.flavour}));
        let mut rx = link.subscribe();
        let allowed = std::iter::once(ap.endpoint.system).chain(st.cfg.link.goal_systems.iter().copied()).collect();
        let mut desk = desk::CommandDesk::open(&link, allowed);
        let mut tick = tokio::time::interval(poll);
        let mut streams = Streams::new(tokio::time::Instant::now(), STREAM_GRACE);
        // A position from before this connection (a reboot, a moved vehicle) is never used.
        st.position = None;
        let session = Session { link: &link, ap, tcfg, cancel: &cancel };
        loop {
            tokio::select! {
                _ = stop.cancelled() => break 'connect,
                _ = tick.tick() => {}
            }
            let mut worked = false;
            // Telemetry and MAVLink goals that arrived meanwhile.
            loop {
                match rx.try_recv() {
                    Ok(m) => match &m.msg {
                        MavMessage::GLOBAL_POSITION_INT(p) if m.system == ap.endpoint.system => {
                            streams.seen(streams::GLOBAL_POSITION_INT, tokio::time::Instant::now());
                            let rebooted = st.boot_ms.is_some_and(|b| p.time_boot_ms + 1000 < b);
                            st.boot_ms = Some(p.time_boot_ms);
                            // A position from before a reboot is not used: this one is from after it.
                            st.position = crate::link::codec::vehicle_fix(p).map(|f| (f, tokio::time::Instant::now()));
                            if rebooted {
                                warn!(system = m.system, "the autopilot rebooted");
                                st.events.write("autopilot_rebooted", json!({"system": m.system}));
                                streams.reset(tokio::time::Instant::now());
                                desk.begin(None).await;
                                worker::reverify_active(&mut st, &session).await;
                                desk.end();
                                worked = true;
                            }
                        }
                        MavMessage::HOME_POSITION(_) if m.system == ap.endpoint.system => {
                            streams.seen(streams::HOME_POSITION, tokio::time::Instant::now());
                        }
                        MavMessage::MISSION_CURRENT(_) if m.system == ap.endpoint.system => {
                            streams.seen(streams::MISSION_CURRENT, tokio::time::Instant::now());
                        }
                        _ => {}
                    },
                    Err(TryRecvError::Lagged(n)) => {
                        warn!(missed = n, "the daemon fell behind the link and missed messages (telemetry, goals)");
                    }
                    Err(_) => break,
                }
            }
            // Commands the desk queued since the last tick; while each runs, others are answered at once.
            while let Some(cmd) = desk.next() {
                desk.begin(Some(desk::key_of(cmd.system, cmd.component, &cmd.command))).await;
                worker::mavlink_goal(&mut st, &session, &cmd).await;
                desk.end();
                worked = true;
            }
            for (id, us) in streams.due(tokio::time::Instant::now()) {
                info!(
                    message = streams::name_of(id),
                    id,
                    interval_us = us,
                    "asking the autopilot for a telemetry stream it does not send"
                );
                let _ = link.request_interval(&ap, id, us).await;
            }
            if !link.is_alive() || link.silence() > Duration::from_millis(st.cfg.link.silence_timeout_ms) {
                warn!(
                    silent_ms = link.silence().as_millis() as u64,
                    alive = link.is_alive(),
                    "link lost; reconnecting"
                );
                st.events.write(
                    "link_lost",
                    json!({"silent_ms": link.silence().as_millis() as u64, "alive": link.is_alive()}),
                );
                link.flush_recording();
                continue 'connect;
            }
            let stamp = map_stamp(&st.cfg.planner.map);
            if stamp != st.map_stamp {
                desk.begin(None).await;
                worker::check_map(&mut st, &session, stamp).await;
                desk.end();
                worked = true;
            }
            if let Some(claimed) = st.inbox.claim_next() {
                desk.begin(None).await;
                let outcome = worker::handle_goal(&mut st, &session, &claimed).await;
                desk.end();
                worked = true;
                match outcome {
                    GoalOutcome::Finished => {}
                    GoalOutcome::Retry => {
                        link.flush_recording();
                        continue 'connect;
                    }
                    GoalOutcome::Stopped => break 'connect,
                }
            }
            if worked {
                // Telemetry that piled up during a job is stale: read on from now, not from
                // a backlog the channel had to cut (the commands have their own channel).
                rx = rx.resubscribe();
            }
            link.flush_recording();
            if !recording_reported && crate::link::conn::recording_failed() {
                recording_reported = true;
                st.events.write("recording_failed", json!({"tlog": "from now on MAVLink traffic is not recorded"}));
            }
        }
    }
    if let Ok(mut w) = recorder.lock() {
        let _ = w.flush();
    }
    st.events.write("stop", json!({}));
    info!("daemon stopped");
}

// What kind of failure this is, for the exit code (`crate::error`).
impl crate::error::Kind for DaemonError {
    fn kind(&self) -> crate::error::ErrorKind {
        use crate::daemon::DaemonError as D;
        match self {
            D::Config(_) | D::Map(_) | D::Goal { .. } => crate::error::ErrorKind::Input,
            D::Inbox(crate::daemon::inbox::OpenError::Locked { .. }) => crate::error::ErrorKind::Input,
            _ => crate::error::ErrorKind::Failure,
        }
    }
}
