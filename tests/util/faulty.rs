//! A faulty radio between riskplan and an autopilot, mock or real: a
//! proxy that riskplan reaches as `udpout:127.0.0.1:PORT` and that passes
//! each MAVLink frame on to the autopilot (UDP, or ArduPilot SITL's TCP)
//! and back, losing, duplicating, reordering, delaying and queueing them
//! as a bad link does: random loss, outages of a two-state Gilbert-Elliott
//! channel, a propagation delay each way, late copies (a frame arriving
//! again seconds later, in the next transfer), and a half-duplex radio of
//! a given baud rate whose bandwidth both directions, telemetry included,
//! share, with a bounded buffer that drops what does not fit.

use riskplan::link::frame::frame_len;
use riskplan::rng::Rng;
use std::collections::BinaryHeap;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::time::Instant;

/// What the link does to frames (each frame, each way, unless said).
#[derive(Debug, Clone, Copy, Default)]
pub struct Faults {
    /// Probability of losing a frame.
    pub loss: f64,
    /// Outages: (mean seconds up, mean seconds down), exponentially
    /// distributed; every frame either way is lost while down.
    pub burst: Option<(f64, f64)>,
    /// Propagation delay each way (the round trip is twice this).
    pub one_way: Duration,
    /// Probability of a frame arriving twice.
    pub dup: f64,
    /// Probability of a frame being held back up to 100 ms (later frames overtake it).
    pub reorder: f64,
    /// (probability, delay): a frame also arrives again this much later.
    pub late: Option<(f64, Duration)>,
    /// A half-duplex radio of this many baud (10 bits a byte) shared by both ways.
    pub baud: Option<u32>,
    /// The radio's buffer in bytes: a frame that would wait behind more is dropped.
    pub buffer: usize,
    /// Seed of every random choice.
    pub seed: u64,
}

/// What the proxy did, for the table.
#[derive(Debug, Default)]
pub struct Counts {
    /// Frames offered, both ways.
    pub frames: AtomicU64,
    /// Lost (random loss or an outage).
    pub lost: AtomicU64,
    /// Dropped because the radio's buffer was full.
    pub overflowed: AtomicU64,
}

/// Where the autopilot is.
#[derive(Debug, Clone, Copy)]
pub enum Upstream {
    /// A UDP autopilot at this address (the mock).
    Udp(SocketAddr),
    /// An autopilot that sends to this local UDP port (PX4 SITL): replies go to its last sender.
    UdpIn(u16),
    /// A TCP server (ArduPilot SITL's SERIAL0).
    Tcp(SocketAddr),
}

/// A running faulty link; stopped when dropped.
pub struct FaultyLink {
    /// The address `riskplan --link` takes.
    pub link: String,
    /// What happened to the frames so far.
    pub counts: Arc<Counts>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Drop for FaultyLink {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Which way a frame goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Way {
    /// riskplan to the autopilot.
    Up,
    /// The autopilot to riskplan.
    Down,
}

/// The channel's random state and the radio's queue.
struct Channel {
    faults: Faults,
    rng: Rng,
    up_now: bool,
    switch_at: Instant,
    line_free: Instant,
    counts: Arc<Counts>,
}

impl Channel {
    fn exp(&mut self, mean: f64) -> Duration {
        Duration::from_secs_f64(-mean * (1.0 - self.rng.next_f64()).ln())
    }

    /// When each copy of `frame` arrives, if at all.
    fn send(&mut self, now: Instant, len: usize) -> Vec<Instant> {
        self.counts.frames.fetch_add(1, Ordering::Relaxed);
        if let Some((good, bad)) = self.faults.burst {
            while now >= self.switch_at {
                self.up_now = !self.up_now;
                let d = self.exp(if self.up_now { good } else { bad });
                self.switch_at += d;
            }
            if !self.up_now {
                self.counts.lost.fetch_add(1, Ordering::Relaxed);
                return vec![];
            }
        }
        if self.rng.next_f64() < self.faults.loss {
            self.counts.lost.fetch_add(1, Ordering::Relaxed);
            return vec![];
        }
        // The radio: frames wait their turn on the air, behind at most `buffer` bytes.
        let mut at = now;
        if let Some(baud) = self.faults.baud {
            let per_byte = Duration::from_secs_f64(10.0 / baud as f64);
            let start = self.line_free.max(now);
            let waiting = (start - now).as_secs_f64() / per_byte.as_secs_f64();
            if waiting > self.faults.buffer as f64 {
                self.counts.overflowed.fetch_add(1, Ordering::Relaxed);
                return vec![];
            }
            self.line_free = start + per_byte * len as u32;
            at = self.line_free;
        }
        at += self.faults.one_way;
        if self.rng.next_f64() < self.faults.reorder {
            at += Duration::from_millis(self.rng.below(100) + 1);
        }
        let mut arrivals = vec![at];
        if self.rng.next_f64() < self.faults.dup {
            arrivals.push(at + Duration::from_millis(1));
        }
        if let Some((p, later)) = self.faults.late {
            if self.rng.next_f64() < p {
                arrivals.push(at + later);
            }
        }
        arrivals
    }
}

impl FaultyLink {
    /// Starts a faulty link to `upstream`.
    pub fn start(upstream: Upstream, faults: Faults) -> FaultyLink {
        let down = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let link = format!("udpout:{}", down.local_addr().unwrap());
        let counts = Arc::new(Counts::default());
        let stop = Arc::new(AtomicBool::new(false));
        let (c, s) = (Arc::clone(&counts), Arc::clone(&stop));
        let thread = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
            rt.block_on(run(down, upstream, faults, c, s));
        });
        FaultyLink { link, counts, stop, thread: Some(thread) }
    }

