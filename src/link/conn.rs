//! A MAVLink connection: opened from a rust-mavlink address (`udpin:`,
//! `udpout:`, `tcpout:`, `serial:<port>:<baud>`, serial through
//! tokio-serial), heartbeating at 1 Hz as an onboard controller, finding
//! the autopilot from its heartbeat (PX4 or ArduPilot, MAVLink 1 or 2),
//! and fanning every decoded message out to subscribers.

pub use super::relay::Peer;
use super::relay::{Relay, Trust};
use super::tlog::TlogWriter;
use super::transfer::Endpoint;
use crate::mission::Flavour;
use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavState, MavType, COMMAND_LONG_DATA, HEARTBEAT_DATA,
};
use mavlink::{AsyncConnection, AsyncMavConnection, MAVLinkMessageRaw, MavHeader, MavlinkVersion, Message};
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::broadcast;
use tokio::task::JoinHandle;
use tokio::time::{interval, sleep_until, Instant};

/// MAV_COMP_ID_ONBOARD_COMPUTER.
pub const COMPONENT_ONBOARD: u8 = 191;

/// A MAVLink 2 signing key.
#[derive(Clone)]
pub struct SigningKey {
    /// The 32-byte secret.
    pub key: [u8; 32],
    /// Our link id.
    pub link_id: u8,
}

impl SigningKey {
    /// Reads a key file: 32 raw bytes, or 64 hex digits (whitespace
    /// ignored), as link 0. The error says, in words, what is wrong.
    pub fn from_file(path: &std::path::Path) -> Result<SigningKey, String> {
        let bytes = crate::bounded::read_bounded(path, 4096)
            .map_err(|e| format!("{}: cannot read the signing key: {e}", path.display()))?;
        let key: [u8; 32] = if bytes.len() == 32 {
            if bytes.iter().all(u8::is_ascii_hexdigit) {
                return Err(format!(
                    "{}: the signing key is 32 hex characters: as raw bytes that is a weak key, as hex only 16 bytes; write 64 hex digits or 32 raw bytes",
                    path.display()
                ));
            }
            bytes.try_into().expect("32 bytes")
        } else {
            let text: Vec<u8> = bytes.iter().copied().filter(|b| !b.is_ascii_whitespace()).collect();
            if !text.iter().all(u8::is_ascii_hexdigit) {
                return Err(format!("{}: the signing key is not 64 hex digits (nor 32 raw bytes)", path.display()));
            }
            if text.len() != 64 {
                return Err(format!(
                    "{}: a signing key must be 32 raw bytes or 64 hex digits, found {} bytes",
                    path.display(),
                    bytes.len()
                ));
            }
            let mut key = [0u8; 32];
            let digit = |c: u8| (c as char).to_digit(16).expect("a hex digit") as u8;
            for (k, b) in key.iter_mut().enumerate() {
                *b = digit(text[2 * k]) << 4 | digit(text[2 * k + 1]);
            }
            key
        };
        if key.iter().all(|&b| b == 0) {
            return Err(format!("{}: the signing key is all zeros, which anyone can guess", path.display()));
        }
        Ok(SigningKey { key, link_id: 0 })
    }

    /// True when users other than the owner may read the key file.
    pub fn readable_by_others(path: &std::path::Path) -> bool {
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::metadata(path).is_ok_and(|m| m.permissions().mode() & 0o077 != 0)
        }
        #[cfg(not(unix))]
        {
            let _ = path;
            false
        }
    }
}

impl std::fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "SigningKey(link {})", self.link_id)
    }
}

/// How to connect.
#[derive(Debug, Clone)]
pub struct LinkConfig {
    /// A rust-mavlink address, e.g. `udpout:127.0.0.1:14550` or `serial:/dev/ttyTHS1:921600`.
    pub address: String,
    /// Our system id.
    pub system_id: u8,
    /// Our component id (191, onboard computer, by default).
    pub component_id: u8,
    /// Heartbeat period.
    pub heartbeat: Duration,
    /// How long to wait for the autopilot's heartbeat.
    pub discover_timeout: Duration,
    /// Sign outgoing frames and accept only signed ones.
    pub signing: Option<SigningKey>,
    /// `udpin` only: the peers whose datagrams are taken (others are dropped
    /// and logged once); empty takes only the address the autopilot's first
    /// heartbeat came from (any address when signing, which then decides).
    pub allow_peers: Vec<Peer>,
}

