//! The mission-transfer client as a pure state machine.
//!
//! Events go in (the transfer starts, a message arrives, the timer fires,
//! the user cancels); actions come out (send this message, (re)start the
//! timer, finished with this result). No sockets, no clocks: the async
//! driver in [`super::driver`] feeds it, and the tests drive it directly.
//!
//! It follows the MAVLink mission protocol: upload is MISSION_COUNT, then
//! one MISSION_ITEM_INT per MISSION_REQUEST_INT (or legacy
//! MISSION_REQUEST) from the autopilot, ended by its MISSION_ACK;
//! download is MISSION_REQUEST_LIST, MISSION_COUNT, our requests, its
//! items and our final ACK; clear is MISSION_CLEAR_ALL and an ACK; set
//! current is MISSION_SET_CURRENT answered by MISSION_CURRENT. On a
//! timeout the last message is sent again, up to `retries` times; any
//! progress restores the retries. Messages from other systems, for other
//! targets or for another mission type are ignored.

use crate::mission::{MissionItem, MissionType};
use std::time::Duration;

/// A MAVLink system and component.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Endpoint {
    /// System id.
    pub system: u8,
    /// Component id (0 = any).
    pub component: u8,
}

/// Timeouts and retries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TransferConfig {
    /// Waiting for the autopilot to answer a COUNT, CLEAR_ALL or SET_CURRENT.
    pub timeout: Duration,
    /// Waiting for the count or an item we requested during a download,
    /// and for the next request after an item we sent during an upload.
    pub item_timeout: Duration,
    /// How many times a message is sent again before giving up.
    pub retries: u32,
}

/// How often an upload starts again from MISSION_COUNT when the autopilot
/// stopped asking for items midway (it gave up during an outage).
const UPLOAD_RESTARTS: u32 = 2;

/// Retries per message: 10, not the spec's 5. At 30% loss each way one
/// request and answer fails half the time; 5 retries then lose one
/// message in 60 and an upload of 50 items with its read-back about one
/// time in two (measured with the fault harness, `tests/link.rs`); 10 keep
/// 20 of 20. A dead link is then reported after 16.5 s instead of 9 s.
pub const DEFAULT_RETRIES: u32 = 10;

impl Default for TransferConfig {
    /// The mission protocol's timeouts, 1500 ms and 250 ms for items, and
    /// [`DEFAULT_RETRIES`].
    fn default() -> Self {
        TransferConfig {
            timeout: Duration::from_millis(1500),
            item_timeout: Duration::from_millis(250),
            retries: DEFAULT_RETRIES,
        }
    }
}

/// What to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Operation {
    /// Send these items (numbered 0..n).
    Upload(Vec<MissionItem>),
    /// Fetch the autopilot's items.
    Download,
    /// Delete the autopilot's items.
    Clear,
    /// Make this item the current one (mission type only).
    SetCurrent(u16),
}

/// A mission-protocol message from the autopilot, decoded.
#[derive(Debug, Clone, PartialEq)]
pub enum Incoming {
    /// MISSION_REQUEST_INT, or the legacy MISSION_REQUEST.
    Request {
        /// Item asked for.
        seq: u16,
        /// Mission type.
        mission_type: u8,
        /// True for the legacy MISSION_REQUEST.
        legacy: bool,
    },
    /// MISSION_COUNT.
    Count {
        /// Items the autopilot has.
        count: u16,
        /// Mission type.
        mission_type: u8,
    },
    /// MISSION_ITEM_INT.
    Item(MissionItem),
    /// MISSION_ACK.
    Ack {
        /// MAV_MISSION_RESULT.
        result: u8,
        /// Mission type.
        mission_type: u8,
    },
    /// MISSION_CURRENT.
    Current {
        /// The current item.
        seq: u16,
    },
}

/// An incoming message with its addressing.
#[derive(Debug, Clone, PartialEq)]
pub struct Envelope {
    /// Who sent it.
    pub from: Endpoint,
    /// Whom it is for, when the message says (target_system, target_component).
    pub to: Option<Endpoint>,
    /// The message.
    pub msg: Incoming,
}

/// A message to send to the target, for this transfer's mission type.
#[derive(Debug, Clone, PartialEq)]
pub enum Outgoing {
    /// MISSION_COUNT.
    Count(u16),
    /// MISSION_ITEM_INT.
    Item(MissionItem),
    /// MISSION_REQUEST_LIST.
    RequestList,
    /// MISSION_REQUEST_INT.
    RequestInt(u16),
    /// MISSION_ACK with a MAV_MISSION_RESULT.
    Ack(u8),
    /// MISSION_CLEAR_ALL.
    ClearAll,
    /// MISSION_SET_CURRENT.
    SetCurrent(u16),
}

