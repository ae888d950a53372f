//! `kestrel-imu --config FILE [--source NAME] [--port PATH] [--baud N]`.

use std::process::ExitCode;

fn main() -> ExitCode {
    kestrel_runtime::daemon::main_with_args("kestrel-imu", kestrel_imu::run)
}
