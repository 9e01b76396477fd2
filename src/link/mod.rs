//! The MAVLink side: the mission-transfer state machine ([`transfer`]),
//! and the connection and async driver that run it over real links.

pub mod transfer;

#[cfg(test)]
mod transfer_tests;
