//! Offline replay of recorded missions: read a `.tlog` (ours, or one
//! written by MAVProxy, QGroundControl or pymavlink), reconstruct every
//! mission upload in it and the vehicle's track, check each mission
//! against the map as the gate traces it (from where the vehicle was when
//! the mission went up, when the recording holds a position of the
//! 3 s before; the footprint of every item: acceptance radii, loiter
//! circles; the safety product, blocked cells and geofence crossings), plan the same start and goal
//! again and report the differences, and check the track flown after
//! each upload against that mission: the cells the airborne vehicle was in, the safety
//! product over them and every cell outside the mission's. The same input
//! gives the same output.

use crate::grid::{Cell, LatLon, RiskMap};
use crate::link::codec::{decode, item_from, legacy_item_from, position_fix};
use crate::link::frame::split;
use crate::link::tlog::TlogRecord;
use crate::link::transfer::{Endpoint, Incoming};
use crate::mission::footprint::{flown_path, start_item};
use crate::mission::{
    trace_mission, trace_path, Flavour, FlightParams, MissionItem, MissionTrace, MissionType, VehicleFix,
};
use crate::planner::Planner;
use crate::request::{PlanRequest, SearchSettings, Threshold};
use mavlink::dialects::ardupilotmega::{MavAutopilot, MavMessage};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};

/// A mission list sent to an autopilot, as recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedUpload {
    /// Who sent it.
    pub from: Endpoint,
    /// To which system.
    pub to: u8,
    /// Mission, fence or rally.
    pub mission_type: MissionType,
    /// The items, in order.
    pub items: Vec<MissionItem>,
    /// When the last item was recorded, µs since the epoch.
    pub micros: u64,
    /// The ordinal of the frame that completed it: windows follow the
    /// recording's order, not its clock (which may step back).
    pub at: usize,
    /// The autopilot answered the upload with an error: it does not hold it.
    pub denied: bool,
}

/// One recorded vehicle position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPoint {
    /// Where.
    pub pos: LatLon,
    /// Height above home, metres (GLOBAL_POSITION_INT.relative_alt).
    pub alt_m: f64,
    /// Ground velocity north and east, m/s.
    pub velocity_ne: (f64, f64),
    /// The system that reported it.
    pub system: u8,
    /// The ordinal of its frame in the recording.
    pub at: usize,
    /// When, µs since the epoch.
    pub micros: u64,
}

/// A point counts as flown (not on the ground) above this height above home.
pub const AIRBORNE_M: f64 = 1.0;

/// What a recording holds.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Recording {
    /// Complete uploads, in order.
    pub uploads: Vec<RecordedUpload>,
    /// The vehicle's positions (GLOBAL_POSITION_INT), in order.
    pub track: Vec<TrackPoint>,
    /// Systems that said they are ArduPilot in a heartbeat.
    pub ardupilots: BTreeSet<u8>,
    /// Frames read (with a good checksum).
    pub frames: usize,
    /// Frames skipped: a bad checksum, a message this dialect does not know.
    pub skipped: usize,
}

/// An upload in a recording: (sender, target system, mission type).
type UploadKey = (u8, u8, u8);

