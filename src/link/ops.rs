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

/// Why an operation failed.
#[derive(Debug, thiserror::Error)]
pub enum OpsError {
    /// An item cannot be sent.
    #[error(transparent)]
    Codec(#[from] CodecError),
    /// The link or the transfer failed.
    #[error(transparent)]
    Drive(#[from] DriveError),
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

/// Uploads one list and, with `verify`, downloads it again and compares.
/// On failure the error comes with what the list now holds.
pub async fn upload_list(
    link: &Link,
    ap: &Autopilot,
    items: &[MissionItem],
    t: MissionType,
    verify: bool,
    cfg: TransferConfig,
    cancel: &Cancel,
) -> Result<Held, (OpsError, Held)> {
    check_items(items).map_err(|e| (e.into(), Held::Previous))?;
    let mut transfer = Transfer::new(Operation::Upload(items.to_vec()), t, link.me(), ap.endpoint, cfg);
    if let Err(e) = drive(link, &mut transfer, cancel.cancelled()).await {
        let held = held_after_failure(ap, t, &transfer, items.len(), &e);
        return Err((e.into(), held));
    }
    if !verify {
        return Ok(Held::New { items: items.len(), verified: false });
    }
    let back = match download(link, ap, t, cfg).await {
        Ok(b) => b,
        Err(e) => {
            let detail = format!("its read-back failed ({e})");
            return Err((e, Held::NewUnconfirmed { items: items.len(), detail }));
        }
    };
    match compare(items, &back, t, ap.flavour) {
        Ok(()) => Ok(Held::New { items: items.len(), verified: true }),
        Err(e) => {
            let detail = match &e {
                OpsError::Mismatch { detail, .. } => format!("its read-back differs at {detail}"),
                other => other.to_string(),
            };
            Err((e, Held::NewUnconfirmed { items: items.len(), detail }))
        }
    }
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
    for (_, items) in &order {
        check_items(items).map_err(|e| UploadError { cause: e.into(), state: state.clone() })?;
    }
    for (k, &(t, items)) in order.iter().enumerate() {
        match upload_list(link, ap, items, t, verify, cfg, cancel).await {
            Ok(held) => state.0[k].1 = held,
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
        duration: t0.elapsed(),
    })
}
