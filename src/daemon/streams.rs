//! The telemetry the daemon needs, asked for when it does not arrive by
//! itself: ArduPilot sends nothing on a link whose stream rates are 0 (a
//! SITL port, a fresh serial port, any link after a reboot), so the daemon
//! sends `MAV_CMD_SET_MESSAGE_INTERVAL` for each message it has not seen
//! for a while, and again after a reconnect or a reboot. Pure: the caller
//! passes the time in and sends what [`Streams::due`] returns.

use std::time::{Duration, Instant};

/// MAVLink message id of GLOBAL_POSITION_INT.
pub const GLOBAL_POSITION_INT: u32 = 33;
/// MAVLink message id of MISSION_CURRENT.
pub const MISSION_CURRENT: u32 = 42;
/// MAVLink message id of HOME_POSITION.
pub const HOME_POSITION: u32 = 242;

/// The messages wanted, with the interval asked for (µs).
pub const WANTED: [(u32, u32); 3] =
    [(GLOBAL_POSITION_INT, 200_000), (HOME_POSITION, 1_000_000), (MISSION_CURRENT, 1_000_000)];

/// When each wanted message was last seen and last asked for.
#[derive(Debug, Clone)]
pub struct Streams {
    /// How long a message may be missing before it is asked for (again).
    grace: Duration,
    since: Instant,
    seen: [Option<Instant>; WANTED.len()],
    asked: [Option<Instant>; WANTED.len()],
}

impl Streams {
    /// Nothing seen yet, counting from `now` (a connect).
    pub fn new(now: Instant, grace: Duration) -> Self {
        Streams { grace, since: now, seen: [None; WANTED.len()], asked: [None; WANTED.len()] }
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
        }
    }

    /// The (message id, interval µs) to ask for now: those not seen within
    /// the grace period and not asked for within it either.
    pub fn due(&mut self, now: Instant) -> Vec<(u32, u32)> {
        let mut out = Vec::new();
        for (k, &(id, us)) in WANTED.iter().enumerate() {
            let last = self.seen[k].unwrap_or(self.since);
            let quiet = now.saturating_duration_since(last) >= self.grace;
            let not_recently_asked = self.asked[k].is_none_or(|a| now.saturating_duration_since(a) >= self.grace);
            if quiet && not_recently_asked {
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
}