/// What the driver must do.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Send a message.
    Send(Outgoing),
    /// (Re)start the one timer.
    StartTimer(Duration),
    /// The transfer is over.
    Finished(Result<Outcome, TransferError>),
}

/// A successful transfer.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// The autopilot accepted this many items.
    Uploaded(usize),
    /// The autopilot's items.
    Downloaded(Vec<MissionItem>),
    /// The autopilot cleared its items.
    Cleared,
    /// The autopilot reports this item as current.
    CurrentSet(u16),
}

/// MAV_MISSION_RESULT, with what it means for a person.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MissionResult(pub u8);

/// MAV_MISSION_ACCEPTED.
pub const MISSION_ACCEPTED: u8 = 0;
/// MAV_MISSION_ERROR: the generic refusal, also PX4's answer to a repeated
/// MISSION_COUNT while it is already receiving ("IGN MISSION_COUNT: Busy").
pub const MISSION_ERROR: u8 = 1;
/// MAV_MISSION_INVALID_SEQUENCE.
pub const MISSION_INVALID_SEQUENCE: u8 = 13;
/// MAV_MISSION_OPERATION_CANCELLED.
pub const MISSION_OPERATION_CANCELLED: u8 = 15;

impl MissionResult {
    /// The enum name, as in the MAVLink definition.
    pub fn name(self) -> &'static str {
        match self.0 {
            0 => "MAV_MISSION_ACCEPTED",
            1 => "MAV_MISSION_ERROR",
            2 => "MAV_MISSION_UNSUPPORTED_FRAME",
            3 => "MAV_MISSION_UNSUPPORTED",
            4 => "MAV_MISSION_NO_SPACE",
            5 => "MAV_MISSION_INVALID",
            6 => "MAV_MISSION_INVALID_PARAM1",
            7 => "MAV_MISSION_INVALID_PARAM2",
            8 => "MAV_MISSION_INVALID_PARAM3",
            9 => "MAV_MISSION_INVALID_PARAM4",
            10 => "MAV_MISSION_INVALID_PARAM5_X",
            11 => "MAV_MISSION_INVALID_PARAM6_Y",
            12 => "MAV_MISSION_INVALID_PARAM7",
            13 => "MAV_MISSION_INVALID_SEQUENCE",
            14 => "MAV_MISSION_DENIED",
            15 => "MAV_MISSION_OPERATION_CANCELLED",
            _ => "unknown MAV_MISSION_RESULT",
        }
    }

    /// What it means, in words.
    pub fn meaning(self) -> &'static str {
        match self.0 {
            0 => "the autopilot accepted the items",
            1 => "the autopilot reported a generic error",
            2 => "the autopilot does not support the coordinate frame of an item",
            3 => "the autopilot does not support the command of an item",
            4 => "the autopilot has no room for this many items",
            5 => "an item has an invalid parameter",
            6..=9 => "an item's command parameter (param1 to param4) is out of range",
            10 | 11 => "an item's latitude or longitude is invalid",
            12 => "an item's altitude is invalid",
            13 => "the autopilot received items out of sequence",
            14 => "the autopilot is not accepting missions now (for example while armed or busy)",
            15 => "the transfer was cancelled",
            _ => "the autopilot sent a result code this client does not know",
        }
    }
}

impl std::fmt::Display for MissionResult {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ({}): {}", self.name(), self.0, self.meaning())
    }
}

/// Why a transfer failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TransferError {
    /// No answer after every retry.
    #[error("{stage}: no answer from the autopilot after {attempts} attempts ({timeout_ms} ms each)")]
    Timeout {
        /// What we were waiting for.
        stage: String,
        /// Attempts made.
        attempts: u32,
        /// Timeout per attempt.
        timeout_ms: u64,
    },
    /// The autopilot answered with an error code.
    #[error("{stage}: the autopilot refused: {result}")]
    Rejected {
        /// What we were doing.
        stage: String,
        /// Its code.
        result: MissionResult,
    },
    /// The autopilot broke the protocol.
    #[error("protocol error: {0}")]
    Protocol(String),
    /// The autopilot acknowledged the list before asking for every item.
    #[error(
        "the autopilot acknowledged the {list} plan as accepted after only {requested} of {count} items were requested"
    )]
    EarlyAccept {
        /// Which list.
        list: &'static str,
        /// Items it asked for.
        requested: usize,
        /// Items sent in the count.
        count: usize,
    },
    /// We cancelled it.
    #[error("the transfer was cancelled (OPERATION_CANCELLED sent)")]
    Cancelled,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    Idle,
    /// Upload: waiting for requests or the final ACK.
    Sending,
    /// Download: waiting for MISSION_COUNT.
    AwaitCount,
    /// Download: waiting for this item.
    AwaitItem(u16),
    /// Clear: waiting for the ACK.
    AwaitAck,
    /// Set current: waiting for MISSION_CURRENT.
    AwaitCurrent(u16),
    Done,
}

