//! `kestrel-mapper --config FILE`: see the crate documentation.

fn main() -> std::process::ExitCode {
    kestrel_runtime::daemon::main::<kestrel_mapper::daemon::MapperConfig>("kestrel-mapper", kestrel_mapper::daemon::run)
}
