//! `kestrel run [--config FILE] [--config-dir DIR] [--bin-dir DIR]`: the pipeline's
//! supervisor, `kestrel-supervisor`, on the command line.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use kestrel_runtime::config;
use kestrel_supervisor::{Paths, RunConfig};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Directory of the daemons' configuration files when `--config` is not given.
    #[arg(long, value_name = "DIR")]
    config_dir: Option<PathBuf>,
    /// Where the `kestrel-<daemon>` binaries are (default: beside this `kestrel`).
    #[arg(long, value_name = "DIR")]
    bin_dir: Option<PathBuf>,
}

pub fn run(args: Args, config_path: Option<&Path>) -> Result<()> {
    let cfg: RunConfig = config::load(config_path)?;
    let bin_dir = match args.bin_dir {
        Some(d) => d,
        None => std::env::current_exe()?.parent().context("the kestrel binary has no directory")?.to_path_buf(),
    };
    kestrel_supervisor::run(&cfg, &Paths::new(bin_dir, config_path, args.config_dir))?;
    Ok(())
}
