//! kestrel's C ABI for consumers: C and C++ controllers attach to a running pipeline through
//! `libkestrel_client.so` and `include/kestrel_client.h` (which includes
//! `shared_types/include/kestrel_types.h`), with the very service settings the daemons use
//! (`kestrel_runtime::settings`); iceoryx2 refuses a subscriber whose settings differ, and
//! re-creating them by hand in another language is how that goes wrong.
//!
//! Fixed-size topics only (`imu/raw`, `lidar/scan`, `pose/live`, `motion`, `imu/health`,
//! `lidar/health`): a sample is copied into the caller's struct (a `kestrel_Pose` is 120
//! bytes). A handle belongs to one thread at a time. Every function catches panics, never
//! unwinds into C, and reports failures through its return value and
//! [`kestrel_last_error`].
//!
//! Not for: publishing, the chunk topics (`pose/corrected`, `points`, `map`), or Rust
//! programs (they use `kestrel_runtime::Bus` directly).

use std::cell::RefCell;
use std::ffi::{CStr, CString, c_char, c_int};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::Duration;

use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::prelude::ZeroCopySend;
use kestrel_runtime::bus::{Bus, BusError, Subscriber, Wakeable};
use kestrel_types::{Health, ImuSample, LidarScan, MotionEvent, Pose, Stamped, Topic, TopicKind};

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn set_error(message: impl Into<String>) {
    let text = message.into().replace('\0', " ");
    LAST_ERROR.with(|e| *e.borrow_mut() = CString::new(text).unwrap_or_default());
}

/// Runs `f`, turning an error or a panic into `fallback` plus the thread's last error.
fn guarded<R>(fallback: R, f: impl FnOnce() -> Result<R, String>) -> R {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(r)) => r,
        Ok(Err(e)) => {
            set_error(e);
            fallback
        }
        Err(_) => {
            set_error("internal error (panic) in libkestrel_client");
            fallback
        }
    }
}

enum Port {
    Imu(Subscriber<ImuSample>),
    Scan(Subscriber<LidarScan>),
    Pose(Subscriber<Pose>),
    Motion(Subscriber<MotionEvent>),
    Health(Subscriber<Health>),
}

/// Applies `$body` to the typed subscriber inside a [`Port`], whatever its payload type.
macro_rules! with_port {
    ($port:expr, $sub:ident => $body:expr) => {
        match $port {
            Port::Imu($sub) => $body,
            Port::Scan($sub) => $body,
            Port::Pose($sub) => $body,
            Port::Motion($sub) => $body,
            Port::Health($sub) => $body,
        }
    };
}

/// An open subscription (`kestrel_subscriber` in C).
pub struct KestrelSubscriber {
    port: Port,
    payload_size: usize,
    // The node must outlive its ports: fields drop in declaration order.
    _bus: Bus,
}

fn open(prefix: &str, topic_name: &str) -> Result<KestrelSubscriber, String> {
    let topic = Topic::from_name(prefix, topic_name).ok_or_else(|| format!("unknown topic `{topic_name}`"))?;
    if topic.kind() != TopicKind::Sample {
        return Err(format!("`{}` carries chunks (header + slice); libkestrel_client reads fixed-size topics only", topic.path()));
    }
    let bus = Bus::new(&format!("kestrel-client-{}", std::process::id()), prefix).map_err(|e| e.to_string())?;
    let err = |e: BusError| e.to_string();
    let (port, payload_size) = match topic {
        Topic::ImuRaw => (Port::Imu(bus.subscriber(topic).map_err(err)?), size_of::<ImuSample>()),
        Topic::LidarScan => (Port::Scan(bus.subscriber(topic).map_err(err)?), size_of::<LidarScan>()),
        Topic::PoseLive => (Port::Pose(bus.subscriber(topic).map_err(err)?), size_of::<Pose>()),
        Topic::Motion => (Port::Motion(bus.subscriber(topic).map_err(err)?), size_of::<MotionEvent>()),
        Topic::ImuHealth | Topic::LidarHealth => (Port::Health(bus.subscriber(topic).map_err(err)?), size_of::<Health>()),
        other => return Err(format!("`{}` is not a fixed-size topic", other.path())),
    };
    Ok(KestrelSubscriber { port, payload_size, _bus: bus })
}

