//! Read-back verification: what an autopilot may legitimately change in a
//! list it stored, per autopilot flavour, and the comparison that accepts
//! exactly those changes and nothing more.
//!
//! Every entry was found by uploading to the real SITL builds (ArduCopter
//! at ArduPilot master `90700977c553`, PX4 release/1.18 `83c4f4e58055`)
//! and reading back every command and frame riskplan sends, fences and
//! rally points included (see the README's "Tested autopilots"). What is
//! never allowed to differ: the number and order of items, the commands,
//! the positions as the wire's integers, the altitudes, and every
//! parameter the table does not name. The `current` flag is not compared
//! (it says which item is active, not what the item is).

use crate::mission::{Flavour, MissionItem, MissionType};

/// One change an autopilot makes to what it stores.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Allowed {
    /// The item comes back in another frame with the same meaning (a
    /// frame's INT and non-INT twins; a fence vertex's altitude frame,
    /// which fences do not use).
    Frame {
        /// The list.
        mission_type: MissionType,
        /// The frame sent.
        sent: u8,
        /// The frame read back.
        back: u8,
    },
    /// The autopilot does not store `autocontinue` for this list (reads back 0).
    NoAutocontinue {
        /// The list.
        mission_type: MissionType,
    },
    /// A parameter left at `sent` comes back filled in as `back`.
    ParamFilled {
        /// The command.
        command: u16,
        /// Which parameter, 1 to 4.
        param: usize,
        /// The value sent.
        sent: f32,
        /// The value read back.
        back: f32,
    },
    /// A parameter the autopilot does not store: it reads back as 0.
    ParamNotStored {
        /// The command.
        command: u16,
        /// Which parameter, 1 to 4.
        param: usize,
    },
    /// A parameter sent as NaN ("unset", as QGroundControl writes `null`) is stored as 0.
    NanAsZero,
    /// Mission item 0 is the home position, which the autopilot rewrites
    /// with its own (position and altitude); its command stays `NAV_WAYPOINT`.
    HomeRewritten,
}

use Allowed::*;
use MissionType::{Fence, Mission, Rally};

/// ArduPilot (ArduCopter SITL): mission and rally items read back in the
/// non-INT twin of their frame (GLOBAL_RELATIVE_ALT_INT 6 -> 3,
/// GLOBAL_INT 5 -> 0) and MAV_FRAME_MISSION (2) as GLOBAL (0); fence
/// vertices always as GLOBAL (0); fence and rally items with autocontinue
/// 0; `NAV_LAND` param4 0 -> 1 and `NAV_LOITER_TIME` param3 0 -> 1; NaN
/// parameters (a plan file's `null`) as 0; `NAV_WAYPOINT`'s acceptance
/// radius (param2) not stored (Copter uses `WPNAV_RADIUS`); home at
/// mission seq 0.
pub const ARDUPILOT: &[Allowed] = &[
    Frame { mission_type: Mission, sent: 6, back: 3 },
    Frame { mission_type: Mission, sent: 5, back: 0 },
    Frame { mission_type: Mission, sent: 2, back: 0 },
    Frame { mission_type: Rally, sent: 6, back: 3 },
    Frame { mission_type: Rally, sent: 5, back: 0 },
    Frame { mission_type: Fence, sent: 3, back: 0 },
    Frame { mission_type: Fence, sent: 5, back: 0 },
    Frame { mission_type: Fence, sent: 6, back: 0 },
    NoAutocontinue { mission_type: Fence },
    NoAutocontinue { mission_type: Rally },
    ParamFilled { command: 21, param: 4, sent: 0.0, back: 1.0 },
    ParamFilled { command: 19, param: 3, sent: 0.0, back: 1.0 },
    ParamNotStored { command: 16, param: 2 },
    NanAsZero,
    HomeRewritten,
];

