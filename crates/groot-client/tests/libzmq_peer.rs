//! The client against a server on libzmq, msgpack-python and numpy (`peers/groot_server.py`):
//! the wire format the real GR00T server reads and writes, not only this crate's own reading of
//! it. The Python packages come from `scripts/setup.sh` (`$GAZE2ACT_DEPS/python-peer`).

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

mod common;

use gaze2act_groot_client::codec::{Array, get};
use gaze2act_groot_client::g1::{self, ChunkInfo};
use gaze2act_groot_client::{ClientConfig, GrootClient, GrootError};
use gaze2act_messages::{Image, JointLayout, RobotState};

/// Kills the server when the test ends, passed or not.
struct Server(Child);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn deps() -> PathBuf {
    std::env::var_os("GAZE2ACT_DEPS").map_or_else(
        || {
            let home = std::env::var_os("HOME").expect("HOME is set");
            PathBuf::from(home).join(".cache/gaze2act/deps")
        },
        PathBuf::from,
    )
}

fn start_server(port: u16) -> Server {
    let deps = deps();
    let python_path = format!(
        "{}:{}",
        deps.join("python-peer").display(),
        deps.join("python").display()
    );
    let script = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("run by cargo"))
        .join("tests/peers/groot_server.py");
    let mut child = Command::new("python3")
        .arg(&script)
        .arg(port.to_string())
        .env("PYTHONPATH", &python_path)
        .stdout(Stdio::piped())
        .spawn()
        .expect("python3 runs");
    let mut line = String::new();
    BufReader::new(child.stdout.take().expect("piped stdout"))
        .read_line(&mut line)
        .expect("the server prints a line");
    assert_eq!(
        line.trim(),
        "ready",
        "{} did not start (PYTHONPATH={python_path}; pyzmq, msgpack and numpy come from ./scripts/setup.sh)",
        script.display()
    );
    Server(child)
}

#[test]
fn get_action_round_trips_through_libzmq_msgpack_and_numpy() {
    let port = common::free_port();
    let _server = start_server(port);
    let mut client = GrootClient::new(ClientConfig {
        port,
        timeout: Duration::from_secs(10),
        ..ClientConfig::default()
    })
    .expect("a client");
    assert!(g1::ping_ok(&client.ping().expect("ping")));

    let layout = JointLayout::g1_arms_and_hands();
    let state = RobotState {
        layout: layout.clone(),
        positions: (0..28).map(|i| i as f32 * 0.05 - 0.7).collect(),
        velocities: vec![0.0; 28],
        stamp_ns: 1,
    };
    let pixels: Vec<u8> = (0..32 * 24 * 3).map(|i| (i % 251) as u8).collect();
    let mean = pixels.iter().map(|&p| f64::from(p)).sum::<f64>() / pixels.len() as f64;
    let frame = Image::from_rgb8(32, 24, pixels, "rs_view", 1, 0);
    let obs = g1::observation(&frame, &state, &layout, "pick up the gazed cup").expect("obs");
    let reply = client.get_action(obs).expect("get_action");
    let seen = Array::from_value(get(&reply, "video_mean").expect("video_mean"))
        .expect("an array")
        .expect("decodes");
    assert!(
        (f64::from(seen.to_f32()[0]) - mean).abs() < 1e-3,
        "{seen:?} vs {mean}"
    );
    let info = ChunkInfo {
        layout,
        lower: vec![-4.0; 28],
        upper: vec![4.0; 28],
        dt: 0.05,
        stamp_ns: 1,
    };
    let chunk = g1::action_chunk(&reply, &info).expect("a chunk");
    assert_eq!(chunk.horizon, 16);
    let last = chunk.step(15).expect("step 15");
    for (j, v) in last.iter().enumerate() {
        let want = state.positions[j] + 0.15;
        assert!((v - want).abs() < 1e-5, "joint {j}: {v} vs {want}");
    }
    // A malformed observation is the server's error, as text.
    let err = client
        .get_action(gaze2act_groot_client::codec::map(vec![]))
        .unwrap_err();
    assert!(
        matches!(&err, GrootError::Server(m) if m.contains("KeyError")),
        "{err}"
    );
}
