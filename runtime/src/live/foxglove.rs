//! A Foxglove WebSocket server (protocol `foxglove.websocket.v1`), the live
//! view the Foxglove app and Lichtblick connect to.
//!
//! What it speaks: the handshake must offer the `foxglove.websocket.v1`
//! subprotocol (anything else is refused with an HTTP 400 saying so); a new
//! client gets `serverInfo` (no capabilities) and one `advertise` of every
//! channel known so far, and each channel advertised later; it may
//! `subscribe` and `unsubscribe`, and receives `messageData` binary frames
//! (opcode 0x01, u32 LE subscription id, u64 LE log time in ns, the JSON
//! payload) of the channels it subscribed to. A request it cannot take gets
//! a `status` (level 2, error) and the connection stays up.
//!
//! Threads: one accepts connections; each client has one that does its
//! handshake, reads its requests and writes what was queued for it. The
//! publisher only copies a message into a subscriber's bounded queue: a full
//! queue (a client that does not keep up) drops the message and counts it
//! ([`FoxgloveServer::dropped`]); nothing waits for a client. The server
//! serves until the process ends.

use std::{
    collections::HashMap,
    io,
    net::{SocketAddr, TcpListener, TcpStream},
    sync::{
        Arc, Mutex, MutexGuard, PoisonError,
        atomic::{AtomicU64, Ordering},
    },
    thread,
    time::{Duration, SystemTime, UNIX_EPOCH},
};

use crossbeam_queue::ArrayQueue;
use serde::Deserialize;
use serde_json::json;
use tungstenite::{
    HandshakeError, Message, WebSocket,
    handshake::server::{ErrorResponse, Request, Response},
    http::{HeaderValue, StatusCode, header},
    protocol::WebSocketConfig,
};

use super::LiveSink;

/// The WebSocket subprotocol this server speaks, and the only one it accepts.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";
/// Messages waiting for one client before further ones are dropped.
const CLIENT_QUEUE: usize = 1024;
/// How long a client's thread waits for the client's next request before it
/// writes what was queued: the most a message waits while the client is idle.
const POLL: Duration = Duration::from_millis(5);
/// How long a client's thread waits for a socket that takes no more bytes
/// before it reads the client's requests again.
const WRITE_WAIT: Duration = Duration::from_millis(50);
/// How long a connection may take to complete its handshake.
const HANDSHAKE_WAIT: Duration = Duration::from_secs(5);

/// Why the live view could not start.
#[derive(Debug, thiserror::Error)]
pub enum FoxgloveError {
    /// The listening socket could not be opened.
    #[error(
        "cannot listen for Foxglove clients on {addr}: {source}; if another program (another `eima serve`?) holds \
         that port, choose another one (port 0 takes any free port)"
    )]
    Bind {
        /// The address asked for.
        addr: String,
        /// The I/O error.
        source: io::Error,
    },
    /// The thread that accepts clients could not be started.
    #[error("cannot start the thread that accepts Foxglove clients: {source}")]
    Spawn {
        /// The I/O error.
        source: io::Error,
    },
}

/// A Foxglove WebSocket server; clones share it.
#[derive(Clone)]
pub struct FoxgloveServer {
    shared: Arc<Shared>,
}

/// What the publisher, the accepting thread and the clients' threads share.
struct Shared {
    local_addr: SocketAddr,
    /// The `serverInfo` message, the same for every client.
    server_info: String,
    /// The channels; a channel's id is its index.
    channels: Mutex<Vec<Channel>>,
    clients: Mutex<Vec<Arc<Client>>>,
    dropped: AtomicU64,
}

struct Channel {
    topic: String,
    schema_name: String,
    schema: String,
}

/// One connected client, as the publisher sees it.
struct Client {
    /// `messageData` frames to write, each with the subscription it was made for.
    data: ArrayQueue<Outgoing>,
    /// JSON messages to write (advertisements, statuses): never dropped.
    control: Mutex<Vec<String>>,
    /// Channel id → the client's subscription id (one subscription a channel).
    subscriptions: Mutex<HashMap<u32, u32>>,
}

