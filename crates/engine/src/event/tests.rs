//! Unit tests of `event`.

use super::*;

#[test]
fn streams_are_named_not_numbered() {
    let ev = Event::from(&RateEvent::Streaming(msg_id::RAW_IMU));
    assert_eq!(ev.to_string(), "rates: RAW_IMU streaming");
    assert_eq!(format!("{ev:?}"), "StreamConfirmed { message: RAW_IMU }");
    let json = serde_json::to_value(&ev).unwrap();
    assert_eq!(
        json,
        serde_json::json!({"event": "stream_confirmed", "message": "RAW_IMU"})
    );
    assert_eq!(json["event"], ev.name());
    // an id the engine does not know stays a number
    let other = serde_json::to_value(Event::StreamSilent {
        message: MessageId(9999),
    })
    .unwrap();
    assert_eq!(other["message"], 9999);
}

#[test]
fn what_the_ground_station_hears_as_critical_is_an_error() {
    assert_eq!(Event::NoImu.level(), EventLevel::Error);
    assert_eq!(
        Event::from(SwitchEvent::Failed(SourceSet::ExtNav)).level(),
        EventLevel::Error
    );
    assert_eq!(
        Event::from(SwitchEvent::Confirmed(SourceSet::Gps)).level(),
        EventLevel::Info
    );
    let lost = Event::GnssChanged {
        from: GnssState::Healthy,
        to: GnssState::Lost,
        reason: Some(LossReason::ManualDenial),
    };
    assert_eq!(lost.level(), EventLevel::Warn);
    assert_eq!(lost.to_string(), "gnss: Healthy -> Lost (ManualDenial)");
    let json = serde_json::to_value(&lost).unwrap();
    assert_eq!(json["reason"], "ManualDenial");
    assert_eq!(json["to"], "Lost");
}
