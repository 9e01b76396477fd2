//! The thin async driver: runs a [`Transfer`] over a [`Link`], turning
//! received messages, the timer and cancellation into events, and the
//! machine's actions into messages and timers.

use super::codec::{decode, encode};
use super::conn::{Link, LinkError};
use super::transfer::{Action, Outcome, Transfer, TransferError};
use std::future::Future;
use tokio::sync::broadcast::error::RecvError;
use tokio::time::{sleep_until, Instant};

/// Why a transfer over a link failed.
#[derive(Debug, thiserror::Error)]
pub enum DriveError {
    /// The link failed.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// The transfer failed.
    #[error(transparent)]
    Transfer(#[from] TransferError),
}

/// Runs `transfer` to its end; `cancel` resolving cancels it.
pub async fn drive(
    link: &Link,
    transfer: &mut Transfer,
    cancel: impl Future<Output = ()>,
) -> Result<Outcome, DriveError> {
    let mut rx = link.subscribe();
    let (target, mission_type) = (transfer.target(), transfer.mission_type());
    let mut deadline = Instant::now();
    let mut actions = transfer.start();
    tokio::pin!(cancel);
    let mut cancelled = false;
    loop {
        for a in actions.drain(..) {
            match a {
                Action::Send(out) => {
                    tracing::debug!(?out, "mission protocol: sent");
                    link.send(&encode(&out, target, mission_type)).await?
                }
                Action::StartTimer(d) => deadline = Instant::now() + d,
                Action::Finished(r) => return r.map_err(DriveError::from),
            }
        }
        tokio::select! {
            r = rx.recv() => match r {
                Ok(m) => {
                    if let Some(env) = decode(m.system, m.component, &m.msg) {
                        tracing::debug!(msg = ?env.msg, "mission protocol: received");
                        actions = transfer.on_message(&env);
                    }
                }
                Err(RecvError::Lagged(n)) => {
                    tracing::warn!(missed = n, "the transfer fell behind the link and missed messages; retries cover it");
                }
                Err(RecvError::Closed) => return Err(LinkError::Closed.into()),
            },
            _ = sleep_until(deadline) => {
                tracing::debug!("mission protocol: timeout");
                actions = transfer.on_timeout();
            }
            _ = &mut cancel, if !cancelled => {
                cancelled = true;
                actions = transfer.cancel();
            }
        }
    }
}
