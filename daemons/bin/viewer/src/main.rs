//! `kestrel-viewer [--config FILE] [--bind ADDR:PORT]`: see the crate documentation.

fn main() -> std::process::ExitCode {
    kestrel_runtime::daemon::main_with_args::<kestrel_viewer::config::ViewerConfig, kestrel_viewer::daemon::ViewerArgs>(
        "kestrel-viewer",
        kestrel_viewer::daemon::run,
    )
}
