//! The live view of `stream --http ADDR`: a page (`live.html`, no build step, no external
//! resources) that draws the current skeletons, the top classes as bars, latency and drop
//! counters, fed by server-sent events from every stream the server receives.
//!
//! - `GET /`: the page (`/?snapshot`: the latest event, then it stops listening, for
//!   screenshots). `GET /layout`: the run's views (joint names, parents, whether y points
//!   up). `GET /events`: `text/event-stream`, one `data: {...}` event per prediction (and, from
//!   a camera or video, per estimated frame); a new subscriber gets the latest event at once,
//!   and a comment every 15 s keeps idle connections open. `GET /frame.jpg`: the latest camera
//!   frame with its skeletons and the top class drawn (404 before the first; events carry
//!   `"image": N`, its number).
//! - Each prediction is published to a one-value cell ([`Live::publish`]): subscribers that are
//!   slow skip to the newest, so the view never holds up recognition or grows memory.

use anyhow::{Context, Result};
use serde_json::{json, Value};
use skelfuse_nn::run::encoder::EncoderState;
use std::io::Write;
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

const PAGE: &str = include_str!("live.html");

/// Most live-view connections served at once.
const MAX_VIEWERS: usize = 16;

#[derive(Default)]
struct State {
    seq: u64,
    last: Option<String>,
    /// The fields of the latest event, as [`Live::merge`] builds it.
    fields: serde_json::Map<String, Value>,
    /// The latest camera frame, JPEG.
    image: Option<Arc<Vec<u8>>>,
    /// How many camera frames were set, and how many of them had been fetched when the last
    /// `GET /frame.jpg` came.
    images_set: u64,
    images_fetched: u64,
    viewers: usize,
}

/// The latest prediction, for the live view's subscribers.
#[derive(Clone, Default)]
pub struct Live(Arc<(Mutex<State>, Condvar)>);

impl Live {
    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        self.0 .0.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Makes `event` the latest (what [`Live::merge`] patches next); wakes the subscribers.
    pub fn publish(&self, event: &Value) {
        let mut s = self.lock();
        s.seq += 1;
        s.last = Some(event.to_string());
        s.fields = event.as_object().cloned().unwrap_or_default();
        self.0 .1.notify_all();
    }

    /// Sets `patch`'s fields in the latest event (the others stay) and publishes it.
    pub fn merge(&self, patch: &Value) {
        let mut s = self.lock();
        if let Value::Object(m) = patch {
            for (k, v) in m {
                s.fields.insert(k.clone(), v.clone());
            }
        }
        s.seq += 1;
        s.last = Some(Value::Object(s.fields.clone()).to_string());
        self.0 .1.notify_all();
    }

    /// Makes `jpeg` the latest camera frame.
    pub fn set_image(&self, jpeg: Vec<u8>) {
        let mut s = self.lock();
        s.image = Some(Arc::new(jpeg));
        s.images_set += 1;
    }

    /// Whether a page (an `/events` subscriber) is connected.
    pub fn watching(&self) -> bool {
        self.lock().viewers > 0
    }

    /// Waits up to `timeout` until the latest camera frame has been fetched, or nobody watches:
    /// frames are drawn at the rate the page asks for them.
    pub fn wait_fetched(&self, timeout: Duration) {
        let s = self.lock();
        let _ = self.0 .1.wait_timeout_while(s, timeout, |s| s.viewers > 0 && s.images_fetched < s.images_set);
    }

    /// The latest camera frame, counted as fetched.
    fn fetch_image(&self) -> Option<Arc<Vec<u8>>> {
        let mut s = self.lock();
        s.images_fetched = s.images_set;
        self.0 .1.notify_all();
        s.image.clone()
    }

    /// Waits up to `timeout` for an event newer than `seen`.
    fn next(&self, seen: u64, timeout: Duration) -> Option<(u64, String)> {
        let s = self.lock();
        let (s, _) = self.0 .1.wait_timeout_while(s, timeout, |s| s.seq <= seen).unwrap_or_else(|e| e.into_inner());
        (s.seq > seen).then(|| (s.seq, s.last.clone().unwrap_or_default()))
    }
}

/// The run's views as the page draws them.
pub fn layout_json(enc: &EncoderState) -> Value {
    let mut parts = serde_json::Map::new();
    for (key, info) in &enc.views {
        let l = info.layout.layout();
        let up = matches!(info.space, skelfuse_core::CoordSpace::World { .. });
        parts.insert(
            key.part.as_str().to_string(),
            json!({
                "layout": info.layout.as_str(),
                "joints": l.names().collect::<Vec<_>>(),
                "parents": (0..l.num_joints()).map(|j| l.parent(j)).collect::<Vec<_>>(),
                "y_up": up,
            }),
        );
    }
    json!({"classes": enc.classes, "parts": parts})
}