/// Reconstructs uploads and the track from tlog records.
/// Takes the records by value or by reference, so a [`crate::link::tlog::TlogReader`]
/// can stream a recording of any length through it.
#[allow(deprecated)] // the legacy MISSION_ITEM, which MAVProxy and Mission Planner still send
pub fn reconstruct(records: impl IntoIterator<Item = impl std::borrow::Borrow<TlogRecord>>) -> Recording {
    let mut rec = Recording::default();
    let mut autopilots = BTreeSet::new();
    // Uploads in progress by (sender, target system, mission type): the
    // count, and the items received so far (memory grows with what arrives,
    // not with what a count claims).
    let mut pending: BTreeMap<UploadKey, (u16, BTreeMap<u16, MissionItem>)> = BTreeMap::new();
    // The last complete upload per (sender, target, type), for the autopilot's answer.
    let mut answered: BTreeMap<UploadKey, usize> = BTreeMap::new();
    for r in records {
        let r = r.borrow();
        let Some(frame) = split(&r.frame) else {
            rec.skipped += 1;
            continue;
        };
        let (sys, comp) = (frame.system, frame.component);
        let Some(msg) = frame.message() else {
            rec.skipped += 1;
            continue;
        };
        let at = rec.frames;
        rec.frames += 1;
        match &msg {
            MavMessage::HEARTBEAT(hb) => {
                if hb.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID {
                    autopilots.insert(sys);
                }
                if hb.autopilot == MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA {
                    rec.ardupilots.insert(sys);
                }
                continue;
            }
            MavMessage::GLOBAL_POSITION_INT(p) => {
                if let Some(pos) = position_fix(p) {
                    rec.track.push(TrackPoint {
                        pos,
                        alt_m: p.relative_alt as f64 / 1e3,
                        velocity_ne: (p.vx as f64 / 100.0, p.vy as f64 / 100.0),
                        system: sys,
                        at,
                        micros: r.micros,
                    });
                }
                continue;
            }
            MavMessage::MISSION_ITEM_INT(_) | MavMessage::MISSION_ITEM(_) => {
                let (target, mt, item) = match &msg {
                    MavMessage::MISSION_ITEM_INT(d) => (d.target_system, d.mission_type as u8, item_from(d)),
                    MavMessage::MISSION_ITEM(d) => (d.target_system, d.mission_type as u8, legacy_item_from(d)),
                    _ => unreachable!(),
                };
                let key = (sys, target, mt);
                if let (Some((count, got)), Some(item)) = (pending.get_mut(&key), item) {
                    if item.seq < *count {
                        got.insert(item.seq, item);
                    }
                    if got.len() == *count as usize {
                        let (_, got) = pending.remove(&key).unwrap();
                        answered.insert(key, rec.uploads.len());
                        rec.uploads.push(RecordedUpload {
                            from: Endpoint { system: sys, component: comp },
                            to: key.1,
                            mission_type: item.mission_type,
                            items: got.into_values().collect(),
                            micros: r.micros,
                            at,
                            denied: false,
                        });
                    }
                }
                continue;
            }
            MavMessage::MISSION_ACK(d) => {
                // The autopilot's answer to a complete upload: an error means it does not hold it.
                if let Some(k) = answered.remove(&(d.target_system, sys, d.mission_type as u8)) {
                    rec.uploads[k].denied = d.mavtype as u8 != 0;
                }
                continue;
            }
            _ => {}
        }
        // A MISSION_COUNT from a non-autopilot starts an upload (one from the
        // autopilot answers a download and is not an upload).
        if let Some(env) = decode(sys, comp, &msg) {
            if let (Incoming::Count { count, mission_type }, Some(to)) = (&env.msg, env.to) {
                if !autopilots.contains(&sys) && *count > 0 {
                    pending.insert((sys, to.system, *mission_type), (*count, BTreeMap::new()));
                }
            }
        }
    }
    rec
}

/// One mission of the replay report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MissionReport {
    /// Sending system.
    pub from_system: u8,
    /// Target system.
    pub target_system: u8,
    /// The items as uploaded.
    pub items: Vec<ItemJson>,
    /// Cells the mission's legs cross (with a map).
    pub cells: Vec<[u32; 2]>,
    /// Product of (1 - r) over the cells entered (with a map).
    pub safety: Option<f64>,
    /// What is wrong with it, in words (with a map).
    pub violations: Vec<String>,
    /// Length of the route planned again from the same start to the same goal.
    pub replanned_length: Option<usize>,
    /// Cells the recorded mission's legs cross, less one (for a mission
    /// flown along the grid, its moves; straight legs cross more cells).
    pub recorded_length: Option<usize>,
    /// Length of the recorded mission's legs, metres.
    pub recorded_m: Option<f64>,
    /// Length flown by the route planned again (straight legs where safe), metres.
    pub replanned_m: Option<f64>,
    /// The track flown from this upload to the next mission upload (with a map).
    pub flight: Option<FlightReport>,
}