/// Copies the oldest waiting sample of `sub` into `out`; 1 when one was taken, 0 when none.
fn take<T: std::fmt::Debug + ZeroCopySend + Stamped + 'static>(sub: &Subscriber<T>, out: *mut u8) -> Result<c_int, String> {
    match sub.receive().map_err(|e| e.to_string())? {
        Some(sample) => {
            // SAFETY: the caller guarantees `out` points to `size_of::<T>()` writable bytes
            // (checked against `out_size` before); a byte copy, so any alignment will do.
            unsafe { std::ptr::copy_nonoverlapping((sample.payload() as *const T).cast::<u8>(), out, size_of::<T>()) };
            Ok(1)
        }
        None => Ok(0),
    }
}

fn c_str<'a>(p: *const c_char, what: &str) -> Result<&'a str, String> {
    if p.is_null() {
        return Err(format!("{what} is NULL"));
    }
    // SAFETY: the caller passes a NUL-terminated string (header contract).
    unsafe { CStr::from_ptr(p) }.to_str().map_err(|_| format!("{what} is not UTF-8"))
}

fn handle<'a>(sub: *mut KestrelSubscriber) -> Result<&'a mut KestrelSubscriber, String> {
    // SAFETY: a non-NULL handle came from kestrel_subscriber_open and is not yet closed.
    unsafe { sub.as_mut() }.ok_or_else(|| "subscriber is NULL".to_string())
}

/// Opens a subscriber on `<prefix>/<topic>`; NULL on failure (see `kestrel_last_error`).
///
/// # Safety
/// `prefix` (NULL means `kestrel`) and `topic` are NUL-terminated strings.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kestrel_subscriber_open(prefix: *const c_char, topic: *const c_char) -> *mut KestrelSubscriber {
    guarded(std::ptr::null_mut(), || {
        let prefix = if prefix.is_null() { "kestrel" } else { c_str(prefix, "prefix")? };
        let topic = c_str(topic, "topic")?;
        Ok(Box::into_raw(Box::new(open(prefix, topic)?)))
    })
}

/// The size in bytes of one sample of the subscriber's topic (`sizeof(kestrel_Pose)`, …); 0
/// for NULL.
///
/// # Safety
/// `sub` is NULL or an open handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kestrel_subscriber_payload_size(sub: *const KestrelSubscriber) -> usize {
    // SAFETY: as documented.
    unsafe { sub.as_ref() }.map_or(0, |s| s.payload_size)
}

/// Takes the oldest waiting sample into `out` (`out_size` must equal the payload size):
/// 1 a sample was copied, 0 none waits, -1 error.
///
/// # Safety
/// `sub` is an open handle; `out` points to `out_size` writable bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kestrel_subscriber_take(sub: *mut KestrelSubscriber, out: *mut u8, out_size: usize) -> c_int {
    guarded(-1, || {
        let sub = handle(sub)?;
        if out.is_null() || out_size != sub.payload_size {
            return Err(format!("out must point to {} bytes (the payload's size), got {out_size}", sub.payload_size));
        }
        with_port!(&sub.port, s => take(s, out))
    })
}

/// Sleeps until a sample may be waiting or `timeout_ms` passes: 1 woken (or a sample
/// already waits), 0 timed out or interrupted by a signal (check your stop flag and call
/// again), -1 error.
///
/// # Safety
/// `sub` is an open handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kestrel_subscriber_wait(sub: *mut KestrelSubscriber, timeout_ms: u32) -> c_int {
    guarded(-1, || {
        let sub = handle(sub)?;
        with_port!(&sub.port, s => {
            if s.has_samples() {
                return Ok(1);
            }
            let listener = s.listener().ok_or("this subscriber has no listener")?;
            match listener.timed_wait(|_| {}, Duration::from_millis(timeout_ms.into())) {
                Ok(woken) => Ok(c_int::from(woken > 0 || s.has_samples())),
                // A signal (the caller's Ctrl-C handler) ends the wait early: not an error.
                Err(ListenerWaitError::InterruptSignal) => Ok(c_int::from(s.has_samples())),
                Err(e) => Err(format!("waiting: {e:?}")),
            }
        })
    })
}

/// Samples the publishers sent that this subscriber never received (the sum of its `seq`
/// gaps); 0 for NULL.
///
/// # Safety
/// `sub` is NULL or an open handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kestrel_subscriber_missed(sub: *const KestrelSubscriber) -> u64 {
    // SAFETY: as documented.
    unsafe { sub.as_ref() }.map_or(0, |s| with_port!(&s.port, p => p.gap_stats().missed))
}