/// One transfer with one autopilot.
#[derive(Debug, Clone)]
pub struct Transfer {
    op: Operation,
    mission_type: MissionType,
    me: Endpoint,
    target: Endpoint,
    cfg: TransferConfig,
    state: State,
    retries_left: u32,
    attempts: u32,
    last: Option<(Outgoing, Duration)>,
    requested: Vec<bool>,
    /// How often an upload may start again from its count after the autopilot stopped asking.
    restarts_left: u32,
    /// An ACCEPTED that came before every item was asked for: believed only
    /// if the autopilot then stops asking (a late ACK of an earlier transfer
    /// is followed by this transfer's requests).
    early_accept: Option<usize>,
    /// A MAV_MISSION_ERROR during an upload: believed only if the autopilot
    /// then stops asking until the retries run out (PX4 answers our repeated
    /// count so while it goes on receiving).
    suspect_error: bool,
    received: Vec<MissionItem>,
    count: u16,
}

impl Transfer {
    /// A transfer of `op` for `mission_type` from `me` to `target`.
    pub fn new(op: Operation, mission_type: MissionType, me: Endpoint, target: Endpoint, cfg: TransferConfig) -> Self {
        Transfer {
            op,
            mission_type,
            me,
            target,
            cfg,
            state: State::Idle,
            retries_left: cfg.retries,
            attempts: 0,
            last: None,
            requested: Vec::new(),
            restarts_left: UPLOAD_RESTARTS,
            early_accept: None,
            suspect_error: false,
            received: Vec::new(),
            count: 0,
        }
    }

    /// The mission type this transfer is for.
    pub fn mission_type(&self) -> MissionType {
        self.mission_type
    }

    /// The autopilot this transfer talks to.
    pub fn target(&self) -> Endpoint {
        self.target
    }

    /// True once the transfer has finished.
    pub fn is_done(&self) -> bool {
        self.state == State::Done
    }

    fn send(&mut self, out: Outgoing, wait: Duration) -> Vec<Action> {
        self.last = Some((out.clone(), wait));
        self.attempts = 1;
        // A shorter timeout (a download's items) gets as much patience in time as the others.
        let budget = self.cfg.timeout.as_millis() * (self.cfg.retries as u128 + 1);
        let in_time = (budget / wait.as_millis().max(1)).saturating_sub(1);
        self.retries_left = self.cfg.retries.max(in_time.min(u32::MAX as u128) as u32);
        vec![Action::Send(out), Action::StartTimer(wait)]
    }

    fn finish(&mut self, r: Result<Outcome, TransferError>) -> Vec<Action> {
        self.state = State::Done;
        vec![Action::Finished(r)]
    }

    fn stage(&self) -> String {
        let t = self.mission_type.name();
        match (&self.op, self.state) {
            (Operation::Upload(items), _) => format!("upload of {} {t} items", items.len()),
            (Operation::Download, State::AwaitItem(s)) => format!("download of {t} item {s}"),
            (Operation::Download, _) => format!("download of the {t} list"),
            (Operation::Clear, _) => format!("clear of the {t} list"),
            (Operation::SetCurrent(s), _) => format!("set current mission item {s}"),
        }
    }

    /// Starts the transfer.
    pub fn start(&mut self) -> Vec<Action> {
        if self.state != State::Idle {
            return Vec::new();
        }
        let t = self.cfg.timeout;
        match self.op.clone() {
            Operation::Upload(items) => {
                self.state = State::Sending;
                self.requested = vec![false; items.len()];
                self.send(Outgoing::Count(items.len() as u16), t)
            }
            Operation::Download => {
                // Asked as often as an item (with the same patience in time): on a
                // slow radio shared with telemetry a request gets into the radio's
                // buffer by chance, and 11 tries in 16.5 s all failed now and then.
                // The autopilot answers each with its count; on an in-order link
                // the repeats all reach it before our first item request.
                self.state = State::AwaitCount;
                self.send(Outgoing::RequestList, self.cfg.item_timeout)
            }
            Operation::Clear => {
                self.state = State::AwaitAck;
                self.send(Outgoing::ClearAll, t)
            }
            Operation::SetCurrent(seq) => {
                self.state = State::AwaitCurrent(seq);
                self.send(Outgoing::SetCurrent(seq), t)
            }
        }
    }