/// An item as the report shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ItemJson {
    /// Sequence.
    pub seq: u16,
    /// MAV_CMD.
    pub command: u16,
    /// MAV_FRAME.
    pub frame: u8,
    /// Latitude * 1e7.
    pub x: i32,
    /// Longitude * 1e7.
    pub y: i32,
    /// Altitude.
    pub z: f32,
}

/// The track flown while a mission was the latest upload, against it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FlightReport {
    /// Points recorded above [`AIRBORNE_M`] in that time.
    pub airborne_points: usize,
    /// The cells the airborne vehicle was in, in order (repeats removed).
    pub cells: Vec<[u32; 2]>,
    /// Product of (1 - r) over every cell the airborne vehicle entered.
    pub safety: f64,
    /// Flown cells that the mission's legs do not cross.
    pub outside_route: Vec<[u32; 2]>,
    /// Airborne points outside the map.
    pub off_map_points: usize,
}

/// The replay report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayReport {
    /// Mission (type 0) uploads the autopilot did not refuse, in order.
    pub missions: Vec<MissionReport>,
    /// Positions recorded.
    pub track_points: usize,
    /// Frames skipped (a bad checksum, an unknown message).
    pub skipped_frames: usize,
}

/// The airborne track of `system` between frames `since` and `until`
/// (in the recording's order), cell by cell, against `route` cells.
pub fn flight_report(
    track: &[TrackPoint],
    system: u8,
    (since, until): (usize, usize),
    map: &RiskMap,
    route: &[Cell],
) -> FlightReport {
    let g = &map.grid;
    let (mut cells, mut off_map_points, mut airborne_points) = (Vec::<Cell>::new(), 0, 0);
    let flown = |p: &&TrackPoint| p.system == system && p.at >= since && p.at < until && p.alt_m > AIRBORNE_M;
    for p in track.iter().filter(flown) {
        airborne_points += 1;
        let (gx, gy) = map.georef.latlon_to_grid(p.pos);
        if gx < 0.0 || gy < 0.0 || gx >= g.width() as f64 || gy >= g.height() as f64 {
            off_map_points += 1;
            continue;
        }
        let c = Cell::new(gx as u32, gy as u32);
        if cells.last() != Some(&c) {
            cells.push(c);
        }
    }
    let safety = cells.iter().skip(1).map(|&c| 1.0 - g.risk(g.index(c))).product();
    let mut outside: Vec<Cell> = cells.iter().copied().filter(|c| !route.contains(c)).collect();
    outside.sort_by_key(|c| (c.y, c.x));
    outside.dedup();
    FlightReport {
        airborne_points,
        cells: cells.iter().map(|c| [c.x, c.y]).collect(),
        safety,
        outside_route: outside.iter().map(|c| [c.x, c.y]).collect(),
        off_map_points,
    }
}

/// Builds the report: each mission checked against `map` and planned again.
pub fn report(rec: &Recording, map: Option<&RiskMap>, threshold: Threshold) -> ReplayReport {
    // One planner for every mission (its tables are reused from one to the next).
    let mut planner = Planner::new(SearchSettings::exact(threshold)).ok();
    // What the autopilot refused it never held.
    let uploads: Vec<&RecordedUpload> =
        rec.uploads.iter().filter(|u| u.mission_type == MissionType::Mission && !u.denied).collect();
    let missions: Vec<MissionReport> = uploads
        .iter()
        .enumerate()
        .map(|(k, u)| {
            let items = u
                .items
                .iter()
                .map(|i| ItemJson { seq: i.seq, command: i.command, frame: i.frame, x: i.x, y: i.y, z: i.z })
                .collect();
            let mut m = MissionReport {
                from_system: u.from.system,
                target_system: u.to,
                items,
                cells: Vec::new(),
                safety: None,
                violations: Vec::new(),
                replanned_length: None,
                recorded_length: None,
                recorded_m: None,
                replanned_m: None,
                flight: None,
            };
            if let Some(map) = map {
                let flavour = if rec.ardupilots.contains(&u.to) { Flavour::ArduPilot } else { Flavour::Px4 };
                let t = trace_from_vehicle(&u.items, flavour, map, threshold, vehicle_at(&rec.track, u));
                m.cells = t.cells.iter().map(|c| [c.x, c.y]).collect();
                m.safety = Some(t.safety);
                m.violations = t.violations;
                m.recorded_length = t.cells.len().checked_sub(1);
                m.recorded_m = Some(t.length_m);
                if let Some((moves, flown)) = planner.as_mut().and_then(|p| replan(p, map, t.ends)) {
                    m.replanned_length = Some(moves);
                    m.replanned_m = Some(flown * map.georef.cell_size_m);
                }
                let until = uploads.get(k + 1).map_or(usize::MAX, |next| next.at);
                m.flight = Some(flight_report(&rec.track, u.to, (u.at, until), map, &t.cells));
            }
            m
        })
        .collect();
    ReplayReport { missions, track_points: rec.track.len(), skipped_frames: rec.skipped }
}