/// PX4 (SIH SITL): mission and rally items read back in the INT twin of
/// their frame (GLOBAL_RELATIVE_ALT 3 -> 6, GLOBAL 0 -> 5); fence
/// vertices always as GLOBAL_INT (5) with autocontinue 0.
pub const PX4: &[Allowed] = &[
    Frame { mission_type: Mission, sent: 3, back: 6 },
    Frame { mission_type: Mission, sent: 0, back: 5 },
    Frame { mission_type: Rally, sent: 3, back: 6 },
    Frame { mission_type: Rally, sent: 0, back: 5 },
    Frame { mission_type: Fence, sent: 0, back: 5 },
    Frame { mission_type: Fence, sent: 3, back: 5 },
    Frame { mission_type: Fence, sent: 6, back: 5 },
    NoAutocontinue { mission_type: Fence },
];

/// The table for `flavour`.
pub fn table(flavour: Flavour) -> &'static [Allowed] {
    match flavour {
        Flavour::ArduPilot => ARDUPILOT,
        Flavour::Px4 => PX4,
    }
}

/// Where and how a read-back differs from what was sent.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Difference {
    /// A different number of items.
    #[error("sent {sent} items, read back {back}")]
    Count {
        /// Items sent.
        sent: usize,
        /// Items read back.
        back: usize,
    },
    /// One item differs in a way the autopilot's table does not allow.
    #[error("item {seq}: {field} sent {sent}, read back {back}")]
    Item {
        /// The item.
        seq: u16,
        /// Which field.
        field: &'static str,
        /// Its value as sent.
        sent: String,
        /// Its value as read back.
        back: String,
    },
}

fn same_f32(a: f32, b: f32) -> bool {
    a == b || (a.is_nan() && b.is_nan())
}

fn item_difference(a: &MissionItem, b: &MissionItem, t: MissionType, rules: &[Allowed]) -> Option<Difference> {
    let diff =
        |field: &'static str, sent: String, back: String| Some(Difference::Item { seq: a.seq, field, sent, back });
    if a.seq != b.seq {
        return diff("seq", a.seq.to_string(), b.seq.to_string());
    }
    if a.mission_type != b.mission_type {
        return diff("mission_type", a.mission_type.name().into(), b.mission_type.name().into());
    }
    if a.command != b.command {
        return diff("command", a.command.to_string(), b.command.to_string());
    }
    let home = t == Mission && a.seq == 0 && rules.contains(&HomeRewritten);
    if home {
        // Only the command (checked above) says what home is; the autopilot owns the rest.
        return None;
    }
    if a.frame != b.frame && !rules.contains(&Frame { mission_type: t, sent: a.frame, back: b.frame }) {
        return diff("frame", a.frame.to_string(), b.frame.to_string());
    }
    if a.autocontinue != b.autocontinue && !(b.autocontinue == 0 && rules.contains(&NoAutocontinue { mission_type: t }))
    {
        return diff("autocontinue", a.autocontinue.to_string(), b.autocontinue.to_string());
    }
    const NAMES: [&str; 4] = ["param1", "param2", "param3", "param4"];
    for (k, (&s, &r)) in a.params.iter().zip(&b.params).enumerate() {
        let filled = rules.iter().any(|rule| {
            matches!(*rule, ParamFilled { command, param, sent, back }
                if command == a.command && param == k + 1 && sent == s && back == r)
        });
        let zeroed = r == 0.0
            && ((s.is_nan() && rules.contains(&NanAsZero))
                || rules.contains(&ParamNotStored { command: a.command, param: k + 1 }));
        if !same_f32(s, r) && !filled && !zeroed {
            return diff(NAMES[k], s.to_string(), r.to_string());
        }
    }
    if a.x != b.x {
        return diff("x (latitude * 1e7)", a.x.to_string(), b.x.to_string());
    }
    if a.y != b.y {
        return diff("y (longitude * 1e7)", a.y.to_string(), b.y.to_string());
    }
    if !same_f32(a.z, b.z) {
        return diff("z (altitude)", a.z.to_string(), b.z.to_string());
    }
    None
}