    fn for_us(&self, env: &Envelope) -> bool {
        if env.from.system != self.target.system {
            return false;
        }
        if self.target.component != 0 && env.from.component != self.target.component {
            return false;
        }
        if let Some(to) = env.to {
            if (to.system != 0 && to.system != self.me.system)
                || (to.component != 0 && to.component != self.me.component)
            {
                return false;
            }
        }
        let mt = self.mission_type.wire();
        match &env.msg {
            Incoming::Request { mission_type, .. }
            | Incoming::Count { mission_type, .. }
            | Incoming::Ack { mission_type, .. } => *mission_type == mt,
            Incoming::Item(it) => it.mission_type == self.mission_type,
            Incoming::Current { .. } => true,
        }
    }

    /// How many distinct items the autopilot has requested so far (uploads).
    pub fn items_requested(&self) -> usize {
        self.requested.iter().filter(|&&r| r).count()
    }

    /// Handles a message from the link.
    pub fn on_message(&mut self, env: &Envelope) -> Vec<Action> {
        if self.state == State::Done || self.state == State::Idle || !self.for_us(env) {
            return Vec::new();
        }
        match (self.state, &env.msg) {
            (State::Sending, Incoming::Request { seq, .. }) => {
                let Operation::Upload(items) = &self.op else { unreachable!() };
                let n = items.len();
                let seq = *seq as usize;
                if seq >= n {
                    let mut a = vec![Action::Send(Outgoing::Ack(MISSION_INVALID_SEQUENCE))];
                    a.extend(self.finish(Err(TransferError::Protocol(format!(
                        "the autopilot requested item {seq} of a {n}-item {} plan",
                        self.mission_type.name()
                    )))));
                    return a;
                }
                let mut item = items[seq];
                item.seq = seq as u16;
                // Still asking: an ACCEPTED or an ERROR before this did not end the transfer.
                self.early_accept = None;
                self.suspect_error = false;
                if std::mem::replace(&mut self.requested[seq], true) {
                    // Asked again for an item it had: answer, but only a new item
                    // restarts the timer and the retries, so an autopilot that
                    // asks for the same items forever runs out of them.
                    self.last = Some((Outgoing::Item(item), self.cfg.item_timeout));
                    return vec![Action::Send(Outgoing::Item(item))];
                }
                // An item unanswered goes again after the item timeout, as often
                // as the autopilot itself asks again (PX4 every 250 ms), with the
                // same patience in time as a count (see `send`): on a radio that
                // drops most frames one copy in 1.5 s rarely beats PX4's 5 s.
                self.send(Outgoing::Item(item), self.cfg.item_timeout)
            }
            (State::Sending, Incoming::Ack { result, .. }) if *result == MISSION_INVALID_SEQUENCE => {
                // ArduPilot's answer to an item it did not ask for just then (a
                // duplicate after its re-request, a late one): the transfer goes on.
                Vec::new()
            }
            (State::Sending, Incoming::Ack { result, .. }) => {
                let sent = self.items_requested();
                if *result == MISSION_ERROR {
                    // Believed only if the autopilot stops asking: the transfer goes on
                    // as before, and ends with this error if its retries run out.
                    self.suspect_error = true;
                    return Vec::new();
                }
                if *result != MISSION_ACCEPTED {
                    let e = TransferError::Rejected { stage: self.stage(), result: MissionResult(*result) };
                    return self.finish(Err(e));
                }
                if sent < self.requested.len() {
                    // Believed only if no request follows within a timeout (see `early_accept`).
                    self.early_accept = Some(sent);
                    return vec![Action::StartTimer(self.cfg.timeout)];
                }
                self.finish(Ok(Outcome::Uploaded(sent)))
            }
            (State::AwaitCount, Incoming::Count { count, .. }) => {
                self.count = *count;
                if *count == 0 {
                    let mut a = vec![Action::Send(Outgoing::Ack(MISSION_ACCEPTED))];
                    a.extend(self.finish(Ok(Outcome::Downloaded(Vec::new()))));
                    return a;
                }
                self.state = State::AwaitItem(0);
                self.send(Outgoing::RequestInt(0), self.cfg.item_timeout)
            }
            (State::AwaitItem(next), Incoming::Count { count, .. }) if *count == self.count => {
                // Our request was lost and the autopilot repeated its count.
                self.send(Outgoing::RequestInt(next), self.cfg.item_timeout)
            }
            (State::AwaitItem(next), Incoming::Item(it)) => {
                if it.seq != next {
                    return Vec::new(); // a duplicate or an item out of order: wait for the one we asked for
                }
                let mut it = *it;
                it.current = 0;
                self.received.push(it);
                if next + 1 == self.count {
                    let items = std::mem::take(&mut self.received);
                    let mut a = vec![Action::Send(Outgoing::Ack(MISSION_ACCEPTED))];
                    a.extend(self.finish(Ok(Outcome::Downloaded(items))));
                    return a;
                }
                self.state = State::AwaitItem(next + 1);
                self.send(Outgoing::RequestInt(next + 1), self.cfg.item_timeout)
            }
            (State::AwaitCount | State::AwaitItem(_), Incoming::Ack { result, .. }) if *result != MISSION_ACCEPTED => {
                let e = TransferError::Rejected { stage: self.stage(), result: MissionResult(*result) };
                self.finish(Err(e))
            }
            (State::AwaitAck, Incoming::Ack { result, .. }) => {
                if *result == MISSION_ACCEPTED {
                    self.finish(Ok(Outcome::Cleared))
                } else {
                    let e = TransferError::Rejected { stage: self.stage(), result: MissionResult(*result) };
                    self.finish(Err(e))
                }
            }
            (State::AwaitCurrent(want), Incoming::Current { seq }) if *seq == want => {
                self.finish(Ok(Outcome::CurrentSet(want)))
            }
            _ => Vec::new(),
        }
    }

