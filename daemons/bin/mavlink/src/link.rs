//! The link to the autopilot: one I/O thread per daemon that owns the socket or serial port.
//!
//! The daemon's loop never touches the link: it puts each message into its kind's slot of
//! the `Outbox` (one slot per kind, the newest wins: a slow link loses old poses, counted,
//! and never queues them) and wakes the thread through an eventfd. The thread `poll`s the
//! port and the eventfd together, so a message goes out the moment it is put and a frame
//! from the autopilot is stamped the moment it arrives. It also does everything the link
//! itself needs: our heartbeat, `TIMESYNC` (answering the autopilot's requests, sending
//! ours and estimating the offset), the EKF origin until the autopilot confirms it, noticing
//! that the autopilot vanished (no heartbeat, port gone: counted and logged once per burst)
//! and reopening a serial port with backoff.

use std::io::{Read as _, Write as _};
use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicI64, AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use kestrel_drivers::ArrivalClock;
use kestrel_drivers::deframe::{Deframer, Verdict};
use kestrel_drivers::link::Backoff;
use kestrel_drivers::mavlink_imu::examine;
use kestrel_types::{HealthState, clock};
use mavlink::dialects::ardupilotmega::{MavAutopilot, MavMessage};
use mavlink::{MavHeader, MavlinkVersion, Message};

use crate::config::{LinkKind, MavlinkDaemonConfig};
use crate::messages;
use crate::timesync::{TimeSync, Update};

/// The kinds of message the daemon's loop hands to the link, one slot each.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Slot {
    /// `ODOMETRY`.
    Odometry = 0,
    /// `VISION_POSITION_ESTIMATE`.
    VisionPosition = 1,
    /// `VISION_SPEED_ESTIMATE`.
    VisionSpeed = 2,
}

const SLOTS: usize = 3;

