//! The frame readers of `stream` (stdin, or TCP clients one at a time) and the one-slot
//! mailbox that hands windows to the model: bounded memory whatever the frame rate.

use anyhow::{Context, Result};
use skelfuse_nn::encoder::EncoderState;
use skelfuse_nn::stream::{Streamer, Window};
use std::io::BufRead;
use std::net::TcpStream;
use std::sync::{Arc, Condvar, Mutex};
use std::time::Instant;

/// A window waiting for the model, with where to send the prediction.
pub struct Job {
    pub window: Window,
    pub arrived: Instant,
    pub reply: Option<TcpStream>,
}

#[derive(Default)]
struct Slot {
    job: Option<Job>,
    closed: bool,
    dropped: usize,
}

/// The one-slot mailbox between frame reading and the model. Dropping mode replaces a waiting
/// window by the newer one (counted); `no_drop` makes the reader wait instead.
#[derive(Clone, Default)]
pub struct Mailbox(Arc<(Mutex<Slot>, Condvar)>);

impl Mailbox {
    /// Posts a window; waits while one is waiting in `no_drop` mode, else replaces it.
    pub fn post(&self, job: Job, no_drop: bool) {
        let (m, cv) = &*self.0;
        let mut mb = m.lock().expect("mailbox");
        while no_drop && mb.job.is_some() {
            mb = cv.wait(mb).expect("mailbox");
        }
        if mb.job.replace(job).is_some() {
            mb.dropped += 1;
        }
        cv.notify_all();
    }

    /// The next window and the drop count so far; `None` once the input has ended and no
    /// window waits.
    pub fn take(&self) -> Option<(Job, usize)> {
        let (m, cv) = &*self.0;
        let mut mb = m.lock().expect("mailbox");
        while mb.job.is_none() && !mb.closed {
            mb = cv.wait(mb).expect("mailbox");
        }
        let job = mb.job.take()?;
        cv.notify_all();
        Some((job, mb.dropped))
    }

    /// No more windows will come.
    pub fn close(&self) {
        let (m, cv) = &*self.0;
        m.lock().expect("mailbox").closed = true;
        cv.notify_all();
    }
}

/// What the reader needs to cut windows.
pub struct ReaderSettings {
    pub enc: EncoderState,
    pub window: usize,
    pub stride: usize,
    pub no_drop: bool,
    /// A TCP address to listen on; none: stdin.
    pub listen: Option<String>,
}

/// Reads frames from one input until it ends, posting every due window; a rejected line is
/// reported on stderr as `{"error", "line", "source"}` and the stream goes on.
fn serve(s: &ReaderSettings, mailbox: &Mailbox, input: &mut dyn BufRead, reply: Option<TcpStream>, who: &str) {
    let mut streamer = Streamer::new(s.enc.clone(), s.window, s.stride).expect("settings checked before reading");
    let mut line = String::new();
    let mut n = 0usize;
    loop {
        line.clear();
        match input.read_line(&mut line) {
            Ok(0) => break,
            Ok(_) => {}
            Err(e) => {
                eprintln!("{}", serde_json::json!({"error": format!("{who}: read failed: {e}")}));
                break;
            }
        }
        n += 1;
        if line.trim().is_empty() {
            continue;
        }
        match streamer.push(line.trim()) {
            Ok(Some(w)) => mailbox.post(Job { window: w, arrived: Instant::now(), reply: reply.as_ref().and_then(|r| r.try_clone().ok()) }, s.no_drop),
            Ok(None) => {}
            Err(e) => eprintln!("{}", serde_json::json!({"error": e.to_string(), "line": n, "source": who})),
        }
    }
}

/// Starts the reader thread: stdin, or a TCP listener serving one client at a time (a client
/// that disconnects ends only its own session). The mailbox is closed when the input ends.
pub fn spawn_reader(settings: ReaderSettings, mailbox: Mailbox) -> std::thread::JoinHandle<Result<()>> {
    std::thread::spawn(move || -> Result<()> {
        let result = (|| -> Result<()> {
            match &settings.listen {
                None => serve(&settings, &mailbox, &mut std::io::stdin().lock(), None, "stdin"),
                Some(addr) => {
                    let l = std::net::TcpListener::bind(addr).with_context(|| format!("listening on {addr}"))?;
                    eprintln!("listening on {}", l.local_addr()?);
                    for conn in l.incoming() {
                        let Ok(conn) = conn else { continue };
                        let who = conn.peer_addr().map(|p| p.to_string()).unwrap_or_else(|_| "client".into());
                        let reply = conn.try_clone().ok();
                        serve(&settings, &mailbox, &mut std::io::BufReader::new(conn), reply, &who);
                        eprintln!("{}", serde_json::json!({"info": format!("{who} disconnected")}));
                    }
                }
            }
            Ok(())
        })();
        mailbox.close();
        result
    })
}