impl LinkConfig {
    /// Defaults for `address`: system 245, component 191, 1 Hz, 5 s discovery, no signing.
    pub fn new(address: &str) -> Self {
        LinkConfig {
            address: address.into(),
            system_id: 245,
            component_id: COMPONENT_ONBOARD,
            heartbeat: Duration::from_secs(1),
            discover_timeout: Duration::from_secs(5),
            signing: None,
            allow_peers: Vec::new(),
        }
    }
}

/// Why the link failed.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The address could not be opened.
    #[error("cannot open MAVLink link `{address}`: {source}")]
    Open {
        /// The address.
        address: String,
        /// Why.
        source: std::io::Error,
    },
    /// No autopilot heartbeat arrived.
    #[error("no autopilot heartbeat on `{address}` within {waited_ms} ms (is the autopilot running, and the address and signing key right?)")]
    NoAutopilot {
        /// The address.
        address: String,
        /// How long we waited.
        waited_ms: u64,
    },
    /// Writing failed.
    #[error("cannot send on the MAVLink link: {0}")]
    Send(String),
    /// The reader stopped.
    #[error("the MAVLink link closed")]
    Closed,
}

/// The autopilot found on the link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Autopilot {
    /// Its system and component.
    pub endpoint: Endpoint,
    /// PX4 or ArduPilot.
    pub flavour: Flavour,
    /// It speaks only MAVLink 1 (its heartbeat came as a v1 frame).
    pub mavlink1: bool,
}

/// The first message on `rx` within `wait` that `pick` turns into a value
/// (`None` when none does in time, or the link ends). Messages missed
/// because the receiver fell behind are skipped.
pub async fn first_of<T>(
    rx: &mut broadcast::Receiver<Arc<Received>>,
    wait: Duration,
    mut pick: impl FnMut(&Received) -> Option<T>,
) -> Option<T> {
    tokio::time::timeout(wait, async {
        loop {
            match rx.recv().await {
                Ok(m) => {
                    if let Some(v) = pick(&m) {
                        return Some(v);
                    }
                }
                Err(broadcast::error::RecvError::Lagged(_)) => continue,
                Err(_) => return None,
            }
        }
    })
    .await
    .ok()
    .flatten()
}

/// One message received.
#[derive(Debug, Clone)]
pub struct Received {
    /// Sender system.
    pub system: u8,
    /// Sender component.
    pub component: u8,
    /// The decoded message.
    pub msg: MavMessage,
    /// The frame exactly as received.
    pub raw: Vec<u8>,
}

fn decode_raw(raw: &MAVLinkMessageRaw) -> Option<Received> {
    let msg = MavMessage::parse(raw.version(), raw.message_id(), raw.payload()).ok()?;
    let bytes = match raw {
        MAVLinkMessageRaw::V1(m) => m.raw_bytes().to_vec(),
        MAVLinkMessageRaw::V2(m) => m.raw_bytes().to_vec(),
    };
    Some(Received { system: raw.system_id() as u8, component: raw.component_id(), msg, raw: bytes })
}

/// The frame we send, serialised for the recording (the connection sets its
/// own sequence number and signature on the wire).
pub(crate) fn frame_bytes(version: MavlinkVersion, header: MavHeader, msg: &MavMessage) -> Vec<u8> {
    let mut out = Vec::new();
    let _ = mavlink::write_versioned_msg(&mut out, version, header, msg);
    out
}

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// Where a link records its traffic, both directions, as a tlog.
pub type Recorder = Arc<Mutex<TlogWriter<std::io::BufWriter<std::fs::File>>>>;

/// Set once a recording write has failed, so that it is said once, loudly.
static RECORDING_FAILED: AtomicBool = AtomicBool::new(false);

/// True once writing the recording has failed (a full disk, a removed directory).
pub fn recording_failed() -> bool {
    RECORDING_FAILED.load(Ordering::Relaxed)
}

fn recording_error(e: &std::io::Error) {
    if !RECORDING_FAILED.swap(true, Ordering::Relaxed) {
        tracing::error!(cause = %e, "CANNOT WRITE THE RECORDING (tlog); MAVLink traffic from now on is not recorded");
    }
}

