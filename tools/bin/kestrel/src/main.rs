//! `kestrel`: the command line of the kestrel pipeline.
//!
//! Looks into a running vehicle (`list`, `echo`, `hz`, `pub`, like `ros2 topic`) and runs
//! the offline tools. Each subcommand lives in its own module with an `Args` struct and a
//! `run` function.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod bag_cli;
mod bench;
mod bus_cli;
mod calibrate;
mod decode;
mod demo;
mod echo;
mod eval;
mod export;
mod hz;
mod import;
mod imu_files;
mod info;
mod list;
mod map;
mod process;
mod publish;
mod recording_cli;
mod replay;
mod run;
mod sim;
mod tap;

/// kestrel: IMU + 2D-LiDAR pose estimation and mapping over shared memory.
#[derive(Debug, Parser)]
#[command(name = "kestrel", version, about, propagate_version = true)]
struct Cli {
    /// Configuration file whose `[bus]` section (service prefix, wait mode) the command
    /// uses; without it the defaults apply.
    #[arg(long, global = true, value_name = "FILE")]
    config: Option<PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Latency of the live pose through kestrel-estimator: iceoryx2 (WaitSet, busy-poll)
    /// against UNIX sockets, and the estimator's CPU use.
    Bench(bench::Args),
    /// The socket relay of `kestrel bench` (started by it).
    #[command(hide = true)]
    BenchRelay(bench::RelayArgs),
    /// Simulate the paper's experiment, play it through the real pipeline, evaluate it.
    Demo(demo::Args),
    /// The kestrel services alive now, with publisher and subscriber counts.
    List(list::Args),
    /// Print the samples of a service, one line each (or one JSON object with --json).
    Echo(echo::Args),
    /// Rate, seq gaps and stamp-to-receive latency of a service.
    Hz(hz::Args),
    /// Start the configured daemons, restart any that dies, stop all on Ctrl-C.
    Run(run::Args),
    /// Commands to the running mapper (`kestrel map save FILE`).
    Map(map::Args),
    /// Publish a synthetic test signal on a service (IMU at rest, a rotating room scan).
    Pub(publish::Args),
    /// Calibrate an IMU from a still-then-many-orientations recording (Tedaldi / imu_tk), or
    /// with --noise measure its noise model (Allan deviation) from a static one.
    Calibrate(calibrate::Args),
    /// Decode a raw byte capture of a sensor (YDLIDAR, LD06, WitMotion, MAVLink) to JSON lines.
    Decode(decode::Args),
    /// Publish a recording into shared memory, with its timing or as fast as possible.
    Replay(replay::Args),
    /// Channels, message counts, rates, duration and seq gaps of a recording.
    Info(info::Args),
    /// Run the estimator offline over recorded data (a kestrel recording, a ROS bag, an IMU
    /// CSV) and write the trajectories.
    Process(process::Args),
    /// Write a recording as a rosbag2 of ROS 2 messages (`--rosbag2`), for `rosbags` and
    /// `ros2 bag`.
    Export(export::Args),
    /// Write a ROS bag (ROS 1 `.bag`, rosbag2 MCAP) as a kestrel recording, for `replay`.
    Import(import::Args),
    /// Simulate a run with ground truth: recording, true trajectory, cloud and calibration.
    Sim(sim::Args),
    /// Compare a cloud (and trajectories) with ground truth: ICP, deviations, drift, plots.
    Eval(eval::Args),
}

fn main() -> ExitCode {
    // A closed pipe (`kestrel echo imu/raw | head`) ends the program quietly, as it does for
    // any Unix tool, instead of a panic in the next print.
    // SAFETY: setting a signal's disposition to the default before any thread starts.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    kestrel_runtime::logging::init("warn");
    let cli = Cli::parse();
    let config = cli.config.as_deref();
    let result = match cli.command {
        Command::Bench(args) => bench::run(args),
        Command::BenchRelay(args) => bench::relay(args),
        Command::Demo(args) => demo::run(args),
        Command::List(args) => list::run(args, config),
        Command::Echo(args) => echo::run(args, config),
        Command::Hz(args) => hz::run(args, config),
        Command::Pub(args) => publish::run(args, config),
        Command::Calibrate(args) => calibrate::run(args, config),
        Command::Decode(args) => decode::run(args),
        Command::Process(args) => process::run(args, config),
        Command::Import(args) => import::run(args),
        Command::Export(args) => export::run(args),
        Command::Replay(args) => replay::run(args, config),
        Command::Info(args) => info::run(args),
        Command::Map(args) => map::run(args, config),
        Command::Run(args) => run::run(args, config),
        Command::Sim(args) => sim::run(args, config),
        Command::Eval(args) => eval::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("kestrel: error: {}", error_chain(&e));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes, `: `-separated, each said once: many errors spell out their
/// source in their own message too, and `{:#}` would then print it twice.
fn error_chain(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_cause_already_in_the_message_is_not_printed_again() {
        // Regression: "No such file or directory (os error 2): No such file or directory (os error 2)".
        let io = std::io::Error::from_raw_os_error(libc_enoent());
        let e = anyhow::Error::new(io).context("reading x.csv").context("calibration");
        assert_eq!(super::error_chain(&e), "calibration: reading x.csv: No such file or directory (os error 2)");
        #[derive(Debug)]
        struct Wrapper(std::io::Error);
        impl std::fmt::Display for Wrapper {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "a.ply: {}", self.0)
            }
        }
        impl std::error::Error for Wrapper {
            fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
                Some(&self.0)
            }
        }
        let e = anyhow::Error::new(Wrapper(std::io::Error::from_raw_os_error(libc_enoent())));
        assert_eq!(super::error_chain(&e), "a.ply: No such file or directory (os error 2)");
    }

    fn libc_enoent() -> i32 {
        2
    }

    #[test]
    fn a_negative_yaw_rate_is_a_value_not_a_flag() {
        use clap::Parser;
        let cli = super::Cli::try_parse_from(["kestrel", "pub", "pose/live", "--yaw-rate", "-0.5", "-n", "3"])
            .expect("parses");
        let super::Command::Pub(args) = cli.command else { panic!("not pub: {cli:?}") };
        assert_eq!(args.yaw_rate(), -0.5);
    }
}
