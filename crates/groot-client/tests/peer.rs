//! The client against the protocol peer (`peer`, written from the server's spec): ping, the
//! modality config, a G1 get_action round trip, server errors, the API token, a server that is
//! down or slower than the timeout.

// The peer and helpers below are test code too (clippy allows unwrap only inside #[test] fns).
#![allow(clippy::unwrap_used)]

use std::time::{Duration, Instant};

mod common;

use common::free_port;
use gaze2act_groot_client::codec::{self, Array, get};
use gaze2act_groot_client::g1::{self, ChunkInfo};
use gaze2act_groot_client::peer::{self, PeerConfig};
use gaze2act_groot_client::{ClientConfig, GrootClient, GrootError};
use gaze2act_messages::{Image, JointLayout, RobotState};

const HORIZON: usize = 16;

/// Serves `requests` requests on `port` in a thread.
fn serve(
    port: u16,
    requests: usize,
    token: Option<&'static str>,
    delay: Duration,
) -> std::thread::JoinHandle<()> {
    let mut config = PeerConfig::g1(format!("tcp://127.0.0.1:{port}"));
    config.requests = Some(requests);
    config.api_token = token.map(str::to_owned);
    config.delay = delay;
    config.horizon = HORIZON;
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let handle = std::thread::spawn(move || {
        peer::serve(&config, || ready_tx.send(()).unwrap()).unwrap();
    });
    ready_rx
        .recv_timeout(Duration::from_secs(5))
        .expect("peer bound");
    handle
}

fn g1_state() -> RobotState {
    let layout = JointLayout::g1_arms_and_hands();
    let d = layout.dim();
    RobotState {
        layout,
        positions: (0..d).map(|i| i as f32 * 0.1).collect(),
        velocities: vec![0.0; d],
        stamp_ns: 42,
    }
}

fn frame() -> Image {
    Image::from_rgb8(6, 4, (0..72).collect(), "rs_view", 42, 0)
}

fn client(port: u16, timeout_ms: u64, retries: u32) -> GrootClient {
    GrootClient::new(ClientConfig {
        port,
        timeout: Duration::from_millis(timeout_ms),
        retries,
        ..ClientConfig::default()
    })
    .unwrap()
}

#[test]
fn ping_modality_and_get_action_round_trip() {
    let port = free_port();
    let peer = serve(port, 4, None, Duration::ZERO);
    let mut c = client(port, 5_000, 0);
    assert!(g1::ping_ok(&c.ping().unwrap()));
    let modality = c.modality_config().unwrap();
    assert!(get(&modality, "video").is_some());

    let state = g1_state();
    let layout = JointLayout::g1_arms_and_hands();
    let obs = g1::observation(&frame(), &state, &layout, "pick up the gazed cup").unwrap();
    let reply = c.get_action(obs).unwrap();
    let d = layout.dim();
    let info = ChunkInfo {
        layout,
        lower: vec![-4.0; d],
        upper: vec![4.0; d],
        dt: 1.0 / 30.0,
        stamp_ns: 42,
    };
    let chunk = g1::action_chunk(&reply, &info).unwrap();
    assert_eq!(chunk.horizon, HORIZON);
    for t in [0, 5, HORIZON - 1] {
        let step = chunk.step(t).unwrap();
        for (j, v) in step.iter().enumerate() {
            let want = state.positions[j] + 0.01 * t as f32;
            assert!((v - want).abs() < 1e-6, "step {t} joint {j}: {v} vs {want}");
        }
    }
    // A server-side failure is the server's error, not a retry.
    let err = c.call("no_such_endpoint", None).unwrap_err();
    assert!(
        matches!(&err, GrootError::Server(m) if m.contains("Unknown endpoint")),
        "{err}"
    );
    peer.join().unwrap();
}

#[test]
fn api_token_is_sent() {
    let port = free_port();
    let peer = serve(port, 2, Some("s3cret"), Duration::ZERO);
    let mut without = client(port, 5_000, 0);
    let err = without.ping().unwrap_err().to_string();
    assert!(err.contains("Unauthorized"), "{err}");
    let mut with = GrootClient::new(ClientConfig {
        port,
        api_token: Some("s3cret".into()),
        ..ClientConfig::default()
    })
    .unwrap();
    assert!(g1::ping_ok(&with.ping().unwrap()));
    peer.join().unwrap();
}

#[test]
fn a_down_or_slow_server_times_out_and_the_client_recovers() {
    let port = free_port();
    // Nobody listens: a clear error naming the endpoint, after the retries, in bounded time.
    let mut c = client(port, 300, 1);
    let started = Instant::now();
    let err = c.ping().unwrap_err();
    assert!(
        started.elapsed() < Duration::from_secs(3),
        "{:?}",
        started.elapsed()
    );
    let text = err.to_string();
    assert!(text.contains(&format!("127.0.0.1:{port}")), "{text}");

    // A server slower than the timeout: timeout; once it answers in time, the same client
    // works again on a fresh socket.
    // It serves the first try and the retry (both too slow), then the ping.
    let peer = serve(port, 3, None, Duration::from_millis(800));
    let state = g1_state();
    let layout = JointLayout::g1_arms_and_hands();
    let obs = g1::observation(&frame(), &state, &layout, "pick up the gazed cup").unwrap();
    let err = c.get_action(obs).unwrap_err();
    assert!(matches!(err, GrootError::Timeout { .. }), "{err}");
    // The server is busy with the two slow requests until ~1.6 s in.
    std::thread::sleep(Duration::from_millis(1200));
    assert!(g1::ping_ok(&c.ping().unwrap()));
    peer.join().unwrap();
}

#[test]
fn bad_observations_and_replies_are_named() {
    let mut state = g1_state();
    let want = JointLayout::g1_arms_and_hands();
    state.layout = JointLayout::new([("left_arm", 7), ("right_arm", 7), ("left_hand", 14)]);
    let err = g1::observation(&frame(), &state, &want, "x")
        .unwrap_err()
        .to_string();
    assert!(err.contains("left_hand") && err.contains("14"), "{err}");
    state.layout = JointLayout::new([
        ("left_arm", 7),
        ("right_arm", 7),
        ("left_hand", 7),
        ("waist", 7),
    ]);
    let err = g1::observation(&frame(), &state, &want, "x")
        .unwrap_err()
        .to_string();
    assert!(err.contains("no `right_hand` group"), "{err}");
    let layout = JointLayout::g1_arms_and_hands();
    let info = ChunkInfo {
        layout: layout.clone(),
        lower: vec![-1.0; 28],
        upper: vec![1.0; 28],
        dt: 0.02,
        stamp_ns: 0,
    };
    let wrong = codec::map(vec![(
        "action.left_arm",
        Array::f32(&[4, 6], vec![0.0; 24])
            .unwrap()
            .to_value()
            .unwrap(),
    )]);
    let err = g1::action_chunk(&wrong, &info).unwrap_err().to_string();
    assert!(err.contains("[4, 6]") && err.contains("7"), "{err}");
}
