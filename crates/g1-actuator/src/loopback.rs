//! A minimal robot on DDS, for tests and the timing bench where neither a G1 nor `g1-sim`
//! runs: it publishes `rt/lowstate` at 500 Hz (arms at a fixed pose, Unitree's CRC) and
//! records every `rt/arm_sdk` command with its arrival time. It has no physics: `g1-sim` is
//! the simulated robot.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread;
use std::time::{Duration, Instant};

use gaze2act_unitree::dds::{Channels, DdsError, topics};
use gaze2act_unitree::hg::{LowCmd, LowState};

/// One `rt/arm_sdk` command as it arrived.
#[derive(Debug, Clone)]
pub struct Arrival {
    pub at: Instant,
    pub cmd: LowCmd,
}

/// The stand-in; it stops when dropped.
pub struct LoopbackRobot {
    stop: Arc<AtomicBool>,
    arrivals: Arc<Mutex<Vec<Arrival>>>,
    thread: Option<thread::JoinHandle<()>>,
}

impl LoopbackRobot {
    /// Starts on `domain` over `lo`, its arms (motors 15–28) at `arm_q`, `mode_machine` 5.
    pub fn start(domain: u16, arm_q: f32) -> Result<Self, DdsError> {
        let dds = Channels::new(domain, Some("lo"))?;
        let lowstate = dds.publisher::<LowState>(topics::LOW_STATE)?;
        let mut arm_sdk = dds.subscriber::<LowCmd>(topics::ARM_SDK)?;
        let stop = Arc::new(AtomicBool::new(false));
        let arrivals = Arc::new(Mutex::new(Vec::new()));
        let (stop2, arrivals2) = (stop.clone(), arrivals.clone());
        let thread = thread::spawn(move || {
            let mut state = LowState {
                mode_machine: 5,
                ..LowState::default()
            };
            for m in &mut state.motor_state[15..29] {
                m.q = arm_q;
            }
            let start = Instant::now();
            let mut next_state = Duration::ZERO;
            while !stop2.load(Ordering::Relaxed) {
                if start.elapsed() >= next_state {
                    next_state += Duration::from_millis(2);
                    state.tick += 2;
                    state.crc = state.compute_crc();
                    // A full queue here only delays the next sample.
                    let _ = lowstate.write(state.clone());
                }
                let now = Instant::now();
                let taken = arm_sdk.take();
                if !taken.is_empty() {
                    let mut log = arrivals2.lock().unwrap_or_else(|p| p.into_inner());
                    log.extend(
                        taken
                            .into_iter()
                            .filter_map(Result::ok)
                            .map(|cmd| Arrival { at: now, cmd }),
                    );
                }
                // Poll often: arrival times are only as fine as this.
                thread::sleep(Duration::from_micros(100));
            }
            // Endpoints before their participant.
            drop(arm_sdk);
            drop(lowstate);
            drop(dds);
        });
        Ok(Self {
            stop,
            arrivals,
            thread: Some(thread),
        })
    }

    /// Every command received so far.
    pub fn arrivals(&self) -> Vec<Arrival> {
        self.arrivals
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }
}

impl Drop for LoopbackRobot {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
