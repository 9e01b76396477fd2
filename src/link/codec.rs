//! Conversions between MAVLink messages (rust-mavlink's `ardupilotmega`
//! dialect, a superset of `common`) and the state machine's plain types.

// The legacy MISSION_REQUEST and MISSION_SET_CURRENT are deprecated in the
// MAVLink definitions but still spoken by ArduPilot and older autopilots.
#![allow(deprecated)]

use super::transfer::{Endpoint, Envelope, Incoming, Outgoing};
use crate::mission::{MissionItem, MissionType};
use mavlink::dialects::ardupilotmega::{
    MavCmd, MavFrame, MavMessage, MavMissionResult, MavMissionType, GLOBAL_POSITION_INT_DATA, MISSION_ACK_DATA,
    MISSION_CLEAR_ALL_DATA, MISSION_COUNT_DATA, MISSION_ITEM_DATA, MISSION_ITEM_INT_DATA, MISSION_REQUEST_INT_DATA,
    MISSION_REQUEST_LIST_DATA, MISSION_SET_CURRENT_DATA,
};
use num_traits::{FromPrimitive, ToPrimitive};

/// Why an item cannot be put on the wire.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CodecError {
    /// The command number is not in the MAVLink dialect.
    #[error("mission item {seq}: command {command} is not a MAVLink command this link knows")]
    UnknownCommand {
        /// Item.
        seq: u16,
        /// MAV_CMD.
        command: u16,
    },
    /// The frame number is not a MAV_FRAME.
    #[error("mission item {seq}: frame {frame} is not a MAV_FRAME")]
    UnknownFrame {
        /// Item.
        seq: u16,
        /// MAV_FRAME.
        frame: u8,
    },
}

fn mission_type(t: MissionType) -> MavMissionType {
    match t {
        MissionType::Mission => MavMissionType::MAV_MISSION_TYPE_MISSION,
        MissionType::Fence => MavMissionType::MAV_MISSION_TYPE_FENCE,
        MissionType::Rally => MavMissionType::MAV_MISSION_TYPE_RALLY,
    }
}

fn wire_type(t: MavMissionType) -> u8 {
    t.to_u8().unwrap_or(255)
}

/// The vehicle's position from GLOBAL_POSITION_INT, unless the autopilot
/// has no fix yet (it then reports 0°, 0°, as ArduPilot does in the first
/// seconds after boot).
pub fn position_fix(p: &GLOBAL_POSITION_INT_DATA) -> Option<crate::grid::LatLon> {
    (p.lat != 0 || p.lon != 0).then(|| crate::grid::LatLon { lat: p.lat as f64 / 1e7, lon: p.lon as f64 / 1e7 })
}

/// Where the vehicle is, from one GLOBAL_POSITION_INT: its position (none
/// without a fix), ground velocity, whether it flies (more than a metre
/// above home) and home's altitude above mean sea level.
pub fn vehicle_fix(p: &GLOBAL_POSITION_INT_DATA) -> Option<crate::mission::VehicleFix> {
    let position = position_fix(p)?;
    Some(crate::mission::VehicleFix {
        position,
        velocity_ne: (p.vx as f64 / 100.0, p.vy as f64 / 100.0),
        in_air: p.relative_alt > 1000,
        home_amsl_m: Some((p.alt as f64 - p.relative_alt as f64) / 1000.0),
        stopped_at: None,
    })
}

/// Checks that every item can be encoded (command and frame known).
pub fn check_items(items: &[MissionItem]) -> Result<(), CodecError> {
    for it in items {
        if MavCmd::from_u16(it.command).is_none() {
            return Err(CodecError::UnknownCommand { seq: it.seq, command: it.command });
        }
        if MavFrame::from_u8(it.frame).is_none() {
            return Err(CodecError::UnknownFrame { seq: it.seq, frame: it.frame });
        }
    }
    Ok(())
}

/// MISSION_ITEM_INT for `target` (items are checked beforehand).
pub fn item_message(it: &MissionItem, target: Endpoint) -> MavMessage {
    MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
        param1: it.params[0],
        param2: it.params[1],
        param3: it.params[2],
        param4: it.params[3],
        x: it.x,
        y: it.y,
        z: it.z,
        seq: it.seq,
        command: MavCmd::from_u16(it.command).unwrap_or(MavCmd::MAV_CMD_NAV_WAYPOINT),
        target_system: target.system,
        target_component: target.component,
        frame: MavFrame::from_u8(it.frame).unwrap_or(MavFrame::MAV_FRAME_GLOBAL),
        current: it.current,
        autocontinue: it.autocontinue,
        mission_type: mission_type(it.mission_type),
    })
}