/// How old a recorded position may be and still stand for where the vehicle was at an upload, µs.
const FIX_AGE_US: u64 = 3_000_000;

/// The vehicle `u` went to, as recorded last before it (at most 3 s before).
fn vehicle_at(track: &[TrackPoint], u: &RecordedUpload) -> Option<VehicleFix> {
    let p = track.iter().rev().find(|p| p.system == u.to && p.at <= u.at)?;
    (u.micros.abs_diff(p.micros) <= FIX_AGE_US).then_some(VehicleFix {
        position: p.pos,
        velocity_ne: p.velocity_ne,
        in_air: p.alt_m > AIRBORNE_M,
        home_amsl_m: None,
        stopped_at: None,
    })
}

/// The mission traced as the gate traces it: from where the vehicle was
/// when it went up (the stretch to the mission and, in the air, from the
/// first item that moves it on) when the recording says; from its first
/// item otherwise.
fn trace_from_vehicle(
    items: &[MissionItem],
    flavour: Flavour,
    map: &RiskMap,
    threshold: Threshold,
    vehicle: Option<VehicleFix>,
) -> MissionTrace {
    let Some(v) = vehicle else { return trace_mission(items, flavour, map, threshold.get()) };
    let start = start_item(items, flavour, None, v.in_air);
    match flown_path(items, flavour, &FlightParams::defaults(flavour), Some(&v), start, &map.georef) {
        Ok(path) => {
            let mut t = trace_path(&path, map, threshold.get());
            t.violations.extend(path.refusals);
            t
        }
        Err(_) => trace_mission(items, flavour, map, threshold.get()),
    }
}

