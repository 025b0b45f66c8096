//! Prompt discovery on one host, with and without multicast on `lo` (issue 17): our `Channels`
//! and a robot stand-in, Unitree's SDK (`peers/unitree_peer.py`, CycloneDDS, with the
//! same-host settings of `CYCLONEDDS_SAME_HOST`) or another rustdds participant (as g1-sim),
//! exchange `rt/lowstate` and `rt/arm_sdk` within [`BOUND`] of both being up, whichever starts
//! first.
//!
//! Each test re-runs this binary in a network namespace of its own (`unshare -n` as root, else
//! `unshare -rn` in a user namespace), where [`inner`] sets `lo` up with its `MULTICAST` flag on
//! or off and runs the four cases one after the other; the rustdds robot is this binary again
//! ([`rustdds_robot`]). Where neither is allowed the tests fail saying so, unless
//! `GAZE2ACT_SKIP_NETNS=1`.
//!
//! For measuring: `GAZE2ACT_DISCOVERY_SDK_DEFAULTS=1` runs Unitree's SDK with its own CycloneDDS
//! settings (the slow case of the issue), `GAZE2ACT_DISCOVERY_CYCLONEDDS=<xml>` with others,
//! `GAZE2ACT_DISCOVERY_BOUND_S` sets the bound; run with `--nocapture` to see the times.

use std::process::Command;
use std::time::{Duration, Instant};

use gaze2act_unitree::dds::{
    CYCLONEDDS_SAME_HOST, Channels, Publisher, SIM_DOMAIN, Subscriber, interface_multicast, topics,
};
use gaze2act_unitree::hg::{LowCmd, LowState};
use serde_json::Value;

mod support;
use support::{Peer, start_unitree_peer};

/// Set inside the namespace: `on` or `off`, the `MULTICAST` flag `inner` gives `lo`.
const NETNS: &str = "GAZE2ACT_DISCOVERY_NETNS";
/// The network namespace the outer test ran in, which `inner` must not be in.
const OUTER_NETNS: &str = "GAZE2ACT_DISCOVERY_OUTER_NETNS";
/// Set for the rustdds robot: how many seconds it runs at most.
const ROBOT: &str = "GAZE2ACT_DISCOVERY_ROBOT";
const SKIP: &str = "GAZE2ACT_SKIP_NETNS";
const SDK_DEFAULTS: &str = "GAZE2ACT_DISCOVERY_SDK_DEFAULTS";
const BOUND_S: &str = "GAZE2ACT_DISCOVERY_BOUND_S";
const CYCLONEDDS: &str = "GAZE2ACT_DISCOVERY_CYCLONEDDS";

/// From both sides up to lowstate at ours and our command at the peer.
const BOUND: Duration = Duration::from_secs(2);
/// How long the side started first runs alone: past its start-up announcements, as a simulator
/// that has been up for a while.
const ALONE: Duration = Duration::from_millis(700);
/// `reserve[0]` of the command that tells a peer the test got through.
const LAST: u32 = 0xFFFF;
/// The robots' `mode_machine` (the Unitree peer's too).
const MODE_MACHINE: u8 = 5;

#[test]
fn lo_without_multicast() {
    in_netns(false);
}

#[test]
fn lo_with_multicast() {
    in_netns(true);
}

/// The README's XML and `CYCLONEDDS_URI` line are the settings the tests use.
#[test]
fn readme_carries_the_cyclonedds_settings() {
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md"))
        .expect("the crate's README");
    assert!(
        readme.contains(CYCLONEDDS_SAME_HOST),
        "README.md's CycloneDDS XML is not dds::CYCLONEDDS_SAME_HOST"
    );
    let one_line: String = CYCLONEDDS_SAME_HOST.lines().map(str::trim).collect();
    assert!(
        readme.contains(&format!("export CYCLONEDDS_URI='{one_line}'")),
        "README.md's CYCLONEDDS_URI line is not dds::CYCLONEDDS_SAME_HOST on one line"
    );
}

fn netns_id() -> String {
    std::fs::read_link("/proc/self/ns/net")
        .map_or_else(|e| format!("unknown ({e})"), |p| p.display().to_string())
}

