//! `kestrel list`: the kestrel services alive now, the remote vehicles' that kestrel-bridge
//! brings in (`<prefix>/remote/V/...`) after the local ones.

use std::path::Path;

use anyhow::Result;
use kestrel_runtime::BusConfig;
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
    for prefix in bus.remote_prefixes()? {
        let remote = bus_cli::open("list", &BusConfig { prefix, ..bus_config.clone() })?;
        for topic in Topic::ALL {
            if let Some(c) = remote.port_counts(topic)? {
                rows.push((remote.service_name(topic), topic.payload_type_name(), c));
            }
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
    let width = rows.iter().map(|(name, ..)| name.len()).max().unwrap_or(0).max(28);
    println!("{:<width$} {:<26} {:>4} {:>4} {:>5}", "SERVICE", "TYPE", "PUB", "SUB", "NODES");
    for (name, type_name, c) in rows {
        println!("{name:<width$} {type_name:<26} {:>4} {:>4} {:>5}", c.publishers, c.subscribers, c.nodes);
    }
    Ok(())
}