fn record(rec: &Option<Recorder>, frame: &[u8]) {
    if let Some(r) = rec {
        if let Ok(mut w) = r.lock() {
            if let Err(e) = w.write_frame(frame) {
                recording_error(&e);
            }
        }
    }
}

/// An open link to one autopilot.
pub struct Link {
    /// How we send (who we are, the version, the recording): also lent to other tasks.
    out: LinkSender,
    tx: broadcast::Sender<Arc<Received>>,
    /// Commands only (COMMAND_INT, COMMAND_LONG): a channel of their own,
    /// so that telemetry flooding the other while we are busy cannot push one out.
    commands: broadcast::Sender<Arc<Received>>,
    tasks: Vec<JoinHandle<()>>,
    alive: Arc<AtomicBool>,
    last_heartbeat_ms: Arc<AtomicU64>,
    started: Instant,
    /// A `udpin` link's relay: dropped after the tasks, it forwards what was sent before it stops.
    _relay: Option<Relay>,
}

impl Drop for Link {
    fn drop(&mut self) {
        for t in &self.tasks {
            t.abort();
        }
    }
}

/// Opens the transport. `udpout` sockets are connected to the autopilot's
/// address, so the kernel drops datagrams from anyone else; a `udpin` link
/// is fed through a relay that takes datagrams only from the listed peers
/// or, without a list and without signing, only from the address the
/// autopilot's first heartbeat came from. Everything else is rust-mavlink's own.
async fn open(cfg: &LinkConfig) -> std::io::Result<(AsyncConnection<MavMessage>, Option<Relay>)> {
    use mavlink::{AsyncConnectable, ConnectionAddress, UdpConfig, UdpMode};
    let invalid = |m: String| std::io::Error::new(std::io::ErrorKind::InvalidInput, m);
    let (scheme, rest) = cfg.address.split_once(':').unwrap_or((&cfg.address, ""));
    if !cfg.allow_peers.is_empty() && scheme != "udpin" {
        return Err(invalid(format!("an allow-list of peers applies to udpin links only, not {scheme}")));
    }
    let trust = match (cfg.allow_peers.is_empty(), &cfg.signing) {
        (false, _) => Some(Trust::Listed(cfg.allow_peers.clone())),
        (true, None) => Some(Trust::FirstAutopilot),
        (true, Some(_)) => None,
    };
    match (scheme, trust) {
        ("udpout", _) => {
            let dest = tokio::net::lookup_host(rest)
                .await?
                .next()
                .ok_or_else(|| invalid(format!("{rest} resolves to no address")))?;
            let any: SocketAddr = if dest.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" }.parse().expect("literal");
            let socket = std::net::UdpSocket::bind(any)?;
            socket.connect(dest)?;
            let c = ConnectionAddress::Udp(UdpConfig::from_socket(socket, UdpMode::Udpout)?);
            Ok((c.connect_async::<MavMessage>().await?, None))
        }
        ("udpin", Some(trust)) => {
            let public = std::net::UdpSocket::bind(rest)?;
            let inner = std::net::UdpSocket::bind("127.0.0.1:0")?;
            let relay = Relay::start(public, inner.local_addr()?, trust)?;
            let c = ConnectionAddress::Udp(UdpConfig::from_socket(inner, UdpMode::Udpin)?);
            Ok((c.connect_async::<MavMessage>().await?, Some(relay)))
        }
        _ => Ok((mavlink::connect_async::<MavMessage>(&cfg.address).await?, None)),
    }
}

impl Link {
    /// Opens the link and waits for an autopilot's heartbeat.
    pub async fn connect(cfg: &LinkConfig) -> Result<(Link, Autopilot), LinkError> {
        Self::connect_recorded(cfg, None).await
    }