/// Encodes a state-machine message for `target` and mission type `t`.
pub fn encode(out: &Outgoing, target: Endpoint, t: MissionType) -> MavMessage {
    let (ts, tc, mt) = (target.system, target.component, mission_type(t));
    match out {
        Outgoing::Count(count) => MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: *count,
            target_system: ts,
            target_component: tc,
            mission_type: mt,
            opaque_id: 0,
        }),
        Outgoing::Item(it) => item_message(it, target),
        Outgoing::RequestList => MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
            target_system: ts,
            target_component: tc,
            mission_type: mt,
        }),
        Outgoing::RequestInt(seq) => MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq: *seq,
            target_system: ts,
            target_component: tc,
            mission_type: mt,
        }),
        Outgoing::Ack(result) => MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: ts,
            target_component: tc,
            mavtype: MavMissionResult::from_u8(*result).unwrap_or(MavMissionResult::MAV_MISSION_ERROR),
            mission_type: mt,
            opaque_id: 0,
        }),
        Outgoing::ClearAll => MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
            target_system: ts,
            target_component: tc,
            mission_type: mt,
        }),
        Outgoing::SetCurrent(seq) => MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA {
            seq: *seq,
            target_system: ts,
            target_component: tc,
        }),
    }
}

/// Our item from MISSION_ITEM_INT (None for an unknown mission type).
pub fn item_from(d: &MISSION_ITEM_INT_DATA) -> Option<MissionItem> {
    Some(MissionItem {
        seq: d.seq,
        frame: d.frame.to_u8()?,
        command: d.command.to_u16()?,
        current: d.current,
        autocontinue: d.autocontinue,
        params: [d.param1, d.param2, d.param3, d.param4],
        x: d.x,
        y: d.y,
        z: d.z,
        mission_type: MissionType::from_wire(wire_type(d.mission_type))?,
    })
}

/// A legacy MISSION_ITEM (float latitude and longitude in degrees, as
/// MAVProxy and Mission Planner send to ArduPilot) as a mission item.
pub fn legacy_item_from(d: &MISSION_ITEM_DATA) -> Option<MissionItem> {
    let deg = |v: f32| (v as f64 * 1e7).round();
    let (x, y) = (deg(d.x), deg(d.y));
    if !(x.abs() <= i32::MAX as f64 && y.abs() <= i32::MAX as f64) {
        return None;
    }
    item_from(&MISSION_ITEM_INT_DATA {
        param1: d.param1,
        param2: d.param2,
        param3: d.param3,
        param4: d.param4,
        x: x as i32,
        y: y as i32,
        z: d.z,
        seq: d.seq,
        command: d.command,
        target_system: d.target_system,
        target_component: d.target_component,
        frame: d.frame,
        current: d.current,
        autocontinue: d.autocontinue,
        mission_type: d.mission_type,
    })
}

/// Decodes a mission-protocol message; anything else is `None`.
pub fn decode(system: u8, component: u8, msg: &MavMessage) -> Option<Envelope> {
    let from = Endpoint { system, component };
    let to = |s: u8, c: u8| Some(Endpoint { system: s, component: c });
    let (to, msg) = match msg {
        MavMessage::MISSION_REQUEST_INT(d) => (
            to(d.target_system, d.target_component),
            Incoming::Request { seq: d.seq, mission_type: wire_type(d.mission_type), legacy: false },
        ),
        MavMessage::MISSION_REQUEST(d) => (
            to(d.target_system, d.target_component),
            Incoming::Request { seq: d.seq, mission_type: wire_type(d.mission_type), legacy: true },
        ),
        MavMessage::MISSION_COUNT(d) => (
            to(d.target_system, d.target_component),
            Incoming::Count { count: d.count, mission_type: wire_type(d.mission_type) },
        ),
        MavMessage::MISSION_ITEM_INT(d) => (to(d.target_system, d.target_component), Incoming::Item(item_from(d)?)),
        MavMessage::MISSION_ACK(d) => (
            to(d.target_system, d.target_component),
            Incoming::Ack { result: d.mavtype.to_u8().unwrap_or(1), mission_type: wire_type(d.mission_type) },
        ),
        MavMessage::MISSION_CURRENT(d) => (None, Incoming::Current { seq: d.seq }),
        _ => return None,
    };
    Some(Envelope { from, to, msg })
}

// What kind of failure this is, for the exit code (`crate::error`).
crate::error::always_kind!(Input: CodecError);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::{CMD_NAV_TAKEOFF, FRAME_GLOBAL_RELATIVE_ALT_INT};

    #[test]
    fn items_survive_encoding_and_decoding() {
        let mut it = MissionItem::at(
            CMD_NAV_TAKEOFF,
            FRAME_GLOBAL_RELATIVE_ALT_INT,
            47.1234567,
            8.7654321,
            30.0,
            MissionType::Fence,
        );
        it.seq = 7;
        it.params = [1.0, 2.0, f32::NAN, 4.0];
        let msg = item_message(&it, Endpoint { system: 1, component: 1 });
        let env = decode(1, 1, &msg).unwrap();
        match env.msg {
            Incoming::Item(back) => assert!(back.same_as(&it), "{back:?}"),
            other => panic!("{other:?}"),
        }
        assert!(check_items(&[MissionItem { command: 65000, ..it }]).is_err());
    }
}
