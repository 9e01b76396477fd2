//! Exhaustive tests of the mission-transfer state machine, without
//! sockets or clocks (the way MAVSDK tests its mission transfer).

use super::transfer::*;
use crate::mission::{MissionItem, MissionType, CMD_NAV_WAYPOINT, FRAME_GLOBAL_RELATIVE_ALT_INT};
use std::time::Duration;

const ME: Endpoint = Endpoint { system: 245, component: 191 };
const AP: Endpoint = Endpoint { system: 1, component: 1 };

fn items(n: usize) -> Vec<MissionItem> {
    (0..n)
        .map(|k| {
            let mut it = MissionItem::at(
                CMD_NAV_WAYPOINT,
                FRAME_GLOBAL_RELATIVE_ALT_INT,
                47.0 + k as f64 * 1e-4,
                8.0,
                30.0,
                MissionType::Mission,
            );
            it.seq = k as u16;
            it
        })
        .collect()
}

fn from_ap(msg: Incoming) -> Envelope {
    Envelope { from: AP, to: Some(ME), msg }
}

fn req(seq: u16) -> Envelope {
    from_ap(Incoming::Request { seq, mission_type: 0, legacy: false })
}

fn ack(result: u8) -> Envelope {
    from_ap(Incoming::Ack { result, mission_type: 0 })
}

fn upload(n: usize) -> Transfer {
    Transfer::new(Operation::Upload(items(n)), MissionType::Mission, ME, AP, TransferConfig::default())
}

/// How often an unanswered upload item is sent again before the upload
/// gives up or starts again: the count's patience in time, in item timeouts.
fn item_retries() -> u32 {
    let c = TransferConfig::default();
    (c.timeout.as_millis() * (u128::from(c.retries) + 1) / c.item_timeout.as_millis() - 1) as u32
}

fn sent(actions: &[Action]) -> Vec<Outgoing> {
    actions.iter().filter_map(|a| if let Action::Send(o) = a { Some(o.clone()) } else { None }).collect()
}

fn finished(actions: &[Action]) -> Option<Result<Outcome, TransferError>> {
    actions.iter().find_map(|a| if let Action::Finished(r) = a { Some(r.clone()) } else { None })
}

#[test]
fn upload_sends_count_then_each_requested_item_then_finishes_on_ack() {
    let mut t = upload(3);
    let a = t.start();
    assert_eq!(a, vec![Action::Send(Outgoing::Count(3)), Action::StartTimer(Duration::from_millis(1500))]);
    for seq in 0..3 {
        let a = t.on_message(&req(seq));
        match &sent(&a)[..] {
            [Outgoing::Item(it)] => assert_eq!(it.seq, seq),
            other => panic!("{other:?}"),
        }
        assert!(a.contains(&Action::StartTimer(Duration::from_millis(250))), "an item waits the item timeout");
    }
    assert_eq!(finished(&t.on_message(&ack(0))), Some(Ok(Outcome::Uploaded(3))));
    assert!(t.is_done());
    assert!(t.on_message(&req(0)).is_empty(), "nothing after the end");
    assert!(t.on_timeout().is_empty());
}

#[test]
fn legacy_mission_request_is_answered_with_mission_item_int() {
    let mut t = upload(1);
    t.start();
    let a = t.on_message(&from_ap(Incoming::Request { seq: 0, mission_type: 0, legacy: true }));
    assert!(matches!(&sent(&a)[..], [Outgoing::Item(it)] if it.seq == 0));
}

