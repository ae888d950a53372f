//! `kestrel-estimator --config FILE`: see the crate documentation.

fn main() -> std::process::ExitCode {
    kestrel_runtime::daemon::main::<kestrel_estimator::EstimatorDaemonConfig>(
        "kestrel-estimator",
        kestrel_estimator::run,
    )
}
