//! `kestrel map save FILE`: asks the running mapper to write its voxel map as PLY.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use kestrel_runtime::requests::RequestClient;
use kestrel_types::{MapSaveRequest, MapSaveResponse, RequestService};

use crate::bus_cli;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    action: Action,
}

#[derive(Debug, clap::Subcommand)]
enum Action {
    /// Write the map to FILE (binary PLY; the mapper writes it, so the path is made
    /// absolute here).
    Save {
        file: PathBuf,
        /// Seconds to wait for the mapper's answer.
        #[arg(long, default_value_t = 30.0)]
        timeout: f64,
    },
}

/// The absolute form of `file`, whose directory must exist.
fn absolute(file: &Path) -> Result<PathBuf> {
    let file = if file.is_absolute() { file.to_path_buf() } else { std::env::current_dir()?.join(file) };
    let dir = file.parent().context("the map file needs a directory")?;
    let dir = dir.canonicalize().with_context(|| format!("directory {} does not exist", dir.display()))?;
    Ok(dir.join(file.file_name().context("the map file needs a name")?))
}

pub fn run(args: Args, config: Option<&Path>) -> Result<()> {
    let Action::Save { file, timeout } = args.action;
    let path = absolute(&file)?;
    let path_str = path.to_str().context("the map path must be UTF-8")?;
    let request = MapSaveRequest::new(path_str)
        .with_context(|| format!("the map path is longer than {} bytes", kestrel_types::MAP_SAVE_PATH_LEN - 1))?;
    let bus_config = bus_cli::bus_config(config)?;
    let bus = bus_cli::open("map", &bus_config)?;
    let client = RequestClient::<MapSaveRequest, MapSaveResponse>::new(&bus, RequestService::MapSave)?;
    match client.call(request, Duration::from_secs_f64(timeout))? {
        None => {
            bail!("no answer from kestrel-mapper within {timeout} s (is it running under prefix `{}`?)", bus.prefix())
        }
        Some(r) if r.ok == 1 => {
            println!("{}", r.message());
            Ok(())
        }
        Some(r) => bail!("kestrel-mapper could not write the map: {}", r.message()),
    }
}