/// Closes the subscriber (NULL is allowed).
///
/// # Safety
/// `sub` is NULL or an open handle, not used afterwards.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kestrel_subscriber_close(sub: *mut KestrelSubscriber) {
    if !sub.is_null() {
        // SAFETY: the handle came from Box::into_raw in kestrel_subscriber_open.
        let _ = catch_unwind(AssertUnwindSafe(|| drop(unsafe { Box::from_raw(sub) })));
    }
}

/// The calling thread's last error message ("" when none); valid until the thread's next
/// failing call.
#[unsafe(no_mangle)]
pub extern "C" fn kestrel_last_error() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ptr())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn last_error() -> String {
        // SAFETY: kestrel_last_error returns a valid NUL-terminated string.
        unsafe { CStr::from_ptr(kestrel_last_error()) }.to_string_lossy().into_owned()
    }

    #[test]
    fn bad_arguments_are_errors_not_crashes() {
        // SAFETY: the arguments are valid or NULL as the functions allow.
        unsafe {
            assert!(kestrel_subscriber_open(std::ptr::null(), std::ptr::null()).is_null());
            assert!(last_error().contains("topic is NULL"), "{}", last_error());
            assert!(kestrel_subscriber_open(c"kt_client".as_ptr(), c"no/such".as_ptr()).is_null());
            assert!(last_error().contains("unknown topic `no/such`"), "{}", last_error());
            assert!(kestrel_subscriber_open(c"kt_client".as_ptr(), c"points".as_ptr()).is_null());
            assert!(last_error().contains("fixed-size topics only"), "{}", last_error());
            assert_eq!(kestrel_subscriber_take(std::ptr::null_mut(), std::ptr::null_mut(), 0), -1);
            assert_eq!(kestrel_subscriber_wait(std::ptr::null_mut(), 0), -1);
            assert_eq!(kestrel_subscriber_payload_size(std::ptr::null()), 0);
            kestrel_subscriber_close(std::ptr::null_mut());
        }
    }

    #[test]
    fn samples_arrive_through_the_c_abi() {
        let prefix = format!("kt_client_{}", std::process::id());
        let cprefix = CString::new(prefix.clone()).expect("prefix");
        // SAFETY: valid strings; the handle is used only while open.
        unsafe {
            let sub = kestrel_subscriber_open(cprefix.as_ptr(), c"pose/live".as_ptr());
            assert!(!sub.is_null(), "{}", last_error());
            assert_eq!(kestrel_subscriber_payload_size(sub), size_of::<Pose>());
            let mut pose = std::mem::MaybeUninit::<Pose>::uninit();
            assert_eq!(kestrel_subscriber_take(sub, pose.as_mut_ptr().cast(), 3), -1, "wrong size refused");
            assert_eq!(kestrel_subscriber_take(sub, pose.as_mut_ptr().cast(), size_of::<Pose>()), 0);
            assert_eq!(kestrel_subscriber_wait(sub, 10), 0, "nothing published: times out");

            let bus = Bus::new("kt-client-pub", &prefix).expect("bus");
            let publisher = bus.publisher::<Pose>(Topic::PoseLive, kestrel_runtime::bus::Delivery::Lossy).expect("publisher");
            for seq in 0..3u64 {
                let mut p: Pose = bytemuck_zeroed();
                p.seq = seq;
                p.imu_seq = 100 + seq;
                p.world_from_body = [1.0, 0.0, 0.0, 0.0];
                publisher.publish(p).expect("publish");
            }
            assert_eq!(kestrel_subscriber_wait(sub, 1000), 1);
            let mut got = Vec::new();
            while kestrel_subscriber_take(sub, pose.as_mut_ptr().cast(), size_of::<Pose>()) == 1 {
                got.push(pose.assume_init().imu_seq);
            }
            assert_eq!(got, [100, 101, 102]);
            assert_eq!(kestrel_subscriber_missed(sub), 0);
            kestrel_subscriber_close(sub);
        }
    }

    fn bytemuck_zeroed() -> Pose {
        // SAFETY: Pose is plain numbers; all-zero is a valid value.
        unsafe { std::mem::zeroed() }
    }
}