/// The last frame of a window, per part, as `[[x, y(, z)], ...]` (null for a missing joint).
pub fn last_frame(clip: &skelfuse_core::Clip) -> Value {
    let part = |s: &skelfuse_core::Sequence| -> Value {
        let t = s.frames().saturating_sub(1);
        (0..s.joints()).map(|j| if s.is_present(t, j) { json!(s.joint(t, j)) } else { Value::Null }).collect()
    };
    json!({
        "body": part(&clip.body),
        "left_hand": clip.left_hand.as_ref().map(part),
        "right_hand": clip.right_hand.as_ref().map(part),
    })
}

fn events(live: &Live, mut w: Box<dyn Write + Send>) {
    let head = "HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-cache\r\nConnection: close\r\nAccess-Control-Allow-Origin: *\r\n\r\n";
    if w.write_all(head.as_bytes()).and_then(|_| w.flush()).is_err() {
        return;
    }
    // The latest prediction at once, then each newer one.
    let mut seen = 0;
    loop {
        let msg = match live.next(seen, Duration::from_secs(15)) {
            Some((seq, data)) => {
                seen = seq;
                format!("data: {data}\n\n")
            }
            None => ": keepalive\n\n".to_string(),
        };
        if w.write_all(msg.as_bytes()).and_then(|_| w.flush()).is_err() {
            return;
        }
    }
}

/// Serves the live view on `addr` from a thread of its own; returns the bound address.
pub fn spawn(addr: &str, enc: &EncoderState, live: Live) -> Result<std::net::SocketAddr> {
    let server = tiny_http::Server::http(addr).map_err(|e| anyhow::anyhow!("{e}")).with_context(|| format!("--http {addr}: cannot listen"))?;
    let bound = server.server_addr().to_ip().context("--http: not an IP address")?;
    let layout = layout_json(enc).to_string();
    std::thread::spawn(move || {
        for req in server.incoming_requests() {
            let path = req.url().split('?').next().unwrap_or("").to_string();
            match path.as_str() {
                "/events" => {
                    let live = live.clone();
                    {
                        let mut s = live.lock();
                        if s.viewers >= MAX_VIEWERS {
                            drop(s);
                            let _ = req.respond(tiny_http::Response::from_string("too many viewers").with_status_code(503));
                            continue;
                        }
                        s.viewers += 1;
                    }
                    let w = req.into_writer();
                    std::thread::spawn(move || {
                        events(&live, w);
                        live.lock().viewers -= 1;
                        live.0 .1.notify_all();
                    });
                }
                "/" | "/index.html" => {
                    let h = tiny_http::Header::from_bytes("Content-Type", "text/html; charset=utf-8").expect("a valid header");
                    let _ = req.respond(tiny_http::Response::from_string(PAGE).with_header(h));
                }
                "/frame.jpg" => {
                    let image = live.fetch_image();
                    match image {
                        Some(jpeg) => {
                            let h = tiny_http::Header::from_bytes("Content-Type", "image/jpeg").expect("a valid header");
                            let nc = tiny_http::Header::from_bytes("Cache-Control", "no-store").expect("a valid header");
                            let _ = req.respond(tiny_http::Response::from_data(jpeg.as_slice()).with_header(h).with_header(nc));
                        }
                        None => {
                            let _ = req.respond(tiny_http::Response::from_string("no frame yet").with_status_code(404));
                        }
                    }
                }
                "/layout" => {
                    let h = tiny_http::Header::from_bytes("Content-Type", "application/json").expect("a valid header");
                    let _ = req.respond(tiny_http::Response::from_string(layout.clone()).with_header(h));
                }
                _ => {
                    let _ = req.respond(tiny_http::Response::from_string("not found").with_status_code(404));
                }
            }
        }
    });
    Ok(bound)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A patch (the source's end, a camera frame's fields) keeps the fields of the prediction
    /// published before it, whichever way that was published.
    #[test]
    fn a_merge_keeps_the_fields_of_the_event_published_before_it() {
        let live = Live::default();
        live.publish(&json!({"top": [{"class": "a"}], "source": "stdin"}));
        live.merge(&json!({"state": "ended"}));
        let (_, latest) = live.next(0, Duration::from_millis(1)).unwrap();
        let v: Value = serde_json::from_str(&latest).unwrap();
        assert_eq!(v, json!({"top": [{"class": "a"}], "source": "stdin", "state": "ended"}));
        live.publish(&json!({"top": []}));
        let (_, latest) = live.next(0, Duration::from_millis(1)).unwrap();
        assert_eq!(serde_json::from_str::<Value>(&latest).unwrap(), json!({"top": []}), "a published event replaces the last");
    }
}
