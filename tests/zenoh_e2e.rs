//! End to end over Zenoh on loopback: the `conav sim` binary on a free port, a client that
//! subscribes to its odometry and drives it with joystick messages, as a developer would.

use crate::support;

use std::time::{Duration, Instant};

use conav_protocol::{
    decode_grid, Event, GlobalPlan, GoalState, LocalPlan, Mode, Odometry, PoseEstimate, PoseSource,
    Status,
};
use support::{connect, SimProcess};

const JOY_FORWARD: &[u8] = br#"{"forward": 0.4, "turn": 0}"#;

/// Publishes `payload` on `key` at 20 Hz for `how_long`.
async fn publish_for(session: &zenoh::Session, key: &str, payload: &[u8], how_long: Duration) {
    let start = Instant::now();
    while start.elapsed() < how_long {
        session.put(key, payload.to_vec()).await.expect("put");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn joystick_drives_silence_stops_and_estop_holds() {
    let sim = SimProcess::start(&["--chair", "e2e", "--seed", "3"]);
    let session = connect(&sim.endpoint).await;
    let odom = support::Collector::<Odometry>::subscribe(&session, "conav/e2e/state/odom").await;
    let status = support::Collector::<Status>::subscribe(&session, "conav/e2e/state/status").await;
    odom.wait_for(Duration::from_secs(10), |_| true)
        .await
        .expect("odometry is published");

    // Forward: the chair moves within 1 s of the first joystick message.
    let t0 = Instant::now();
    let x0 = odom.latest().expect("odom").pose.x;
    let drive = publish_for(
        &session,
        "conav/e2e/cmd/joy",
        JOY_FORWARD,
        Duration::from_secs(2),
    );
    let moved = async {
        odom.wait_for(Duration::from_secs(1), |o| {
            o.pose.x > x0 + 0.02 && o.twist.v > 0.05
        })
        .await
    };
    let ((), moved) = tokio::join!(drive, moved);
    let moved_at = moved.expect("the chair moved forward within 1 s");
    assert!(moved_at - t0 <= Duration::from_secs(1));

    // Silence: the watchdog stops it within 1 s of the last message.
    let last_message = Instant::now();
    let stopped = odom
        .wait_for(Duration::from_millis(1000), |o| o.twist.v.abs() < 0.05)
        .await
        .expect("the chair stopped within 1 s of the last joystick message");
    assert!(
        stopped - last_message <= Duration::from_millis(1000),
        "moved after {:?}, stopped {:?} after the last message",
        moved_at - t0,
        stopped - last_message
    );
    let s = status
        .wait_for(Duration::from_secs(1), |s| s.joystick_timeout)
        .await;
    assert!(s.is_some(), "the status reports the joystick timeout");

    // E-stop: engaged, then joystick messages are ignored.
    session
        .put("conav/e2e/cmd/estop", br#"{"engaged": true}"#.to_vec())
        .await
        .expect("put");
    status
        .wait_for(Duration::from_secs(2), |s| s.estop)
        .await
        .expect("the status shows the e-stop engaged");
    let x_before = odom.latest().expect("odom").pose.x;
    publish_for(
        &session,
        "conav/e2e/cmd/joy",
        JOY_FORWARD,
        Duration::from_millis(1500),
    )
    .await;
    let x_after = odom.latest().expect("odom").pose.x;
    assert!(
        (x_after - x_before).abs() < 0.01,
        "moved {} m under e-stop",
        x_after - x_before
    );
    assert!(status.latest().expect("status").command.v == 0.0);
}

#[tokio::test(flavor = "multi_thread")]
async fn a_malformed_command_is_rejected_with_an_event_and_the_chair_keeps_running() {
    let sim = SimProcess::start(&["--chair", "bad"]);
    let session = connect(&sim.endpoint).await;
    let events =
        support::Collector::<Event>::subscribe(&session, "conav/bad/event/command_rejected").await;
    let odom = support::Collector::<Odometry>::subscribe(&session, "conav/bad/state/odom").await;
    odom.wait_for(Duration::from_secs(10), |_| true)
        .await
        .expect("odometry is published");
    session
        .put(
            "conav/bad/cmd/joy",
            br#"{"forward": "fast", "turn": 0}"#.to_vec(),
        )
        .await
        .expect("put");
    session
        .put("conav/bad/cmd/joy", b"\xff\x00 not json".to_vec())
        .await
        .expect("put");
    let first = events
        .wait_any(Duration::from_secs(2), |e| e.message.contains("forward"))
        .await;
    assert!(
        first.is_some(),
        "rejection names the field: {:?}",
        events.all()
    );
    events
        .wait_any(Duration::from_secs(2), |e| {
            e.message.contains("not valid JSON")
        })
        .await
        .expect("rejection says the payload is not JSON");
    let before = odom.count();
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert!(odom.count() > before + 5, "odometry keeps flowing");
}

#[tokio::test(flavor = "multi_thread")]
async fn a_late_joiner_gets_the_map_and_a_goal_is_planned_and_driven() {
    let sim = SimProcess::start(&["--chair", "nav", "--seed", "4"]);
    let session = connect(&sim.endpoint).await;
    let odom = support::Collector::<Odometry>::subscribe(&session, "conav/nav/state/odom").await;
    let status = support::Collector::<Status>::subscribe(&session, "conav/nav/state/status").await;
    let plans =
        support::Collector::<GlobalPlan>::subscribe(&session, "conav/nav/plan/global").await;
    let local = support::Collector::<LocalPlan>::subscribe(&session, "conav/nav/plan/local").await;
    odom.wait_for(Duration::from_secs(10), |_| true)
        .await
        .expect("odometry is published");

    // The map was published before we joined: ask for it.
    let replies = session.get("conav/nav/map/grid").await.expect("get");
    let reply = tokio::time::timeout(Duration::from_secs(5), replies.recv_async())
        .await
        .expect("an answer in time")
        .expect("a reply");
    let sample = reply.result().expect("the map, not an error");
    let grid = decode_grid(&sample.payload().to_bytes()).expect("a valid grid");
    assert_eq!(grid.resolution_m, 0.05);
    assert!(
        grid.width > 600 && grid.cells.contains(&100),
        "the corridor: {}×{}",
        grid.width,
        grid.height
    );

    // Let the gyro settle, then send the chair to the end of the course on its own.
    tokio::time::sleep(Duration::from_secs(2)).await;
    session
        .put("conav/nav/cmd/mode", br#"{"mode": "autonomous"}"#.to_vec())
        .await
        .expect("put");
    session
        .put("conav/nav/cmd/goal", br#"{"destination": "end"}"#.to_vec())
        .await
        .expect("put");
    plans
        .wait_any(Duration::from_secs(3), |p| {
            p.points.len() >= 2 && (p.goal.x - 25.0).abs() < 1e-9
        })
        .await
        .expect("a global plan to the end");
    local
        .wait_any(Duration::from_secs(3), |l| {
            l.predicted.len() == 26 && l.eta == 0.0
        })
        .await
        .expect("MPC horizons");
    status
        .wait_any(Duration::from_secs(3), |s| {
            s.goal
                .as_ref()
                .is_some_and(|g| g.state == GoalState::Active)
                && s.mode == Mode::Autonomous
        })
        .await
        .expect("the status shows the active goal");
    odom.wait_for(Duration::from_secs(3), |o| o.pose.x > 0.3)
        .await
        .expect("the chair drives toward it");
    session
        .put("conav/nav/cmd/goal", br#"{"cancel": true}"#.to_vec())
        .await
        .expect("put");
    status
        .wait_for(Duration::from_secs(3), |s| {
            s.goal
                .as_ref()
                .is_some_and(|g| g.state == GoalState::Cancelled)
        })
        .await
        .expect("cancelled");
    odom.wait_for(Duration::from_secs(3), |o| o.twist.v.abs() < 0.02)
        .await
        .expect("and stops");
}

#[tokio::test(flavor = "multi_thread")]
async fn refused_commands_echo_little_nested_keys_are_answered_and_floods_are_counted() {
    let sim = SimProcess::start(&["--chair", "junk"]);
    let session = connect(&sim.endpoint).await;
    let rejected =
        support::Collector::<Event>::subscribe(&session, "conav/junk/event/command_rejected").await;
    let status = support::Collector::<Status>::subscribe(&session, "conav/junk/state/status").await;
    status
        .wait_for(Duration::from_secs(10), |_| true)
        .await
        .expect("the chair is up");
    // A 10 MB payload, and a 1 MB unknown field name.
    let huge = vec![b'x'; 10 << 20];
    session.put("conav/junk/cmd/estop", huge).await.unwrap();
    let field = format!(r#"{{"engaged": true, "{}": 1}}"#, "f".repeat(1 << 20));
    session.put("conav/junk/cmd/estop", field).await.unwrap();
    // A nested command key.
    session
        .put(
            "conav/junk/cmd/estop/extra",
            br#"{"engaged": true}"#.to_vec(),
        )
        .await
        .unwrap();
    // Behind 11 MB of junk, which the chair's process takes in first: seconds on a loaded
    // machine (5 s was once too few there).
    rejected
        .wait_for(Duration::from_secs(15), |e| {
            e.message.contains("cmd/estop/extra")
        })
        .await
        .expect("the nested key is answered");
    let all = rejected.all();
    assert_eq!(all.len(), 3, "{all:?}");
    assert!(all.iter().all(|e| e.message.len() < 600), "echoes are cut");
    assert!(
        all[0].message.contains("larger than a command may be"),
        "{:?}",
        all[0]
    );
    // None of it engaged the e-stop.
    let s = status.latest().unwrap();
    assert!(!s.estop);
    // A flood of junk: at most a few events a second, the rest counted.
    for _ in 0..500 {
        session
            .put("conav/junk/cmd/joy", b"junk".to_vec())
            .await
            .unwrap();
    }
    tokio::time::sleep(Duration::from_millis(1500)).await;
    session
        .put("conav/junk/cmd/joy", b"junk".to_vec())
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(500)).await;
    let flood = rejected.all().len() - 3;
    assert!(flood <= 12, "{flood} events for 501 refusals");
    assert!(
        rejected
            .all()
            .iter()
            .any(|e| e.message.contains("more refused before this")),
        "the untold are counted"
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn the_pose_in_map_comes_from_the_lidar_odometry() {
    let sim = SimProcess::start(&["--chair", "pose"]);
    let session = connect(&sim.endpoint).await;
    let pose =
        support::Collector::<PoseEstimate>::subscribe(&session, "conav/pose/state/pose").await;
    pose.wait_for(Duration::from_secs(10), |p| {
        p.source == PoseSource::LidarOdometry && p.matches > 500 && p.frame == "map"
    })
    .await
    .expect("state/pose from registered revolutions");
    let first = pose.all();
    tokio::time::sleep(Duration::from_secs(1)).await;
    let per_second = pose.all().len() - first.len();
    assert!(
        (8..=12).contains(&per_second),
        "{per_second} poses a second"
    );
}
