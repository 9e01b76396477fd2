//! The MAVLink side: the pure mission-transfer state machine
//! ([`transfer`]), conversions to and from rust-mavlink messages
//! ([`codec`]), connections ([`conn`]), the async driver that runs a
//! transfer over a connection ([`driver`]) and the mission operations
//! built on them ([`ops`]).

pub mod codec;
pub mod conn;
pub mod driver;
pub mod ops;
pub mod transfer;

pub use conn::{Autopilot, Link, LinkConfig, LinkError, SigningKey};
pub use ops::{OpsError, UploadReport};
pub use transfer::{Endpoint, TransferConfig};

#[cfg(test)]
mod transfer_tests;