/// Compares the `sent` list with what the autopilot `back` reports,
/// allowing exactly the changes in `flavour`'s table.
pub fn compare(sent: &[MissionItem], back: &[MissionItem], t: MissionType, flavour: Flavour) -> Result<(), Difference> {
    if sent.len() != back.len() {
        return Err(Difference::Count { sent: sent.len(), back: back.len() });
    }
    let rules = table(flavour);
    match sent.iter().zip(back).find_map(|(a, b)| item_difference(a, b, t, rules)) {
        Some(d) => Err(d),
        None => Ok(()),
    }
}

/// What `flavour` reads back for `sent`, by its table: the inverse view,
/// used by the tests to build an autopilot's answer. Home (mission seq 0)
/// is left as sent. For tests only (`--features test-hooks`).
#[cfg(any(test, feature = "test-hooks"))]
pub fn expected_readback(sent: &MissionItem, flavour: Flavour) -> MissionItem {
    let mut b = *sent;
    for rule in table(flavour) {
        match *rule {
            Frame { mission_type, sent, back } if mission_type == b.mission_type && sent == b.frame => b.frame = back,
            NoAutocontinue { mission_type } if mission_type == b.mission_type => b.autocontinue = 0,
            ParamFilled { command, param, sent, back } if command == b.command && b.params[param - 1] == sent => {
                b.params[param - 1] = back
            }
            ParamNotStored { command, param } if command == b.command => b.params[param - 1] = 0.0,
            NanAsZero => b.params.iter_mut().filter(|p| p.is_nan()).for_each(|p| *p = 0.0),
            _ => {}
        }
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::{
        CMD_FENCE_POLYGON_INCLUSION, CMD_NAV_LAND, CMD_NAV_TAKEOFF, CMD_NAV_WAYPOINT, CMD_RALLY_POINT,
    };

    fn item(seq: u16, command: u16, frame: u8, t: MissionType) -> MissionItem {
        let mut it = MissionItem::at(command, frame, 32.71, -117.16, 30.0, t);
        it.seq = seq;
        it
    }

    /// The read-backs measured on the real SITLs, item by item (sent, back).
    fn measured(flavour: Flavour) -> Vec<(MissionItem, MissionItem)> {
        let mut out = Vec::new();
        let mut pair = |sent: MissionItem, f: &dyn Fn(&mut MissionItem)| {
            let mut back = sent;
            f(&mut back);
            out.push((sent, back));
        };
        match flavour {
            Flavour::ArduPilot => {
                pair(item(1, CMD_NAV_TAKEOFF, 6, Mission), &|b| b.frame = 3);
                let mut wp = item(2, CMD_NAV_WAYPOINT, 5, Mission);
                wp.params[1] = 2.0;
                pair(wp, &|b| {
                    b.frame = 0;
                    b.params[1] = 0.0
                });
                pair(item(3, 178, 2, Mission), &|b| b.frame = 0);
                let mut takeoff = item(5, CMD_NAV_TAKEOFF, 3, Mission);
                takeoff.params[3] = f32::NAN;
                pair(takeoff, &|b| b.params[3] = 0.0);
                pair(item(4, CMD_NAV_LAND, 6, Mission), &|b| {
                    b.frame = 3;
                    b.params[3] = 1.0
                });
                pair(item(0, CMD_FENCE_POLYGON_INCLUSION, 0, Fence), &|b| b.autocontinue = 0);
                pair(item(1, CMD_FENCE_POLYGON_INCLUSION, 6, Fence), &|b| {
                    b.frame = 0;
                    b.autocontinue = 0
                });
                pair(item(0, CMD_RALLY_POINT, 6, Rally), &|b| {
                    b.frame = 3;
                    b.autocontinue = 0
                });
            }
            Flavour::Px4 => {
                pair(item(0, CMD_NAV_TAKEOFF, 6, Mission), &|b| b.current = 1);
                pair(item(1, CMD_NAV_WAYPOINT, 3, Mission), &|b| b.frame = 6);
                pair(item(2, CMD_NAV_WAYPOINT, 0, Mission), &|b| b.frame = 5);
                pair(item(3, 178, 2, Mission), &|_| {});
                pair(item(0, CMD_FENCE_POLYGON_INCLUSION, 0, Fence), &|b| {
                    b.frame = 5;
                    b.autocontinue = 0
                });
                pair(item(0, CMD_RALLY_POINT, 0, Rally), &|b| b.frame = 5);
            }
        }
        out
    }

    #[test]
    fn every_measured_readback_is_accepted_and_predicted() {
        for flavour in [Flavour::ArduPilot, Flavour::Px4] {
            for (sent, back) in measured(flavour) {
                let t = sent.mission_type;
                assert_eq!(compare(&[sent], &[back], t, flavour), Ok(()), "{flavour:?} {sent:?}");
                let mut predicted = expected_readback(&sent, flavour);
                predicted.current = back.current;
                assert_eq!(predicted, back, "{flavour:?}");
            }
        }
    }

    #[test]
    fn ardupilot_rewrites_home_but_nothing_else() {
        let home = item(0, CMD_NAV_WAYPOINT, 0, Mission);
        let mut back = home;
        back.x += 3;
        back.z = 20.1;
        assert_eq!(compare(&[home], &[back], Mission, Flavour::ArduPilot), Ok(()));
        assert!(compare(&[home], &[back], Mission, Flavour::Px4).is_err(), "PX4 has no home item");
        back.command = CMD_NAV_TAKEOFF;
        assert!(compare(&[home], &[back], Mission, Flavour::ArduPilot).is_err(), "home stays a waypoint");
        // Not at seq 0, and not in the fence list.
        let mut wp = item(1, CMD_NAV_WAYPOINT, 6, Mission);
        let mut moved = wp;
        moved.frame = 3;
        moved.x += 1;
        assert!(matches!(
            compare(&[wp], &[moved], Mission, Flavour::ArduPilot),
            Err(Difference::Item { seq: 1, field: "x (latitude * 1e7)", .. })
        ));
        wp.seq = 0;
        wp.mission_type = Fence;
        let mut f = wp;
        f.x += 1;
        assert!(compare(&[wp], &[f], Fence, Flavour::ArduPilot).is_err());
    }

    #[test]
    fn anything_outside_the_table_is_a_difference() {
        for flavour in [Flavour::ArduPilot, Flavour::Px4] {
            let sent = item(1, CMD_NAV_WAYPOINT, 6, Mission);
            let ok = expected_readback(&sent, flavour);
            type Change = (&'static str, fn(&mut MissionItem));
            let changes: [Change; 8] = [
                ("command", |b| b.command = 17),
                ("frame", |b| b.frame = 10),
                ("autocontinue", |b| b.autocontinue = 0),
                ("param1", |b| b.params[0] = 1.0),
                ("param4", |b| b.params[3] = 1.0),
                ("x (latitude * 1e7)", |b| b.x -= 1),
                ("y (longitude * 1e7)", |b| b.y += 1),
                ("z (altitude)", |b| b.z = 30.5),
            ];
            for (field, change) in changes {
                let mut back = ok;
                change(&mut back);
                match compare(&[sent], &[back], Mission, flavour) {
                    Err(Difference::Item { field: f, seq: 1, .. }) => assert_eq!(f, field, "{flavour:?}"),
                    other => panic!("{flavour:?} {field}: {other:?}"),
                }
            }
            assert_eq!(compare(&[sent, sent], &[ok], Mission, flavour), Err(Difference::Count { sent: 2, back: 1 }));
        }
        // A filled-in parameter is allowed only from the value the table names.
        let mut land = item(2, CMD_NAV_LAND, 6, Mission);
        land.params[3] = 5.0;
        let mut back = expected_readback(&land, Flavour::ArduPilot);
        back.params[3] = 1.0;
        assert!(compare(&[land], &[back], Mission, Flavour::ArduPilot).is_err());
        // Mission frames are not fence frames: PX4 keeps a mission item's GLOBAL_RELATIVE_ALT_INT.
        let wp = item(1, CMD_NAV_WAYPOINT, 6, Mission);
        let mut moved = wp;
        moved.frame = 5;
        assert!(compare(&[wp], &[moved], Mission, Flavour::Px4).is_err());
    }
}
