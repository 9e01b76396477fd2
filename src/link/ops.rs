//! Mission operations on an autopilot: upload with read-back
//! verification, download, clear and set-current, for mission, fence and
//! rally lists.

use super::codec::{check_items, CodecError};
use super::conn::{Autopilot, Link};
use super::driver::{drive, DriveError};
use super::readback::{self, Difference};
use super::transfer::{Operation, Outcome, Transfer, TransferConfig, TransferError};
use crate::mission::{Flavour, MissionItem, MissionType};
use std::time::{Duration, Instant};
use tracing::warn;

/// Why an operation failed.
#[derive(Debug, thiserror::Error)]
pub enum OpsError {
    /// An item cannot be sent.
    #[error(transparent)]
    Codec(#[from] CodecError),
    /// The link or the transfer failed.
    #[error(transparent)]
    Drive(#[from] DriveError),
    /// The autopilot cannot take a list at all (MAVLink 1 has no fence or rally lists).
    #[error("the autopilot speaks only MAVLink 1, which has no {0} list (MISSION_COUNT has no mission_type there); nothing was sent: upload without the {0}, or switch the link to MAVLink 2")]
    Unsupported(&'static str),
    /// A flight-mode change (holding the vehicle, sending it on) failed.
    #[error("{0}")]
    Mode(#[from] super::modes::ModeError),
    /// The read-back differs from what was sent.
    #[error("verification failed: the autopilot's {mission_type} list differs from what was uploaded: {detail}")]
    Mismatch {
        /// Which list.
        mission_type: &'static str,
        /// Where and how.
        detail: Difference,
    },
}

/// What the autopilot holds in one list after an upload, as far as we know.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Held {
    /// Its previous list: the upload was refused or never started.
    Previous,
    /// The new list, accepted, and verified by read-back unless verification was off.
    New {
        /// Items.
        items: usize,
        /// Read back and matched.
        verified: bool,
    },
    /// The new list was accepted, but its read-back failed or differs.
    NewUnconfirmed {
        /// Items.
        items: usize,
        /// What went wrong with the read-back.
        detail: String,
    },
    /// Unknown: part of the new list may have replaced the old.
    Unknown {
        /// Why.
        reason: String,
    },
}

impl Held {
    /// True unless the list is certainly the previous one.
    pub fn changed(&self) -> bool {
        !matches!(self, Held::Previous)
    }

    /// One word for JSON: `previous`, `new`, `new_unverified`, `new_unconfirmed`, `unknown`.
    pub fn word(&self) -> &'static str {
        match self {
            Held::Previous => "previous",
            Held::New { verified: true, .. } => "new",
            Held::New { verified: false, .. } => "new_unverified",
            Held::NewUnconfirmed { .. } => "new_unconfirmed",
            Held::Unknown { .. } => "unknown",
        }
    }
}

/// What the autopilot holds after an upload, list by list, in upload order.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct VehicleState(pub Vec<(MissionType, Held)>);

impl VehicleState {
    /// True when any list may differ from what the vehicle held before.
    pub fn changed(&self) -> bool {
        self.0.iter().any(|(_, h)| h.changed())
    }

    /// `{"fence": "new", "mission": "previous", "detail": {...}}` for JSON output.
    pub fn to_json(&self) -> serde_json::Value {
        let mut m = serde_json::Map::new();
        let mut detail = serde_json::Map::new();
        for (t, h) in &self.0 {
            m.insert(t.name().into(), h.word().into());
            match h {
                Held::NewUnconfirmed { detail: d, .. } | Held::Unknown { reason: d } => {
                    detail.insert(t.name().into(), d.clone().into());
                }
                _ => {}
            }
        }
        if !detail.is_empty() {
            m.insert("detail".into(), detail.into());
        }
        m.into()
    }
}

impl std::fmt::Display for VehicleState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let parts: Vec<String> = self
            .0
            .iter()
            .map(|(t, h)| {
                let n = t.name();
                match h {
                    Held::Previous => format!("its previous {n}"),
                    Held::New { items, verified: true } => format!("the new {n} ({items} items, verified)"),
                    Held::New { items, verified: false } => format!("the new {n} ({items} items, not verified)"),
                    Held::NewUnconfirmed { items, detail } => {
                        format!("the new {n} ({items} items, accepted), but {detail}")
                    }
                    Held::Unknown { reason } => format!("an unknown {n} ({reason})"),
                }
            })
            .collect();
        write!(f, "the autopilot holds {}", parts.join(", "))
    }
}