    /// Like [`Link::connect`], recording every frame sent and received.
    pub async fn connect_recorded(
        cfg: &LinkConfig,
        recorder: Option<Recorder>,
    ) -> Result<(Link, Autopilot), LinkError> {
        let (mut conn, relay) =
            open(cfg).await.map_err(|source| LinkError::Open { address: cfg.address.clone(), source })?;
        conn.set_allow_recv_any_version(true);
        conn.set_protocol_version(MavlinkVersion::V2);
        if let Some(s) = &cfg.signing {
            conn.setup_signing(Some(mavlink::SigningConfig::new(s.key, s.link_id, true, false)));
        }
        let me = Endpoint { system: cfg.system_id, component: cfg.component_id };
        let header = MavHeader { system_id: me.system as u32, component_id: me.component, sequence: 0 };
        let deadline = Instant::now() + cfg.discover_timeout;
        let mut tick = interval(cfg.heartbeat);
        let autopilot = loop {
            tokio::select! {
                _ = tick.tick() => {
                    conn.send(&header, &heartbeat()).await.map_err(send_error)?;
                }
                r = conn.recv_raw() => {
                    let Ok(raw) = r else { continue };
                    let Some(rx) = decode_raw(&raw) else { continue };
                    record(&recorder, &rx.raw);
                    if let MavMessage::HEARTBEAT(hb) = &rx.msg {
                        if hb.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID && hb.mavtype != MavType::MAV_TYPE_GCS {
                            let flavour = if hb.autopilot == MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA { Flavour::ArduPilot } else { Flavour::Px4 };
                            break Autopilot {
                                endpoint: Endpoint { system: rx.system, component: rx.component },
                                flavour,
                                mavlink1: matches!(raw, MAVLinkMessageRaw::V1(_)),
                            };
                        }
                    }
                }
                _ = sleep_until(deadline) => {
                    return Err(LinkError::NoAutopilot { address: cfg.address.clone(), waited_ms: cfg.discover_timeout.as_millis() as u64 });
                }
            }
        };
        let version = if autopilot.mavlink1 { MavlinkVersion::V1 } else { MavlinkVersion::V2 };
        conn.set_protocol_version(version);
        let conn = Arc::new(conn);
        let (tx, _) = broadcast::channel(1024);
        let (commands, _) = broadcast::channel(256);
        let alive = Arc::new(AtomicBool::new(true));
        let started = Instant::now();
        let last_heartbeat_ms = Arc::new(AtomicU64::new(0));
        let reader = {
            let (conn, tx, alive, rec, beat) =
                (conn.clone(), tx.clone(), alive.clone(), recorder.clone(), last_heartbeat_ms.clone());
            let commands = commands.clone();
            let ap = autopilot.endpoint;
            tokio::spawn(async move {
                while let Ok(raw) = conn.recv_raw().await {
                    if let Some(rx) = decode_raw(&raw) {
                        record(&rec, &rx.raw);
                        if matches!(rx.msg, MavMessage::HEARTBEAT(_)) && rx.system == ap.system {
                            beat.store(started.elapsed().as_millis() as u64, Ordering::Relaxed);
                        }
                        let rx = Arc::new(rx);
                        if matches!(rx.msg, MavMessage::COMMAND_INT(_) | MavMessage::COMMAND_LONG(_)) {
                            let _ = commands.send(rx.clone());
                        }
                        let _ = tx.send(rx);
                    }
                }
                alive.store(false, Ordering::Relaxed);
            })
        };
        let beat = {
            let (conn, alive, rec) = (conn.clone(), alive.clone(), recorder.clone());
            let period = cfg.heartbeat;
            tokio::spawn(async move {
                let mut tick = interval(period);
                tick.tick().await;
                loop {
                    tick.tick().await;
                    record(&rec, &frame_bytes(version, header, &heartbeat()));
                    if conn.send(&header, &heartbeat()).await.is_err() {
                        alive.store(false, Ordering::Relaxed);
                        break;
                    }
                }
            })
        };
        last_heartbeat_ms.store(0, Ordering::Relaxed);
        let tasks = vec![reader, beat];
        let out = LinkSender { conn, me, version, recorder };
        let link = Link { out, tx, commands, tasks, alive, last_heartbeat_ms, started, _relay: relay };
        Ok((link, autopilot))
    }

    /// False once the connection has failed (a serial device vanished, a socket closed).
    pub fn is_alive(&self) -> bool {
        self.alive.load(Ordering::Relaxed)
    }

    /// Time since the autopilot's last heartbeat (since connecting, if none since).
    pub fn silence(&self) -> Duration {
        let last = self.last_heartbeat_ms.load(Ordering::Relaxed);
        self.started.elapsed().saturating_sub(Duration::from_millis(last))
    }