    /// Handles the timer firing.
    pub fn on_timeout(&mut self) -> Vec<Action> {
        if matches!(self.state, State::Done | State::Idle) {
            return Vec::new();
        }
        if let Some(requested) = self.early_accept {
            let e =
                TransferError::EarlyAccept { list: self.mission_type.name(), requested, count: self.requested.len() };
            return self.finish(Err(e));
        }
        let Some((out, wait)) = self.last.clone() else { return Vec::new() };
        if self.retries_left == 0 && self.restarts_left > 0 && matches!(out, Outgoing::Item(_)) {
            // The autopilot stopped asking midway (an outage longer than its own
            // timeout: PX4 gives up after 5 s, ArduPilot after 8 s, long before
            // our retries run out): start the upload again from the count. So
            // too after every item was asked for when the autopilot answers our
            // repeated last item with MAV_MISSION_ERROR: PX4 gave up ("Operation
            // timeout") before that item reached it, holds its previous list
            // and answers any item with that error until a new count comes (a
            // repeat of a last item it had gets ACCEPTED instead).
            if let Operation::Upload(items) = &self.op {
                if self.items_requested() < items.len() || self.suspect_error {
                    self.restarts_left -= 1;
                    let n = items.len();
                    self.requested = vec![false; n];
                    return self.send(Outgoing::Count(n as u16), self.cfg.timeout);
                }
            }
        }
        if self.retries_left == 0 && self.suspect_error {
            let e = TransferError::Rejected { stage: self.stage(), result: MissionResult(MISSION_ERROR) };
            return self.finish(Err(e));
        }
        if self.retries_left == 0 {
            let e = TransferError::Timeout {
                stage: self.stage(),
                attempts: self.attempts,
                timeout_ms: wait.as_millis() as u64,
            };
            return self.finish(Err(e));
        }
        self.retries_left -= 1;
        self.attempts += 1;
        vec![Action::Send(out), Action::StartTimer(wait)]
    }

    /// Cancels the transfer: the autopilot is told OPERATION_CANCELLED.
    pub fn cancel(&mut self) -> Vec<Action> {
        if self.state == State::Done {
            return Vec::new();
        }
        let mut a = Vec::new();
        if matches!(self.state, State::Sending | State::AwaitCount | State::AwaitItem(_)) {
            a.push(Action::Send(Outgoing::Ack(MISSION_OPERATION_CANCELLED)));
        }
        a.extend(self.finish(Err(TransferError::Cancelled)));
        a
    }
}