/// The optimal length between the mission's first and last cells, by the
/// same planner every other entry point uses (exact settings): grid moves
/// and the length flown in straight legs, in cells.
fn replan(planner: &mut Planner, map: &RiskMap, ends: Option<(Cell, Cell)>) -> Option<(usize, f64)> {
    let (from, to) = ends?;
    let req = PlanRequest::new(map, from, to).ok()?;
    planner.plan(&map.grid, &req, false).ok()?.route.map(|r| (r.length(), r.flown_length()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{GeoRef, RiskGrid};

    #[test]
    fn the_flight_report_follows_the_airborne_track_cell_by_cell() {
        let mut risk = vec![0.0; 16];
        risk[1] = 0.1;
        risk[5] = 0.2;
        let grid = RiskGrid::new(4, 4, risk, "t").unwrap();
        let map = RiskMap::new(grid, GeoRef { origin: LatLon { lat: 47.0, lon: 8.0 }, cell_size_m: 10.0 }, 30.0, "t");
        let at = |x: f64, y: f64, alt_m: f64, micros: u64| TrackPoint {
            pos: map.georef.grid_to_latlon(x, y),
            alt_m,
            velocity_ne: (0.0, 0.0),
            system: 1,
            at: micros as usize,
            micros,
        };
        let track = [
            at(1.5, 1.5, 30.0, 5),  // before the upload
            at(0.5, 0.5, 0.0, 20),  // on the ground
            at(0.5, 0.5, 10.0, 21), // climbing in the start cell
            at(1.2, 0.5, 30.0, 22), // cell (1, 0), risk 0.1
            at(1.8, 0.4, 30.0, 23),
            at(1.5, 1.5, 30.0, 24), // cell (1, 1), risk 0.2: off the route
            at(9.0, 0.5, 30.0, 25), // off the map
            at(1.5, 0.5, 0.5, 25),  // landed
            at(1.5, 1.5, 30.0, 26), // after the next upload
            TrackPoint { system: 7, ..at(3.5, 3.5, 30.0, 22) }, // another vehicle
        ];
        let route = [Cell::new(0, 0), Cell::new(1, 0)];
        let f = flight_report(&track, 1, (20, 26), &map, &route);
        assert_eq!(f.airborne_points, 5);
        assert_eq!(f.cells, vec![[0, 0], [1, 0], [1, 1]]);
        assert!((f.safety - 0.9 * 0.8).abs() < 1e-12);
        assert_eq!(f.outside_route, vec![[1, 1]]);
        assert_eq!(f.off_map_points, 1);
    }

    /// A frame of `msg` from `system` (component 1).
    fn frame(system: u8, msg: &MavMessage, micros: u64) -> TlogRecord {
        let header = mavlink::MavHeader { system_id: system as u32, component_id: 1, sequence: 0 };
        TlogRecord { micros, frame: crate::link::conn::frame_bytes(mavlink::MavlinkVersion::V2, header, msg) }
    }

    #[test]
    #[allow(deprecated)]
    fn checksums_legacy_items_refusals_and_the_recording_order_are_honoured() {
        use mavlink::dialects::ardupilotmega::{
            MavFrame, MavMissionResult, MavMissionType, MISSION_ACK_DATA, MISSION_COUNT_DATA, MISSION_ITEM_DATA,
        };
        let count = |n| {
            MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                count: n,
                target_system: 1,
                target_component: 1,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
                opaque_id: 0,
            })
        };
        let legacy = |seq| {
            MavMessage::MISSION_ITEM(MISSION_ITEM_DATA {
                seq,
                x: 47.0 + seq as f32 * 1e-3,
                y: 8.0,
                z: 30.0,
                frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                command: mavlink::dialects::ardupilotmega::MavCmd::MAV_CMD_NAV_WAYPOINT,
                target_system: 1,
                target_component: 1,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
                ..Default::default()
            })
        };
        let ack = |result| {
            MavMessage::MISSION_ACK(MISSION_ACK_DATA {
                target_system: 245,
                target_component: 1,
                mavtype: result,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
                opaque_id: 0,
            })
        };
        let mut corrupt = frame(245, &count(9), 1);
        let last = corrupt.frame.len() - 1;
        corrupt.frame[last] ^= 0xFF;
        // The clock steps back after the first upload: order by record, not by time.
        let records = vec![
            corrupt,
            frame(245, &count(2), 100),
            frame(245, &legacy(0), 101),
            frame(245, &legacy(1), 102),
            frame(1, &ack(MavMissionResult::MAV_MISSION_ACCEPTED), 103),
            frame(245, &count(2), 50),
            frame(245, &legacy(0), 51),
            frame(245, &legacy(1), 52),
            frame(1, &ack(MavMissionResult::MAV_MISSION_DENIED), 53),
        ];
        let rec = reconstruct(records);
        assert_eq!(rec.skipped, 1, "the frame with a bad checksum");
        assert_eq!(rec.frames, 8);
        assert_eq!(rec.uploads.len(), 2, "legacy MISSION_ITEM uploads count");
        assert!((rec.uploads[0].items[1].lat() - 47.001).abs() < 1e-6);
        assert!(!rec.uploads[0].denied);
        assert!(rec.uploads[1].denied, "the autopilot refused the second");
        assert!(rec.uploads[0].at < rec.uploads[1].at, "in the recording's order though its clock went back");
        let rep = report(&rec, None, Threshold::default());
        assert_eq!(rep.missions.len(), 1, "a refused upload is not the vehicle's mission");
        assert_eq!(rep.skipped_frames, 1);
    }
}
