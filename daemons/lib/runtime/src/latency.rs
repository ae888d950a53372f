//! The CPU wake-up latency a process asks the kernel for: `[bus] cpu_dma_latency_us`.
//!
//! A sleeping receive loop is woken by the kernel, and how long that takes is mostly how
//! deep the woken CPU was idle: a core in a deep C-state (or, in a virtual machine, a vCPU
//! the host has halted) takes tens of µs to run again. Linux's PM QoS interface,
//! `/dev/cpu_dma_latency`, lets a process cap the exit latency of the idle states the kernel
//! may enter, for as long as it keeps the file open: 0 keeps idle CPUs polling. That is what
//! `cyclictest`, `ptp4l` and LinuxCNC do; the price is power (no core sleeps deeply while it
//! is held), so it is off unless configured. The kernel drops the request when the file is
//! closed, by [`Drop`] or by the process's death (a `kill -9` leaves nothing behind).

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::Path;

/// The kernel's PM QoS file for the CPU latency limit.
pub const PM_QOS_FILE: &str = "/dev/cpu_dma_latency";

/// A held latency limit; released when dropped.
#[derive(Debug)]
pub struct LatencyLimit {
    _file: File,
}

/// Asks the kernel to keep every CPU's wake-up latency at or below `us` µs while the
/// returned value lives. Fails when the file cannot be opened for writing (it is root's
/// unless a udev rule gives it to a group) or the value is refused.
pub fn hold(us: u32) -> std::io::Result<LatencyLimit> {
    hold_at(Path::new(PM_QOS_FILE), us)
}

fn hold_at(path: &Path, us: u32) -> std::io::Result<LatencyLimit> {
    let value = i32::try_from(us)
        .map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidInput, format!("{us} µs is out of range")))?;
    let mut file = OpenOptions::new().write(true).open(path)?;
    // The binary form: a native-endian 32-bit integer (the file also takes hex text).
    file.write_all(&value.to_ne_bytes())?;
    Ok(LatencyLimit { _file: file })
}

/// The limit in force now (the lowest of every holder's, or the kernel's default when none
/// holds one), µs.
pub fn current_us() -> std::io::Result<i32> {
    let bytes = std::fs::read(PM_QOS_FILE)?;
    let raw: [u8; 4] = bytes
        .get(..4)
        .and_then(|b| b.try_into().ok())
        .ok_or_else(|| std::io::Error::new(std::io::ErrorKind::InvalidData, "short read"))?;
    Ok(i32::from_ne_bytes(raw))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_held_limit_is_in_force_until_it_is_dropped() {
        if !Path::new(PM_QOS_FILE).exists() {
            eprintln!("{PM_QOS_FILE} does not exist on this kernel: nothing to test");
            return;
        }
        let before = current_us().expect("readable");
        let limit = hold(123).expect("kestrel's tests run as root (CI does)");
        assert_eq!(current_us().expect("readable"), before.min(123));
        drop(limit);
        assert_eq!(current_us().expect("readable"), before);
    }

    #[test]
    fn a_path_that_cannot_be_written_is_an_error() {
        let e = hold_at(Path::new("/nonexistent/cpu_dma_latency"), 0).expect_err("no such file");
        assert_eq!(e.kind(), std::io::ErrorKind::NotFound);
        assert_eq!(
            hold_at(Path::new("/dev/null"), u32::MAX).expect_err("too large").kind(),
            std::io::ErrorKind::InvalidInput
        );
    }
}
