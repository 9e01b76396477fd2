//! Raw MAVLink frames as bytes: where one ends, whether its checksum holds,
//! and its parts. Shared by the `.tlog` reader, replay and the `udpin`
//! relay, which all see frames before rust-mavlink does.

use mavlink::dialects::ardupilotmega::{MavAutopilot, MavMessage, MavType};
use mavlink::{MavlinkVersion, Message};

/// The length of the frame starting at `buf[0]`, if it starts a MAVLink frame.
pub fn frame_len(buf: &[u8]) -> Option<usize> {
    match buf.first()? {
        0xFE => Some(6 + *buf.get(1)? as usize + 2),
        0xFD => {
            let payload = *buf.get(1)? as usize;
            let incompat = *buf.get(2)?;
            Some(10 + payload + 2 + if incompat & 0x01 != 0 { 13 } else { 0 })
        }
        _ => None,
    }
}

/// MAVLink's X.25 checksum (CRC-16/MCRF4XX) of `bytes` and the message's CRC_EXTRA.
fn checksum(bytes: &[u8], extra: u8) -> u16 {
    let mut crc: u16 = 0xFFFF;
    for &b in bytes.iter().chain(std::iter::once(&extra)) {
        let mut t = b ^ (crc as u8);
        t ^= t << 4;
        crc = (crc >> 8) ^ ((t as u16) << 8) ^ ((t as u16) << 3) ^ ((t as u16) >> 4);
    }
    crc
}

/// One frame whose checksum holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame<'a> {
    /// MAVLink 1 or 2.
    pub version: MavlinkVersion,
    /// Sender's system id.
    pub system: u8,
    /// Sender's component id.
    pub component: u8,
    /// Message id.
    pub id: u32,
    /// The payload as sent (MAVLink 2 trims trailing zeros).
    pub payload: &'a [u8],
}

impl Frame<'_> {
    /// The message, when this dialect knows it.
    pub fn message(&self) -> Option<MavMessage> {
        MavMessage::parse(self.version, self.id, self.payload).ok()
    }
}

/// Splits a raw frame into its parts, or `None` when it is not a whole
/// frame or its checksum is wrong (the signature, if any, is not checked).
pub fn split(frame: &[u8]) -> Option<Frame<'_>> {
    let (version, header, system, component, id) = match frame.first()? {
        0xFE => (MavlinkVersion::V1, 6, *frame.get(3)?, *frame.get(4)?, *frame.get(5)? as u32),
        0xFD => {
            let id = u32::from_le_bytes([*frame.get(7)?, *frame.get(8)?, *frame.get(9)?, 0]);
            (MavlinkVersion::V2, 10, *frame.get(5)?, *frame.get(6)?, id)
        }
        _ => return None,
    };
    let n = *frame.get(1)? as usize;
    let crc = u16::from_le_bytes([*frame.get(header + n)?, *frame.get(header + n + 1)?]);
    if checksum(frame.get(1..header + n)?, MavMessage::extra_crc(id)) != crc {
        return None;
    }
    Some(Frame { version, system, component, id, payload: frame.get(header..header + n)? })
}

/// The whole frames of a datagram, in order; bytes that start no frame are skipped.
pub fn frames_in(mut datagram: &[u8]) -> impl Iterator<Item = Frame<'_>> {
    std::iter::from_fn(move || loop {
        let n = match frame_len(datagram) {
            Some(n) if n <= datagram.len() => n,
            Some(_) => return None,
            None if datagram.is_empty() => return None,
            None => {
                datagram = &datagram[1..];
                continue;
            }
        };
        let (head, rest) = datagram.split_at(n);
        datagram = rest;
        if let Some(f) = split(head) {
            return Some(f);
        }
    })
}

/// Whether `frame` is an autopilot's heartbeat, as discovery takes one: not
/// a ground station's, not a component's without an autopilot.
pub fn is_autopilot_heartbeat(frame: &Frame) -> bool {
    matches!(frame.message(), Some(MavMessage::HEARTBEAT(hb))
        if hb.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID && hb.mavtype != MavType::MAV_TYPE_GCS)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn heartbeat(system: u8, autopilot: MavAutopilot) -> Vec<u8> {
        let msg = MavMessage::HEARTBEAT(mavlink::dialects::ardupilotmega::HEARTBEAT_DATA {
            autopilot,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            ..Default::default()
        });
        let header = mavlink::MavHeader { system_id: system as u32, component_id: 1, sequence: 7 };
        let mut out = Vec::new();
        mavlink::write_v2_msg(&mut out, header, &msg).unwrap();
        out
    }

    #[test]
    fn frames_of_a_datagram_are_found_past_noise_and_a_bad_checksum_is_not_one() {
        let hb = heartbeat(3, MavAutopilot::MAV_AUTOPILOT_PX4);
        let mut bad = hb.clone();
        *bad.last_mut().unwrap() ^= 0xFF;
        let datagram = [&[0x00, 0x42][..], &bad, &hb, &hb[..5]].concat();
        let found: Vec<_> = frames_in(&datagram).collect();
        assert_eq!(found.len(), 1);
        assert_eq!(found[0].system, 3);
        assert!(is_autopilot_heartbeat(&found[0]));
        let gcs = heartbeat(4, MavAutopilot::MAV_AUTOPILOT_INVALID);
        assert!(!is_autopilot_heartbeat(&split(&gcs).unwrap()));
    }
}
