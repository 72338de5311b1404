//! Round trips and rejection of malformed input, for every codec.

use proptest::prelude::*;

use super::*;
use crate::json::bounded;

fn odom(x: f64, y: f64, theta: f64, v: f64, w: f64) -> Odometry {
    Odometry {
        stamp: 12.5,
        frame: "odom".into(),
        child_frame: "base_link".into(),
        pose: Pose2::new(x, y, theta),
        twist: Twist2::new(v, w),
    }
}

#[test]
fn odometry_carries_version_and_the_documented_fields() {
    let bytes = encode(&odom(1.0, 2.0, 0.5, 0.3, -0.1));
    let v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
    assert_eq!(v["version"], 1);
    assert_eq!(v["stamp"], 12.5);
    assert_eq!(v["pose"]["x"], 1.0);
    assert_eq!(v["pose"]["theta"], 0.5);
    assert_eq!(v["twist"]["v"], 0.3);
    assert_eq!(v["twist"]["w"], -0.1);
    assert_eq!(Odometry::encoding(), "application/json;conav.odom.v1");
}

#[test]
fn hand_typed_commands_need_no_version() {
    let joy = decode::<JoyCommand>(br#"{"forward": 0.5, "turn": -0.25}"#).unwrap();
    assert_eq!(
        joy.stick(),
        Joystick {
            forward: 0.5,
            turn: -0.25
        }
    );
    assert_eq!(joy.source(), "unnamed");
    let named = decode::<JoyCommand>(br#"{"forward": 0, "turn": 0, "source": "pad-1"}"#).unwrap();
    assert_eq!(named.source(), "pad-1");
    let bad = decode::<JoyCommand>(br#"{"forward": 0, "turn": 0, "source": "a/b"}"#).unwrap_err();
    assert_eq!(field_of(bad), "source");
    let estop = decode::<Estop>(br#"{"engaged": true}"#).unwrap();
    assert!(estop.engaged);
    let joy = decode::<JoyCommand>(br#"{"version": 1, "forward": 0, "turn": 0}"#).unwrap();
    assert_eq!(joy, JoyCommand::default());
}

fn field_of(err: DecodeError) -> String {
    match err {
        DecodeError::Field { field, .. } => field,
        other => panic!("expected a field error, got {other}"),
    }
}

#[test]
fn malformed_commands_name_the_field() {
    let cases: &[(&[u8], &str)] = &[
        (br#"{"forward": 1.5, "turn": 0}"#, "forward"),
        (br#"{"forward": 0, "turn": -2}"#, "turn"),
        (br#"{"forward": "fast", "turn": 0}"#, "forward"),
        (br#"{"turn": 0}"#, "(message)"),
        (br#"{"forward": 0, "turn": 0, "speed": 3}"#, "speed"),
        (br#"{"forward": 0, "turn": 0, "version": "one"}"#, "version"),
    ];
    for (bytes, field) in cases {
        let err = decode::<JoyCommand>(bytes).unwrap_err();
        let text = err.to_string();
        assert_eq!(field_of(err), *field, "{}", String::from_utf8_lossy(bytes));
        assert!(!text.is_empty());
    }
    let missing = decode::<JoyCommand>(br#"{"turn": 0}"#)
        .unwrap_err()
        .to_string();
    assert!(missing.contains("forward"), "{missing}");
    let unknown = decode::<JoyCommand>(br#"{"forward": 0, "turn": 0, "speed": 3}"#)
        .unwrap_err()
        .to_string();
    assert!(unknown.contains("speed"), "{unknown}");
}

#[test]
fn nested_bad_fields_are_named_with_their_path() {
    let err = decode::<Odometry>(
        br#"{"version":1,"stamp":1,"pose":{"x":"a","y":0,"theta":0},"twist":{"v":0,"w":0}}"#,
    )
    .unwrap_err();
    assert_eq!(field_of(err), "pose.x");
}

#[test]
fn wrong_version_junk_and_non_finite_numbers_are_rejected() {
    assert!(matches!(
        decode::<JoyCommand>(br#"{"version": 2, "forward": 0, "turn": 0}"#),
        Err(DecodeError::Version { found: 2, .. })
    ));
    assert!(matches!(
        decode::<Odometry>(br#"{"stamp":1,"pose":{"x":0,"y":0,"theta":0},"twist":{"v":0,"w":0}}"#),
        Err(DecodeError::Field { field, .. }) if field == "version"
    ));
    for junk in [
        &b""[..],
        b"{",
        b"null",
        b"[1,2]",
        b"\xff\xfe",
        b"{\"forward\": NaN, \"turn\": 0}",
    ] {
        assert!(decode::<JoyCommand>(junk).is_err());
    }
    // 1e999 overflows f64: serde_json refuses it rather than making an infinity.
    assert!(decode::<JoyCommand>(br#"{"forward": 1e999, "turn": 0}"#).is_err());
}

#[test]
fn a_key_given_twice_is_refused_with_its_path() {
    let err = decode::<Estop>(br#"{"engaged": true, "engaged": false}"#).unwrap_err();
    assert_eq!(field_of(err), "engaged");
    let err = decode_command(
        &Topic::Goal,
        br#"{"pose": {"x": 1, "y": 2, "theta": 0, "x": 3}}"#,
    )
    .unwrap_err();
    assert_eq!(field_of(err), "pose.x");
    let err = decode::<Preferences>(br#"{"no_go": [{"min": [0, 1], "min": [2, 3]}]}"#).unwrap_err();
    assert!(field_of(err).starts_with("no_go[0]"));
    // The same keys in different objects are no duplicates.
    assert!(decode_command(&Topic::Goal, br#"{"pose": {"x": 1, "y": 2, "theta": 0}}"#).is_ok());
}

#[test]
fn an_oversized_command_is_refused_before_parsing_and_echoes_are_cut() {
    let huge = format!(
        r#"{{"engaged": true, "{}": 1}}"#,
        "a".repeat(MAX_COMMAND_BYTES)
    );
    let err = decode_command(&Topic::Estop, huge.as_bytes()).unwrap_err();
    assert!(matches!(err, DecodeError::TooLarge { .. }), "{err}");
    let field = format!(r#"{{"engaged": true, "{}": 1}}"#, "b".repeat(50_000));
    let err = decode_command(&Topic::Estop, field.as_bytes()).unwrap_err();
    let echo = bounded(&err.to_string(), MAX_ECHO_BYTES);
    assert!(echo.len() < 300 && echo.contains("cut"), "{echo}");
    assert_eq!(bounded("short", 10), "short");
    assert!(
        bounded("ééééé", 3).starts_with('é'),
        "cut at a character boundary"
    );
}

#[test]
fn commands_dispatch_by_topic() {
    assert_eq!(
        decode_command(&Topic::Estop, br#"{"engaged": false}"#).unwrap(),
        Command::Estop(Estop { engaged: false })
    );
    assert_eq!(
        decode_command(&Topic::Mode, br#"{"mode": "shared"}"#).unwrap(),
        Command::Mode(Mode::Shared)
    );
    let goal = decode_command(&Topic::Goal, br#"{"destination": "end"}"#).unwrap();
    assert_eq!(
        goal,
        Command::Goal(GoalCommand {
            destination: Some("end".into()),
            ..GoalCommand::default()
        })
    );
    assert!(
        decode_command(&Topic::Goal, b"{}").is_err(),
        "a goal needs one of pose, destination, cancel"
    );
    assert!(decode_command(&Topic::Goal, br#"{"cancel": true, "destination": "end"}"#).is_err());
    assert!(decode_command(&Topic::Mode, br#"{"mode": "turbo"}"#).is_err());
    let prefs = decode_command(
        &Topic::Preferences,
        br#"{"wall_distance_m": 1.0, "no_go": [{"min": [0, 0], "max": [1, 1]}]}"#,
    );
    assert!(
        matches!(prefs, Ok(Command::Preferences(p)) if p.no_go.len() == 1 && p.wall_weight == 1.0)
    );
    let err = decode_command(
        &Topic::Preferences,
        br#"{"no_go": [{"min": [2, 0], "max": [1, 1]}]}"#,
    )
    .unwrap_err();
    assert!(err.to_string().contains("no_go[0]"), "{err}");
    assert!(matches!(
        decode_command(&Topic::Status, b"{}"),
        Err(DecodeError::Unsupported(_))
    ));
}

fn cloud_of(points: Vec<CloudPoint>) -> PointCloud {
    PointCloud {
        stamp: 3.25,
        scan_duration_s: 0.1,
        base_from_lidar: Mount {
            x: 0.3,
            y: -0.25,
            z: 0.9,
            roll: 0.0,
            pitch: 0.0,
            yaw: 0.1,
        },
        points,
    }
}

#[test]
fn cloud_layout_matches_the_documented_offsets() {
    let cloud = cloud_of(vec![CloudPoint {
        x: 1.0,
        y: 2.0,
        z: 3.0,
        t: 0.05,
        ring: 7,
        intensity: 200,
    }]);
    let bytes = encode_cloud(&cloud);
    assert_eq!(bytes.len(), 48 + 20);
    assert_eq!(&bytes[0..4], b"CNCL");
    assert_eq!(u16::from_le_bytes([bytes[4], bytes[5]]), 1);
    assert_eq!(u16::from_le_bytes([bytes[6], bytes[7]]), 20);
    assert_eq!(f64::from_le_bytes(bytes[8..16].try_into().unwrap()), 3.25);
    assert_eq!(u32::from_le_bytes(bytes[16..20].try_into().unwrap()), 1);
    assert_eq!(f32::from_le_bytes(bytes[32..36].try_into().unwrap()), 0.9);
    assert_eq!(f32::from_le_bytes(bytes[48..52].try_into().unwrap()), 1.0);
    assert_eq!(bytes[64], 7);
    assert_eq!(bytes[65], 200);
    assert_eq!(decode_cloud(&bytes).unwrap(), cloud);
}

#[test]
fn truncated_or_lying_clouds_are_rejected() {
    let bytes = encode_cloud(&cloud_of(vec![CloudPoint::default(); 3]));
    assert!(decode_cloud(&bytes[..bytes.len() - 1]).is_err());
    let mut extra = bytes.clone();
    extra.push(0);
    assert!(decode_cloud(&extra).is_err());
    let mut bad_magic = bytes.clone();
    bad_magic[0] = b'X';
    assert!(decode_cloud(&bad_magic).is_err());
    let mut nan = bytes.clone();
    nan[48..52].copy_from_slice(&f32::NAN.to_le_bytes());
    let err = decode_cloud(&nan).unwrap_err().to_string();
    assert!(err.contains("points[0].x"), "{err}");
    let mut huge = bytes;
    huge[16..20].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(decode_cloud(&huge).is_err());
}

#[test]
fn describe_summarises_binary_payloads() {
    let bytes = encode_cloud(&cloud_of(vec![CloudPoint::default(); 5]));
    let v = describe(&Topic::Cloud, &bytes).unwrap();
    assert_eq!(v["points"], 5);
    assert_eq!(v["bytes"], bytes.len());
    assert!(v.get("data").is_none());
}

fn finite() -> impl Strategy<Value = f64> {
    -1e6f64..1e6
}

proptest! {
    #[test]
    fn odometry_round_trips(x in finite(), y in finite(), t in -4.0f64..4.0, v in -2.0f64..2.0, w in -3.0f64..3.0) {
        let m = odom(x, y, t, v, w);
        prop_assert_eq!(decode::<Odometry>(&encode(&m)).unwrap(), m);
    }

    #[test]
    fn joystick_round_trips(forward in -1.0f64..=1.0, turn in -1.0f64..=1.0) {
        let m = JoyCommand::from(Joystick { forward, turn });
        prop_assert_eq!(decode::<JoyCommand>(&encode(&m)).unwrap(), m);
    }

    #[test]
    fn scan_round_trips(ranges in proptest::collection::vec(proptest::option::of(0.0f64..100.0), 0..400)) {
        let m = Scan { stamp: 1.0, frame: "base_link".into(), angle_min: -std::f64::consts::PI, angle_increment: 0.01,
            range_min: 0.1, range_max: 100.0, ranges, camera: vec![[1.0, -0.5]], drops: Vec::new() };
        prop_assert_eq!(decode::<Scan>(&encode(&m)).unwrap(), m);
    }

    #[test]
    fn cloud_round_trips(pts in proptest::collection::vec((finite(), finite(), finite(), 0.0f32..0.1, any::<u8>(), any::<u8>()), 0..50)) {
        let points = pts.into_iter().map(|(x, y, z, t, ring, intensity)| CloudPoint {
            x: x as f32, y: y as f32, z: z as f32, t, ring, intensity }).collect();
        let c = cloud_of(points);
        prop_assert_eq!(decode_cloud(&encode_cloud(&c)).unwrap(), c);
    }

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
        let _ = decode::<Odometry>(&bytes);
        let _ = decode::<JoyCommand>(&bytes);
        let _ = decode::<Status>(&bytes);
        let _ = decode::<Scan>(&bytes);
        let _ = decode::<Event>(&bytes);
        let _ = decode_cloud(&bytes);
        for topic in Topic::FIXED {
            let _ = describe(&topic, &bytes);
        }
    }

    #[test]
    fn corrupted_clouds_never_panic(flip in 0usize..108, byte in any::<u8>()) {
        let mut bytes = encode_cloud(&cloud_of(vec![CloudPoint::default(); 3]));
        bytes[flip] = byte;
        let _ = decode_cloud(&bytes);
    }

    #[test]
    fn every_command_decoder_takes_any_bytes_and_its_echo_is_bounded(
        bytes in proptest::collection::vec(any::<u8>(), 0..400),
        json in r#"\{("(forward|turn|version|engaged|mode|destination|pose|cancel|source|x)": ?(-?[0-9.e]+|"[a-z]{0,300}"|null|true|\[\]|\{"x": ?1\}),? ?){0,6}\}"#,
    ) {
        for topic in Topic::FIXED.iter().filter(|t| t.is_command()) {
            for input in [&bytes[..], json.as_bytes()] {
                if let Err(e) = decode_command(topic, input) {
                    let echo = bounded(&e.to_string(), MAX_ECHO_BYTES);
                    prop_assert!(echo.len() <= MAX_ECHO_BYTES + 40, "{}", echo);
                }
            }
        }
    }

    #[test]
    fn json_like_junk_never_panics(s in r#"\{("(forward|turn|version|engaged)": ?(-?[0-9.e]+|"x"|null|true|\[\]),? ?){0,4}\}"#) {
        let _ = decode::<JoyCommand>(s.as_bytes());
        let _ = decode::<Estop>(s.as_bytes());
    }
}

#[test]
fn every_json_topic_has_a_schema_that_names_its_fields() {
    for topic in Topic::FIXED {
        let Some((name, schema)) = crate::json_schema_for(&topic) else {
            assert!(
                matches!(
                    topic,
                    Topic::Grid | Topic::Cloud | Topic::Depth | Topic::Alive
                ),
                "{topic:?}"
            );
            continue;
        };
        assert!(name.starts_with("conav."), "{name}");
        assert_eq!(schema["title"], serde_json::Value::from(name.clone()));
        let props = schema["properties"].as_object().expect("an object schema");
        assert!(props.contains_key("version"), "{name}");
    }
    let (_, odom) = crate::json_schema_for(&Topic::Odom).unwrap();
    for field in ["stamp", "pose", "twist"] {
        assert!(
            odom["properties"].get(field).is_some(),
            "odom lacks {field}: {odom}"
        );
    }
}