#[test]
fn timeouts_resend_the_last_message_until_retries_run_out() {
    let mut t = upload(2);
    t.start();
    let r = TransferConfig::default().retries;
    for _ in 0..r {
        assert_eq!(sent(&t.on_timeout()), vec![Outgoing::Count(2)]);
    }
    match finished(&t.on_timeout()) {
        Some(Err(TransferError::Timeout { attempts, timeout_ms, .. })) => {
            assert_eq!((attempts, timeout_ms), (r + 1, 1500))
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn progress_restores_the_retries() {
    let mut t = upload(2);
    t.start();
    for _ in 0..4 {
        t.on_timeout();
    }
    t.on_message(&req(0));
    assert_eq!(item_retries(), 65, "16.5 s in 250 ms waits");
    for _ in 0..item_retries() {
        let a = t.on_timeout();
        assert!(matches!(&sent(&a)[..], [Outgoing::Item(it)] if it.seq == 0), "resends item 0");
    }
    assert_eq!(sent(&t.on_timeout()), vec![Outgoing::Count(2)], "then starts again from the count");
}

#[test]
fn duplicate_and_out_of_order_requests_are_answered() {
    let mut t = upload(3);
    t.start();
    t.on_message(&req(0));
    let a = t.on_message(&req(0));
    assert!(matches!(&sent(&a)[..], [Outgoing::Item(it)] if it.seq == 0), "duplicate request: same item again");
    let a = t.on_message(&req(2));
    assert!(matches!(&sent(&a)[..], [Outgoing::Item(it)] if it.seq == 2));
    let a = t.on_message(&req(1));
    assert!(matches!(&sent(&a)[..], [Outgoing::Item(it)] if it.seq == 1));
    assert_eq!(finished(&t.on_message(&ack(0))), Some(Ok(Outcome::Uploaded(3))));
}

#[test]
fn a_request_past_the_end_is_a_protocol_error() {
    let mut t = upload(2);
    t.start();
    let a = t.on_message(&req(2));
    assert_eq!(sent(&a), vec![Outgoing::Ack(MISSION_INVALID_SEQUENCE)]);
    assert!(matches!(finished(&a), Some(Err(TransferError::Protocol(m))) if m.contains("item 2 of a 2-item")));
}

#[test]
fn an_ack_before_every_item_was_requested_is_an_early_accept() {
    let mut t = upload(3);
    t.start();
    t.on_message(&req(0));
    // Believed only once the autopilot stops asking for a timeout.
    let a = t.on_message(&ack(0));
    assert_eq!(finished(&a), None);
    assert!(sent(&a).is_empty(), "nothing is resent for an ACK");
    match finished(&t.on_timeout()) {
        Some(Err(e @ TransferError::EarlyAccept { requested: 1, count: 3, .. })) => {
            assert!(e.to_string().contains("only 1 of 3"), "{e}")
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_late_accept_of_an_earlier_transfer_followed_by_requests_does_not_end_the_upload() {
    let mut t = upload(3);
    t.start();
    // The previous upload's ACCEPTED, delayed on the link, arrives first.
    assert_eq!(finished(&t.on_message(&ack(0))), None);
    for seq in 0..3 {
        let a = t.on_message(&req(seq));
        assert!(matches!(&sent(&a)[..], [Outgoing::Item(it)] if it.seq == seq));
    }
    // And a timeout now resends the last item: the early ACCEPTED was forgotten.
    assert!(matches!(&sent(&t.on_timeout())[..], [Outgoing::Item(it)] if it.seq == 2));
    assert_eq!(finished(&t.on_message(&ack(0))), Some(Ok(Outcome::Uploaded(3))));
}

#[test]
fn invalid_sequence_does_not_end_an_upload() {
    // ArduPilot answers a duplicate or late item with INVALID_SEQUENCE and goes on asking.
    let mut t = upload(2);
    t.start();
    t.on_message(&req(0));
    assert!(t.on_message(&ack(MISSION_INVALID_SEQUENCE)).is_empty());
    assert_eq!(sent(&t.on_message(&req(1))).len(), 1);
    assert_eq!(finished(&t.on_message(&ack(0))), Some(Ok(Outcome::Uploaded(2))));
}

#[test]
fn an_autopilot_that_asks_for_one_item_forever_is_given_up() {
    let mut t = upload(2);
    t.start();
    let mut ended = None;
    t.on_message(&req(0));
    let again = t.on_message(&req(0));
    assert!(!again.iter().any(|x| matches!(x, Action::StartTimer(_))), "a repeat restarts no timer");
    for k in 0..1000 {
        let mut a = t.on_message(&req(0));
        if k % 2 == 1 {
            a.extend(t.on_timeout());
        }
        if let Some(r) = finished(&a) {
            ended = Some(r);
            break;
        }
    }
    assert!(matches!(ended, Some(Err(TransferError::Timeout { .. }))), "the upload never ended: {ended:?}");
}

#[test]
fn every_nack_code_is_a_typed_error_a_person_understands() {
    for code in (1..=15u8).filter(|&c| c != MISSION_INVALID_SEQUENCE) {
        let mut t = upload(2);
        t.start();
        t.on_message(&req(0));
        let mut a = t.on_message(&ack(code));
        while code == MISSION_ERROR && finished(&a).is_none() {
            a = t.on_timeout(); // believed once nothing more is asked for
        }
        match finished(&a) {
            Some(Err(e @ TransferError::Rejected { result, .. })) => {
                assert_eq!(result, MissionResult(code));
                let msg = e.to_string();
                assert!(msg.contains(result.name()) && !msg.contains("does not know"), "{msg}");
            }
            other => panic!("code {code}: {other:?}"),
        }
    }
    assert!(MissionResult(4).to_string().contains("no room"));
}

#[test]
fn unrelated_traffic_and_other_targets_are_ignored() {
    let mut t = upload(2);
    t.start();
    let other_system = Envelope { from: Endpoint { system: 7, component: 1 }, to: Some(ME), msg: req(0).msg };
    let other_component = Envelope { from: Endpoint { system: 1, component: 190 }, to: Some(ME), msg: req(0).msg };
    let for_other_gcs = Envelope { from: AP, to: Some(Endpoint { system: 255, component: 190 }), msg: req(0).msg };
    let fence_request = from_ap(Incoming::Request { seq: 0, mission_type: 1, legacy: false });
    let stray_item = from_ap(Incoming::Item(items(1)[0]));
    let stray_current = from_ap(Incoming::Current { seq: 3 });
    for env in [other_system, other_component, for_other_gcs, fence_request, stray_item, stray_current] {
        assert!(t.on_message(&env).is_empty(), "{env:?}");
    }
    let broadcast = Envelope { from: AP, to: Some(Endpoint { system: 0, component: 0 }), msg: req(0).msg };
    assert_eq!(sent(&t.on_message(&broadcast)).len(), 1, "a request addressed to everyone is for us too");
}

#[test]
fn cancelling_sends_operation_cancelled_and_ends_the_transfer() {
    let mut t = upload(3);
    t.start();
    t.on_message(&req(0));
    let a = t.cancel();
    assert_eq!(sent(&a), vec![Outgoing::Ack(MISSION_OPERATION_CANCELLED)]);
    assert_eq!(finished(&a), Some(Err(TransferError::Cancelled)));
    assert!(t.on_message(&ack(0)).is_empty());
    assert!(t.cancel().is_empty());
}

#[test]
fn empty_plans_upload_as_count_zero() {
    let mut t = upload(0);
    assert_eq!(sent(&t.start()), vec![Outgoing::Count(0)]);
    assert_eq!(finished(&t.on_message(&ack(0))), Some(Ok(Outcome::Uploaded(0))));
    let mut t = upload(0);
    t.start();
    assert!(matches!(finished(&t.on_message(&req(0))), Some(Err(TransferError::Protocol(_)))));
}

fn download() -> Transfer {
    Transfer::new(Operation::Download, MissionType::Mission, ME, AP, TransferConfig::default())
}

fn item(seq: u16) -> Envelope {
    let mut it = items(seq as usize + 1)[seq as usize];
    it.seq = seq;
    from_ap(Incoming::Item(it))
}

#[test]
fn download_requests_each_item_and_acks_at_the_end() {
    let mut t = download();
    assert_eq!(sent(&t.start()), vec![Outgoing::RequestList]);
    let a = t.on_message(&from_ap(Incoming::Count { count: 3, mission_type: 0 }));
    assert_eq!(a, vec![Action::Send(Outgoing::RequestInt(0)), Action::StartTimer(Duration::from_millis(250))]);
    assert_eq!(sent(&t.on_message(&item(0))), vec![Outgoing::RequestInt(1)]);
    assert!(t.on_message(&item(0)).is_empty(), "duplicate ignored");
    assert!(t.on_message(&item(2)).is_empty(), "out of order ignored");
    assert_eq!(sent(&t.on_timeout()), vec![Outgoing::RequestInt(1)], "timeout re-requests");
    assert_eq!(
        sent(&t.on_message(&from_ap(Incoming::Count { count: 3, mission_type: 0 }))),
        vec![Outgoing::RequestInt(1)]
    );
    t.on_message(&item(1));
    let a = t.on_message(&item(2));
    assert_eq!(sent(&a), vec![Outgoing::Ack(MISSION_ACCEPTED)]);
    match finished(&a) {
        Some(Ok(Outcome::Downloaded(got))) => assert_eq!(got.iter().map(|i| i.seq).collect::<Vec<_>>(), vec![0, 1, 2]),
        other => panic!("{other:?}"),
    }
}

#[test]
fn download_of_an_empty_list_and_its_failures() {
    let mut t = download();
    t.start();
    let a = t.on_message(&from_ap(Incoming::Count { count: 0, mission_type: 0 }));
    assert_eq!(finished(&a), Some(Ok(Outcome::Downloaded(vec![]))));
    let mut t = download();
    t.start();
    t.on_message(&from_ap(Incoming::Count { count: 2, mission_type: 0 }));
    assert!(matches!(finished(&t.on_message(&ack(1))), Some(Err(TransferError::Rejected { .. }))));
    // The list is asked for as often as an item, with the count's patience in time.
    let mut t = download();
    assert_eq!(t.start()[1], Action::StartTimer(Duration::from_millis(250)));
    let cfg = TransferConfig::default();
    let tries = (cfg.timeout.as_millis() * (cfg.retries as u128 + 1) / 250) as u32;
    assert_eq!(tries, 66);
    for _ in 1..tries {
        assert_eq!(sent(&t.on_timeout()), vec![Outgoing::RequestList]);
    }
    match finished(&t.on_timeout()) {
        Some(Err(TransferError::Timeout { attempts, timeout_ms, .. })) => assert_eq!((attempts, timeout_ms), (66, 250)),
        other => panic!("{other:?}"),
    }
}

#[test]
fn download_for_fence_ignores_mission_traffic() {
    let mut t = Transfer::new(Operation::Download, MissionType::Fence, ME, AP, TransferConfig::default());
    t.start();
    assert!(t.on_message(&from_ap(Incoming::Count { count: 2, mission_type: 0 })).is_empty());
    assert_eq!(
        sent(&t.on_message(&from_ap(Incoming::Count { count: 2, mission_type: 1 }))),
        vec![Outgoing::RequestInt(0)]
    );
}

#[test]
fn clear_and_set_current() {
    let mut t = Transfer::new(Operation::Clear, MissionType::Mission, ME, AP, TransferConfig::default());
    assert_eq!(sent(&t.start()), vec![Outgoing::ClearAll]);
    assert_eq!(sent(&t.on_timeout()), vec![Outgoing::ClearAll]);
    assert_eq!(finished(&t.on_message(&ack(0))), Some(Ok(Outcome::Cleared)));
    let mut t = Transfer::new(Operation::Clear, MissionType::Mission, ME, AP, TransferConfig::default());
    t.start();
    assert!(matches!(
        finished(&t.on_message(&ack(14))),
        Some(Err(TransferError::Rejected { result: MissionResult(14), .. }))
    ));

    let mut t = Transfer::new(Operation::SetCurrent(2), MissionType::Mission, ME, AP, TransferConfig::default());
    assert_eq!(sent(&t.start()), vec![Outgoing::SetCurrent(2)]);
    assert!(t.on_message(&from_ap(Incoming::Current { seq: 0 })).is_empty(), "an older MISSION_CURRENT");
    assert_eq!(finished(&t.on_message(&from_ap(Incoming::Current { seq: 2 }))), Some(Ok(Outcome::CurrentSet(2))));
}

#[test]
fn custom_timeouts_and_retries_are_used() {
    let cfg =
        TransferConfig { timeout: Duration::from_millis(300), item_timeout: Duration::from_millis(50), retries: 1 };
    let mut t = Transfer::new(Operation::Clear, MissionType::Rally, ME, AP, cfg);
    assert!(t.start().contains(&Action::StartTimer(Duration::from_millis(300))));
    let mut t = Transfer::new(Operation::Download, MissionType::Rally, ME, AP, cfg);
    assert!(t.start().contains(&Action::StartTimer(Duration::from_millis(50))));
    let a = t.on_message(&from_ap(Incoming::Count { count: 1, mission_type: 2 }));
    assert!(a.contains(&Action::StartTimer(Duration::from_millis(50))));
    // An item's 50 ms get the patience of the others in time: 2 x 300 ms, 12 attempts.
    for _ in 0..11 {
        assert_eq!(sent(&t.on_timeout()), vec![Outgoing::RequestInt(0)]);
    }
    match finished(&t.on_timeout()) {
        Some(Err(e @ TransferError::Timeout { .. })) => assert!(e.to_string().contains("rally item 0"), "{e}"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn an_upload_the_autopilot_gave_up_midway_starts_again_from_the_count() {
    let mut t = upload(3);
    t.start();
    t.on_message(&req(0));
    t.on_message(&req(1));
    // An outage longer than the autopilot's own timeout: item 1 goes unanswered.
    for _ in 0..item_retries() {
        assert!(matches!(&sent(&t.on_timeout())[..], [Outgoing::Item(it)] if it.seq == 1));
    }
    assert_eq!(sent(&t.on_timeout()), vec![Outgoing::Count(3)], "the upload starts again");
    for seq in 0..3 {
        assert!(matches!(&sent(&t.on_message(&req(seq)))[..], [Outgoing::Item(it)] if it.seq == seq));
    }
    assert_eq!(finished(&t.on_message(&ack(0))), Some(Ok(Outcome::Uploaded(3))));
}

#[test]
fn an_error_after_every_item_was_asked_for_starts_the_upload_again() {
    // PX4 on a slow radio: it asked for the last item, gave up before our
    // answer reached it, and answers every repeat with MAV_MISSION_ERROR.
    let mut t = upload(3);
    t.start();
    for seq in 0..3 {
        t.on_message(&req(seq));
    }
    for _ in 0..item_retries() {
        assert!(matches!(&sent(&t.on_timeout())[..], [Outgoing::Item(it)] if it.seq == 2));
        assert_eq!(finished(&t.on_message(&ack(MISSION_ERROR))), None);
    }
    assert_eq!(sent(&t.on_timeout()), vec![Outgoing::Count(3)], "the upload starts again");
    for seq in 0..3 {
        assert!(matches!(&sent(&t.on_message(&req(seq)))[..], [Outgoing::Item(it)] if it.seq == seq));
    }
    assert_eq!(finished(&t.on_message(&ack(0))), Some(Ok(Outcome::Uploaded(3))));
}

#[test]
fn a_generic_error_is_believed_only_when_the_autopilot_then_stops_asking() {
    // PX4 answers a repeated MISSION_COUNT (ours, resent on a slow link) with
    // MAV_MISSION_ERROR while it goes on receiving the upload.
    let mut t = upload(2);
    t.start();
    t.on_message(&req(0));
    assert_eq!(finished(&t.on_message(&ack(MISSION_ERROR))), None);
    t.on_message(&req(1));
    assert_eq!(finished(&t.on_message(&ack(0))), Some(Ok(Outcome::Uploaded(2))));
    // A real refusal: nothing is asked for after it.
    let mut t = upload(2);
    t.start();
    assert_eq!(finished(&t.on_message(&ack(MISSION_ERROR))), None);
    let mut a = Vec::new();
    for _ in 0..1000 {
        a = t.on_timeout();
        if finished(&a).is_some() {
            break;
        }
    }
    assert!(matches!(finished(&a), Some(Err(TransferError::Rejected { result: MissionResult(MISSION_ERROR), .. }))));
}
