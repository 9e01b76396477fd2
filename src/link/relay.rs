//! The `udpin` relay: rust-mavlink's UDP server takes datagrams from anyone
//! and answers whoever spoke last, so a `udpin` link is fed through this
//! relay instead. It passes on datagrams only from trusted peers (the
//! listed ones, or the address the autopilot's first heartbeat came from)
//! and sends our replies only to the last trusted peer; strangers are
//! dropped and logged once. It runs on two threads of its own, so that
//! what the link sent just before it closed (a final ACK) still goes out:
//! closing drains the replies before the threads stop.

use super::frame::{frames_in, is_autopilot_heartbeat};
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

/// A peer allowed to talk to a `udpin` link: an IP address, with or without a port.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Peer {
    /// Any port of this address.
    Host(std::net::IpAddr),
    /// Exactly this address and port.
    Socket(SocketAddr),
}

impl Peer {
    /// Parses `IP` or `IP:PORT` (`[v6]:PORT` for IPv6).
    pub fn parse(s: &str) -> Result<Peer, String> {
        if let Ok(a) = s.parse::<SocketAddr>() {
            return Ok(Peer::Socket(a));
        }
        s.parse::<std::net::IpAddr>()
            .map(Peer::Host)
            .map_err(|_| format!("\"{s}\" is not an IP address or IP:PORT (host names are not resolved)"))
    }

    pub(crate) fn admits(&self, from: SocketAddr) -> bool {
        match self {
            Peer::Host(ip) => *ip == from.ip(),
            Peer::Socket(a) => *a == from,
        }
    }
}

/// Whom the relay takes datagrams from.
#[derive(Debug, Clone)]
pub(crate) enum Trust {
    /// Only these peers (`allow_peers`).
    Listed(Vec<Peer>),
    /// The first address an autopilot's heartbeat comes from, and from then
    /// on only that address, whatever system id a frame claims.
    FirstAutopilot,
}

/// How often the threads look at the stop flag.
const POLL: Duration = Duration::from_millis(20);

/// A running relay; stopped (after forwarding what is pending) when dropped.
pub(crate) struct Relay {
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Relay {
    /// Relays between `public` (the link's address) and the link's own socket at `inner`.
    pub(crate) fn start(public: UdpSocket, inner: SocketAddr, trust: Trust) -> std::io::Result<Relay> {
        let relay = UdpSocket::bind("127.0.0.1:0")?;
        relay.connect(inner)?;
        public.set_read_timeout(Some(POLL))?;
        relay.set_read_timeout(Some(POLL))?;
        let (public_in, relay_in) = (public.try_clone()?, relay.try_clone()?);
        let peer: Arc<Mutex<Option<SocketAddr>>> = Arc::new(Mutex::new(None));
        let stop = Arc::new(AtomicBool::new(false));
        let (peer_in, stop_in) = (Arc::clone(&peer), Arc::clone(&stop));
        let incoming = std::thread::spawn(move || {
            let mut buf = vec![0u8; 65_536];
            let mut strangers = std::collections::HashSet::new();
            while !stop_in.load(Ordering::SeqCst) {
                let Ok((n, from)) = public_in.recv_from(&mut buf) else { continue };
                let datagram = &buf[..n];
                let latched = *peer_in.lock().unwrap_or_else(|e| e.into_inner());
                let trusted = match &trust {
                    Trust::Listed(allow) => allow.iter().any(|p| p.admits(from)),
                    Trust::FirstAutopilot => match latched {
                        Some(at) => at == from,
                        None => frames_in(datagram).any(|f| is_autopilot_heartbeat(&f)),
                    },
                };
                if trusted {
                    if latched.is_none() && matches!(trust, Trust::FirstAutopilot) {
                        tracing::info!(peer = %from, "the autopilot speaks from {from}: taking MAVLink from there only");
                    }
                    *peer_in.lock().unwrap_or_else(|e| e.into_inner()) = Some(from);
                    let _ = relay_in.send(datagram);
                } else if (latched.is_some() || matches!(trust, Trust::Listed(_))) && strangers.insert(from) {
                    match trust {
                        Trust::Listed(_) => {
                            tracing::warn!(peer = %from, "dropping MAVLink from a peer not in the allow-list")
                        }
                        Trust::FirstAutopilot => {
                            tracing::warn!(peer = %from, "dropping MAVLink from a peer that is not the autopilot's address")
                        }
                    }
                }
            }
        });
        let stop_out = Arc::clone(&stop);
        let outgoing = std::thread::spawn(move || {
            let mut buf = vec![0u8; 65_536];
            let send = |n: usize, buf: &[u8]| {
                if let Some(to) = *peer.lock().unwrap_or_else(|e| e.into_inner()) {
                    let _ = public.send_to(&buf[..n], to);
                }
            };
            while !stop_out.load(Ordering::SeqCst) {
                if let Ok(n) = relay.recv(&mut buf) {
                    send(n, &buf);
                }
            }
            // Closing: what the link sent before it closed still goes out.
            if relay.set_nonblocking(true).is_ok() {
                while let Ok(n) = relay.recv(&mut buf) {
                    send(n, &buf);
                }
            }
        });
        Ok(Relay { stop, threads: vec![incoming, outgoing] })
    }
}