struct Outgoing {
    channel: u32,
    subscription: u32,
    frame: Vec<u8>,
}

/// A request from a client (the ones this server handles).
#[derive(Deserialize)]
#[serde(tag = "op", rename_all = "camelCase")]
enum ClientRequest {
    Subscribe {
        subscriptions: Vec<SubscriptionRequest>,
    },
    #[serde(rename_all = "camelCase")]
    Unsubscribe {
        subscription_ids: Vec<u32>,
    },
}

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct SubscriptionRequest {
    id: u32,
    channel_id: u32,
}

/// A lock that a panic elsewhere does not make unusable (the data guarded
/// here stays consistent between statements).
fn lock<T>(mutex: &Mutex<T>) -> MutexGuard<'_, T> {
    mutex.lock().unwrap_or_else(PoisonError::into_inner)
}

impl FoxgloveServer {
    /// Listens on `addr` (e.g. `"127.0.0.1:8765"`; port 0 takes any free
    /// port) and serves Foxglove clients from a thread of its own; `name` is
    /// what the clients show as the server's.
    pub fn start(addr: &str, name: &str) -> Result<FoxgloveServer, FoxgloveError> {
        let bind_error = |source| FoxgloveError::Bind { addr: addr.to_owned(), source };
        let listener = TcpListener::bind(addr).map_err(bind_error)?;
        let local_addr = listener.local_addr().map_err(bind_error)?;
        let started_ms = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_millis());
        let server_info = json!({
            "op": "serverInfo",
            "name": name,
            "capabilities": [],
            "supportedEncodings": [],
            "metadata": {},
            "sessionId": started_ms.to_string(),
        });
        let shared = Arc::new(Shared {
            local_addr,
            server_info: server_info.to_string(),
            channels: Mutex::new(Vec::new()),
            clients: Mutex::new(Vec::new()),
            dropped: AtomicU64::new(0),
        });
        let accepting = shared.clone();
        thread::Builder::new()
            .name("foxglove-accept".into())
            .spawn(move || accept(listener, accepting))
            .map_err(|source| FoxgloveError::Spawn { source })?;
        Ok(FoxgloveServer { shared })
    }

    /// The address it listens on (the port chosen, when asked for port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.shared.local_addr
    }

    /// Clients connected now (past their handshake).
    pub fn clients(&self) -> usize {
        lock(&self.shared.clients).len()
    }

    /// Messages dropped because a client could not keep up, over all clients.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }

    /// Clients subscribed to `channel` now.
    #[cfg(test)]
    fn subscribers(&self, channel: u32) -> usize {
        lock(&self.shared.clients).iter().filter(|c| lock(&c.subscriptions).contains_key(&channel)).count()
    }
}

impl LiveSink for FoxgloveServer {
    /// The first declaration of a topic sets its schema; later ones only
    /// return its id.
    fn advertise(&self, topic: &str, schema_name: &str, schema: &str) -> u32 {
        let mut channels = lock(&self.shared.channels);
        if let Some(id) = channels.iter().position(|c| c.topic == topic) {
            return id as u32;
        }
        let id = channels.len() as u32;
        channels.push(Channel {
            topic: topic.to_owned(),
            schema_name: schema_name.to_owned(),
            schema: schema.to_owned(),
        });
        let advertisement = advertise_message(channels.iter().enumerate().skip(id as usize));
        for client in lock(&self.shared.clients).iter() {
            lock(&client.control).push(advertisement.clone());
        }
        id
    }

