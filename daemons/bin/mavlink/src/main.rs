//! `kestrel-mavlink --config FILE [--udp-out HOST:PORT | --udp-in HOST:PORT | --serial PATH
//! --baud N] [--rate HZ]`.

use std::process::ExitCode;

fn main() -> ExitCode {
    kestrel_runtime::daemon::main_with_args("kestrel-mavlink", kestrel_mavlink::run)
}