/// An upload that failed, with what the vehicle holds now.
#[derive(Debug, thiserror::Error)]
#[error("{cause}; {state}")]
pub struct UploadError {
    /// What failed (its message is part of this error's, so it is not a `source`).
    pub cause: OpsError,
    /// What the autopilot holds now.
    pub state: VehicleState,
}

/// What an upload did.
#[derive(Debug, Clone, PartialEq)]
pub struct UploadReport {
    /// Mission items sent (as sent, with their seq).
    pub items: Vec<MissionItem>,
    /// Fence items sent.
    pub fence_items: usize,
    /// Rally points sent.
    pub rally_items: usize,
    /// Every list was downloaded again and matched.
    pub verified: bool,
    /// What the autopilot holds now.
    pub state: VehicleState,
    /// What the operator should know (a final ACK lost and settled by read-back).
    pub notes: Vec<String>,
    /// Wall time of the whole operation.
    pub duration: Duration,
}

/// The lists of one upload. They go up fence first, then rally points,
/// then the mission, so that a failure never leaves a new mission on the
/// vehicle without its new fence.
#[derive(Debug, Clone, Copy, Default)]
pub struct Lists<'a> {
    /// The mission (not sent when empty and `fence` or `rally` is given).
    pub mission: &'a [MissionItem],
    /// The fence, if any.
    pub fence: Option<&'a [MissionItem]>,
    /// The rally points, if any.
    pub rally: Option<&'a [MissionItem]>,
}

impl<'a> Lists<'a> {
    /// Just a mission.
    pub fn mission(items: &'a [MissionItem]) -> Self {
        Lists { mission: items, fence: None, rally: None }
    }

    /// In upload order: fence, rally, mission.
    pub fn in_order(&self) -> Vec<(MissionType, &'a [MissionItem])> {
        let mut out = Vec::new();
        if let Some(f) = self.fence {
            out.push((MissionType::Fence, f));
        }
        if let Some(r) = self.rally {
            out.push((MissionType::Rally, r));
        }
        if !self.mission.is_empty() || out.is_empty() {
            out.push((MissionType::Mission, self.mission));
        }
        out
    }
}

/// Cancels transfers in flight: they end with OPERATION_CANCELLED.
#[derive(Debug, Clone)]
pub struct Cancel(tokio::sync::watch::Receiver<bool>);

/// The sending side of a [`Cancel`].
#[derive(Debug)]
pub struct CancelTrigger(tokio::sync::watch::Sender<bool>);

impl CancelTrigger {
    /// Cancels every transfer that watches this signal, now and later.
    pub fn cancel(&self) {
        let _ = self.0.send(true);
    }
}

impl Cancel {
    /// A signal and its trigger.
    pub fn new() -> (CancelTrigger, Cancel) {
        let (tx, rx) = tokio::sync::watch::channel(false);
        (CancelTrigger(tx), Cancel(rx))
    }

    /// A signal that never fires.
    pub fn never() -> Cancel {
        Cancel::new().1
    }

    /// Resolves once cancelled (never, if the trigger is gone uncancelled).
    pub async fn cancelled(&self) {
        let mut rx = self.0.clone();
        if rx.wait_for(|&c| c).await.is_err() {
            std::future::pending::<()>().await;
        }
    }
}

async fn run(
    link: &Link,
    ap: &Autopilot,
    op: Operation,
    t: MissionType,
    cfg: TransferConfig,
    cancel: &Cancel,
) -> Result<Outcome, OpsError> {
    let mut transfer = Transfer::new(op, t, link.me(), ap.endpoint, cfg);
    Ok(drive(link, &mut transfer, cancel.cancelled()).await?)
}

/// Downloads one list.
pub async fn download(
    link: &Link,
    ap: &Autopilot,
    t: MissionType,
    cfg: TransferConfig,
) -> Result<Vec<MissionItem>, OpsError> {
    match run(link, ap, Operation::Download, t, cfg, &Cancel::never()).await? {
        Outcome::Downloaded(items) => Ok(items),
        other => unreachable!("download finished with {other:?}"),
    }
}

/// Clears one list.
pub async fn clear(link: &Link, ap: &Autopilot, t: MissionType, cfg: TransferConfig) -> Result<(), OpsError> {
    run(link, ap, Operation::Clear, t, cfg, &Cancel::never()).await.map(|_| ())
}

/// Makes `seq` the current mission item.
pub async fn set_current(link: &Link, ap: &Autopilot, seq: u16, cfg: TransferConfig) -> Result<(), OpsError> {
    run(link, ap, Operation::SetCurrent(seq), MissionType::Mission, cfg, &Cancel::never()).await.map(|_| ())
}

