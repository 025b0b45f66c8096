//! Requests to the GR00T policy server: one REQ socket, a timeout per request, and a fresh
//! socket after any failure (a REQ socket that missed its reply cannot send again).

use std::time::Duration;

use zeromq::{Socket, SocketRecv, SocketSend};

use crate::GrootError;
use crate::codec::{self, Value, get};

/// Where the server is and how long to wait for it.
#[derive(Debug, Clone, PartialEq)]
pub struct ClientConfig {
    pub host: String,
    /// The server's port (`run_gr00t_server.py --port`, default 5555).
    pub port: u16,
    /// Per attempt: connecting, sending and receiving the reply.
    pub timeout: Duration,
    /// Further attempts after a timeout or a transport failure (not after a server error).
    pub retries: u32,
    /// Sent as `api_token` when the server was started with one.
    pub api_token: Option<String>,
}

impl Default for ClientConfig {
    fn default() -> Self {
        Self {
            host: "127.0.0.1".into(),
            port: 5555,
            timeout: Duration::from_millis(15_000),
            retries: 1,
            api_token: None,
        }
    }
}

/// A blocking client (it owns a small async runtime for the socket).
pub struct GrootClient {
    config: ClientConfig,
    endpoint: String,
    runtime: tokio::runtime::Runtime,
    socket: Option<zeromq::ReqSocket>,
}

impl GrootClient {
    pub fn new(config: ClientConfig) -> Result<Self, GrootError> {
        let endpoint = format!("tcp://{}:{}", config.host, config.port);
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| GrootError::Transport {
                endpoint: endpoint.clone(),
                reason: format!("starting the I/O runtime: {e}"),
            })?;
        Ok(Self {
            config,
            endpoint,
            runtime,
            socket: None,
        })
    }

    pub fn endpoint(&self) -> &str {
        &self.endpoint
    }

    /// `ping`: the server answers `{"status": "ok", …}`.
    pub fn ping(&mut self) -> Result<Value, GrootError> {
        self.call("ping", None)
    }

    /// `get_modality_config`: the keys and shapes the served policy expects.
    pub fn modality_config(&mut self) -> Result<Value, GrootError> {
        self.call("get_modality_config", None)
    }

    /// `get_action` with an observation map (see [`crate::g1::observation`]).
    pub fn get_action(&mut self, observation: Value) -> Result<Value, GrootError> {
        self.call("get_action", Some(observation))
    }

    /// One request: `{"endpoint": …, "data": …, "api_token": …}`, retried after timeouts and
    /// transport failures; a reply with an `error` key is a [`GrootError::Server`].
    pub fn call(&mut self, endpoint: &str, data: Option<Value>) -> Result<Value, GrootError> {
        let mut request = vec![("endpoint", Value::from(endpoint))];
        if let Some(data) = data {
            request.push(("data", data));
        }
        if let Some(token) = &self.config.api_token {
            request.push(("api_token", Value::from(token.as_str())));
        }
        let bytes = codec::to_bytes(&codec::map(request))?;
        let mut last = None;
        for attempt in 0..=self.config.retries {
            match self.exchange(&bytes) {
                Ok(reply) => {
                    let reply = codec::from_bytes(&reply)?;
                    if let Some(error) = get(&reply, "error") {
                        let text = error
                            .as_str()
                            .map_or_else(|| error.to_string(), str::to_owned);
                        return Err(GrootError::Server(text));
                    }
                    return Ok(reply);
                }
                Err(e) => {
                    tracing::warn!("{endpoint} attempt {}: {e}", attempt + 1);
                    // The REQ socket is stuck waiting for a reply that never came.
                    self.socket = None;
                    last = Some(e);
                }
            }
        }
        Err(last.expect("at least one attempt"))
    }

    /// Sends one request and waits for its reply, connecting first when needed.
    fn exchange(&mut self, request: &[u8]) -> Result<Vec<u8>, GrootError> {
        let timeout = self.config.timeout;
        let endpoint = self.endpoint.clone();
        let transport = |reason: String| GrootError::Transport {
            endpoint: endpoint.clone(),
            reason,
        };
        let timed_out = || GrootError::Timeout {
            endpoint: endpoint.clone(),
            timeout_ms: timeout.as_millis() as u64,
        };
        let socket = self.socket.take();
        let message = zeromq::ZmqMessage::from(request.to_vec());
        let (socket, reply) = self.runtime.block_on(async {
            let attempt = async {
                let mut socket = match socket {
                    Some(s) => s,
                    None => {
                        let mut s = zeromq::ReqSocket::new();
                        s.connect(&endpoint)
                            .await
                            .map_err(|e| transport(format!("connecting: {e}")))?;
                        s
                    }
                };
                socket
                    .send(message)
                    .await
                    .map_err(|e| transport(format!("sending: {e}")))?;
                let reply = socket
                    .recv()
                    .await
                    .map_err(|e| transport(format!("receiving: {e}")))?;
                Ok::<_, GrootError>((socket, reply))
            };
            match tokio::time::timeout(timeout, attempt).await {
                Ok(result) => result,
                Err(_) => Err(timed_out()),
            }
        })?;
        self.socket = Some(socket);
        let frames = reply.into_vec();
        match frames.as_slice() {
            [one] => Ok(one.to_vec()),
            _ => Err(transport(format!(
                "a reply of {} frames (GR00T sends one)",
                frames.len()
            ))),
        }
    }
}
