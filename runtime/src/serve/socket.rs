//! The server's Unix socket: JSON lines, one request per line, each
//! answered by one line; many requests per connection. `{"cmd":"subscribe"}`
//! makes the connection an event stream as well: every event from then on
//! is written to it as a line of its own (`{"event": …}`), between the
//! replies to any further requests (`{"ok": …}`).
//!
//! A request longer than [`MAX_REQUEST_BYTES`] gets an error reply and the
//! connection is closed (the rest of the line is never read); one that is
//! not JSON gets an error reply. Neither touches the server or the robot.

use std::{
    io::{BufRead, BufReader, Read, Write},
    os::unix::net::UnixStream,
    path::{Path, PathBuf},
    sync::{Arc, Mutex},
};

use serde_json::{Value, json};

use super::{MAX_REQUEST_BYTES, Server};

/// Keeps the socket file while the server lasts; removes it after.
pub struct SocketGuard {
    path: PathBuf,
}

impl Drop for SocketGuard {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Serves `server` on a Unix socket at `path`, from threads of its own.
pub fn serve(server: &Server, path: &Path) -> Result<SocketGuard, String> {
    let listener = crate::exec::bind_unix(path, "an eima server's socket")?;
    let server = server.clone();
    crate::exec::accept_on(listener, "eima-serve", move |stream| connection(stream, server.clone()))?;
    Ok(SocketGuard { path: path.to_path_buf() })
}

/// Writes one line (replies and events share the stream).
fn send(out: &Mutex<UnixStream>, value: &str) -> bool {
    let Ok(mut out) = out.lock() else { return false };
    out.write_all(value.as_bytes()).and_then(|()| out.write_all(b"\n")).is_ok()
}

/// Reads one line of at most [`MAX_REQUEST_BYTES`]: `Ok(None)` at the end,
/// `Err(())` for a longer one.
fn read_line(reader: &mut BufReader<UnixStream>, buf: &mut Vec<u8>) -> Result<Option<()>, ()> {
    buf.clear();
    let limit = MAX_REQUEST_BYTES as u64 + 1;
    match reader.by_ref().take(limit).read_until(b'\n', buf) {
        Ok(0) => Ok(None),
        Ok(_) if buf.last() == Some(&b'\n') => Ok(Some(())),
        Ok(n) if (n as u64) < limit => Ok(Some(())), // the last line, without its newline
        Ok(_) => Err(()),
        Err(_) => Ok(None),
    }
}

fn connection(stream: UnixStream, server: Server) {
    let Ok(out) = stream.try_clone() else { return };
    let out = Arc::new(Mutex::new(out));
    let mut reader = BufReader::new(stream);
    let mut buf = Vec::new();
    loop {
        match read_line(&mut reader, &mut buf) {
            Ok(None) => return,
            Err(()) => {
                let error = format!(
                    "the request is longer than {} MiB (an action may be up to 16 MiB): it was not read; the connection is closed",
                    MAX_REQUEST_BYTES >> 20
                );
                send(&out, &json!({"ok": false, "error": error}).to_string());
                return;
            }
            Ok(Some(())) => {}
        }
        let line = String::from_utf8_lossy(&buf);
        if line.trim().is_empty() {
            continue;
        }
        let reply = match serde_json::from_str::<Value>(&line) {
            Ok(request) if request.get("cmd").and_then(Value::as_str) == Some("subscribe") => {
                subscribe(&server, out.clone());
                json!({"ok": true, "subscribed": true})
            }
            Ok(request) if request.is_object() => server.handle(&request),
            Ok(_) => json!({"ok": false, "error": "a request is a JSON object, e.g. {\"cmd\":\"status\"}"}),
            Err(e) => {
                json!({"ok": false, "error": format!("not JSON ({e}); send one JSON object per line, e.g. {{\"cmd\":\"status\"}}")})
            }
        };
        if !send(&out, &reply.to_string()) {
            return;
        }
    }
}

/// Forwards every event to the connection, from a thread of its own, until
/// the connection closes.
fn subscribe(server: &Server, out: Arc<Mutex<UnixStream>>) {
    let events = server.subscribe();
    let _ = std::thread::Builder::new().name("eima-serve-events".to_owned()).spawn(move || {
        while let Ok(line) = events.recv() {
            if !send(&out, &line) {
                return;
            }
        }
    });
}
