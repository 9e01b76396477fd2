//! Mission operations on an autopilot: upload with read-back
//! verification, download, clear and set-current, for mission, fence and
//! rally lists.

use super::codec::{check_items, CodecError};
use super::conn::{Autopilot, Link};
use super::driver::{drive, DriveError};
use super::transfer::{Operation, Outcome, Transfer, TransferConfig};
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
        detail: String,
    },
}

/// What an upload did.
#[derive(Debug, Clone, PartialEq)]
pub struct UploadReport {
    /// Mission items sent (as sent, with their seq).
    pub items: Vec<MissionItem>,
    /// Fence items sent.
    pub fence_items: usize,
    /// Both lists were downloaded again and matched.
    pub verified: bool,
    /// Wall time of the whole operation.
    pub duration: Duration,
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
    let transfer = Transfer::new(op, t, link.me(), ap.endpoint, cfg);
    Ok(drive(link, transfer, cancel.cancelled()).await?)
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

/// Compares what was sent with what came back. ArduPilot rewrites its
/// home item (seq 0) with the real home, so it is not compared there.
pub fn compare(sent: &[MissionItem], got: &[MissionItem], t: MissionType, flavour: Flavour) -> Result<(), OpsError> {
    let name = t.name();
    if sent.len() != got.len() {
        return Err(OpsError::Mismatch {
            mission_type: name,
            detail: format!("sent {} items, read back {}", sent.len(), got.len()),
        });
    }
    let skip_home = flavour == Flavour::ArduPilot && t == MissionType::Mission;
    for (a, b) in sent.iter().zip(got) {
        if skip_home && a.seq == 0 {
            continue;
        }
        if !a.same_as(b) {
            return Err(OpsError::Mismatch {
                mission_type: name,
                detail: format!("item {}: sent {a:?}, read back {b:?}", a.seq),
            });
        }
    }
    Ok(())
}

/// Uploads one list and, with `verify`, downloads it again and compares.
pub async fn upload_list(
    link: &Link,
    ap: &Autopilot,
    items: &[MissionItem],
    t: MissionType,
    verify: bool,
    cfg: TransferConfig,
    cancel: &Cancel,
) -> Result<(), OpsError> {
    check_items(items)?;
    run(link, ap, Operation::Upload(items.to_vec()), t, cfg, cancel).await?;
    if verify {
        let back = download(link, ap, t, cfg).await?;
        compare(items, &back, t, ap.flavour)?;
    }
    Ok(())
}

/// Uploads the mission (and the fence), each verified by read-back.
pub async fn upload(
    link: &Link,
    ap: &Autopilot,
    mission: &[MissionItem],
    fence: Option<&[MissionItem]>,
    verify: bool,
    cfg: TransferConfig,
    cancel: &Cancel,
) -> Result<UploadReport, OpsError> {
    let t0 = Instant::now();
    check_items(mission)?;
    if let Some(f) = fence {
        check_items(f)?;
    }
    upload_list(link, ap, mission, MissionType::Mission, verify, cfg, cancel).await?;
    if let Some(f) = fence {
        upload_list(link, ap, f, MissionType::Fence, verify, cfg, cancel).await?;
    }
    Ok(UploadReport {
        items: mission.to_vec(),
        fence_items: fence.map_or(0, <[_]>::len),
        verified: verify,
        duration: t0.elapsed(),
    })
}
