//! kestrel's C ABI for consumers: C and C++ controllers attach to a running pipeline through
//! `libkestrel_client.so` and `include/kestrel_client.h` (which includes
//! `shared_types/include/kestrel_types.h`), with the very service settings the daemons use
//! (`kestrel_runtime::settings`); iceoryx2 refuses a subscriber whose settings differ, and
//! re-creating them by hand in another language is how that goes wrong.
//!
//! Fixed-size topics (`imu/raw`, `lidar/scan`, `pose/live`, `motion`, `imu/health`,
//! `lidar/health`): a sample is copied into the caller's struct (a `kestrel_Pose` is 120
//! bytes). Chunk topics (`pose/corrected`, `points`, `map`: a header plus a run of poses or
//! points): the header and the elements are copied into the caller's buffers; a chunk that
//! does not fit stays first in line until the caller comes back with room for it. A
//! handle belongs to one thread at a time. Every function catches panics, never unwinds
//! into C, and reports failures through its return value and [`kestrel_last_error`].
//!
//! Not for: publishing, or Rust programs (they use `kestrel_runtime::Bus` directly).

use std::cell::RefCell;
use std::ffi::{CStr, CString, c_char, c_int};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::Duration;

use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::sample::Sample;
use kestrel_runtime::bus::{Bus, ChunkSubscriber, Ipc, Subscriber};
use kestrel_runtime::gaps::GapStats;
use kestrel_runtime::wake::Wakeable;
use kestrel_types::{ChunkElement, ChunkHeader, ChunkTopic, SamplePayload, SampleTopic, TopicVisitor};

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

/// A subscription of one topic, whatever its types: what the C functions work on.
trait Port {
    /// The subscriber to wait on.
    fn wakeable(&self) -> &dyn Wakeable;
    /// Its gap counts.
    fn gap_stats(&self) -> GapStats;
    /// True when a chunk too big for the caller's last buffer is held back.
    fn holds_chunk(&self) -> bool;
    /// A fixed-size topic's sample size; 0 for a chunk topic.
    fn payload_size(&self) -> usize;
    /// A chunk topic's header and element sizes; zeros for a fixed-size topic.
    fn chunk_sizes(&self) -> (usize, usize);
    /// Copies the oldest waiting sample into `out`; 1 when one was taken, 0 when none.
    fn take(&mut self, out: *mut u8) -> Result<c_int, String>;
    /// Copies the oldest waiting chunk (or the one held back) into `header` and `elements`;
    /// its element count goes to `len`. 1 copied, 0 none waits, -2 more elements than
    /// `capacity` (the chunk is held back for the next call).
    fn take_chunk(
        &mut self,
        header: *mut u8,
        elements: *mut u8,
        capacity: usize,
        len: &mut usize,
    ) -> Result<c_int, String>;
}

impl<T: SamplePayload> Port for Subscriber<T> {
    fn wakeable(&self) -> &dyn Wakeable {
        self
    }
    fn gap_stats(&self) -> GapStats {
        Subscriber::gap_stats(self)
    }
    fn holds_chunk(&self) -> bool {
        false
    }
    fn payload_size(&self) -> usize {
        size_of::<T>()
    }
    fn chunk_sizes(&self) -> (usize, usize) {
        (0, 0)
    }
    fn take(&mut self, out: *mut u8) -> Result<c_int, String> {
        match self.receive().map_err(|e| e.to_string())? {
            Some(sample) => {
                // SAFETY: the caller guarantees `out` points to `size_of::<T>()` writable
                // bytes (checked against `out_size` before); a byte copy, so any alignment
                // will do.
                unsafe {
                    std::ptr::copy_nonoverlapping((sample.payload() as *const T).cast::<u8>(), out, size_of::<T>())
                };
                Ok(1)
            }
            None => Ok(0),
        }
    }
    fn take_chunk(&mut self, _: *mut u8, _: *mut u8, _: usize, _: &mut usize) -> Result<c_int, String> {
        Err("a fixed-size topic: use kestrel_subscriber_take".into())
    }
}

/// A chunk subscriber and the chunk that did not fit the caller's buffer, if any.
struct Chunks<H: ChunkHeader, E: ChunkElement> {
    // Drops before the subscriber it was received from.
    held: Option<Sample<Ipc, [E], H>>,
    sub: ChunkSubscriber<H, E>,
}

