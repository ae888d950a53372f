//! `kestrel-lidar --config FILE [--source NAME] [--port PATH] [--baud N]`.

use std::process::ExitCode;

fn main() -> ExitCode {
    kestrel_runtime::daemon::main_with_args("kestrel-lidar", kestrel_lidar::run)
}
