//! The frame readers of `stream` (stdin, or up to `max_clients` TCP clients at once, each on
//! its own thread with its own window) and the mailbox that hands windows to the one model:
//! one slot per client, served in turn, so memory stays bounded whatever the frame rate and a
//! stuck, slow or hostile client holds up only itself.
//!
//! Per connection: an idle timeout and TCP keepalive end stuck connections; lines longer than
//! `max_line_bytes` are reported and skipped without being buffered; with a token, the first
//! line must carry it. Predictions go back through a bounded per-client queue written by the
//! client's own writer thread, so a client that does not read cannot stall the model.

use anyhow::{bail, Context, Result};
use skelfuse_nn::infer::stream::{Streamer, Window};
use skelfuse_nn::run::encoder::EncoderState;
use std::collections::BTreeMap;
use std::io::{BufRead, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{sync_channel, SyncSender, TrySendError};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// Predictions queued for one client's writer before further ones are dropped.
const REPLY_QUEUE: usize = 256;

/// A window waiting for the model, with where to send the prediction.
pub struct Job {
    pub window: Window,
    pub arrived: Instant,
    pub reply: Option<SyncSender<String>>,
    pub source: String,
}

/// A client's stream has ended after `frames` frames (accepted by its streamer).
#[derive(Debug, Clone, PartialEq)]
pub struct Ended {
    pub source: String,
    pub frames: usize,
}

/// What [`Mailbox::take`] hands the model: a window with its client's drop count, or the end of
/// a client's stream (after its last window).
pub enum Taken {
    Window(Box<Job>, usize),
    Ended(Ended),
}

#[derive(Default)]
struct Slot {
    job: Option<Job>,
    dropped: usize,
    /// The client has gone; the slot goes once its last job is taken, and then its end is told.
    gone: Option<Ended>,
}

#[derive(Default)]
struct Slots {
    slots: BTreeMap<u64, Slot>,
    /// Ends of streams whose last window has been taken, not yet told.
    ended: std::collections::VecDeque<Ended>,
    /// The client served last (windows are taken in turn).
    cursor: u64,
    closed: bool,
}

/// Windows waiting for the model, one slot per client. Dropping mode replaces a client's
/// waiting window by its newer one (counted per client); `no_drop` makes that client's reader
/// wait instead.
#[derive(Clone, Default)]
pub struct Mailbox(Arc<(Mutex<Slots>, Condvar)>);

impl Mailbox {
    fn lock(&self) -> std::sync::MutexGuard<'_, Slots> {
        self.0 .0.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Posts client `id`'s window; waits while one of its windows waits in `no_drop` mode, else
    /// replaces it.
    pub fn post(&self, id: u64, job: Job, no_drop: bool) {
        let cv = &self.0 .1;
        let mut s = self.lock();
        while no_drop && s.slots.get(&id).is_some_and(|x| x.job.is_some()) {
            s = cv.wait(s).unwrap_or_else(|e| e.into_inner());
        }
        let slot = s.slots.entry(id).or_default();
        if slot.job.replace(job).is_some() {
            slot.dropped += 1;
        }
        cv.notify_all();
    }

    /// The next end of a stream, else the next window (the next client with one after the last
    /// served) and that client's drop count; `None` once the mailbox is closed and nothing waits.
    pub fn take(&self) -> Option<Taken> {
        let cv = &self.0 .1;
        let mut s = self.lock();
        loop {
            if let Some(e) = s.ended.pop_front() {
                return Some(Taken::Ended(e));
            }
            let cursor = s.cursor;
            let next = s
                .slots
                .iter()
                .filter(|(_, x)| x.job.is_some())
                .map(|(k, _)| *k)
                .find(|&k| k > cursor)
                .or_else(|| s.slots.iter().find(|(_, x)| x.job.is_some()).map(|(k, _)| *k));
            if let Some(k) = next {
                s.cursor = k;
                let slot = s.slots.get_mut(&k).expect("found above");
                let job = slot.job.take().expect("has a job");
                let dropped = slot.dropped;
                if let Some(end) = slot.gone.take() {
                    s.slots.remove(&k);
                    s.ended.push_back(end);
                }
                cv.notify_all();
                return Some(Taken::Window(Box::new(job), dropped));
            }
            if s.closed {
                return None;
            }
            s = cv.wait(s).unwrap_or_else(|e| e.into_inner());
        }
    }

    /// Client `id` has ended: its slot goes once its waiting window (if any) is taken, and
    /// `end` is told after it.
    pub fn leave(&self, id: u64, end: Ended) {
        let mut s = self.lock();
        match s.slots.get_mut(&id) {
            Some(slot) if slot.job.is_some() => slot.gone = Some(end),
            _ => {
                s.slots.remove(&id);
                s.ended.push_back(end);
            }
        }
        self.0 .1.notify_all();
    }

    /// No more windows will come.
    pub fn close(&self) {
        self.lock().closed = true;
        self.0 .1.notify_all();
    }
}

/// What the readers need.
#[derive(Clone)]
pub struct ReaderSettings {
    pub enc: EncoderState,
    pub window: usize,
    pub stride: usize,
    pub no_drop: bool,
    /// A TCP address to listen on; none: stdin.
    pub listen: Option<String>,
    pub max_clients: usize,
    pub idle_timeout: Duration,
    pub max_line_bytes: usize,
    /// The token a client's first line must carry.
    pub token: Option<String>,
}

/// One line read with a bound.
#[derive(Debug, PartialEq, Eq)]
pub enum Line {
    /// A line (without its newline) is in the buffer.
    Text,
    /// A line of this many bytes, over the bound: skipped, never held in memory.
    TooLong(usize),
    Eof,
}

/// Reads one line into `buf` (cleared first), holding at most `max` bytes of it: a longer line
/// is consumed up to its newline and reported as [`Line::TooLong`] with `buf` left empty.
pub fn read_line_bounded(r: &mut dyn BufRead, buf: &mut Vec<u8>, max: usize) -> std::io::Result<Line> {
    buf.clear();
    let (mut len, mut over) = (0usize, false);
    loop {
        let avail = match r.fill_buf() {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        };
        if avail.is_empty() {
            return Ok(match (over, len) {
                (true, _) => Line::TooLong(len),
                (false, 0) => Line::Eof,
                _ => Line::Text,
            });
        }
        let (chunk, done) = match avail.iter().position(|&b| b == b'\n') {
            Some(i) => (i, true),
            None => (avail.len(), false),
        };
        len += chunk;
        if !over && len > max {
            over = true;
            buf.clear();
            buf.shrink_to(max.min(1 << 16));
        }
        if !over {
            buf.extend_from_slice(&avail[..chunk]);
        }
        r.consume(if done { chunk + 1 } else { chunk });
        if done {
            return Ok(if over { Line::TooLong(len) } else { Line::Text });
        }
    }
}

fn report(v: serde_json::Value) {
    eprintln!("{v}");
}

/// Whether the first line carries `token` (the token itself, or `{"token": "..."}`).
fn carries_token(line: &str, token: &str) -> bool {
    let line = line.trim();
    if line == token {
        return true;
    }
    serde_json::from_str::<serde_json::Value>(line).ok().and_then(|v| v.get("token").and_then(|t| t.as_str()).map(|t| t == token)).unwrap_or(false)
}

/// Reads frames from one input until it ends, posting every due window; a rejected line is
/// reported on stderr as `{"error", "line", "source"}` and the stream goes on.
fn serve(s: &ReaderSettings, mailbox: &Mailbox, id: u64, input: &mut dyn BufRead, reply: Option<SyncSender<String>>, who: &str) {
    let mut streamer = Streamer::new(s.enc.clone(), s.window, s.stride).expect("settings checked before reading");
    let mut buf = Vec::new();
    let mut n = 0usize;
    let mut authorized = s.token.is_none() || reply.is_none();
    loop {
        match read_line_bounded(input, &mut buf, s.max_line_bytes) {
            Ok(Line::Eof) => break,
            Ok(Line::TooLong(len)) => {
                n += 1;
                report(
                    serde_json::json!({"error": format!("line of {len} bytes is longer than --max-line-bytes {}; skipped", s.max_line_bytes), "line": n, "source": who}),
                );
                continue;
            }
            Ok(Line::Text) => n += 1,
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {
                report(serde_json::json!({"info": format!("{who}: nothing received for {} s; disconnected", s.idle_timeout.as_secs_f64())}));
                break;
            }
            Err(e) => {
                report(serde_json::json!({"error": format!("{who}: read failed: {e}")}));
                break;
            }
        }
        let line = String::from_utf8_lossy(&buf);
        if !authorized {
            if carries_token(&line, s.token.as_deref().unwrap_or_default()) {
                authorized = true;
                continue;
            }
            report(serde_json::json!({"error": format!("{who}: refused, the first line does not carry the token")}));
            if let Some(r) = &reply {
                let _ = r.try_send(serde_json::json!({"error": "unauthorized: send the token as the first line"}).to_string());
            }
            break;
        }
        if line.trim().is_empty() {
            continue;
        }
        match streamer.push(line.trim()) {
            Ok(Some(w)) => mailbox.post(id, Job { window: w, arrived: Instant::now(), reply: reply.clone(), source: who.to_string() }, s.no_drop),
            Ok(None) => {}
            Err(e) => report(serde_json::json!({"error": e.to_string(), "line": n, "source": who})),
        }
    }
    mailbox.leave(id, Ended { source: who.to_string(), frames: streamer.frames() });
}

/// Sends a prediction to a client's writer; a full queue drops it (the client does not read).
pub fn send_reply(reply: &SyncSender<String>, line: String, who: &str) {
    if let Err(TrySendError::Full(_)) = reply.try_send(line) {
        report(serde_json::json!({"error": format!("{who}: not reading its predictions; one dropped")}));
    }
}

/// Turns on TCP keepalive (probes after 30 s idle, every 10 s, 3 tries) where supported.
fn keepalive(conn: &TcpStream) {
    #[cfg(target_os = "linux")]
    {
        use std::os::fd::AsRawFd;
        let fd = conn.as_raw_fd();
        let set = |level: i32, name: i32, v: i32| {
            // SAFETY: setsockopt on a valid socket descriptor with a pointer to a live i32 of
            // the size given.
            unsafe { libc::setsockopt(fd, level, name, &v as *const i32 as *const libc::c_void, std::mem::size_of::<i32>() as libc::socklen_t) };
        };
        set(libc::SOL_SOCKET, libc::SO_KEEPALIVE, 1);
        set(libc::IPPROTO_TCP, libc::TCP_KEEPIDLE, 30);
        set(libc::IPPROTO_TCP, libc::TCP_KEEPINTVL, 10);
        set(libc::IPPROTO_TCP, libc::TCP_KEEPCNT, 3);
    }
    #[cfg(not(target_os = "linux"))]
    let _ = conn;
}

/// Refuses a non-loopback address without a token.
pub fn check_access(listen: &str, token: Option<&str>) -> Result<()> {
    let addrs: Vec<SocketAddr> = listen.to_socket_addrs().with_context(|| format!("--listen {listen}: not an address"))?.collect();
    if token.is_none() && addrs.iter().any(|a| !a.ip().is_loopback()) {
        bail!(
            "--listen {listen} is reachable from other machines: give --token-file FILE (clients send the token as their first line), or listen on 127.0.0.1"
        );
    }
    Ok(())
}

/// One TCP client: its reader on this thread, its writer on another.
fn client(s: Arc<ReaderSettings>, mailbox: Mailbox, id: u64, conn: TcpStream, active: Arc<AtomicUsize>) {
    let who = conn.peer_addr().map(|p| p.to_string()).unwrap_or_else(|_| "client".into());
    keepalive(&conn);
    let _ = conn.set_read_timeout(Some(s.idle_timeout));
    let (tx, rx) = sync_channel::<String>(REPLY_QUEUE);
    let writer = conn.try_clone().ok().map(|mut w| {
        let _ = w.set_write_timeout(Some(Duration::from_secs(10)));
        std::thread::spawn(move || {
            for line in rx {
                if writeln!(w, "{line}").is_err() {
                    break;
                }
            }
            let _ = w.shutdown(std::net::Shutdown::Both);
        })
    });
    serve(&s, &mailbox, id, &mut std::io::BufReader::new(conn), Some(tx), &who);
    report(serde_json::json!({"info": format!("{who} disconnected")}));
    active.fetch_sub(1, Ordering::SeqCst);
    if let Some(w) = writer {
        // Ends once the model has answered the client's last window.
        let _ = w.join();
    }
}

/// Starts the reader: stdin, or a TCP listener serving up to `max_clients` clients at once (a
/// client that disconnects ends only its own session; one over capacity is refused with a
/// line saying so). The mailbox is closed when the input ends.
pub fn spawn_reader(settings: ReaderSettings, mailbox: Mailbox) -> std::thread::JoinHandle<Result<()>> {
    std::thread::spawn(move || -> Result<()> {
        let result = (|| -> Result<()> {
            match settings.listen.clone() {
                None => serve(&settings, &mailbox, 0, &mut std::io::stdin().lock(), None, "stdin"),
                Some(addr) => {
                    let l = std::net::TcpListener::bind(&addr).with_context(|| format!("listening on {addr}"))?;
                    eprintln!("listening on {}", l.local_addr()?);
                    let settings = Arc::new(settings);
                    let active = Arc::new(AtomicUsize::new(0));
                    let ids = AtomicU64::new(1);
                    for conn in l.incoming() {
                        let Ok(mut conn) = conn else { continue };
                        if active.load(Ordering::SeqCst) >= settings.max_clients {
                            let who = conn.peer_addr().map(|p| p.to_string()).unwrap_or_default();
                            report(serde_json::json!({"error": format!("{who}: refused, {} clients connected (--max-clients)", settings.max_clients)}));
                            let _ = conn.set_write_timeout(Some(Duration::from_secs(1)));
                            let _ = writeln!(
                                conn,
                                "{}",
                                serde_json::json!({"error": format!("server full: {} clients connected (--max-clients {})", settings.max_clients, settings.max_clients)})
                            );
                            continue;
                        }
                        active.fetch_add(1, Ordering::SeqCst);
                        let (s, m, a) = (settings.clone(), mailbox.clone(), active.clone());
                        let id = ids.fetch_add(1, Ordering::SeqCst);
                        std::thread::spawn(move || client(s, m, id, conn, a));
                    }
                }
            }
            Ok(())
        })();
        mailbox.close();
        result
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounded_lines_skip_what_is_too_long_without_holding_it() {
        let text = format!("short\n{}\nnext\ntail", "x".repeat(100));
        let mut r = std::io::BufReader::with_capacity(7, text.as_bytes());
        let mut buf = Vec::new();
        let mut got = Vec::new();
        loop {
            match read_line_bounded(&mut r, &mut buf, 10).unwrap() {
                Line::Eof => break,
                Line::TooLong(n) => {
                    assert!(buf.capacity() <= 1 << 16);
                    got.push(format!("too long {n}"));
                }
                Line::Text => got.push(String::from_utf8(buf.clone()).unwrap()),
            }
        }
        assert_eq!(got, ["short", "too long 100", "next", "tail"]);
    }

    #[test]
    fn windows_are_taken_in_turn_and_dropped_per_client() {
        let body = skelfuse_core::Sequence::from_coords(skelfuse_core::LayoutId::Coco17, skelfuse_core::CoordSpace::ImageNormalized, 1, vec![0.5; 34]).unwrap();
        let clip = skelfuse_core::Clip { id: "w".into(), label: 0, person: String::new(), source: String::new(), body, left_hand: None, right_hand: None };
        let enc_free = || Window { clip: clip.clone(), first_timestamp: 0.0, last_timestamp: 0.0, last_frame: 0 };
        let m = Mailbox::default();
        let job = |src: &str| Job { window: enc_free(), arrived: Instant::now(), reply: None, source: src.into() };
        let take = || match m.take() {
            Some(Taken::Window(j, d)) => format!("{} {d}", j.source),
            Some(Taken::Ended(e)) => format!("end {} {}", e.source, e.frames),
            None => "none".into(),
        };
        m.post(1, job("a1"), false);
        m.post(1, job("a2"), false);
        m.post(2, job("b1"), false);
        assert_eq!(take(), "a2 1");
        assert_eq!(take(), "b1 0");
        m.post(2, job("b2"), false);
        m.post(1, job("a3"), false);
        // Client 1 leaves with a window waiting: its end is told after that window.
        m.leave(1, Ended { source: "a".into(), frames: 30 });
        // After client 2 comes client 1's turn... then 2 again.
        assert_eq!(take(), "a3 1");
        assert_eq!(take(), "end a 30");
        assert_eq!(take(), "b2 0");
        m.leave(2, Ended { source: "b".into(), frames: 9 });
        m.close();
        assert_eq!(take(), "end b 9");
        assert_eq!(take(), "none");
    }
}