    fn publish(&self, channel: u32, log_time_ns: u64, payload: &[u8]) {
        for client in lock(&self.shared.clients).iter() {
            let Some(&subscription) = lock(&client.subscriptions).get(&channel) else { continue };
            if client.data.is_full() {
                self.shared.dropped.fetch_add(1, Ordering::Relaxed);
                continue;
            }
            let mut frame = Vec::with_capacity(13 + payload.len());
            frame.push(0x01);
            frame.extend_from_slice(&subscription.to_le_bytes());
            frame.extend_from_slice(&log_time_ns.to_le_bytes());
            frame.extend_from_slice(payload);
            if client.data.push(Outgoing { channel, subscription, frame }).is_err() {
                self.shared.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

/// An `advertise` message of `channels` (id, channel).
fn advertise_message<'a>(channels: impl Iterator<Item = (usize, &'a Channel)>) -> String {
    let channels: Vec<_> = channels
        .map(|(id, c)| {
            json!({"id": id, "topic": c.topic, "encoding": "json", "schemaName": c.schema_name,
                   "schema": c.schema, "schemaEncoding": "jsonschema"})
        })
        .collect();
    json!({"op": "advertise", "channels": channels}).to_string()
}

fn status_message(level: u8, message: &str) -> String {
    json!({"op": "status", "level": level, "message": message}).to_string()
}

fn accept(listener: TcpListener, shared: Arc<Shared>) {
    for stream in listener.incoming() {
        match stream {
            Ok(stream) => {
                let shared = shared.clone();
                let spawned =
                    thread::Builder::new().name("foxglove-client".into()).spawn(move || serve(&shared, stream));
                if let Err(e) = spawned {
                    tracing::warn!("live view: cannot start a thread for a new client: {e}");
                }
            }
            Err(e) => {
                // Out of file descriptors, most likely: wait rather than spin.
                tracing::warn!("live view: cannot accept a client: {e}");
                thread::sleep(Duration::from_millis(100));
            }
        }
    }
}

/// The handshake's check: the client must offer [`SUBPROTOCOL`], and the
/// answer names it.
fn choose_subprotocol(request: &Request, mut response: Response) -> Result<Response, ErrorResponse> {
    let offered = request
        .headers()
        .get_all(header::SEC_WEBSOCKET_PROTOCOL)
        .iter()
        .filter_map(|value| value.to_str().ok())
        .flat_map(|value| value.split(','))
        .any(|protocol| protocol.trim() == SUBPROTOCOL);
    if offered {
        response.headers_mut().insert(header::SEC_WEBSOCKET_PROTOCOL, HeaderValue::from_static(SUBPROTOCOL));
        return Ok(response);
    }
    let body = format!(
        "This is eima's live view, a Foxglove WebSocket server: it speaks only the {SUBPROTOCOL} subprotocol \
         (Sec-WebSocket-Protocol). Open it in Foxglove or Lichtblick as a Foxglove WebSocket connection.\n"
    );
    let mut refusal = ErrorResponse::new(None);
    *refusal.status_mut() = StatusCode::BAD_REQUEST;
    let headers = refusal.headers_mut();
    headers.insert(header::CONTENT_TYPE, HeaderValue::from_static("text/plain; charset=utf-8"));
    headers.insert(header::CONTENT_LENGTH, HeaderValue::from(body.len()));
    headers.insert(header::CONNECTION, HeaderValue::from_static("close"));
    *refusal.body_mut() = Some(body);
    Err(refusal)
}

/// One client's thread: handshake, then requests and queued messages until
/// the connection ends; then the client is forgotten.
fn serve(shared: &Shared, stream: TcpStream) {
    let peer = stream.peer_addr().map_or_else(|_| "a client".to_owned(), |a| a.to_string());
    if let Err(e) = stream.set_read_timeout(Some(HANDSHAKE_WAIT)).and(stream.set_write_timeout(Some(HANDSHAKE_WAIT))) {
        tracing::warn!("live view: {peer}: {e}");
        return;
    }
    // Clients' requests are small; this bounds what one can make us hold.
    let config = WebSocketConfig::default().max_message_size(Some(1 << 20)).max_frame_size(Some(1 << 20));
    let mut ws = match tungstenite::accept_hdr_with_config(stream, choose_subprotocol, Some(config)) {
        Ok(ws) => ws,
        Err(HandshakeError::Failure(e)) => return tracing::info!("live view: refused {peer}: {e}"),
        Err(HandshakeError::Interrupted(_)) => {
            return tracing::info!("live view: {peer} did not complete the handshake");
        }
    };
    let socket = ws.get_ref();
    // No Nagle delay: what was queued is written in one go each turn anyway.
    let configured = socket.set_nodelay(true).and(socket.set_read_timeout(Some(POLL)));
    if let Err(e) = configured.and(socket.set_write_timeout(Some(WRITE_WAIT))) {
        return tracing::warn!("live view: {peer}: {e}");
    }
    let client = Arc::new(Client {
        data: ArrayQueue::new(CLIENT_QUEUE),
        control: Mutex::new(Vec::new()),
        subscriptions: Mutex::new(HashMap::new()),
    });
    {
        // Under the channels' lock: no channel is advertised twice or missed.
        let channels = lock(&shared.channels);
        lock(&client.control).extend([shared.server_info.clone(), advertise_message(channels.iter().enumerate())]);
        lock(&shared.clients).push(client.clone());
    }
    tracing::info!("live view: {peer} connected");
    let end = converse(shared, &client, &mut ws);
    lock(&shared.clients).retain(|c| !Arc::ptr_eq(c, &client));
    match end {
        Ok(()) | Err(tungstenite::Error::ConnectionClosed) => tracing::info!("live view: {peer} disconnected"),
        Err(e) => tracing::info!("live view: {peer} dropped: {e}"),
    }
}

/// `Ok(true)` when the socket would take no more bytes now (what was given
/// is kept by tungstenite and written first next time).
fn would_block(result: tungstenite::Result<()>) -> tungstenite::Result<bool> {
    match result {
        Ok(()) => Ok(false),
        Err(tungstenite::Error::Io(e)) if matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut) => {
            Ok(true)
        }
        Err(e) => Err(e),
    }
}

fn converse(shared: &Shared, client: &Client, ws: &mut WebSocket<TcpStream>) -> tungstenite::Result<()> {
    let mut blocked = false;
    loop {
        if blocked {
            blocked = would_block(ws.flush())?;
        }
        if !blocked {
            blocked = write_queued(client, ws)?;
        }
        let reply = match ws.read() {
            Ok(Message::Text(text)) => handle(shared, client, text.as_str()),
            Ok(Message::Binary(_)) => {
                vec![status_message(2, "this server takes no binary messages (it has no clientPublish capability)")]
            }
            Ok(_) => Vec::new(), // ping, pong, close: tungstenite answers them
            Err(e) => {
                would_block(Err(e))?;
                Vec::new()
            }
        };
        // A client that sends bad requests and reads nothing: its statuses are dropped.
        let mut control = lock(&client.control);
        if control.len() < CLIENT_QUEUE {
            control.extend(reply);
        }
    }
}

/// Writes the queued JSON messages, then the queued `messageData` of live
/// subscriptions; `Ok(true)` when the socket took no more.
fn write_queued(client: &Client, ws: &mut WebSocket<TcpStream>) -> tungstenite::Result<bool> {
    if !ws.can_write() {
        // Closing: only the close handshake is left to write.
        return would_block(ws.flush());
    }
    let control = std::mem::take(&mut *lock(&client.control));
    let mut control = control.into_iter();
    while let Some(text) = control.next() {
        if would_block(ws.write(Message::text(text)))? {
            // Keep the ones not yet given to tungstenite, ahead of newer ones.
            let mut queued = lock(&client.control);
            let newer = std::mem::replace(&mut *queued, control.collect());
            queued.extend(newer);
            return Ok(true);
        }
    }
    while let Some(message) = client.data.pop() {
        // Queued before an unsubscribe: not for this client any more.
        if lock(&client.subscriptions).get(&message.channel) != Some(&message.subscription) {
            continue;
        }
        if would_block(ws.write(Message::binary(message.frame)))? {
            return Ok(true);
        }
    }
    would_block(ws.flush())
}

/// Carries out one request; what to answer.
fn handle(shared: &Shared, client: &Client, text: &str) -> Vec<String> {
    let request = match serde_json::from_str::<ClientRequest>(text) {
        Ok(request) => request,
        Err(e) => {
            return vec![status_message(
                2,
                &format!("ignored a request: {e} (this server takes `subscribe` and `unsubscribe` JSON requests)"),
            )];
        }
    };
    let channels = lock(&shared.channels).len();
    let mut subscriptions = lock(&client.subscriptions);
    let mut reply = Vec::new();
    match request {
        ClientRequest::Subscribe { subscriptions: wanted } => {
            for SubscriptionRequest { id, channel_id } in wanted {
                let refusal = if channel_id as usize >= channels {
                    format!("cannot subscribe to channel {channel_id}: no such channel was advertised")
                } else if let Some(existing) = subscriptions.get(&channel_id) {
                    format!("cannot subscribe to channel {channel_id} again: subscription {existing} has it")
                } else if let Some((other, _)) = subscriptions.iter().find(|(_, s)| **s == id) {
                    format!("subscription id {id} is in use (for channel {other}): unsubscribe it first")
                } else {
                    subscriptions.insert(channel_id, id);
                    continue;
                };
                reply.push(status_message(2, &refusal));
            }
        }
        ClientRequest::Unsubscribe { subscription_ids } => {
            for id in subscription_ids {
                let before = subscriptions.len();
                subscriptions.retain(|_, s| *s != id);
                if subscriptions.len() == before {
                    reply.push(status_message(1, &format!("cannot unsubscribe {id}: no such subscription")));
                }
            }
        }
    }
    reply
}

#[cfg(test)]
mod tests {
    use std::io::{Read, Write};

