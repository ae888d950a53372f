//! The fast (semaphore) event services after a kill -9: a new bus removes the dead
//! process's semaphore listener from shared memory, and a publisher still wakes the
//! listeners of both event services.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

use kestrel_runtime::bus::{Bus, Delivery};
use kestrel_runtime::{WaitMode, WakeListener, Wakeable};
use kestrel_types::ImuSample;

const CHILD_ENV: &str = "KESTREL_FAST_CLEANUP_CHILD_PREFIX";

/// One clean-up at a time in this process: iceoryx2 lets one thread of a process clean up
/// dead nodes at once, and a second cleaner (another test's new bus) meanwhile removes them
/// with its own node's type (the limit `crate::fast` describes for foreign processes).
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// The files in /dev/shm of the semaphore event of the listener with this id.
fn semaphore_files(listener_id: u128) -> Vec<String> {
    let id = listener_id.to_string();
    std::fs::read_dir("/dev/shm")
        .expect("/dev/shm")
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter(|n| n.starts_with("iox2_") && n.contains(&id))
        .collect()
}

/// Run by the test below as a child process: listens in event mode, says its listener's
/// id, and waits to be killed.
#[test]
fn child_listens_on_a_fast_event_until_killed() {
    let Ok(prefix) = std::env::var(CHILD_ENV) else { return };
    let bus = Bus::new("kt-fast-child", &prefix).expect("bus");
    let sub = bus.subscriber(kestrel_types::IMU_RAW).expect("subscriber");
    let Some(WakeListener::Event(listener, _)) = sub.listener() else { panic!("no semaphore listener") };
    println!("listener {}", listener.id().value());
    std::thread::sleep(Duration::from_secs(60));
}

/// Starts the child above; returns it and its listener's id, once its semaphore exists.
fn listening_child(prefix: &str) -> (std::process::Child, u128) {
    let mut child = Command::new(std::env::current_exe().expect("exe"))
        .args(["--exact", "child_listens_on_a_fast_event_until_killed", "--nocapture", "--test-threads=1"])
        .env(CHILD_ENV, prefix)
        .stdout(Stdio::piped())
        .spawn()
        .expect("child");
    let mut lines = BufReader::new(child.stdout.take().expect("stdout")).lines();
    let id: u128 = lines
        .by_ref()
        .map_while(Result::ok)
        // The harness may have begun the line with the test's name.
        .find_map(|l| l.split_once("listener ").map(|(_, v)| v.trim().parse().expect("id")))
        .expect("the child's listener id");
    assert!(!semaphore_files(id).is_empty(), "the live listener's semaphore is not in /dev/shm");
    (child, id)
}

#[test]
fn a_bus_dropped_after_a_listener_was_killed_removes_its_semaphore() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let prefix = format!("kt_fast_cleanup_drop_{}", std::process::id());
    let earlier = Bus::new("kt-fast-earlier", &prefix).expect("bus");
    let (mut child, id) = listening_child(&prefix);
    child.kill().expect("kill -9");
    child.wait().expect("wait");
    // The nodes' own clean-up at destruction would use the ipc::Service event type.
    drop(earlier);
    assert_eq!(semaphore_files(id), Vec::<String>::new(), "the dead listener's semaphore was left behind");
}

#[test]
fn a_new_bus_removes_the_semaphore_of_a_listener_killed_with_sigkill() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let prefix = format!("kt_fast_cleanup_{}", std::process::id());
    let (mut child, id) = listening_child(&prefix);
    child.kill().expect("kill -9");
    child.wait().expect("wait");
    let bus = Bus::new("kt-fast-cleaner", &prefix).expect("bus");
    assert_eq!(semaphore_files(id), Vec::<String>::new(), "the dead listener's semaphore was left behind");

    // Both event services still wake their listeners.
    let fast = bus.subscriber(kestrel_types::IMU_RAW).expect("fast subscriber");
    let waitset_bus = Bus::new("kt-fast-waitset", &prefix).expect("bus").with_wait_mode(WaitMode::Waitset);
    let compat = waitset_bus.subscriber(kestrel_types::IMU_RAW).expect("waitset subscriber");
    let publisher = bus.publisher(kestrel_types::IMU_RAW, Delivery::Lossy).expect("publisher");
    publisher.publish(&ImuSample::new(1_000, 0, [0.0; 3], [0.0, 0.0, 9.81])).expect("publish");
    for (name, sub) in [("fast", &fast), ("waitset", &compat)] {
        let listener = sub.listener().expect("listener");
        let (woken, _) = listener.timed_wait(Duration::from_secs(5)).expect("wait");
        assert!(woken, "the {name} listener was not notified");
        assert_eq!(sub.receive().expect("receive").map(|s| s.payload().seq), Some(0), "{name}");
    }
}
