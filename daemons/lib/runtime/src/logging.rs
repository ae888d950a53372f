//! Tracing set up from `RUST_LOG`: coloured lines with times on a terminal, plain lines
//! without times otherwise (journald stamps them itself). iceoryx2's own messages pass from
//! warnings up, or from `IOX2_LOG_LEVEL` when that is set.

use std::io::IsTerminal;

use tracing_subscriber::EnvFilter;

/// Installs the global subscriber writing to stderr; `default` is the filter when
/// `RUST_LOG` is unset (e.g. `info`). Calling it twice keeps the first.
pub fn init(default: &str) {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(default));
    let terminal = std::io::stderr().is_terminal();
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(terminal)
        .with_target(false);
    // try_init fails only when a subscriber is already installed, which is fine.
    let _ = if terminal { builder.try_init() } else { builder.without_time().try_init() };
    // iceoryx2 logs through `tracing` (feature "tracing"); let the filter above decide, but
    // keep its own gate at warnings so its per-operation debug messages cost nothing, unless
    // iceoryx2's own `IOX2_LOG_LEVEL` opens it (e.g. `IOX2_LOG_LEVEL=debug RUST_LOG=debug`
    // to see why a clean-up of dead nodes failed).
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Warn);
}