/// Why the link could not start.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// `HOST:PORT` does not resolve.
    #[error("{key} = {addr:?} does not resolve to an address")]
    Resolve {
        /// The configuration key.
        key: &'static str,
        /// The value.
        addr: String,
    },
    /// The UDP socket cannot be made.
    #[error("cannot open the UDP socket on {addr}")]
    Bind {
        /// The local address.
        addr: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// No eventfd or thread.
    #[error("cannot start the link thread")]
    Thread(#[source] std::io::Error),
}

/// Counters and state the link thread keeps and the daemon reports.
#[derive(Debug, Default)]
pub struct Shared {
    /// Messages written.
    pub sent: AtomicU64,
    /// Pose messages written.
    pub odometry_sent: AtomicU64,
    /// Messages replaced in their slot, or not sent for want of a peer.
    pub dropped: AtomicU64,
    /// Writes refused.
    pub write_errors: AtomicU64,
    /// Valid frames received.
    pub frames_received: AtomicU64,
    /// Frames with a wrong CRC.
    pub checksum_errors: AtomicU64,
    /// Times the autopilot vanished.
    pub autopilot_losses: AtomicU64,
    /// The smoothed autopilot-minus-companion offset, ns (valid when `synced`).
    pub offset_ns: AtomicI64,
    /// An offset is known.
    pub synced: AtomicBool,
    /// Round trip of the last exchange used, ns.
    pub rtt_ns: AtomicU64,
    /// System id of the autopilot heard (0: none).
    pub autopilot_system: AtomicU32,
    /// `MAV_AUTOPILOT` of the autopilot heard.
    pub autopilot_kind: AtomicU32,
    /// A [`HealthState`] as `u32`.
    pub state: AtomicU32,
    /// The daemon sends usable poses (our heartbeat says `active`).
    pub active: AtomicBool,
}

impl Shared {
    /// Whether the autopilot heard is PX4.
    pub fn autopilot_is_px4(&self) -> bool {
        self.autopilot_kind.load(Ordering::Relaxed) == MavAutopilot::MAV_AUTOPILOT_PX4 as u32
    }
}

/// Where the daemon puts its messages.
struct Outbox {
    slots: Mutex<[Option<MavMessage>; SLOTS]>,
    wake: OwnedFd,
}

impl Outbox {
    fn new() -> std::io::Result<Self> {
        // SAFETY: eventfd has no memory preconditions; the result is checked.
        let fd = unsafe { libc::eventfd(0, libc::EFD_NONBLOCK | libc::EFD_CLOEXEC) };
        if fd < 0 {
            return Err(std::io::Error::last_os_error());
        }
        // SAFETY: `fd` is a new descriptor that nothing else owns.
        let wake = unsafe { OwnedFd::from_raw_fd(fd) };
        Ok(Self { slots: Mutex::new(std::array::from_fn(|_| None)), wake })
    }

    /// Puts `msg` into its slot; true when it replaced one the link had not taken.
    fn put(&self, slot: Slot, msg: MavMessage) -> bool {
        let replaced = match self.slots.lock() {
            Ok(mut s) => s[slot as usize].replace(msg).is_some(),
            Err(poisoned) => poisoned.into_inner()[slot as usize].replace(msg).is_some(),
        };
        let one: u64 = 1;
        // SAFETY: writes 8 bytes from a valid u64 to our eventfd. A full counter (never, at
        // these rates) only means the thread is already woken.
        unsafe { libc::write(self.wake.as_raw_fd(), (&one as *const u64).cast(), 8) };
        replaced
    }

    fn take(&self) -> [Option<MavMessage>; SLOTS] {
        let mut s = match self.slots.lock() {
            Ok(s) => s,
            Err(poisoned) => poisoned.into_inner(),
        };
        std::array::from_fn(|i| s[i].take())
    }

    fn clear_wake(&self) {
        let mut v: u64 = 0;
        // SAFETY: reads 8 bytes into a valid u64 from our non-blocking eventfd.
        unsafe { libc::read(self.wake.as_raw_fd(), (&mut v as *mut u64).cast(), 8) };
    }
}

/// The running link.
pub struct Link {
    outbox: Arc<Outbox>,
    shared: Arc<Shared>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Link {
    /// Opens the socket (a serial port is opened, and reopened, by the thread) and starts
    /// the thread.
    pub fn start(config: &MavlinkDaemonConfig) -> Result<Self, LinkError> {
        let port = Port::new(config)?;
        let outbox = Arc::new(Outbox::new().map_err(LinkError::Thread)?);
        let shared = Arc::new(Shared::default());
        shared.state.store(HealthState::Starting as u32, Ordering::Relaxed);
        let stop = Arc::new(AtomicBool::new(false));
        let mut io = Io::new(config, port, Arc::clone(&outbox), Arc::clone(&shared), Arc::clone(&stop));
        let thread = std::thread::Builder::new()
            .name("mavlink-link".into())
            .spawn(move || io.run())
            .map_err(LinkError::Thread)?;
        Ok(Self { outbox, shared, stop, thread: Some(thread) })
    }

    /// Hands `msg` to the link; a message of the same kind not yet written is dropped.
    pub fn send(&self, slot: Slot, msg: MavMessage) {
        if self.outbox.put(slot, msg) {
            self.shared.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// The counters and state.
    pub fn shared(&self) -> &Shared {
        &self.shared
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        self.outbox.clear_wake();
        let one: u64 = 1;
        // SAFETY: as in `Outbox::put`.
        unsafe { libc::write(self.outbox.wake.as_raw_fd(), (&one as *const u64).cast(), 8) };
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The socket or serial port.
enum Port {
    /// A UDP socket; `peer` is where datagrams go (fixed for udpout, the last sender for
    /// udpin).
    Udp { socket: UdpSocket, peer: Option<SocketAddr>, fixed_peer: bool },
    /// A serial device, open or waiting to reopen.
    Serial { path: PathBuf, baud: u32, port: Option<serialport::TTYPort>, backoff: Backoff, logged: bool, opened: u64 },
}

fn resolve(key: &'static str, addr: &str) -> Result<SocketAddr, LinkError> {
    addr.to_socket_addrs()
        .ok()
        .and_then(|mut a| a.next())
        .ok_or_else(|| LinkError::Resolve { key, addr: addr.to_string() })
}

impl Port {
    fn new(config: &MavlinkDaemonConfig) -> Result<Self, LinkError> {
        let l = &config.link;
        let bind = |addr: SocketAddr| {
            let socket = UdpSocket::bind(addr).map_err(|source| LinkError::Bind { addr: addr.to_string(), source })?;
            socket.set_nonblocking(true).map_err(|source| LinkError::Bind { addr: addr.to_string(), source })?;
            Ok::<_, LinkError>(socket)
        };
        Ok(match l.kind {
            LinkKind::Udpout => {
                let peer = resolve("link.udp_out", &l.udp_out)?;
                let any: SocketAddr =
                    if peer.is_ipv6() { "[::]:0".parse().expect("addr") } else { "0.0.0.0:0".parse().expect("addr") };
                Port::Udp { socket: bind(any)?, peer: Some(peer), fixed_peer: true }
            }
            LinkKind::Udpin => {
                let local = resolve("link.udp_in", &l.udp_in)?;
                Port::Udp { socket: bind(local)?, peer: None, fixed_peer: false }
            }
            LinkKind::Serial => Port::Serial {
                path: l.serial.clone(),
                baud: l.baud,
                port: None,
                backoff: Backoff::default(),
                logged: false,
                opened: 0,
            },
        })
    }

    fn fd(&self) -> Option<RawFd> {
        match self {
            Port::Udp { socket, .. } => Some(socket.as_raw_fd()),
            Port::Serial { port, .. } => port.as_ref().map(AsRawFd::as_raw_fd),
        }
    }

    /// Opens a closed serial port once its backoff has passed; true when it just opened.
    fn ensure_open(&mut self) -> bool {
        let Port::Serial { path, baud, port, backoff, logged, opened } = self else { return false };
        if port.is_some() || !backoff.wait_left(Instant::now()).is_zero() {
            return false;
        }
        match serialport::new(path.to_string_lossy(), *baud).timeout(Duration::from_millis(100)).open_native() {
            Ok(p) => {
                *opened += 1;
                tracing::info!(port = %path.display(), baud = *baud, opened = *opened, "serial port open");
                *port = Some(p);
                *logged = false;
                backoff.succeeded();
                true
            }
            Err(e) => {
                if !*logged {
                    tracing::warn!(port = %path.display(), error = %e, "cannot open the serial port; retrying with backoff (logged again once it opens)");
                    *logged = true;
                }
                backoff.failed(Instant::now());
                false
            }
        }
    }

    /// Closes a serial port after an error; it reopens with backoff.
    fn close(&mut self, why: &str) {
        if let Port::Serial { path, port, backoff, logged, .. } = self
            && port.take().is_some()
        {
            tracing::warn!(port = %path.display(), "{why}; reopening with backoff (logged again once it opens)");
            *logged = true;
            backoff.failed(Instant::now());
        }
    }

    /// Writes one frame. `Ok(false)`: nowhere to send it yet (udpin without a peer, serial
    /// closed).
    fn send(&mut self, frame: &[u8]) -> std::io::Result<bool> {
        match self {
            Port::Udp { socket, peer, .. } => match peer {
                Some(p) => socket.send_to(frame, *p).map(|_| true),
                None => Ok(false),
            },
            Port::Serial { port, .. } => match port {
                Some(p) => p.write_all(frame).map(|()| true),
                None => Ok(false),
            },
        }
    }

    /// Reads what waits; `Ok(0)` when nothing does.
    fn recv(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        match self {
            Port::Udp { socket, peer, fixed_peer } => match socket.recv_from(buf) {
                Ok((n, from)) => {
                    if !*fixed_peer {
                        *peer = Some(from);
                    }
                    Ok(n)
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Ok(0),
                // An ICMP error of an earlier datagram: nothing to read.
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => Ok(0),
                Err(e) => Err(e),
            },
            Port::Serial { port, .. } => match port {
                Some(p) => match p.read(buf) {
                    Ok(0) => Err(std::io::Error::new(std::io::ErrorKind::UnexpectedEof, "end of file")),
                    Ok(n) => Ok(n),
                    Err(e) if matches!(e.kind(), std::io::ErrorKind::TimedOut | std::io::ErrorKind::WouldBlock) => {
                        Ok(0)
                    }
                    Err(e) => Err(e),
                },
                None => Ok(0),
            },
        }
    }

    fn is_serial(&self) -> bool {
        matches!(self, Port::Serial { .. })
    }
}

/// The autopilot heard.
#[derive(Debug, Clone, Copy)]
struct Autopilot {
    system: u8,
    component: u8,
    last_heartbeat: Instant,
}

/// Largest MAVLink 2 frame (signed).
const MAX_FRAME: usize = 280;

/// The link thread's state.
struct Io {
    port: Port,
    outbox: Arc<Outbox>,
    shared: Arc<Shared>,
    stop: Arc<AtomicBool>,
    /// Taken while it parses, so that each frame can be handled at once.
    deframer: Option<Deframer>,
    config: MavlinkDaemonConfig,
    sequence: u8,
    autopilot: Option<Autopilot>,
    timesync: TimeSync,
    /// `ts1` of our last request.
    pending_request: Option<i64>,
    origin_confirmed: bool,
    next_heartbeat: Instant,
    next_timesync: Instant,
    next_origin: Instant,
    write_failing: bool,
    /// Answers to the autopilot's `TIMESYNC` requests, written after the frame that asked.
    replies: [Option<MavMessage>; 2],
}

impl Io {
    fn new(
        config: &MavlinkDaemonConfig,
        port: Port,
        outbox: Arc<Outbox>,
        shared: Arc<Shared>,
        stop: Arc<AtomicBool>,
    ) -> Self {
        let now = Instant::now();
        let baud = if port.is_serial() { config.link.baud } else { 0 };
        Self {
            port,
            outbox,
            shared,
            stop,
            deframer: Some(Deframer::new(8 * MAX_FRAME, ArrivalClock::for_baud(baud))),
            config: config.clone(),
            sequence: 0,
            autopilot: None,
            timesync: TimeSync::new(config.time.smoothing, (config.time.max_rtt_ms * 1e6) as u64),
            pending_request: None,
            origin_confirmed: false,
            next_heartbeat: now,
            next_timesync: now,
            next_origin: now,
            write_failing: false,
            replies: [None, None],
        }
    }

    fn run(&mut self) {
        let mut buf = vec![0u8; 4096];
        while !self.stop.load(Ordering::Relaxed) {
            self.port.ensure_open();
            let now = Instant::now();
            let next = self.next_heartbeat.min(self.next_timesync).min(self.next_origin);
            let timeout = next.saturating_duration_since(now).min(Duration::from_millis(100));
            let (port_ready, _) = self.poll(timeout);
            if port_ready {
                self.receive(&mut buf);
            }
            self.outbox.clear_wake();
            for (i, msg) in self.outbox.take().into_iter().enumerate() {
                if let Some(msg) = msg {
                    let pose = i == Slot::Odometry as usize || i == Slot::VisionPosition as usize;
                    self.write(&msg, pose);
                }
            }
            self.periodic(Instant::now());
        }
    }

    /// Waits for the port or the outbox; (port readable, outbox woken).
    fn poll(&self, timeout: Duration) -> (bool, bool) {
        let mut fds = [
            libc::pollfd { fd: self.outbox.wake.as_raw_fd(), events: libc::POLLIN, revents: 0 },
            libc::pollfd { fd: self.port.fd().unwrap_or(-1), events: libc::POLLIN, revents: 0 },
        ];
        let ms = timeout.as_millis().min(i32::MAX as u128) as i32;
        // SAFETY: two valid pollfd structs; a negative fd is ignored by poll(2).
        let n = unsafe { libc::poll(fds.as_mut_ptr(), 2, ms) };
        if n <= 0 {
            return (false, false);
        }
        (fds[1].revents != 0, fds[0].revents != 0)
    }

    fn receive(&mut self, buf: &mut [u8]) {
        loop {
            match self.port.recv(buf) {
                Ok(0) => return,
                Ok(n) => {
                    let t_ns = clock::monotonic_ns();
                    let Some(mut deframer) = self.deframer.take() else { return };
                    let before = deframer.stats().checksum_errors;
                    deframer.push(&buf[..n], t_ns, examine, |frame, _| match parse(frame) {
                        Some((header, msg)) => {
                            self.shared.frames_received.fetch_add(1, Ordering::Relaxed);
                            self.handle(header, &msg, t_ns as i64);
                            Verdict::Used
                        }
                        None => Verdict::Other,
                    });
                    let bad = deframer.stats().checksum_errors - before;
                    self.shared.checksum_errors.fetch_add(bad, Ordering::Relaxed);
                    self.deframer = Some(deframer);
                    let replies = std::mem::take(&mut self.replies);
                    for r in replies.into_iter().flatten() {
                        self.write(&r, false);
                    }
                    if !self.port.is_serial() {
                        // One datagram per read; there may be more.
                        continue;
                    }
                    return;
                }
                Err(e) => {
                    self.port.close(&format!("serial port lost: {e}"));
                    self.lose("the port is gone");
                    return;
                }
            }
        }
    }

    fn handle(&mut self, header: MavHeader, msg: &MavMessage, t_ns: i64) {
        let id = &self.config.mavlink;
        // MAVLink system ids are one byte on the wire.
        let system = header.system_id as u8;
        if system == id.system_id && header.component_id == id.component_id {
            return; // our own, echoed by a router
        }
        let target = id.target_system;
        let from_autopilot = self.autopilot.is_some_and(|a| a.system == system && a.component == header.component_id);
        match msg {
            MavMessage::HEARTBEAT(hb) if hb.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID => {
                if target != 0 && system != target {
                    return;
                }
                let now = Instant::now();
                match &mut self.autopilot {
                    Some(a) if a.system == system && a.component == header.component_id => a.last_heartbeat = now,
                    _ => {
                        tracing::info!(
                            system,
                            component = header.component_id,
                            autopilot = ?hb.autopilot,
                            "autopilot heard"
                        );
                        self.autopilot =
                            Some(Autopilot { system, component: header.component_id, last_heartbeat: now });
                        self.shared.autopilot_system.store(u32::from(system), Ordering::Relaxed);
                        self.shared.autopilot_kind.store(hb.autopilot as u32, Ordering::Relaxed);
                        self.shared.state.store(HealthState::Ok as u32, Ordering::Relaxed);
                        self.origin_confirmed = false;
                        let soon = now + Duration::from_millis(50);
                        self.next_timesync = soon;
                        self.next_origin = soon;
                    }
                }
            }
            MavMessage::TIMESYNC(ts) if ts.tc1 == 0 => {
                // A request: answer with our clock, whoever asks (PX4 syncs this way).
                let reply = messages::timesync(clock::monotonic_ns() as i64, ts.ts1, system, header.component_id);
                if let Some(free) = self.replies.iter_mut().find(|r| r.is_none()) {
                    *free = Some(reply);
                }
            }
            MavMessage::TIMESYNC(ts) => {
                if !from_autopilot || self.pending_request != Some(ts.ts1) {
                    return;
                }
                self.pending_request = None;
                match self.timesync.answer(ts.ts1, ts.tc1, t_ns) {
                    Update::Used(o) | Update::Reset(o) => {
                        if !self.shared.synced.swap(true, Ordering::Relaxed) {
                            tracing::info!(
                                offset_ms = o as f64 * 1e-6,
                                rtt_ms = self.timesync.last_rtt_ns() as f64 * 1e-6,
                                "autopilot clock synced (TIMESYNC)"
                            );
                        }
                        self.shared.offset_ns.store(o, Ordering::Relaxed);
                        self.shared.rtt_ns.store(self.timesync.last_rtt_ns(), Ordering::Relaxed);
                    }
                    Update::TooSlow | Update::Jump => {}
                }
            }
            MavMessage::GPS_GLOBAL_ORIGIN(_) if from_autopilot => {
                if !self.origin_confirmed {
                    tracing::info!("the autopilot reports its EKF origin");
                }
                self.origin_confirmed = true;
            }
            _ => {}
        }
    }

    /// The autopilot is gone (heartbeats stopped or the port vanished).
    fn lose(&mut self, why: &str) {
        if let Some(a) = self.autopilot.take() {
            let losses = self.shared.autopilot_losses.fetch_add(1, Ordering::Relaxed) + 1;
            tracing::warn!(system = a.system, losses, "autopilot lost: {why} (logged again once it is heard)");
        }
        self.shared.state.store(HealthState::Disconnected as u32, Ordering::Relaxed);
        // The offset stays: the autopilot's clock runs on while it is out of reach, and
        // time_usec must not jump back to the companion's clock (a rebooted autopilot
        // replaces the offset after a few answers, `TimeSync`'s jump rule).
        self.pending_request = None;
        self.origin_confirmed = false;
    }

    fn periodic(&mut self, now: Instant) {
        if now >= self.next_heartbeat {
            self.next_heartbeat = now + Duration::from_secs_f64(1.0 / self.config.mavlink.heartbeat_hz);
            let hb = messages::heartbeat(self.shared.active.load(Ordering::Relaxed));
            self.write(&hb, false);
        }
        let timeout = Duration::from_millis(self.config.link.heartbeat_timeout_ms);
        if self.autopilot.is_some_and(|a| now.duration_since(a.last_heartbeat) > timeout) {
            self.lose(&format!("no heartbeat for {} ms", self.config.link.heartbeat_timeout_ms));
        }
        let Some(a) = self.autopilot else {
            // Nothing to ask of nobody; a heartbeat heard brings both forward (`handle`).
            let later = now + Duration::from_millis(500);
            self.next_timesync = later;
            self.next_origin = later;
            return;
        };
        if self.config.time.timesync_hz > 0.0 && now >= self.next_timesync {
            self.next_timesync = now + Duration::from_secs_f64(1.0 / self.config.time.timesync_hz);
            let ts1 = clock::monotonic_ns() as i64;
            self.pending_request = Some(ts1);
            let req = messages::timesync(0, ts1, a.system, a.component);
            self.write(&req, false);
        } else if self.config.time.timesync_hz <= 0.0 {
            self.next_timesync = now + Duration::from_secs(3600);
        }
        let o = &self.config.origin;
        if o.enabled && !self.origin_confirmed && now >= self.next_origin {
            self.next_origin = now + Duration::from_secs_f64(o.repeat_s);
            let msg = messages::gps_origin(
                a.system,
                o.latitude_deg,
                o.longitude_deg,
                o.altitude_m,
                clock::monotonic_ns() / 1000,
            );
            self.write(&msg, false);
        } else if !o.enabled || self.origin_confirmed {
            self.next_origin = self.next_origin.max(now + Duration::from_millis(500));
        }
    }

    fn write(&mut self, msg: &MavMessage, pose: bool) {
        let header = MavHeader {
            system_id: u32::from(self.config.mavlink.system_id),
            component_id: self.config.mavlink.component_id,
            sequence: self.sequence,
        };
        let mut raw = mavlink::MAVLinkV2MessageRaw::new();
        raw.serialize_message(header, msg);
        match self.port.send(raw.raw_bytes()) {
            Ok(true) => {
                self.sequence = self.sequence.wrapping_add(1);
                self.shared.sent.fetch_add(1, Ordering::Relaxed);
                if pose {
                    self.shared.odometry_sent.fetch_add(1, Ordering::Relaxed);
                }
                if self.write_failing {
                    tracing::info!("writes to the link work again");
                    self.write_failing = false;
                }
            }
            Ok(false) => {
                self.shared.dropped.fetch_add(1, Ordering::Relaxed);
            }
            Err(e) => {
                self.shared.write_errors.fetch_add(1, Ordering::Relaxed);
                if !self.write_failing {
                    tracing::warn!(error = %e, "write to the link failed (logged again once writes work)");
                    self.write_failing = true;
                }
                let transient = matches!(
                    e.kind(),
                    std::io::ErrorKind::TimedOut | std::io::ErrorKind::WouldBlock | std::io::ErrorKind::Interrupted
                );
                if self.port.is_serial() && !transient {
                    self.port.close(&format!("serial write failed: {e}"));
                    self.lose("the port is gone");
                }
            }
        }
    }
}

/// The header and message of the MAVLink frame at the start of `frame`; `None` when no
/// complete frame with a valid CRC is there, or its message is not in the dialect.
pub fn parse(frame: &[u8]) -> Option<(MavHeader, MavMessage)> {
    if frame.is_empty() || !matches!(examine(frame), kestrel_drivers::deframe::Examine::Frame(_)) {
        return None;
    }
    let v2 = frame[0] == mavlink::MAV_STX_V2;
    let (version, header_len) = if v2 { (MavlinkVersion::V2, 10) } else { (MavlinkVersion::V1, 6) };
    let head = frame.get(..header_len)?;
    let (system, component, sequence, id) = if v2 {
        (head[5], head[6], head[4], u32::from_le_bytes([head[7], head[8], head[9], 0]))
    } else {
        (head[3], head[4], head[2], u32::from(head[5]))
    };
    let payload = frame.get(header_len..header_len + usize::from(head[1]))?;
    let msg = MavMessage::parse(version, id, payload).ok()?;
    Some((MavHeader { system_id: u32::from(system), component_id: component, sequence }, msg))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_we_write_parses_back() {
        let msg = messages::timesync(0, 42, 1, 1);
        let mut raw = mavlink::MAVLinkV2MessageRaw::new();
        raw.serialize_message(MavHeader { system_id: 7, component_id: 197, sequence: 3 }, &msg);
        assert_eq!(examine(raw.raw_bytes()), kestrel_drivers::deframe::Examine::Frame(raw.raw_bytes().len()));
        let (h, back) = parse(raw.raw_bytes()).expect("parses");
        assert_eq!((h.system_id, h.component_id, h.sequence), (7, 197, 3));
        assert_eq!(back.message_id(), msg.message_id());
        // Short, cut or corrupt input is no frame, never a panic.
        let bytes = raw.raw_bytes();
        for n in 0..bytes.len() {
            assert!(parse(&bytes[..n]).is_none(), "{n} bytes");
        }
        let mut bad = bytes.to_vec();
        bad[12] ^= 0x55;
        assert!(parse(&bad).is_none());
        assert!(parse(&[0xFD]).is_none() && parse(&[0xFE, 200]).is_none());
    }

    #[test]
    fn the_newest_message_of_a_kind_wins_and_the_old_one_is_counted() {
        let outbox = Outbox::new().expect("eventfd");
        assert!(!outbox.put(Slot::Odometry, messages::heartbeat(true)));
        assert!(outbox.put(Slot::Odometry, messages::heartbeat(false)));
        assert!(!outbox.put(Slot::VisionSpeed, messages::heartbeat(false)));
        let taken = outbox.take();
        assert!(
            matches!(&taken[0], Some(MavMessage::HEARTBEAT(h)) if h.system_status == mavlink::dialects::ardupilotmega::MavState::MAV_STATE_STANDBY)
        );
        assert!(taken[1].is_none() && taken[2].is_some());
        assert!(outbox.take().iter().all(Option::is_none));
    }
}