impl<H: ChunkHeader, E: ChunkElement> Port for Chunks<H, E> {
    fn wakeable(&self) -> &dyn Wakeable {
        &self.sub
    }
    fn gap_stats(&self) -> GapStats {
        self.sub.gap_stats()
    }
    fn holds_chunk(&self) -> bool {
        self.held.is_some()
    }
    fn payload_size(&self) -> usize {
        0
    }
    fn chunk_sizes(&self) -> (usize, usize) {
        (size_of::<H>(), size_of::<E>())
    }
    fn take(&mut self, _: *mut u8) -> Result<c_int, String> {
        Err("a chunk topic: use kestrel_subscriber_take_chunk".into())
    }
    fn take_chunk(
        &mut self,
        header: *mut u8,
        elements: *mut u8,
        capacity: usize,
        len: &mut usize,
    ) -> Result<c_int, String> {
        let chunk = match self.held.take() {
            Some(held) => held,
            None => match self.sub.receive().map_err(|e| e.to_string())? {
                Some(chunk) => chunk,
                None => return Ok(0),
            },
        };
        let n = chunk.payload().len();
        *len = n;
        if n > capacity {
            self.held = Some(chunk);
            return Ok(-2);
        }
        if n > 0 && elements.is_null() {
            self.held = Some(chunk);
            return Err(format!("elements is NULL and the chunk has {n}"));
        }
        // SAFETY: the caller guarantees `header` holds `size_of::<H>()` bytes (checked against
        // header_size before) and `elements` `capacity` elements (n <= capacity); byte copies,
        // so any alignment will do.
        unsafe {
            std::ptr::copy_nonoverlapping((chunk.user_header() as *const H).cast::<u8>(), header, size_of::<H>());
            if n > 0 {
                std::ptr::copy_nonoverlapping(
                    chunk.payload().as_ptr().cast::<u8>(),
                    elements,
                    size_of_val(chunk.payload()),
                );
            }
        }
        Ok(1)
    }
}

/// Opens the port of the visited topic.
struct OpenPort<'a>(&'a Bus);

impl TopicVisitor for OpenPort<'_> {
    type Output = Result<Box<dyn Port>, String>;
    fn sample<T: SamplePayload>(self, topic: SampleTopic<T>) -> Self::Output {
        Ok(Box::new(self.0.subscriber(topic).map_err(|e| e.to_string())?))
    }
    fn chunk<H: ChunkHeader, E: ChunkElement>(self, topic: ChunkTopic<H, E>) -> Self::Output {
        Ok(Box::new(Chunks { held: None, sub: self.0.chunk_subscriber(topic).map_err(|e| e.to_string())? }))
    }
}

/// An open subscription (`kestrel_subscriber` in C).
pub struct KestrelSubscriber {
    port: Box<dyn Port>,
    // The node must outlive its ports: fields drop in declaration order.
    _bus: Bus,
}

fn open(prefix: &str, topic_name: &str) -> Result<KestrelSubscriber, String> {
    // A remote vehicle's topic (`remote/V/pose/live`) lives under the prefix of that vehicle.
    let (prefix, topic) =
        kestrel_types::resolve_name(prefix, topic_name).ok_or_else(|| format!("unknown topic `{topic_name}`"))?;
    let bus = Bus::new(&format!("kestrel-client-{}", std::process::id()), &prefix).map_err(|e| e.to_string())?;
    let port = topic.visit(OpenPort(&bus))?;
    Ok(KestrelSubscriber { port, _bus: bus })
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
pub unsafe extern "C" fn kestrel_subscriber_open(
    prefix: *const c_char,
    topic: *const c_char,
) -> *mut KestrelSubscriber {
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
    unsafe { sub.as_ref() }.map_or(0, |s| s.port.payload_size())
}

/// A chunk topic's header size (`sizeof(kestrel_PoseChunkHeader)`, …); 0 for a fixed-size
/// topic or NULL.
///
/// # Safety
/// `sub` is NULL or an open handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kestrel_subscriber_header_size(sub: *const KestrelSubscriber) -> usize {
    // SAFETY: as documented.
    unsafe { sub.as_ref() }.map_or(0, |s| s.port.chunk_sizes().0)
}

/// A chunk topic's element size (`sizeof(kestrel_Pose)`, `sizeof(kestrel_WorldPoint)`); 0
/// for a fixed-size topic or NULL.
///
/// # Safety
/// `sub` is NULL or an open handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kestrel_subscriber_element_size(sub: *const KestrelSubscriber) -> usize {
    // SAFETY: as documented.
    unsafe { sub.as_ref() }.map_or(0, |s| s.port.chunk_sizes().1)
}

