//! `kestrel-bridge [--config FILE]`: see the crate documentation.

fn main() -> std::process::ExitCode {
    kestrel_runtime::daemon::main::<kestrel_bridge::config::BridgeConfig>("kestrel-bridge", kestrel_bridge::run)
}
