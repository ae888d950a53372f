//! `kestrel echo SERVICE`: the samples of a service, one line each.

use std::io::Write;
use std::path::Path;

use anyhow::Result;
use kestrel_runtime::receive::Flow;

use crate::tap::Describe;
use crate::{bus_cli, tap};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The service, as `imu/raw` or `kestrel/imu/raw`; a remote vehicle's as
    /// `remote/VEHICLE/imu/raw` (kestrel-bridge).
    service: String,
    /// One JSON object per line instead of text.
    #[arg(long)]
    json: bool,
    /// With --json: every point of scans and chunks, not only their summary.
    #[arg(long, requires = "json")]
    full: bool,
    /// Exit after this many samples.
    #[arg(long, short = 'n', value_name = "N")]
    count: Option<u64>,
}

pub fn run(args: Args, config: Option<&Path>) -> Result<()> {
    let (bus_config, topic) = bus_cli::any_topic(&bus_cli::bus_config(config)?, &args.service)?;
    let bus = bus_cli::open("echo", &bus_config)?;
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut seen = 0u64;
    let mut write_error = None;
    let (_, gaps) = tap::run(&bus, topic, bus_config.wait, bus_config.tick(), |event| {
        let tap::Event::Item(item) = event else {
            // Flush at every tick so a slow service still shows up promptly.
            return match out.flush() {
                Ok(()) => Flow::Continue,
                Err(e) => {
                    write_error = Some(e);
                    Flow::Stop
                }
            };
        };
        let written =
            if args.json { writeln!(out, "{}", item.json(args.full)) } else { writeln!(out, "{}", item.line()) };
        if let Err(e) = written {
            // A closed pipe (`kestrel echo ... | head`) ends the command quietly.
            write_error = Some(e);
            return Flow::Stop;
        }
        seen += 1;
        if args.count.is_some_and(|n| seen >= n) { Flow::Stop } else { Flow::Continue }
    })?;
    match write_error {
        Some(e) if e.kind() != std::io::ErrorKind::BrokenPipe => return Err(e.into()),
        _ => {
            let _ = out.flush();
        }
    }
    if gaps.missed > 0 {
        eprintln!("kestrel echo: {} samples missed in {} gaps", gaps.missed, gaps.gaps);
    }
    Ok(())
}