/// Runs [`inner`] in a fresh network namespace whose `lo` has `multicast` as its flag.
fn in_netns(multicast: bool) {
    if std::env::var_os(SKIP).is_some_and(|v| v == "1") {
        eprintln!(
            "{SKIP}=1: not testing discovery over lo with multicast {} (the test needs `unshare \
             -n`, i.e. root or CAP_SYS_ADMIN)",
            on_off(multicast)
        );
        return;
    }
    let exe = std::env::current_exe().expect("the test binary's path");
    // As root a network namespace; otherwise one inside a user namespace of its own (where we
    // are root too), if the kernel lets unprivileged users have one.
    let mut refused = Vec::new();
    let mut run = None;
    for flags in ["-n", "-rn"] {
        let output = Command::new("unshare")
            .arg(flags)
            .arg(&exe)
            .args(["--exact", "inner", "--ignored", "--nocapture"])
            .args(["--test-threads", "1"])
            .env(NETNS, on_off(multicast))
            .env(OUTER_NETNS, netns_id())
            .output()
            .unwrap_or_else(|e| {
                panic!(
                    "cannot run `unshare` (util-linux) for a network namespace: {e}; set \
                     {SKIP}=1 to skip this test"
                )
            });
        let stderr = String::from_utf8_lossy(&output.stderr);
        if !output.status.success() && stderr.contains("unshare failed") {
            refused.push(format!("`unshare {flags}`: {}", stderr.trim()));
            continue;
        }
        run = Some(output);
        break;
    }
    let Some(output) = run else {
        panic!(
            "no network namespace for the test ({}): it needs root, CAP_SYS_ADMIN or \
             unprivileged user namespaces; set {SKIP}=1 to skip this test",
            refused.join("; ")
        );
    };
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    // The times, shown with --nocapture.
    for line in stdout
        .lines()
        .filter_map(|l| l.find("lo multicast").map(|at| &l[at..]))
    {
        println!("{line}");
    }
    assert!(
        output.status.success(),
        "discovery over lo with multicast {} failed ({}):\n{stdout}\n{stderr}",
        on_off(multicast),
        output.status
    );
    assert!(
        stdout.contains("test result: ok. 1 passed"),
        "the namespace ran no test:\n{stdout}\n{stderr}"
    );
}

fn on_off(multicast: bool) -> &'static str {
    if multicast { "on" } else { "off" }
}

fn ip(args: &[&str]) {
    let status = Command::new("ip")
        .args(args)
        .status()
        .unwrap_or_else(|e| panic!("ip (iproute2) does not run: {e}"));
    assert!(status.success(), "ip {} failed: {status}", args.join(" "));
}

#[derive(Clone, Copy, PartialEq)]
enum PeerKind {
    UnitreeSdk,
    Rustdds,
}

/// How long each case took, from both sides up.
struct Timing {
    label: String,
    /// The first `rt/lowstate` at ours.
    state: Option<Duration>,
    /// The peer got our `rt/arm_sdk`.
    command: Option<Duration>,
}

/// Runs in the namespace [`in_netns`] made; a no-op anywhere else.
#[test]
#[ignore = "run by lo_with_multicast and lo_without_multicast in a network namespace"]
fn inner() {
    let Ok(mode) = std::env::var(NETNS) else {
        eprintln!("inner runs only in the network namespace that lo_with(out)_multicast make");
        return;
    };
    assert_ne!(
        std::env::var(OUTER_NETNS).ok(),
        Some(netns_id()),
        "not in a network namespace of its own: lo stays as it is"
    );
    let multicast = mode == "on";
    ip(&["link", "set", "lo", "up"]);
    ip(&["link", "set", "lo", "multicast", &mode]);
    assert_eq!(
        interface_multicast("lo"),
        Some(multicast),
        "lo's MULTICAST flag did not follow `ip link set lo multicast {mode}`"
    );
    let bound = std::env::var(BOUND_S)
        .ok()
        .and_then(|s| s.parse().ok())
        .map_or(BOUND, Duration::from_secs_f64);
    let sdk_defaults = std::env::var_os(SDK_DEFAULTS).is_some_and(|v| v == "1");

    let mut timings = Vec::new();
    for kind in [PeerKind::UnitreeSdk, PeerKind::Rustdds] {
        for peer_first in [true, false] {
            let t = run_case(kind, peer_first, bound, sdk_defaults);
            let show = |d: Option<Duration>| {
                d.map_or_else(|| format!("not within {bound:?}"), |d| format!("{d:.2?}"))
            };
            println!(
                "lo multicast {mode}, {}: lowstate at ours after {}, our command at the peer \
                 after {}",
                t.label,
                show(t.state),
                show(t.command)
            );
            timings.push(t);
        }
    }
    for t in &timings {
        assert!(
            t.state.is_some() && t.command.is_some(),
            "lo multicast {mode}, {}: not discovered within {bound:?} of both being up",
            t.label
        );
    }
}

/// Our side: the actuator's writer and reader.
struct Ours {
    _dds: Channels,
    arm: Publisher<LowCmd>,
    lowstate: Subscriber<LowState>,
}

impl Ours {
    fn new() -> Self {
        let dds = Channels::new(SIM_DOMAIN, Some("lo")).expect("a participant on lo");
        Self {
            arm: dds.publisher(topics::ARM_SDK).expect("arm_sdk writer"),
            lowstate: dds.subscriber(topics::LOW_STATE).expect("lowstate reader"),
            _dds: dds,
        }
    }
}

