//! A MAVLink connection: opened from a rust-mavlink address (`udpin:`,
//! `udpout:`, `tcpout:`, `serial:<port>:<baud>`, serial through
//! tokio-serial), heartbeating at 1 Hz as an onboard controller, finding
//! the autopilot from its heartbeat (PX4 or ArduPilot, MAVLink 1 or 2),
//! and fanning every decoded message out to subscribers.

use super::transfer::Endpoint;
use crate::mission::Flavour;
use mavlink::dialects::ardupilotmega::{MavAutopilot, MavMessage, MavModeFlag, MavState, MavType, HEARTBEAT_DATA};
use mavlink::{AsyncConnection, AsyncMavConnection, MAVLinkMessageRaw, MavHeader, MavlinkVersion, Message};
use std::sync::Arc;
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

/// An open link to one autopilot.
pub struct Link {
    conn: Arc<AsyncConnection<MavMessage>>,
    me: Endpoint,
    tx: broadcast::Sender<Arc<Received>>,
    tasks: Vec<JoinHandle<()>>,
}

impl Drop for Link {
    fn drop(&mut self) {
        for t in &self.tasks {
            t.abort();
        }
    }
}

impl Link {
    /// Opens the link and waits for an autopilot's heartbeat.
    pub async fn connect(cfg: &LinkConfig) -> Result<(Link, Autopilot), LinkError> {
        let mut conn = mavlink::connect_async::<MavMessage>(&cfg.address)
            .await
            .map_err(|source| LinkError::Open { address: cfg.address.clone(), source })?;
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
                    conn.send(&header, &heartbeat()).await.map_err(|e| LinkError::Send(e.to_string()))?;
                }
                r = conn.recv_raw() => {
                    let Ok(raw) = r else { continue };
                    let Some(rx) = decode_raw(&raw) else { continue };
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
        if autopilot.mavlink1 {
            conn.set_protocol_version(MavlinkVersion::V1);
        }
        let conn = Arc::new(conn);
        let (tx, _) = broadcast::channel(1024);
        let reader = {
            let (conn, tx) = (conn.clone(), tx.clone());
            tokio::spawn(async move {
                while let Ok(raw) = conn.recv_raw().await {
                    if let Some(rx) = decode_raw(&raw) {
                        let _ = tx.send(Arc::new(rx));
                    }
                }
            })
        };
        let beat = {
            let conn = conn.clone();
            let period = cfg.heartbeat;
            tokio::spawn(async move {
                let mut tick = interval(period);
                tick.tick().await;
                loop {
                    tick.tick().await;
                    if conn.send(&header, &heartbeat()).await.is_err() {
                        break;
                    }
                }
            })
        };
        Ok((Link { conn, me, tx, tasks: vec![reader, beat] }, autopilot))
    }

    /// Our system and component.
    pub fn me(&self) -> Endpoint {
        self.me
    }

    /// A receiver of every message from now on.
    pub fn subscribe(&self) -> broadcast::Receiver<Arc<Received>> {
        self.tx.subscribe()
    }

    /// Sends a message from us.
    pub async fn send(&self, msg: &MavMessage) -> Result<(), LinkError> {
        let header = MavHeader { system_id: self.me.system as u32, component_id: self.me.component, sequence: 0 };
        self.conn.send(&header, msg).await.map(|_| ()).map_err(|e| LinkError::Send(e.to_string()))
    }
}
