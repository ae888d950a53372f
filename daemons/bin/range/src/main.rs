//! `kestrel-range --config FILE [--source NAME] [--port PATH] [--baud N]`.

use std::process::ExitCode;

fn main() -> ExitCode {
    kestrel_runtime::daemon::main_with_args("kestrel-range", kestrel_range::run)
}