/// GLOBAL_POSITION_INT (message 33) at 5 Hz: (message id, interval µs),
/// asked for because ArduPilot streams nothing on a link whose rates are 0.
pub const POSITION_STREAM: (u32, u32) = (33, 200_000);

/// Where the vehicle is now: the first GLOBAL_POSITION_INT with a fix from
/// the autopilot that arrives within `wait` of this call (so never one from
/// before it, nor from before a reconnect), after asking for the stream.
pub async fn vehicle_fix(link: &Link, ap: &Autopilot, wait: Duration) -> Option<crate::mission::VehicleFix> {
    let mut rx = link.subscribe();
    let (id, us) = POSITION_STREAM;
    let _ = link.request_interval(ap, id, us).await;
    super::conn::first_of(&mut rx, wait, |m| super::conn::fix_from(ap, m)).await
}

/// Compares what was sent with what came back, allowing exactly what the
/// autopilot's flavour legitimately changes ([`super::readback`]).
pub fn compare(sent: &[MissionItem], got: &[MissionItem], t: MissionType, flavour: Flavour) -> Result<(), OpsError> {
    readback::compare(sent, got, t, flavour).map_err(|detail| OpsError::Mismatch { mission_type: t.name(), detail })
}

/// What a failed transfer leaves in the list. PX4 stores a list only when
/// the whole upload succeeded; ArduPilot shortens its mission and rally
/// lists at MISSION_COUNT and writes items as they arrive (its fence is
/// written at the end). An upload whose every item went out but whose ACK
/// never came may have been stored.
fn held_after_failure(ap: &Autopilot, t: MissionType, transfer: &Transfer, n: usize, e: &DriveError) -> Held {
    let requested = transfer.items_requested();
    let refused = matches!(e, DriveError::Transfer(TransferError::Rejected { .. }));
    if matches!(e, DriveError::Transfer(TransferError::EarlyAccept { .. })) {
        return Held::Unknown {
            reason: format!(
                "it acknowledged the list as accepted after {requested} of {n} items: it may hold a part of it"
            ),
        };
    }
    if requested == n && n > 0 && !refused {
        return Held::Unknown { reason: "every item was sent but no final ACK came: it may hold the new list".into() };
    }
    let writes_as_it_goes = ap.flavour == Flavour::ArduPilot && t != MissionType::Fence;
    if writes_as_it_goes && requested > 0 {
        return Held::Unknown {
            reason: format!(
                "ArduPilot writes items as they arrive: {requested} of {n} new items may have replaced the old ones"
            ),
        };
    }
    Held::Previous
}

/// After an upload whose end is unknown (the final ACK lost, an early
/// ACCEPTED, a refusal midway on ArduPilot): the list as the autopilot now
/// holds it. `Ok` when it is exactly what was sent; otherwise what it holds.
async fn read_back_after_failure(
    link: &Link,
    ap: &Autopilot,
    items: &[MissionItem],
    t: MissionType,
    cfg: TransferConfig,
    held: &Held,
) -> Result<Held, Held> {
    let Held::Unknown { reason } = held else { return Err(held.clone()) };
    match download(link, ap, t, cfg).await {
        Err(e) => Err(Held::Unknown { reason: format!("{reason}; reading it back failed too ({e})") }),
        Ok(back) => match compare(items, &back, t, ap.flavour) {
            Ok(()) => Ok(Held::New { items: items.len(), verified: true }),
            Err(_) if back.is_empty() => {
                Err(Held::Unknown { reason: format!("{reason}; read back, it holds an empty {} list", t.name()) })
            }
            Err(d) => Err(Held::Unknown {
                reason: format!(
                    "{reason}; read back, it holds {} {} items that are not the new list ({d})",
                    back.len(),
                    t.name()
                ),
            }),
        },
    }
}