    use tungstenite::client::IntoClientRequest;

    use super::*;

    fn started() -> FoxgloveServer {
        FoxgloveServer::start("127.0.0.1:0", "eima test").expect("a server on a free port")
    }

    fn connect(server: &FoxgloveServer) -> WebSocket<TcpStream> {
        let stream = TcpStream::connect(server.local_addr()).expect("connect");
        stream.set_read_timeout(Some(Duration::from_secs(5))).expect("timeout");
        let mut request = format!("ws://{}", server.local_addr()).into_client_request().expect("request");
        let offered = HeaderValue::from_static("other.v2, foxglove.websocket.v1");
        request.headers_mut().insert(header::SEC_WEBSOCKET_PROTOCOL, offered);
        let (ws, response) = tungstenite::client(request, stream).expect("handshake");
        assert_eq!(response.headers()[header::SEC_WEBSOCKET_PROTOCOL], SUBPROTOCOL);
        ws
    }

    /// A client past the greeting of a server with one channel: its
    /// `serverInfo` and `advertise`.
    fn greeted(server: &FoxgloveServer) -> WebSocket<TcpStream> {
        let mut ws = connect(server);
        read_json(&mut ws);
        read_json(&mut ws);
        ws
    }

    fn read_json(ws: &mut WebSocket<TcpStream>) -> serde_json::Value {
        match ws.read().expect("a message") {
            Message::Text(text) => serde_json::from_str(text.as_str()).expect("JSON"),
            other => panic!("expected a JSON message, got {other:?}"),
        }
    }