/// Takes the oldest waiting chunk: its header into `header` (`header_size` must equal the
/// header size), up to `capacity` elements into `elements`, its element count into `*len`.
/// 1 copied, 0 none waits, -1 error, -2 the chunk has more than `capacity` elements:
/// nothing is copied, `*len` says how many, and the chunk stays first in line for a call
/// with room for it.
///
/// # Safety
/// `sub` is an open handle; `header` points to `header_size` writable bytes, `elements` to
/// `capacity` writable elements (NULL if `capacity` is 0), `len` to a `size_t`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kestrel_subscriber_take_chunk(
    sub: *mut KestrelSubscriber,
    header: *mut u8,
    header_size: usize,
    elements: *mut u8,
    capacity: usize,
    len: *mut usize,
) -> c_int {
    guarded(-1, || {
        let sub = handle(sub)?;
        let (size, _) = sub.port.chunk_sizes();
        if size == 0 {
            return Err("a fixed-size topic: use kestrel_subscriber_take".into());
        }
        if header.is_null() || header_size != size {
            return Err(format!("header must point to {size} bytes (the header's size), got {header_size}"));
        }
        // SAFETY: as documented.
        let len = unsafe { len.as_mut() }.ok_or("len is NULL")?;
        sub.port.take_chunk(header, elements, capacity, len)
    })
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
        let size = sub.port.payload_size();
        if out.is_null() || out_size != size {
            return Err(format!("out must point to {size} bytes (the payload's size), got {out_size}"));
        }
        sub.port.take(out)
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
        let (s, held) = (sub.port.wakeable(), sub.port.holds_chunk());
        if held || s.has_samples() {
            return Ok(1);
        }
        let listener = s.listener().ok_or("this subscriber has no listener")?;
        // The bus's default wait mode: the semaphore of the topic's fast event service.
        match listener.timed_wait(Duration::from_millis(timeout_ms.into())) {
            Ok((woken, _)) => Ok(c_int::from(woken || s.has_samples())),
            // A signal (the caller's Ctrl-C handler) ends the wait early: not an error.
            Err(ListenerWaitError::InterruptSignal) => Ok(c_int::from(s.has_samples())),
            Err(e) => Err(format!("waiting: {e:?}")),
        }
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
    unsafe { sub.as_ref() }.map_or(0, |s| s.port.gap_stats().missed)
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
    use kestrel_types::{PointChunkHeader, Pose, PoseChunkHeader, WorldPoint};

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
            let publisher =
                bus.publisher(kestrel_types::POSE_LIVE, kestrel_runtime::bus::Delivery::Lossy).expect("publisher");
            for seq in 0..3u64 {
                let mut p: Pose = bytemuck_zeroed();
                p.seq = seq;
                p.imu_seq = 100 + seq;
                p.world_from_body = [1.0, 0.0, 0.0, 0.0];
                publisher.publish(&p).expect("publish");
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

    #[test]
    fn chunks_arrive_through_the_c_abi_and_one_too_big_waits_for_room() {
        let prefix = format!("kt_client_chunks_{}", std::process::id());
        let cprefix = CString::new(prefix.clone()).expect("prefix");
        // SAFETY: valid strings and buffers of the sizes given; the handle is used only while open.
        unsafe {
            let sub = kestrel_subscriber_open(cprefix.as_ptr(), c"points".as_ptr());
            assert!(!sub.is_null(), "{}", last_error());
            assert_eq!(kestrel_subscriber_payload_size(sub), 0);
            assert_eq!(kestrel_subscriber_header_size(sub), size_of::<PointChunkHeader>());
            assert_eq!(kestrel_subscriber_element_size(sub), size_of::<WorldPoint>());
            let mut header = std::mem::MaybeUninit::<PointChunkHeader>::uninit();
            let hp = header.as_mut_ptr().cast::<u8>();
            let mut points = vec![WorldPoint { position_m: [0.0; 3], intensity: 0.0 }; 4];
            let mut len = 99usize;
            assert_eq!(
                kestrel_subscriber_take_chunk(
                    sub,
                    hp,
                    size_of::<PointChunkHeader>(),
                    points.as_mut_ptr().cast(),
                    4,
                    &mut len
                ),
                0
            );
            assert_eq!(kestrel_subscriber_take(sub, hp, 0), -1);
            assert!(last_error().contains("kestrel_subscriber_take_chunk"), "{}", last_error());

            let bus = Bus::new("kt-client-chunk-pub", &prefix).expect("bus");
            let publisher =
                bus.chunk_publisher(kestrel_types::POINTS, kestrel_runtime::bus::Delivery::Lossy).expect("publisher");
            let chunk = |n: usize| -> Vec<WorldPoint> {
                (0..n).map(|i| WorldPoint { position_m: [i as f32, 2.0, 3.0], intensity: 0.5 }).collect()
            };
            for (seq, n) in [(0u64, 3usize), (1, 10), (2, 0)] {
                let mut h: PointChunkHeader = std::mem::zeroed();
                h.seq = seq;
                h.point_count = n as u32;
                publisher.publish(&h, &chunk(n)).expect("publish");
            }
            assert_eq!(kestrel_subscriber_wait(sub, 1000), 1);
            assert_eq!(
                kestrel_subscriber_take_chunk(sub, hp, 3, points.as_mut_ptr().cast(), 4, &mut len),
                -1,
                "wrong header size"
            );
            assert_eq!(
                kestrel_subscriber_take_chunk(
                    sub,
                    hp,
                    size_of::<PointChunkHeader>(),
                    points.as_mut_ptr().cast(),
                    4,
                    &mut len
                ),
                1
            );
            assert_eq!((header.assume_init().seq, len), (0, 3));
            assert_eq!(points[2].position_m, [2.0, 2.0, 3.0]);
            // Ten points do not fit in four: told how many, and the chunk waits.
            assert_eq!(
                kestrel_subscriber_take_chunk(
                    sub,
                    hp,
                    size_of::<PointChunkHeader>(),
                    points.as_mut_ptr().cast(),
                    4,
                    &mut len
                ),
                -2
            );
            assert_eq!(len, 10);
            assert_eq!(kestrel_subscriber_wait(sub, 0), 1, "a held chunk is waiting");
            points.resize(len, WorldPoint { position_m: [0.0; 3], intensity: 0.0 });
            assert_eq!(
                kestrel_subscriber_take_chunk(
                    sub,
                    hp,
                    size_of::<PointChunkHeader>(),
                    points.as_mut_ptr().cast(),
                    len,
                    &mut len
                ),
                1
            );
            assert_eq!((header.assume_init().seq, len, points[9].position_m[0]), (1, 10, 9.0));
            // An empty chunk needs no element buffer.
            assert_eq!(
                kestrel_subscriber_take_chunk(
                    sub,
                    hp,
                    size_of::<PointChunkHeader>(),
                    std::ptr::null_mut(),
                    0,
                    &mut len
                ),
                1
            );
            assert_eq!((header.assume_init().seq, len), (2, 0));
            assert_eq!(
                kestrel_subscriber_take_chunk(
                    sub,
                    hp,
                    size_of::<PointChunkHeader>(),
                    points.as_mut_ptr().cast(),
                    10,
                    &mut len
                ),
                0
            );
            assert_eq!(kestrel_subscriber_missed(sub), 0);
            kestrel_subscriber_close(sub);

            // The corrected poses, and the fixed-size call refused on them.
            let sub = kestrel_subscriber_open(cprefix.as_ptr(), c"pose/corrected".as_ptr());
            assert!(!sub.is_null(), "{}", last_error());
            assert_eq!(
                (kestrel_subscriber_header_size(sub), kestrel_subscriber_element_size(sub)),
                (size_of::<PoseChunkHeader>(), size_of::<Pose>())
            );
            kestrel_subscriber_close(sub);
            let sub = kestrel_subscriber_open(cprefix.as_ptr(), c"pose/live".as_ptr());
            assert_eq!(
                kestrel_subscriber_take_chunk(
                    sub,
                    hp,
                    size_of::<PointChunkHeader>(),
                    std::ptr::null_mut(),
                    0,
                    &mut len
                ),
                -1
            );
            assert!(last_error().contains("kestrel_subscriber_take"), "{}", last_error());
            kestrel_subscriber_close(sub);
        }
    }

    fn bytemuck_zeroed() -> Pose {
        // SAFETY: Pose is plain numbers; all-zero is a valid value.
        unsafe { std::mem::zeroed() }
    }
}