/// Uploads one list and, with `verify`, downloads it again and compares.
/// On failure the error comes with what the list now holds; on success,
/// with a note when the upload was settled by reading the list back.
pub async fn upload_list(
    link: &Link,
    ap: &Autopilot,
    items: &[MissionItem],
    t: MissionType,
    verify: bool,
    cfg: TransferConfig,
    cancel: &Cancel,
) -> Result<(Held, Option<String>), (OpsError, Held)> {
    check_items(items).map_err(|e| (e.into(), Held::Previous))?;
    let mut transfer = Transfer::new(Operation::Upload(items.to_vec()), t, link.me(), ap.endpoint, cfg);
    if let Err(e) = drive(link, &mut transfer, cancel.cancelled()).await {
        let held = held_after_failure(ap, t, &transfer, items.len(), &e);
        if matches!(e, DriveError::Transfer(TransferError::Cancelled)) || !matches!(held, Held::Unknown { .. }) {
            return Err((e.into(), held));
        }
        // Unknown: read the list back and say what it is.
        return match read_back_after_failure(link, ap, items, t, cfg, &held).await {
            Ok(verified) => {
                let note = format!(
                    "the {} upload ended without its final ACK ({e}), but the read-back matches every item sent: verified",
                    t.name()
                );
                warn!("{note}");
                Ok((verified, Some(note)))
            }
            Err(held) => Err((e.into(), held)),
        };
    }
    if !verify {
        return Ok((Held::New { items: items.len(), verified: false }, None));
    }
    // A frame of an earlier transfer (a radio's late copy of an item read
    // back before) can stand in for the item asked for, so a read-back that
    // differs is read once more. A stray item can only be one the autopilot
    // sent, of a list it held; a second read-back that matches every item
    // is as good as a first one.
    let unconfirmed = |e: OpsError| {
        let detail = match &e {
            OpsError::Mismatch { detail, .. } => format!("its read-back differs at {detail}"),
            other => format!("its read-back failed ({other})"),
        };
        Err((e, Held::NewUnconfirmed { items: items.len(), detail }))
    };
    let verified = Held::New { items: items.len(), verified: true };
    let first = match read_back(link, ap, items, t, cfg).await {
        Ok(()) => return Ok((verified, None)),
        Err(OpsError::Mismatch { detail, .. }) => detail,
        Err(e) => return unconfirmed(e),
    };
    if let Err(e) = read_back(link, ap, items, t, cfg).await {
        return unconfirmed(e);
    }
    let note =
        format!("the {} read-back differed at {first}, a second read-back matches every item sent: verified", t.name());
    warn!("{note}");
    Ok((verified, Some(note)))
}

/// Downloads one list and compares it with what was sent.
async fn read_back(
    link: &Link,
    ap: &Autopilot,
    items: &[MissionItem],
    t: MissionType,
    cfg: TransferConfig,
) -> Result<(), OpsError> {
    compare(items, &download(link, ap, t, cfg).await?, t, ap.flavour)
}

/// Uploads the lists (fence, rally points, mission, in that order), each
/// verified by read-back with `verify`. Every list is checked before the
/// first is sent; the first failure stops the rest, and the error says
/// what the vehicle now holds.
pub async fn upload(
    link: &Link,
    ap: &Autopilot,
    lists: Lists<'_>,
    verify: bool,
    cfg: TransferConfig,
    cancel: &Cancel,
) -> Result<UploadReport, UploadError> {
    let t0 = Instant::now();
    let order = lists.in_order();
    let mut state = VehicleState(order.iter().map(|&(t, _)| (t, Held::Previous)).collect());
    let mut notes = Vec::new();
    for &(t, items) in &order {
        check_items(items).map_err(|e| UploadError { cause: e.into(), state: state.clone() })?;
        if ap.mavlink1 && t != MissionType::Mission {
            return Err(UploadError { cause: OpsError::Unsupported(t.name()), state });
        }
    }
    for (k, &(t, items)) in order.iter().enumerate() {
        match upload_list(link, ap, items, t, verify, cfg, cancel).await {
            Ok((held, note)) => {
                state.0[k].1 = held;
                notes.extend(note);
            }
            Err((cause, held)) => {
                state.0[k].1 = held;
                return Err(UploadError { cause, state });
            }
        }
    }
    Ok(UploadReport {
        items: lists.mission.to_vec(),
        fence_items: lists.fence.map_or(0, <[_]>::len),
        rally_items: lists.rally.map_or(0, <[_]>::len),
        verified: verify,
        state,
        notes,
        duration: t0.elapsed(),
    })
}

// What kind of failure this is, for the exit code (`crate::error`).
impl crate::error::Kind for OpsError {
    fn kind(&self) -> crate::error::ErrorKind {
        match self {
            // Refused before anything was sent: the request does not suit the list or the vehicle.
            Self::Codec(_) | Self::Unsupported(_) => crate::error::ErrorKind::Input,
            _ => crate::error::ErrorKind::Link,
        }
    }
}

