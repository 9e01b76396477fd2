//! The telemetry the daemon needs, asked for when it does not arrive by
//! itself: ArduPilot sends nothing on a link whose stream rates are 0 (a
//! SITL port, a fresh serial port, any link after a reboot), so the daemon
//! sends `MAV_CMD_SET_MESSAGE_INTERVAL` for each message it has not seen
//! for a while, and again after a reconnect or a reboot. A message that
//! still does not come is asked for again at doubling intervals (up to a
//! minute), so an autopilot that lacks one is not flooded. Pure: the
//! caller passes the time in and sends what [`Streams::due`] returns.

use std::time::Duration;
use tokio::time::Instant;

/// The name of the telemetry message `id` (`GLOBAL_POSITION_INT`), for logs.
pub fn name_of(id: u32) -> &'static str {
    match id {
        GLOBAL_POSITION_INT => "GLOBAL_POSITION_INT",
        MISSION_CURRENT => "MISSION_CURRENT",
        HOME_POSITION => "HOME_POSITION",
        _ => "a telemetry message",
    }
}

/// MAVLink message id of GLOBAL_POSITION_INT.
pub const GLOBAL_POSITION_INT: u32 = 33;
/// MAVLink message id of MISSION_CURRENT.
pub const MISSION_CURRENT: u32 = 42;
/// MAVLink message id of HOME_POSITION.
pub const HOME_POSITION: u32 = 242;

/// GLOBAL_POSITION_INT at 5 Hz: (message id, interval µs), as `upload` asks for it too.
pub const POSITION: (u32, u32) = crate::link::ops::POSITION_STREAM;

/// The messages wanted, with the interval asked for (µs).
pub const WANTED: [(u32, u32); 3] = [POSITION, (HOME_POSITION, 1_000_000), (MISSION_CURRENT, 1_000_000)];

/// The longest wait between two requests for a message that does not come.
const MAX_GAP: Duration = Duration::from_secs(60);

/// When each wanted message was last seen and last asked for.
#[derive(Debug, Clone)]
pub struct Streams {
    /// How long a message may be missing before it is asked for (again).
    grace: Duration,
    since: Instant,
    seen: [Option<Instant>; WANTED.len()],
    asked: [Option<Instant>; WANTED.len()],
    /// The wait before the next request, per message: doubles while it does not come.
    gap: [Duration; WANTED.len()],
}

impl Streams {
    /// Nothing seen yet, counting from `now` (a connect).
    pub fn new(now: Instant, grace: Duration) -> Self {
        const N: usize = WANTED.len();
        Streams { grace, since: now, seen: [None; N], asked: [None; N], gap: [grace; N] }
    }

    /// Forget what was seen and asked: after a reconnect or a reboot the
    /// autopilot's stream rates may be back at 0.
    pub fn reset(&mut self, now: Instant) {
        *self = Streams::new(now, self.grace);
    }

    /// Message `id` arrived.
    pub fn seen(&mut self, id: u32, now: Instant) {
        if let Some(k) = WANTED.iter().position(|&(w, _)| w == id) {
            self.seen[k] = Some(now);
            self.gap[k] = self.grace;
        }
    }

    /// The (message id, interval µs) to ask for now: those not seen within
    /// the grace period and not asked for within their current gap.
    pub fn due(&mut self, now: Instant) -> Vec<(u32, u32)> {
        let mut out = Vec::new();
        for (k, &(id, us)) in WANTED.iter().enumerate() {
            let last = self.seen[k].unwrap_or(self.since);
            let quiet = now.saturating_duration_since(last) >= self.grace;
            let waited = self.asked[k].is_none_or(|a| now.saturating_duration_since(a) >= self.gap[k]);
            if quiet && waited {
                if self.asked[k].is_some_and(|a| self.seen[k].is_none_or(|s| s < a)) {
                    self.gap[k] = (self.gap[k] * 2).min(MAX_GAP); // asked before, still nothing
                }
                self.asked[k] = Some(now);
                out.push((id, us));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn asks_for_what_is_missing_once_per_grace_period() {
        let t0 = Instant::now();
        let g = Duration::from_secs(1);
        let mut s = Streams::new(t0, g);
        assert!(s.due(t0).is_empty(), "the autopilot gets a grace period after the connect");
        s.seen(GLOBAL_POSITION_INT, t0 + Duration::from_millis(500));
        let due: Vec<u32> = s.due(t0 + g).iter().map(|d| d.0).collect();
        assert_eq!(due, vec![HOME_POSITION, MISSION_CURRENT], "position arrives by itself");
        assert!(s.due(t0 + g + Duration::from_millis(400)).is_empty(), "not asked again at once");
        let due: Vec<u32> = s.due(t0 + 2 * g).iter().map(|d| d.0).collect();
        assert_eq!(due, vec![GLOBAL_POSITION_INT, HOME_POSITION, MISSION_CURRENT], "position stopped too");
        for id in [GLOBAL_POSITION_INT, HOME_POSITION, MISSION_CURRENT] {
            s.seen(id, t0 + 2 * g + Duration::from_millis(100));
        }
        assert!(s.due(t0 + 2 * g + Duration::from_millis(900)).is_empty());
        s.reset(t0 + 3 * g);
        assert!(s.due(t0 + 3 * g).is_empty());
        assert_eq!(s.due(t0 + 4 * g).len(), 3, "after a reboot everything is asked for again");
    }

    #[test]
    fn a_message_that_never_comes_is_asked_for_less_and_less_often() {
        let t0 = Instant::now();
        let g = Duration::from_secs(1);
        let mut s = Streams::new(t0, g);
        let mut asked_at = Vec::new();
        for ms in (0..40_000).step_by(100) {
            let now = t0 + Duration::from_millis(ms);
            s.seen(GLOBAL_POSITION_INT, now);
            s.seen(MISSION_CURRENT, now);
            if !s.due(now).is_empty() {
                asked_at.push(ms / 1000);
            }
        }
        assert_eq!(asked_at, vec![1, 2, 4, 8, 16, 32], "HOME_POSITION never comes: asked at doubling gaps");
    }
}