fn start_peer(kind: PeerKind, seconds: u32, sdk_defaults: bool) -> (Peer, Instant) {
    match kind {
        PeerKind::UnitreeSdk => {
            let other = std::env::var(CYCLONEDDS).ok();
            let settings = match &other {
                Some(xml) => Some(xml.as_str()),
                None => (!sdk_defaults).then_some(CYCLONEDDS_SAME_HOST),
            };
            start_unitree_peer(SIM_DOMAIN, "lo", seconds, settings)
        }
        PeerKind::Rustdds => {
            let mut command =
                Command::new(std::env::current_exe().expect("the test binary's path"));
            command
                .args(["--exact", "rustdds_robot", "--ignored", "--nocapture"])
                .args(["--test-threads", "1"])
                .env(ROBOT, seconds.to_string());
            let peer = Peer::spawn("the rustdds robot", command);
            let (at, _) = peer
                .wait_line(|l| l.ends_with("PEER ready"), Duration::from_secs(10))
                .expect("the rustdds robot starts");
            (peer, at)
        }
    }
}

/// Whether a peer's line says it got our last command.
fn got_last(kind: PeerKind, line: &str) -> bool {
    match kind {
        PeerKind::UnitreeSdk => serde_json::from_str::<Value>(line)
            .is_ok_and(|report| report["finished"] == Value::Bool(true)),
        // libtest's "test rustdds_robot ... " may precede it on the line.
        PeerKind::Rustdds => line.ends_with("PEER got-last"),
    }
}

fn last_command() -> LowCmd {
    let mut cmd = LowCmd {
        mode_machine: MODE_MACHINE,
        ..LowCmd::default()
    };
    cmd.reserve[0] = LAST;
    cmd.seal();
    cmd
}

fn run_case(kind: PeerKind, peer_first: bool, bound: Duration, sdk_defaults: bool) -> Timing {
    let other = std::env::var_os(CYCLONEDDS).is_some();
    let name = match (kind, sdk_defaults, other) {
        (PeerKind::UnitreeSdk, _, true) => {
            "Unitree's SDK (settings from GAZE2ACT_DISCOVERY_CYCLONEDDS)"
        }
        (PeerKind::UnitreeSdk, false, _) => "Unitree's SDK (same-host settings)",
        (PeerKind::UnitreeSdk, true, _) => "Unitree's SDK (its own settings)",
        (PeerKind::Rustdds, _, _) => "a rustdds robot",
    };
    let label = if peer_first {
        format!("{name} first, then ours")
    } else {
        format!("ours first, then {name}")
    };
    let seconds = bound.as_secs() as u32 + 10;
    let (peer, mut ours, up) = if peer_first {
        let (peer, _) = start_peer(kind, seconds, sdk_defaults);
        std::thread::sleep(ALONE);
        let ours = Ours::new();
        (peer, ours, Instant::now())
    } else {
        let ours = Ours::new();
        std::thread::sleep(ALONE);
        let (peer, ready) = start_peer(kind, seconds, sdk_defaults);
        (peer, ours, ready)
    };

    let deadline = up + bound;
    let (mut state, mut command) = (None, None);
    while command.is_none() && Instant::now() < deadline {
        if state.is_none() {
            let states = ours.lowstate.take();
            if states
                .iter()
                .any(|s| s.as_ref().is_ok_and(|s| s.mode_machine == MODE_MACHINE))
            {
                state = Some(up.elapsed());
            }
        }
        // The Unitree peer stops publishing once it has our last command: send it only after
        // its state arrived.
        if state.is_some() {
            ours.arm.write(last_command()).expect("write");
        }
        if let Some((at, _)) = peer.try_line(|l| got_last(kind, l)) {
            command = Some(at.saturating_duration_since(up));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    drop(peer);
    Timing {
        label,
        state,
        command,
    }
}

/// The rustdds robot of [`inner`]: `rt/lowstate` at 500 Hz, "PEER ready" once its channels
/// exist, "PEER got-last" when our last command arrives; a no-op unless run as that robot.
#[test]
#[ignore = "run by inner as the rustdds robot"]
fn rustdds_robot() {
    let Some(seconds) = std::env::var(ROBOT)
        .ok()
        .and_then(|s| s.parse::<u64>().ok())
    else {
        eprintln!("rustdds_robot runs only as inner's robot");
        return;
    };
    let dds = Channels::new(SIM_DOMAIN, Some("lo")).expect("a participant on lo");
    let lowstate = dds
        .publisher::<LowState>(topics::LOW_STATE)
        .expect("lowstate writer");
    let mut commands = dds
        .subscriber::<LowCmd>(topics::ARM_SDK)
        .expect("arm_sdk reader");
    println!("PEER ready");
    let mut state = LowState {
        mode_machine: MODE_MACHINE,
        ..LowState::default()
    };
    let deadline = Instant::now() + Duration::from_secs(seconds);
    while Instant::now() < deadline {
        state.tick += 1;
        state.crc = state.compute_crc();
        lowstate.write(state.clone()).expect("write");
        if commands.take().iter().any(|c| {
            c.as_ref()
                .is_ok_and(|c| c.reserve[0] == LAST && c.crc == c.compute_crc())
        }) {
            println!("PEER got-last");
            return;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}
