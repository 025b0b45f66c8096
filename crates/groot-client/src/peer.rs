//! A stand-in for the GR00T policy server, written from its protocol: a ZMQ REP socket that
//! answers `ping`, `get_modality_config` and `get_action` like `BaseInferenceServer` does. Its
//! "policy" holds the robot where it is, plus `ramp` radians per step, so that tests (and dry
//! runs of the rig without a GPU box) can tell groups and steps apart.

use std::time::Duration;

use zeromq::{Socket, SocketRecv, SocketSend};

use crate::GrootError;
use crate::codec::{self, Array, Value, get};
use crate::g1;

/// How the stand-in behaves.
#[derive(Debug, Clone)]
pub struct PeerConfig {
    /// `tcp://host:port` to bind.
    pub endpoint: String,
    /// Stop after this many requests (`None`: serve until the socket fails).
    pub requests: Option<usize>,
    /// Required `api_token`, if any.
    pub api_token: Option<String>,
    /// Time `get_action` takes (a slow GPU box).
    pub delay: Duration,
    /// Steps per answered chunk.
    pub horizon: usize,
    /// Radians added per step.
    pub ramp: f32,
    /// The G1 groups (name, joints) it reads as `state.<name>` and answers as `action.<name>`.
    pub groups: Vec<(String, usize)>,
}

impl PeerConfig {
    pub fn g1(endpoint: String) -> Self {
        Self {
            endpoint,
            requests: None,
            api_token: None,
            delay: Duration::ZERO,
            horizon: 16,
            ramp: 0.01,
            groups: ["left_arm", "right_arm", "left_hand", "right_hand"]
                .iter()
                .map(|g| ((*g).to_owned(), 7))
                .collect(),
        }
    }
}

/// Binds `config.endpoint` and serves on the calling thread (its own runtime); `ready` is
/// called once the socket is bound.
pub fn serve(config: &PeerConfig, ready: impl FnOnce()) -> Result<(), GrootError> {
    let transport = |reason: String| GrootError::Transport {
        endpoint: config.endpoint.clone(),
        reason,
    };
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| transport(format!("starting the I/O runtime: {e}")))?;
    runtime.block_on(async {
        let mut socket = zeromq::RepSocket::new();
        socket
            .bind(&config.endpoint)
            .await
            .map_err(|e| transport(format!("binding: {e}")))?;
        ready();
        let mut served = 0;
        while config.requests.is_none_or(|n| served < n) {
            let message = socket
                .recv()
                .await
                .map_err(|e| transport(format!("receiving: {e}")))?;
            let bytes: Vec<u8> = message.into_vec().concat();
            let reply = match codec::from_bytes(&bytes) {
                Ok(request) => answer(config, &request).await,
                Err(e) => error(e.to_string()),
            };
            socket
                .send(zeromq::ZmqMessage::from(codec::to_bytes(&reply)?))
                .await
                .map_err(|e| transport(format!("sending: {e}")))?;
            served += 1;
        }
        Ok(())
    })
}

fn error(text: String) -> Value {
    codec::map(vec![("error", text.into())])
}

/// What the server answers to one decoded request.
async fn answer(config: &PeerConfig, request: &Value) -> Value {
    if let Some(want) = &config.api_token
        && get(request, "api_token").and_then(Value::as_str) != Some(want.as_str())
    {
        return error("Unauthorized: Invalid API token".into());
    }
    let endpoint = get(request, "endpoint")
        .and_then(Value::as_str)
        .unwrap_or("get_action");
    match endpoint {
        "ping" => codec::map(vec![
            ("status", "ok".into()),
            ("message", "Server is running".into()),
        ]),
        "get_modality_config" => codec::map(vec![(
            "video",
            codec::map(vec![(
                "modality_keys",
                Value::Array(vec![g1::VIDEO_KEY.into()]),
            )]),
        )]),
        "get_action" => {
            tokio::time::sleep(config.delay).await;
            get_action(config, get(request, "data").unwrap_or(&Value::Nil)).unwrap_or_else(error)
        }
        other => error(format!("Unknown endpoint: {other}")),
    }
}

/// Checks the observation as the G1 config has it and answers each group's state plus
/// `ramp` per step.
fn get_action(config: &PeerConfig, data: &Value) -> Result<Value, String> {
    let array = |key: &str| -> Result<Array, String> {
        Array::from_value(get(data, key).ok_or(format!("missing {key}"))?)
            .ok_or(format!("{key} is not an array"))?
            .map_err(|e| e.to_string())
    };
    let video = array(g1::VIDEO_KEY)?;
    if !matches!(video, Array::U8(_)) || !matches!(video.shape(), [1, _, _, 3]) {
        return Err(format!(
            "{} has shape {:?}, expected (1, H, W, 3) u8",
            g1::VIDEO_KEY,
            video.shape()
        ));
    }
    let task = get(data, g1::TASK_KEY).and_then(Value::as_array);
    if !task.is_some_and(|t| t.len() == 1 && t[0].is_str()) {
        return Err(format!("{} must be a list of one string", g1::TASK_KEY));
    }
    let mut reply = Vec::new();
    for (group, dim) in &config.groups {
        let state = array(&format!("state.{group}"))?;
        if state.shape() != [1, *dim] {
            return Err(format!(
                "state.{group} has shape {:?}, expected (1, {dim})",
                state.shape()
            ));
        }
        let s = state.to_f32();
        let values: Vec<f32> = (0..config.horizon)
            .flat_map(|t| s.iter().map(move |v| v + config.ramp * t as f32))
            .collect();
        let action = Array::f32(&[config.horizon, *dim], values).map_err(|e| e.to_string())?;
        reply.push((
            Value::from(format!("action.{group}")),
            action.to_value().map_err(|e| e.to_string())?,
        ));
    }
    Ok(Value::Map(reply))
}
