//! Flight modes, for replacing a mission the vehicle is flying: read the
//! mode from the autopilot's HEARTBEAT, change it with
//! `MAV_CMD_DO_SET_MODE` (acknowledged, then confirmed by a HEARTBEAT in
//! the new mode), and wait until the vehicle has stopped.
//!
//! ArduCopter writes mission items as they arrive and, in AUTO, flies the
//! new list's item at its old index at once, so a mission is replaced in
//! the air only while the copter holds in BRAKE; PX4 swaps the list
//! atomically and needs none of this.

use super::conn::fix_from;
use super::conn::{first_of, Autopilot, Link};
use super::transfer::TransferConfig;
use crate::mission::VehicleFix;
use mavlink::dialects::ardupilotmega::{MavCmd, MavMessage, MavModeFlag, MavResult, MavType, COMMAND_LONG_DATA};
use std::time::Duration;

/// ArduCopter's AUTO mode number (HEARTBEAT custom_mode).
pub const COPTER_AUTO: u32 = 3;
/// ArduCopter's BRAKE mode number: stops at once and holds position.
pub const COPTER_BRAKE: u32 = 17;

/// What a HEARTBEAT says about the vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Mode {
    /// The autopilot's own mode number.
    pub custom_mode: u32,
    /// Motors armed.
    pub armed: bool,
    /// A multicopter (quad, hexa, octo, tri, coaxial, helicopter).
    pub multicopter: bool,
}

/// Why a mode change failed.
#[derive(Debug, thiserror::Error)]
pub enum ModeError {
    /// The autopilot answered with something other than ACCEPTED.
    #[error("the autopilot refused mode {mode} ({result:?})")]
    Refused {
        /// The mode asked for.
        mode: u32,
        /// Its answer.
        result: MavResult,
    },
    /// No answer, or the HEARTBEAT never showed the mode.
    #[error("the autopilot did not confirm mode {mode} within {waited_ms} ms")]
    NoConfirmation {
        /// The mode asked for.
        mode: u32,
        /// How long we waited.
        waited_ms: u64,
    },
}

fn is_multicopter(t: MavType) -> bool {
    use MavType::*;
    matches!(
        t,
        MAV_TYPE_QUADROTOR
            | MAV_TYPE_HEXAROTOR
            | MAV_TYPE_OCTOROTOR
            | MAV_TYPE_TRICOPTER
            | MAV_TYPE_COAXIAL
            | MAV_TYPE_HELICOPTER
            | MAV_TYPE_DODECAROTOR
            | MAV_TYPE_DECAROTOR
    )
}

/// The mode in the next HEARTBEAT from the autopilot within `wait`.
pub async fn current(link: &Link, ap: &Autopilot, wait: Duration) -> Option<Mode> {
    let mut rx = link.subscribe();
    first_of(&mut rx, wait, |m| match &m.msg {
        MavMessage::HEARTBEAT(h) if m.system == ap.endpoint.system && m.component == ap.endpoint.component => {
            Some(Mode {
                custom_mode: h.custom_mode,
                armed: h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
                multicopter: is_multicopter(h.mavtype),
            })
        }
        _ => None,
    })
    .await
}

/// Sets the autopilot's mode to `mode` and waits until a HEARTBEAT shows
/// it (which is proof enough when the COMMAND_ACK was lost): the command is
/// sent again after each of `cfg`'s timeouts, up to its retries; a refusal
/// ends it at once.
pub async fn set(link: &Link, ap: &Autopilot, mode: u32, cfg: TransferConfig) -> Result<(), ModeError> {
    let mut rx = link.subscribe();
    let cmd = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32,
        param2: mode as f32,
        param3: 0.0,
        param4: 0.0,
        param5: 0.0,
        param6: 0.0,
        param7: 0.0,
        command: MavCmd::MAV_CMD_DO_SET_MODE,
        target_system: ap.endpoint.system,
        target_component: ap.endpoint.component,
        confirmation: 0,
    });
    // A HEARTBEAT comes once a second: give each attempt at least two.
    let wait = cfg.timeout.max(Duration::from_millis(2500));
    for _ in 0..=cfg.retries {
        let _ = link.send(&cmd).await;
        let answer = first_of(&mut rx, wait, |m| match &m.msg {
            _ if m.system != ap.endpoint.system => None,
            MavMessage::COMMAND_ACK(a)
                if a.command == MavCmd::MAV_CMD_DO_SET_MODE && a.result != MavResult::MAV_RESULT_ACCEPTED =>
            {
                Some(Err(ModeError::Refused { mode, result: a.result }))
            }
            MavMessage::HEARTBEAT(h) if m.component == ap.endpoint.component && h.custom_mode == mode => Some(Ok(())),
            _ => None,
        })
        .await;
        if let Some(r) = answer {
            return r;
        }
    }
    Err(ModeError::NoConfirmation { mode, waited_ms: (wait * (cfg.retries + 1)).as_millis() as u64 })
}

/// Ground speed below which the vehicle counts as stopped, m/s.
const STILL_MPS: f64 = 0.3;

/// The vehicle's position once its ground speed has fallen below 0.3 m/s,
/// or `None` when that does not happen within `wait`.
pub async fn wait_still(link: &Link, ap: &Autopilot, wait: Duration) -> Option<VehicleFix> {
    let mut rx = link.subscribe();
    first_of(&mut rx, wait, |m| fix_from(ap, m).filter(|f| f.velocity_ne.0.hypot(f.velocity_ne.1) < STILL_MPS)).await
}
/// Whether a mission must be replaced with the vehicle held first: an
/// ArduPilot multicopter flying in AUTO. `Err` when it flies in AUTO but
/// cannot be held (not a multicopter: no BRAKE mode).
pub fn must_hold(ap: &Autopilot, in_air: bool, mode: Option<Mode>) -> Result<bool, String> {
    if ap.flavour != crate::mission::Flavour::ArduPilot || !in_air {
        return Ok(false);
    }
    match mode {
        Some(m) if m.multicopter && m.custom_mode == COPTER_AUTO => Ok(true),
        Some(m) if m.multicopter => Ok(false),
        Some(_) => Err("the vehicle is an ArduPilot vehicle in the air but not a multicopter: riskplan replaces missions in flight only on copters (it holds them in BRAKE first)".into()),
        None => Err("no HEARTBEAT came to say the vehicle's flight mode, so it is not known whether ArduPilot would fly the new items as they are written".into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::Endpoint;
    use crate::mission::Flavour;

    #[test]
    fn only_an_ardupilot_copter_flying_auto_is_held() {
        let ap = |flavour| Autopilot { endpoint: Endpoint { system: 1, component: 1 }, flavour, mavlink1: false };
        let copter = |custom_mode| Some(Mode { custom_mode, armed: true, multicopter: true });
        assert_eq!(must_hold(&ap(Flavour::ArduPilot), true, copter(COPTER_AUTO)), Ok(true));
        assert_eq!(must_hold(&ap(Flavour::ArduPilot), true, copter(5)), Ok(false), "LOITER flies no mission");
        assert_eq!(must_hold(&ap(Flavour::ArduPilot), false, copter(COPTER_AUTO)), Ok(false), "on the ground");
        assert_eq!(must_hold(&ap(Flavour::Px4), true, copter(COPTER_AUTO)), Ok(false), "PX4 swaps atomically");
        assert!(must_hold(&ap(Flavour::ArduPilot), true, None).is_err());
        let plane = Some(Mode { custom_mode: 10, armed: true, multicopter: false });
        assert!(must_hold(&ap(Flavour::ArduPilot), true, plane).is_err());
    }
}
