//! The MAVLink side: the pure mission-transfer state machine
//! ([`transfer`]), conversions to and from rust-mavlink messages
//! ([`codec`]), connections ([`conn`]), the async driver that runs a
//! transfer over a connection ([`driver`]) and the mission operations
//! built on them ([`ops`]), flight modes for replacing a mission in the air
//! ([`modes`]), what each autopilot may change in a
//! read-back ([`readback`]), and the `.tlog` recordings of a link's traffic
//! ([`tlog`]) and raw frames as bytes ([`frame`]).

pub mod codec;
pub mod conn;
pub mod driver;
pub mod frame;
pub mod modes;
pub mod ops;
pub mod readback;
mod relay;
pub mod tlog;
pub mod transfer;

pub use conn::{Autopilot, Link, LinkConfig, LinkError, Peer, SigningKey};
pub use ops::{Held, Lists, OpsError, UploadError, UploadReport, VehicleState};
pub use transfer::{Endpoint, TransferConfig};

#[cfg(test)]
mod transfer_tests;
