//! Python consumers: the PyPI `iceoryx2` package with kestrel's ctypes mirrors, attached to
//! services published by the real Rust processes.

use std::process::Command;
use std::time::Duration;

use kestrel_tests::*;

/// `print_pose.py` with `args` (its prefix first).
fn print_pose(args: &[&str]) -> Command {
    let mut cmd = Command::new(python());
    cmd.arg(repo_root().join("tools/clients/python/examples/print_pose.py")).args(args);
    cmd
}

/// `kestrel pub imu/raw`: `n` samples at `rate` Hz once a subscriber is there.
fn publish_imu(config: &std::path::Path, n: u32, rate: u32) -> Proc {
    let (n, rate) = (n.to_string(), rate.to_string());
    Proc::spawn(
        "pub",
        Command::new(bin("kestrel")).arg("--config").arg(config).args([
            "pub",
            "imu/raw",
            "-n",
            &n,
            "--rate",
            &rate,
            "--wait-subscribers",
            "1",
        ]),
    )
}

#[test]
fn the_python_example_receives_every_imu_sample_in_order() {
    let dir = scratch_dir("python_imu");
    let prefix = unique_prefix("python_imu");
    let config = bus_config(&dir, &prefix, "");
    let consumer =
        Proc::spawn("print_pose.py", &mut print_pose(&["--prefix", &prefix, "--topic", "imu/raw", "--count", "300"]));
    // The consumer opens (never creates) services, so it waits for the publisher.
    let mut publisher = publish_imu(&config, 300, 300);
    let lines = consumer.lines_until_eof(Duration::from_secs(30));
    assert!(publisher.wait_timeout(Duration::from_secs(10)).is_some_and(|s| s.success()), "{}", publisher.stderr());
    let seqs: Vec<u64> = lines
        .iter()
        .map(|l| l.rsplit(' ').next().and_then(|s| s.parse().ok()).unwrap_or_else(|| panic!("bad line {l}")))
        .collect();
    assert_eq!(seqs, (0..300).collect::<Vec<u64>>(), "python stderr: {}", consumer.stderr());
}

/// A Python controller started before kestrel waits for it, says so, and attaches once the
/// daemon is up; given `--open-timeout`, it gives up with iceoryx2's open error instead.
#[test]
fn the_python_example_waits_for_kestrel_and_gives_up_only_when_told_to() {
    let dir = scratch_dir("python_wait");
    let prefix = unique_prefix("python_wait");
    let config = bus_config(&dir, &prefix, "");

    let mut impatient = Proc::spawn(
        "print_pose.py --open-timeout",
        &mut print_pose(&["--prefix", &prefix, "--topic", "imu/raw", "--open-timeout", "0.3"]),
    );
    let status = impatient.wait_timeout(Duration::from_secs(20)).expect("it gives up");
    assert!(!status.success(), "it did not give up: {}", impatient.stderr());
    assert!(impatient.stderr().contains("OpenError"), "no open error: {}", impatient.stderr());

    // An error waiting cannot mend is raised at once: here a service of the topic's name with
    // another payload type.
    let squatter_code = format!(
        "import ctypes, sys, time, iceoryx2 as iox2\n\
         class Other(ctypes.Structure):\n    _fields_ = [('v', ctypes.c_uint8)]\n    \
         @staticmethod\n    def type_name(): return 'Other'\n\
         node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)\n\
         s = node.service_builder(iox2.ServiceName.new('{prefix}/range/down')).publish_subscribe(Other).create()\n\
         print('made', flush=True)\ntime.sleep(60)\n"
    );
    let squatter = Proc::spawn("squatter", Command::new(python()).args(["-c", &squatter_code]));
    assert!(squatter.line(Duration::from_secs(20)).is_some_and(|l| l == "made"), "{}", squatter.stderr());
    let mut mistyped = Proc::spawn(
        "print_pose.py on a mistyped service",
        &mut print_pose(&["--prefix", &prefix, "--topic", "range/down"]),
    );
    let status = mistyped.wait_timeout(Duration::from_secs(20)).expect("it fails at once");
    assert!(!status.success() && mistyped.stderr().contains("Incompatible"), "{}", mistyped.stderr());
    assert!(!mistyped.stderr().contains("kestrel: waiting for"), "it waited: {}", mistyped.stderr());
    drop(squatter);

    let consumer =
        Proc::spawn("print_pose.py", &mut print_pose(&["--prefix", &prefix, "--topic", "imu/raw", "--count", "5"]));
    let said = wait_for(Duration::from_secs(20), || consumer.stderr().contains("kestrel: waiting for").then_some(()));
    assert!(said.is_some(), "it does not say it waits: {}", consumer.stderr());
    let mut publisher = publish_imu(&config, 5, 50);
    let lines = consumer.lines_until_eof(Duration::from_secs(30));
    assert!(publisher.wait_timeout(Duration::from_secs(10)).is_some_and(|s| s.success()), "{}", publisher.stderr());
    assert_eq!(lines.len(), 5, "python stderr: {}", consumer.stderr());
}