    /// "N frames, L% lost, O overflowed the radio's buffer".
    pub fn summary(&self) -> String {
        let n = self.counts.frames.load(Ordering::Relaxed).max(1);
        let lost = self.counts.lost.load(Ordering::Relaxed);
        let over = self.counts.overflowed.load(Ordering::Relaxed);
        format!("{n} frames, {:.0}% lost, {over} over the radio's buffer", 100.0 * lost as f64 / n as f64)
    }
}

/// A frame on its way: (arrival, order sent, which way, bytes).
type Due = (Instant, u64, Way, Vec<u8>);

/// The autopilot's side of the proxy.
enum Up {
    Udp(tokio::net::UdpSocket, Option<SocketAddr>),
    Tcp(tokio::net::TcpStream, Vec<u8>),
}

async fn run(
    down: std::net::UdpSocket,
    upstream: Upstream,
    faults: Faults,
    counts: Arc<Counts>,
    stop: Arc<AtomicBool>,
) {
    down.set_nonblocking(true).unwrap();
    let down = tokio::net::UdpSocket::from_std(down).unwrap();
    let mut up = match upstream {
        Upstream::Udp(a) => {
            let s = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
            s.connect(a).await.unwrap();
            Up::Udp(s, Some(a))
        }
        Upstream::UdpIn(port) => Up::Udp(tokio::net::UdpSocket::bind(("127.0.0.1", port)).await.unwrap(), None),
        Upstream::Tcp(a) => Up::Tcp(tokio::net::TcpStream::connect(a).await.unwrap(), Vec::new()),
    };
    let now = Instant::now();
    let mut ch = Channel { faults, rng: Rng::new(faults.seed), up_now: true, switch_at: now, line_free: now, counts };
    if let Some((good, _)) = faults.burst {
        ch.switch_at = now + ch.exp(good);
    }
    let mut riskplan: Option<SocketAddr> = None;
    let mut queue: BinaryHeap<std::cmp::Reverse<Due>> = BinaryHeap::new();
    let mut order = 0u64;
    let (mut buf_down, mut buf_up) = (vec![0u8; 65_536], vec![0u8; 65_536]);
    while !stop.load(Ordering::SeqCst) {
        let next = queue.peek().map(|e| e.0 .0).unwrap_or_else(|| Instant::now() + Duration::from_millis(50));
        let next = next.min(Instant::now() + Duration::from_millis(50));
        let mut frames: Vec<(Way, Vec<u8>)> = Vec::new();
        tokio::select! {
            r = down.recv_from(&mut buf_down) => {
                if let Ok((n, from)) = r {
                    riskplan = Some(from);
                    frames.push((Way::Up, buf_down[..n].to_vec()));
                }
            }
            r = recv_up(&mut up, &mut buf_up) => frames.extend(r.into_iter().map(|f| (Way::Down, f))),
            _ = tokio::time::sleep_until(next) => {}
        }
        let now = Instant::now();
        for (way, f) in frames {
            for at in ch.send(now, f.len()) {
                order += 1;
                queue.push(std::cmp::Reverse((at, order, way, f.clone())));
            }
        }
        while queue.peek().is_some_and(|e| e.0 .0 <= Instant::now()) {
            let std::cmp::Reverse((_, _, way, f)) = queue.pop().unwrap();
            match way {
                Way::Up => match &mut up {
                    Up::Udp(s, Some(to)) => {
                        let _ = s.send_to(&f, *to).await;
                    }
                    Up::Udp(_, None) => {}
                    Up::Tcp(s, _) => {
                        let _ = s.write_all(&f).await;
                    }
                },
                Way::Down => {
                    if let Some(to) = riskplan {
                        let _ = down.send_to(&f, to).await;
                    }
                }
            }
        }
    }
}

/// The next datagram, or the next whole frames of the TCP stream.
async fn recv_up(up: &mut Up, buf: &mut [u8]) -> Vec<Vec<u8>> {
    match up {
        Up::Udp(s, peer) => match s.recv_from(buf).await {
            Ok((n, from)) => {
                *peer = Some(from);
                vec![buf[..n].to_vec()]
            }
            Err(_) => vec![],
        },
        Up::Tcp(s, pending) => {
            let n = match s.read(buf).await {
                Ok(0) | Err(_) => {
                    // The server went away: wait to be stopped.
                    std::future::pending::<()>().await;
                    0
                }
                Ok(n) => n,
            };
            pending.extend_from_slice(&buf[..n]);
            let mut frames = Vec::new();
            loop {
                match frame_len(pending) {
                    Some(len) if len <= pending.len() => frames.push(pending.drain(..len).collect()),
                    Some(_) => break,
                    None if pending.is_empty() => break,
                    None => {
                        pending.remove(0);
                    }
                }
            }
            frames
        }
    }
}