// What kind of failure this is, for the exit code (`crate::error`).
impl crate::error::Kind for UploadError {
    fn kind(&self) -> crate::error::ErrorKind {
        if self.state.changed() {
            crate::error::ErrorKind::VehicleChanged
        } else {
            crate::error::Kind::kind(&self.cause)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::transfer::{Endpoint, Envelope, Incoming, MissionResult};
    use crate::mission::{CMD_FENCE_POLYGON_INCLUSION, CMD_NAV_WAYPOINT};

    const ME: Endpoint = Endpoint { system: 245, component: 191 };
    const AP: Endpoint = Endpoint { system: 1, component: 1 };

    /// An upload of 5 items of type `t` in which the autopilot requested the first `requested`.
    fn upload_after(t: MissionType, requested: u16) -> Transfer {
        let cmd = if t == MissionType::Fence { CMD_FENCE_POLYGON_INCLUSION } else { CMD_NAV_WAYPOINT };
        let items: Vec<MissionItem> = (0..5).map(|_| MissionItem::at(cmd, 6, 47.0, 8.0, 30.0, t)).collect();
        let mut tr = Transfer::new(Operation::Upload(items), t, ME, AP, TransferConfig::default());
        tr.start();
        for seq in 0..requested {
            let msg = Incoming::Request { seq, mission_type: t.wire(), legacy: false };
            tr.on_message(&Envelope { from: AP, to: Some(ME), msg });
        }
        tr
    }

    fn autopilot(flavour: Flavour) -> Autopilot {
        Autopilot { endpoint: AP, flavour, mavlink1: false }
    }

    #[test]
    fn what_a_failed_transfer_leaves_depends_on_how_far_it_went_and_on_the_autopilot() {
        let timeout: DriveError =
            TransferError::Timeout { stage: "upload".into(), attempts: 6, timeout_ms: 1500 }.into();
        let refused: DriveError = TransferError::Rejected { stage: "upload".into(), result: MissionResult(4) }.into();
        let (ap, px4) = (autopilot(Flavour::ArduPilot), autopilot(Flavour::Px4));
        let m = MissionType::Mission;
        let held = |a: &Autopilot, t: MissionType, requested: u16, e: &DriveError| {
            held_after_failure(a, t, &upload_after(t, requested), 5, e)
        };
        assert_eq!(held(&px4, m, 0, &timeout), Held::Previous, "nothing requested");
        assert_eq!(held(&ap, m, 0, &refused), Held::Previous, "refused at the count");
        assert_eq!(held(&px4, m, 2, &timeout), Held::Previous, "PX4 stores a list only when it is complete");
        assert!(matches!(held(&ap, m, 2, &timeout), Held::Unknown { .. }), "ArduPilot writes as items arrive");
        assert!(matches!(held(&ap, MissionType::Rally, 2, &timeout), Held::Unknown { .. }));
        assert_eq!(
            held(&ap, MissionType::Fence, 2, &timeout),
            Held::Previous,
            "ArduPilot's fence is written at the end"
        );
        assert!(matches!(held(&px4, m, 5, &timeout), Held::Unknown { .. }), "every item sent, the ACK lost");
        assert_eq!(held(&px4, m, 5, &refused), Held::Previous, "refused at the end");
    }

    #[test]
    fn the_vehicle_state_is_said_in_words_and_in_json() {
        let state = VehicleState(vec![
            (MissionType::Fence, Held::New { items: 37, verified: true }),
            (MissionType::Mission, Held::NewUnconfirmed { items: 7, detail: "its read-back differs at item 3".into() }),
        ]);
        assert!(state.changed());
        assert_eq!(
            state.to_string(),
            "the autopilot holds the new fence (37 items, verified), the new mission (7 items, accepted), but its read-back differs at item 3"
        );
        assert_eq!(
            state.to_json(),
            serde_json::json!({"fence": "new", "mission": "new_unconfirmed", "detail": {"mission": "its read-back differs at item 3"}})
        );
        let untouched = VehicleState(vec![(MissionType::Mission, Held::Previous)]);
        assert!(!untouched.changed());
        assert_eq!(untouched.to_string(), "the autopilot holds its previous mission");
    }

    #[test]
    fn lists_go_up_fence_rally_mission() {
        let m = [MissionItem::at(CMD_NAV_WAYPOINT, 6, 47.0, 8.0, 30.0, MissionType::Mission)];
        let f = [MissionItem::at(CMD_FENCE_POLYGON_INCLUSION, 0, 47.0, 8.0, 0.0, MissionType::Fence)];
        let r = [MissionItem::at(5100, 0, 47.0, 8.0, 40.0, MissionType::Rally)];
        let order: Vec<MissionType> =
            Lists { mission: &m, fence: Some(&f), rally: Some(&r) }.in_order().iter().map(|l| l.0).collect();
        assert_eq!(order, vec![MissionType::Fence, MissionType::Rally, MissionType::Mission]);
        let order: Vec<MissionType> =
            Lists { mission: &[], fence: Some(&f), rally: None }.in_order().iter().map(|l| l.0).collect();
        assert_eq!(order, vec![MissionType::Fence], "a fence alone");
    }
}
