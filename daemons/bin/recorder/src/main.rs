//! `kestrel-recorder`: records kestrel services to MCAP (see `config/recorder.toml`).

use std::process::ExitCode;

use kestrel_recorder::config::RecorderConfig;

fn main() -> ExitCode {
    kestrel_runtime::daemon::main::<RecorderConfig>("kestrel-recorder", |ctx| Ok(kestrel_recorder::run(ctx)?))
}
