//! A client for Isaac-GR00T's policy server, so that a real fine-tuned GR00T N1.5 running on a
//! GPU box drives the robot: ZMQ REQ to the server's REP socket (default port 5555), msgpack
//! messages `{"endpoint": "get_action" | "ping" | "get_modality_config", "data": {…}}`, numpy
//! arrays as `{"__ndarray_class__": true, "as_npy": <.npy bytes>}`, errors as `{"error": …}`.
//!
//! - [`codec`]: msgpack values and numpy arrays (both ways).
//! - [`GrootClient`]: requests with a timeout, a fresh socket after a failure, retries.
//! - [`g1`]: the Unitree G1 observation (`video.rs_view`, `state.{left,right}_{arm,hand}`,
//!   `annotation.human.task_description`) and the reply's `action.<group>` arrays as an
//!   [`gaze2act_messages::ActionChunk`].
//! - [`peer`]: a stand-in server written from the protocol, for tests and dry runs.

pub mod client;
pub mod codec;
pub mod g1;
pub mod peer;

pub use client::{ClientConfig, GrootClient};
pub use codec::{Array, Value};

/// What can go wrong talking to the server; each message says what to check.
#[derive(Debug, thiserror::Error)]
pub enum GrootError {
    #[error(
        "GR00T server at {endpoint}: no reply within {timeout_ms} ms (is `run_gr00t_server.py` running there, port open?)"
    )]
    Timeout { endpoint: String, timeout_ms: u64 },
    #[error("GR00T server at {endpoint}: {reason}")]
    Transport { endpoint: String, reason: String },
    #[error("GR00T server answered an error: {0}")]
    Server(String),
    #[error("GR00T message: {0}")]
    Codec(String),
    #[error("GR00T observation/action: {0}")]
    Mapping(String),
}