    fn read_binary(ws: &mut WebSocket<TcpStream>) -> Vec<u8> {
        match ws.read().expect("a message") {
            Message::Binary(data) => data.to_vec(),
            other => panic!("expected a binary message, got {other:?}"),
        }
    }

    fn send(ws: &mut WebSocket<TcpStream>, request: serde_json::Value) {
        ws.send(Message::text(request.to_string())).expect("send");
    }

    fn wait_until(what: &str, done: impl Fn() -> bool) {
        let deadline = std::time::Instant::now() + Duration::from_secs(5);
        while !done() {
            assert!(std::time::Instant::now() < deadline, "timed out waiting until {what}");
            thread::sleep(Duration::from_millis(2));
        }
    }

    fn message_data(subscription: u32, log_time_ns: u64, payload: &[u8]) -> Vec<u8> {
        [&[1u8][..], &subscription.to_le_bytes(), &log_time_ns.to_le_bytes(), payload].concat()
    }

    #[test]
    fn a_subscriber_gets_the_messages_of_its_channel_only() {
        let server = started();
        let state = server.advertise("/state", "eima.StateEntry", r#"{"type":"object"}"#);
        let sensor = server.advertise("/sensor/force", "eima.Values", "{}");
        assert_eq!(server.advertise("/state", "eima.StateEntry", r#"{"type":"object"}"#), state);
        let mut ws = connect(&server);
        let info = read_json(&mut ws);
        assert_eq!(info["op"], "serverInfo");
        assert_eq!(info["name"], "eima test");
        assert_eq!(info["capabilities"], json!([]));
        assert!(info["sessionId"].is_string());
        let advertised = read_json(&mut ws);
        assert_eq!(advertised["op"], "advertise");
        assert_eq!(
            advertised["channels"][0],
            json!({"id": state, "topic": "/state", "encoding": "json", "schemaName": "eima.StateEntry",
                   "schema": r#"{"type":"object"}"#, "schemaEncoding": "jsonschema"})
        );
        assert_eq!(advertised["channels"][1]["topic"], "/sensor/force");
        wait_until("the client is counted", || server.clients() == 1);
        let later = server.advertise("/command/arm", "eima.Command", "{}");
        let advertised = read_json(&mut ws);
        assert_eq!(advertised["channels"].as_array().map(Vec::len), Some(1));
        assert_eq!(advertised["channels"][0]["id"], later);

        send(&mut ws, json!({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": state}]}));
        wait_until("the subscription is made", || server.subscribers(state) == 1);
        server.publish(sensor, 1, br#"{"values":[1]}"#);
        server.publish(state, 10, br#"{"state":"approach"}"#);
        server.publish(sensor, 11, br#"{"values":[2]}"#);
        server.publish(state, 20, br#"{"state":"grasp"}"#);
        assert_eq!(read_binary(&mut ws), message_data(7, 10, br#"{"state":"approach"}"#));
        assert_eq!(read_binary(&mut ws), message_data(7, 20, br#"{"state":"grasp"}"#));
        ws.get_ref().set_read_timeout(Some(Duration::from_millis(200))).expect("timeout");
        assert!(matches!(ws.read(), Err(tungstenite::Error::Io(_))), "nothing more was published on /state");

        send(&mut ws, json!({"op": "unsubscribe", "subscriptionIds": [7]}));
        wait_until("the subscription is gone", || server.subscribers(state) == 0);
        server.publish(state, 30, b"{}");
        assert!(matches!(ws.read(), Err(tungstenite::Error::Io(_))), "no messages after unsubscribing");
        assert_eq!(server.dropped(), 0);
        drop(ws);
        wait_until("the client is forgotten", || server.clients() == 0);
    }

    #[test]
    fn a_client_without_the_subprotocol_is_refused() {
        let server = started();
        let mut stream = TcpStream::connect(server.local_addr()).expect("connect");
        stream.set_read_timeout(Some(Duration::from_secs(5))).expect("timeout");
        let request = "GET / HTTP/1.1\r\nHost: localhost\r\nConnection: Upgrade\r\nUpgrade: websocket\r\n\
                       Sec-WebSocket-Version: 13\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\r\n";
        stream.write_all(request.as_bytes()).expect("write");
        let mut answer = String::new();
        stream.read_to_string(&mut answer).expect("the refusal, then the end of the connection");
        assert!(answer.starts_with("HTTP/1.1 400"), "{answer}");
        assert!(answer.contains("it speaks only the foxglove.websocket.v1 subprotocol"), "{answer}");
        assert_eq!(server.clients(), 0);
    }

    #[test]
    fn a_bad_request_gets_an_error_status_and_the_connection_stays_up() {
        let server = started();
        let state = server.advertise("/state", "eima.StateEntry", "{}");
        let mut ws = greeted(&server);
        let status_after = |ws: &mut WebSocket<TcpStream>, request: Message| {
            ws.send(request).expect("send");
            let status = read_json(ws);
            assert_eq!((&status["op"], &status["level"]), (&json!("status"), &json!(2)), "{status}");
            status["message"].as_str().unwrap_or_default().to_owned()
        };
        let message = status_after(&mut ws, Message::text("{not json"));
        assert!(message.contains("key must be a string"), "{message}");
        let message = status_after(&mut ws, Message::text(r#"{"op":"getParameters","parameterNames":[]}"#));
        assert!(message.contains("unknown variant `getParameters`"), "{message}");
        let message = status_after(&mut ws, Message::binary(vec![1, 2, 3]));
        assert!(message.contains("no binary messages"), "{message}");
        let subscribe = |id: u32, channel: u32| {
            Message::text(json!({"op": "subscribe", "subscriptions": [{"id": id, "channelId": channel}]}).to_string())
        };
        let message = status_after(&mut ws, subscribe(1, 99));
        assert!(message.contains("no such channel"), "{message}");

        ws.send(subscribe(1, state)).expect("send");
        wait_until("the subscription is made", || server.subscribers(state) == 1);
        let message = status_after(&mut ws, subscribe(2, state));
        assert!(message.contains("subscription 1 has it"), "{message}");
        server.publish(state, 5, b"{}");
        assert_eq!(read_binary(&mut ws), message_data(1, 5, b"{}"));
    }

    #[test]
    fn a_client_that_does_not_read_loses_messages_and_the_publisher_does_not_wait() {
        let server = started();
        let state = server.advertise("/state", "eima.StateEntry", "{}");
        let mut ws = greeted(&server);
        send(&mut ws, json!({"op": "subscribe", "subscriptions": [{"id": 0, "channelId": state}]}));
        wait_until("the subscription is made", || server.subscribers(state) == 1);
        // 4000 × 16 KiB = 64 MiB: far more than the queue (1024 messages)
        // and the sockets' buffers hold while the client reads nothing.
        let payload = vec![b' '; 16 << 10];
        for t in 0..4000 {
            server.publish(state, t, &payload);
        }
        assert!(server.dropped() >= 1000, "dropped {}", server.dropped());
        assert_eq!(server.clients(), 1);
        drop(ws);
    }

    /// The Python client of the integration tests against this server: run
    /// with `PYTHONPATH` holding `websockets` (runtime/tests/python-requirements.txt):
    /// `cargo test -p eima-runtime --lib live:: -- --ignored`.
    #[test]
    #[ignore = "needs python3 and the websockets package"]
    fn the_python_client_reads_what_is_published() {
        let server = started();
        let state = server.advertise("/state", "eima.StateEntry", r#"{"type":"object"}"#);
        let sensor = server.advertise("/sensor/force", "eima.Values", "{}");
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/clients/foxglove_subscribe.py");
        let mut child = std::process::Command::new("python3")
            .args([script, &format!("ws://{}", server.local_addr()), "/state", "10", "3"])
            .stdout(std::process::Stdio::piped())
            .spawn()
            .expect("python3");
        let mut t = 0;
        while child.try_wait().expect("wait").is_none() {
            t += 1;
            server.publish(sensor, t, br#"{"values":[0.5]}"#);
            server.publish(state, t, format!(r#"{{"state":"s{t}"}}"#).as_bytes());
            thread::sleep(Duration::from_millis(10));
        }
        let output = child.wait_with_output().expect("output");
        assert!(output.status.success(), "{:?}", output.status);
        let report: serde_json::Value = serde_json::from_slice(&output.stdout).expect("one JSON object");
        assert_eq!(report["server"], "eima test");
        assert_eq!(report["topics"], json!(["/state", "/sensor/force"]));
        let messages = report["messages"].as_array().expect("messages");
        assert_eq!(messages.len(), 3);
        for m in messages {
            assert_eq!(m["topic"], "/state");
            assert_eq!(m["payload"]["state"], format!("s{}", m["log_time_ns"]));
        }
    }
}