    /// Flushes the recording, if any.
    pub fn flush_recording(&self) {
        if let Some(r) = &self.out.recorder {
            if let Ok(mut w) = r.lock() {
                if let Err(e) = w.flush() {
                    recording_error(&e);
                }
            }
        }
    }

    /// Our system and component.
    pub fn me(&self) -> Endpoint {
        self.out.me
    }

    /// A receiver of every message from now on.
    pub fn subscribe(&self) -> broadcast::Receiver<Arc<Received>> {
        self.tx.subscribe()
    }

    /// A receiver of every command (COMMAND_INT, COMMAND_LONG) from now on,
    /// kept apart from telemetry so that none is lost to a busy moment.
    pub fn subscribe_commands(&self) -> broadcast::Receiver<Arc<Received>> {
        self.commands.subscribe()
    }

    /// Asks the autopilot to send message `id` every `interval_us` µs
    /// (`MAV_CMD_SET_MESSAGE_INTERVAL`).
    pub async fn request_interval(&self, ap: &Autopilot, id: u32, interval_us: u32) -> Result<(), LinkError> {
        let cmd = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: id as f32,
            param2: interval_us as f32,
            param3: 0.0,
            param4: 0.0,
            param5: 0.0,
            param6: 0.0,
            param7: 0.0,
            command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            target_system: ap.endpoint.system,
            target_component: ap.endpoint.component,
            confirmation: 0,
        });
        self.send(&cmd).await
    }

    /// Sends a message from us.
    pub async fn send(&self, msg: &MavMessage) -> Result<(), LinkError> {
        self.out.send(msg).await
    }

    /// A handle that sends on this link from another task (recorded as
    /// [`Link::send`] is); it stops working when the link is dropped.
    pub fn sender(&self) -> LinkSender {
        self.out.clone()
    }
}

/// Sends on a [`Link`] from another task: see [`Link::sender`].
#[derive(Clone)]
pub struct LinkSender {
    conn: Arc<AsyncConnection<MavMessage>>,
    me: Endpoint,
    version: MavlinkVersion,
    recorder: Option<Recorder>,
}

impl LinkSender {
    /// Sends one message as us, recording it.
    pub async fn send(&self, msg: &MavMessage) -> Result<(), LinkError> {
        let header = MavHeader { system_id: self.me.system as u32, component_id: self.me.component, sequence: 0 };
        if self.recorder.is_some() {
            record(&self.recorder, &frame_bytes(self.version, header, msg));
        }
        self.conn.send(&header, msg).await.map(|_| ()).map_err(send_error)
    }

    /// Who we are on the link.
    pub fn me(&self) -> Endpoint {
        self.me
    }
}

/// A send error in words: an I/O error as the system says it ("Connection
/// refused (os error 111)"), not the mavlink crate's debug dump of it.
fn send_error(e: mavlink::error::MessageWriteError) -> LinkError {
    match e {
        mavlink::error::MessageWriteError::Io(io) => LinkError::Send(io.to_string()),
        other => LinkError::Send(other.to_string()),
    }
}

/// The vehicle fix in `m` if it is a GLOBAL_POSITION_INT with a fix from the autopilot.
pub(crate) fn fix_from(ap: &Autopilot, m: &Received) -> Option<crate::mission::VehicleFix> {
    match &m.msg {
        mavlink::dialects::ardupilotmega::MavMessage::GLOBAL_POSITION_INT(p) if m.system == ap.endpoint.system => {
            super::codec::vehicle_fix(p)
        }
        _ => None,
    }
}

// What kind of failure this is, for the exit code (`crate::error`).
impl crate::error::Kind for LinkError {
    fn kind(&self) -> crate::error::ErrorKind {
        match self {
            // The address itself: a typo, a missing device.
            Self::Open { .. } => crate::error::ErrorKind::Input,
            _ => crate::error::ErrorKind::Link,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_send_error_reads_as_the_system_says_it() {
        let e = send_error(mavlink::error::MessageWriteError::Io(std::io::ErrorKind::ConnectionRefused.into()));
        let said = e.to_string();
        assert!(said.contains("connection refused") || said.contains("Connection refused"), "{said}");
        assert!(!said.contains("Os {") && !said.contains("kind:"), "no debug dump: {said}");
    }
}
