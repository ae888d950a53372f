//! `kestrel list`: the kestrel services alive now.

use std::path::Path;

use anyhow::Result;
use kestrel_types::Topic;

use crate::bus_cli;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// One JSON object per service instead of a table.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args, config: Option<&Path>) -> Result<()> {
    let bus_config = bus_cli::bus_config(config)?;
    let bus = bus_cli::open("list", &bus_config)?;
    let mut rows = Vec::new();
    for topic in Topic::ALL {
        if let Some(c) = bus.port_counts(topic)? {
            rows.push((bus.service_name(topic), topic.payload_type_name(), c));
        }
    }
    if args.json {
        for (name, type_name, c) in &rows {
            let v = serde_json::json!({
                "service": name, "type": type_name,
                "publishers": c.publishers, "subscribers": c.subscribers, "nodes": c.nodes,
            });
            println!("{v}");
        }
        return Ok(());
    }
    if rows.is_empty() {
        println!("no kestrel services under prefix `{}`", bus.prefix());
        return Ok(());
    }
    println!("{:<28} {:<26} {:>4} {:>4} {:>5}", "SERVICE", "TYPE", "PUB", "SUB", "NODES");
    for (name, type_name, c) in rows {
        println!("{name:<28} {type_name:<26} {:>4} {:>4} {:>5}", c.publishers, c.subscribers, c.nodes);
    }
    Ok(())
}
