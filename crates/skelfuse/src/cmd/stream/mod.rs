//! `skelfuse stream`: live recognition on JSON-line frames (stdin or TCP).

mod server;

use super::predict::ranked;
use crate::cli::StreamArgs;
use anyhow::Result;
use server::{Mailbox, ReaderSettings};
use std::io::Write;

pub fn run(a: StreamArgs) -> Result<()> {
    let (_, enc, model) = skelfuse_nn::train::load_run(&a.run, tch::Device::Cpu)?;
    // Validate the window settings once, before any input.
    skelfuse_nn::stream::Streamer::new(enc.clone(), a.window, a.stride)?;
    let mailbox = Mailbox::default();
    let settings = ReaderSettings { enc: enc.clone(), window: a.window, stride: a.stride, no_drop: a.no_drop, listen: a.listen.clone() };
    let reader = server::spawn_reader(settings, mailbox.clone());
    let stdout = std::io::stdout();
    while let Some((job, dropped)) = mailbox.take() {
        let top: Vec<_> = ranked(&model, &enc.classes, enc.encode(&job.window.clip)?, a.top)?
            .into_iter()
            .map(|(c, p)| serde_json::json!({"class": c, "probability": p}))
            .collect();
        let out = serde_json::json!({
            "timestamp": job.window.last_timestamp,
            "window": [job.window.first_timestamp, job.window.last_timestamp],
            "top": top,
            "latency_ms": job.arrived.elapsed().as_secs_f64() * 1000.0,
            "dropped": dropped,
        })
        .to_string();
        writeln!(stdout.lock(), "{out}")?;
        if let Some(mut r) = job.reply {
            // A client that went away does not stop the server.
            let _ = writeln!(r, "{out}");
        }
    }
    reader.join().map_err(|_| anyhow::anyhow!("the reader thread panicked"))??;
    Ok(())
}
