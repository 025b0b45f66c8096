//! Shared by `interop.rs` and `discovery.rs`: a peer process (Unitree's SDK in
//! `peers/unitree_peer.py`, or this test binary in a peer role) whose stdout lines arrive with
//! the time they were read, and which is killed when the test ends, passed or not.

#![allow(dead_code)] // each test file uses its own part

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::time::{Duration, Instant};

/// A running peer and its stdout, line by line.
pub struct Peer {
    name: String,
    child: Child,
    lines: Receiver<(Instant, String)>,
}

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Peer {
    pub fn spawn(name: &str, mut command: Command) -> Self {
        let mut child = command
            .stdout(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("{name} does not start: {e}"));
        let stdout = child.stdout.take().expect("piped stdout");
        let (tx, lines) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send((Instant::now(), line)).is_err() {
                    break;
                }
            }
        });
        Self {
            name: name.to_owned(),
            child,
            lines,
        }
    }

    /// The first line (from now) that `wanted` accepts, with when it was read; `None` after
    /// `timeout` or once the peer's stdout closed.
    pub fn wait_line(
        &self,
        wanted: impl Fn(&str) -> bool,
        timeout: Duration,
    ) -> Option<(Instant, String)> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok((at, line)) if wanted(line.trim()) => return Some((at, line)),
                Ok(_) => {}
                Err(RecvTimeoutError::Timeout | RecvTimeoutError::Disconnected) => return None,
            }
        }
    }

    /// A line that `wanted` accepts among those already read, without waiting.
    pub fn try_line(&self, wanted: impl Fn(&str) -> bool) -> Option<(Instant, String)> {
        while let Ok((at, line)) = self.lines.try_recv() {
            if wanted(line.trim()) {
                return Some((at, line));
            }
        }
        None
    }

    pub fn name(&self) -> &str {
        &self.name
    }
}

pub fn deps() -> PathBuf {
    std::env::var_os("GAZE2ACT_DEPS").map_or_else(
        || {
            let home = std::env::var_os("HOME").expect("HOME is set");
            PathBuf::from(home).join(".cache/gaze2act/deps")
        },
        PathBuf::from,
    )
}

/// Unitree's SDK (`peers/unitree_peer.py`) on `domain` over `iface` for at most `seconds`, with
/// `cyclonedds` in place of the SDK's own CycloneDDS XML if given (through `CYCLONEDDS_URI`, as
/// the README says); returns once it printed "ready", with that moment.
pub fn start_unitree_peer(
    domain: u16,
    iface: &str,
    seconds: u32,
    cyclonedds: Option<&str>,
) -> (Peer, Instant) {
    let python_path = deps().join("python-unitree");
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/peers/unitree_peer.py");
    let mut command = Command::new("python3");
    command
        .arg(&script)
        .args([domain.to_string(), iface.into(), seconds.to_string()])
        .env("PYTHONPATH", &python_path);
    match cyclonedds {
        Some(xml) => command.env("CYCLONEDDS_URI", xml),
        None => command.env_remove("CYCLONEDDS_URI"),
    };
    let peer = Peer::spawn("Unitree's SDK", command);
    let ready = peer.wait_line(|l| l == "ready", Duration::from_secs(30));
    let Some((at, _)) = ready else {
        panic!(
            "{} did not start (PYTHONPATH={}: unitree-sdk2py-dimos and cyclonedds come from \
             ./scripts/setup.sh)",
            script.display(),
            python_path.display()
        );
    };
    (peer, at)
}
