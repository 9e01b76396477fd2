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

async fn run(
    link: &Link,
    ap: &Autopilot,
    op: Operation,
    t: MissionType,
    cfg: TransferConfig,
) -> Result<Outcome, OpsError> {
    let transfer = Transfer::new(op, t, link.me(), ap.endpoint, cfg);
    Ok(drive(link, transfer, std::future::pending()).await?)
}

/// Downloads one list.
pub async fn download(
    link: &Link,
    ap: &Autopilot,
    t: MissionType,
    cfg: TransferConfig,
) -> Result<Vec<MissionItem>, OpsError> {
    match run(link, ap, Operation::Download, t, cfg).await? {
        Outcome::Downloaded(items) => Ok(items),
        other => unreachable!("download finished with {other:?}"),
    }
}

/// Clears one list.
pub async fn clear(link: &Link, ap: &Autopilot, t: MissionType, cfg: TransferConfig) -> Result<(), OpsError> {
    run(link, ap, Operation::Clear, t, cfg).await.map(|_| ())
}

/// Makes `seq` the current mission item.
pub async fn set_current(link: &Link, ap: &Autopilot, seq: u16, cfg: TransferConfig) -> Result<(), OpsError> {
    run(link, ap, Operation::SetCurrent(seq), MissionType::Mission, cfg).await.map(|_| ())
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

/// Uploads the mission (and the fence), then downloads each and compares.
pub async fn upload(
    link: &Link,
    ap: &Autopilot,
    mission: &[MissionItem],
    fence: Option<&[MissionItem]>,
    verify: bool,
    cfg: TransferConfig,
) -> Result<UploadReport, OpsError> {
    let t0 = Instant::now();
    check_items(mission)?;
    if let Some(f) = fence {
        check_items(f)?;
    }
    let lists: Vec<(MissionType, &[MissionItem])> =
        std::iter::once((MissionType::Mission, mission)).chain(fence.map(|f| (MissionType::Fence, f))).collect();
    for &(t, items) in &lists {
        run(link, ap, Operation::Upload(items.to_vec()), t, cfg).await?;
        if verify {
            let back = download(link, ap, t, cfg).await?;
            compare(items, &back, t, ap.flavour)?;
        }
    }
    Ok(UploadReport {
        items: mission.to_vec(),
        fence_items: fence.map_or(0, <[_]>::len),
        verified: verify,
        duration: t0.elapsed(),
    })
}
