//! `kestrel info FILE`: what a recording holds — channels, message counts, rates, time
//! span and `seq` gaps — read with the same reader replay and process use.

use std::path::PathBuf;

use anyhow::Result;
use kestrel_recording::RecordingInfo;
use serde_json::json;

use crate::recording_cli;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The MCAP recording.
    file: PathBuf,
    /// One JSON object instead of the table.
    #[arg(long)]
    json: bool,
    /// Report a file that is cut short (recorder killed) instead of failing on it.
    #[arg(long)]
    allow_truncated: bool,
}

fn rate_hz(messages: u64, first_ns: u64, last_ns: u64) -> f64 {
    if messages < 2 || last_ns <= first_ns {
        return 0.0;
    }
    (messages - 1) as f64 / ((last_ns - first_ns) as f64 * 1e-9)
}

pub fn run(args: Args) -> Result<()> {
    let rec = recording_cli::open(&args.file)?;
    let bar = recording_cli::progress(rec.message_count_hint(), "reading");
    let mut info = RecordingInfo::scan_with_progress(&rec, |n| bar.set_position(n))?;
    bar.finish_and_clear();
    let error = info.error.take();
    if args.json {
        let channels: Vec<_> = info
            .channels
            .values()
            .map(|c| {
                json!({
                    "topic": c.topic, "message_encoding": c.message_encoding, "schema": c.schema,
                    "kestrel_topic": c.kestrel_topic.map(|t| t.path()), "messages": c.messages,
                    "bytes": c.bytes, "first_log_ns": c.first_log_ns, "last_log_ns": c.last_log_ns,
                    "rate_hz": rate_hz(c.messages, c.first_log_ns, c.last_log_ns),
                    "seq_gaps": c.seq_gaps.map(|g| json!({"missed": g.missed, "gaps": g.gaps, "restarts": g.restarts})),
                })
            })
            .collect();
        println!(
            "{}",
            json!({
                "file": args.file.display().to_string(), "file_bytes": info.file_bytes,
                "finished": info.finished, "messages": info.messages, "start_ns": info.start_ns,
                "end_ns": info.end_ns, "duration_s": info.duration_s(), "channels": channels,
                "error": error.as_ref().map(|e| e.to_string()),
            })
        );
    } else {
        println!(
            "file:      {} ({:.1} MiB, {})",
            args.file.display(),
            info.file_bytes as f64 / (1024.0 * 1024.0),
            if info.finished { "finished" } else { "not finished: no summary" }
        );
        println!(
            "duration:  {:.3} s (log time {:.6} .. {:.6} s)",
            info.duration_s(),
            info.start_ns as f64 * 1e-9,
            info.end_ns as f64 * 1e-9
        );
        println!("messages:  {}", info.messages);
        println!("{:<24} {:<15} {:<50} {:>9} {:>9}  seq gaps", "channel", "encoding", "schema", "messages", "rate Hz");
        for c in info.channels.values() {
            let gaps = match c.seq_gaps {
                Some(g) if g.missed == 0 && g.restarts == 0 => "none".to_string(),
                Some(g) => format!("{} missed in {} gaps, {} restarts", g.missed, g.gaps, g.restarts),
                None => "-".to_string(),
            };
            println!(
                "{:<24} {:<15} {:<50} {:>9} {:>9.2}  {gaps}",
                c.topic,
                c.message_encoding,
                c.schema,
                c.messages,
                rate_hz(c.messages, c.first_log_ns, c.last_log_ns)
            );
        }
    }
    match error {
        Some(e) => recording_cli::stream_ended(e, args.allow_truncated),
        None => Ok(()),
    }
}
