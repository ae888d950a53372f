//! A serial port that is always either open or being reopened: the link of every serial
//! sensor. Reads never fail; a vanished port, a read error or a silent device closes the
//! link, logs once, and reopens it with [`Backoff`].

use std::io::Read as _;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use kestrel_types::clock;
use serde::Deserialize;

pub use crate::link::Received;
use crate::link::{Backoff, ByteLink, LinkState};

/// How to reach a serial sensor.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SerialConfig {
    /// Device path; prefer a stable `/dev/serial/by-id/...` link, which survives replugs.
    pub port: PathBuf,
    /// Baud rate; 0 takes the protocol's default.
    pub baud: u32,
    /// Reopen the port when no byte arrived for this long, ms.
    pub silence_timeout_ms: u64,
    /// Raise DTR after opening (the YDLIDAR X4's motor enable; harmless elsewhere).
    pub dtr: bool,
}

impl Default for SerialConfig {
    fn default() -> Self {
        Self { port: PathBuf::from("/dev/ttyUSB0"), baud: 0, silence_timeout_ms: 2000, dtr: true }
    }
}

impl SerialConfig {
    /// The baud rate in effect: the configured one, or `protocol_default` for 0.
    pub fn baud_or(&self, protocol_default: u32) -> u32 {
        if self.baud == 0 { protocol_default } else { self.baud }
    }
}

/// A self-healing serial port.
pub struct SerialLink {
    config: SerialConfig,
    baud: u32,
    port: Option<Box<dyn serialport::SerialPort>>,
    backoff: Backoff,
    state: LinkState,
    last_byte: Instant,
    opened_once: bool,
    reconnects: u64,
    failure_logged: bool,
    /// A close was logged and no byte came since: the burst goes on, stay quiet.
    quiet: bool,
}

impl std::fmt::Debug for SerialLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SerialLink").field("port", &self.config.port).field("state", &self.state).finish()
    }
}

impl SerialLink {
    /// A link to `config.port` at `baud` (the effective rate); opened by the first read.
    pub fn new(config: SerialConfig, baud: u32) -> Self {
        Self {
            config,
            baud,
            port: None,
            backoff: Backoff::default(),
            state: LinkState::Closed,
            last_byte: Instant::now(),
            opened_once: false,
            reconnects: 0,
            failure_logged: false,
            quiet: false,
        }
    }

    /// The link's state.
    pub fn state(&self) -> LinkState {
        self.state
    }

    /// Times the port was reopened after it closed.
    pub fn reconnects(&self) -> u64 {
        self.reconnects
    }

    /// The baud rate in use.
    pub fn baud(&self) -> u32 {
        self.baud
    }

    fn open(&mut self) {
        let path = self.config.port.to_string_lossy().into_owned();
        let result = serialport::new(&path, self.baud).timeout(Duration::from_millis(50)).open();
        match result {
            Ok(mut port) => {
                if self.config.dtr {
                    // A pseudo-terminal or an adapter without modem lines refuses; the
                    // sensors that need DTR are on adapters that have it.
                    if let Err(e) = port.write_data_terminal_ready(true) {
                        tracing::debug!(port = %path, error = %e, "cannot raise DTR");
                    }
                }
                // Bytes queued before we were listening have no usable arrival time.
                let _ = port.clear(serialport::ClearBuffer::Input);
                if self.opened_once {
                    self.reconnects += 1;
                    if !self.quiet {
                        tracing::info!(port = %path, reconnects = self.reconnects, "serial port reopened");
                    }
                } else {
                    tracing::info!(port = %path, baud = self.baud, "serial port open");
                }
                self.opened_once = true;
                self.failure_logged = false;
                self.backoff.succeeded();
                self.port = Some(port);
                self.state = LinkState::Opened;
                self.last_byte = Instant::now();
            }
            Err(e) => {
                if !self.failure_logged {
                    tracing::warn!(port = %path, error = %e, "cannot open the serial port; retrying with backoff (logged again once it opens)");
                    self.failure_logged = true;
                }
                self.backoff.failed(Instant::now());
            }
        }
    }

    fn close(&mut self, why: &str) -> Received {
        if !self.quiet {
            tracing::warn!(port = %self.config.port.display(), "{why}; reopening with backoff (logged again once bytes flow)");
            self.quiet = true;
        }
        self.port = None;
        self.state = LinkState::Closed;
        self.failure_logged = true;
        self.backoff.failed(Instant::now());
        Received::Lost
    }

    /// Reads what arrived into `buf`, waiting at most about 50 ms; (re)opens the port when
    /// it is closed and its backoff has passed.
    pub fn read(&mut self, buf: &mut [u8]) -> Received {
        if self.port.is_none() {
            let wait = self.backoff.wait_left(Instant::now());
            if !wait.is_zero() {
                std::thread::sleep(wait.min(Duration::from_millis(50)));
                return Received::Idle;
            }
            self.open();
            if self.port.is_none() {
                return Received::Idle;
            }
        }
        let Some(port) = self.port.as_mut() else { return Received::Idle };
        match port.read(buf) {
            Ok(0) => self.close("serial port reached end of file"),
            Ok(n) => {
                let t_ns = clock::monotonic_ns();
                self.last_byte = Instant::now();
                if self.quiet {
                    tracing::info!(port = %self.config.port.display(), reconnects = self.reconnects, "bytes flow again");
                    self.quiet = false;
                }
                self.state = LinkState::Receiving;
                Received::Data { n, t_ns }
            }
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut || e.kind() == std::io::ErrorKind::Interrupted => {
                let silence = Duration::from_millis(self.config.silence_timeout_ms);
                if self.last_byte.elapsed() >= silence {
                    let why = format!("no byte for {} ms", self.config.silence_timeout_ms);
                    return self.close(&why);
                }
                Received::Idle
            }
            Err(e) => self.close(&format!("serial read failed: {e}")),
        }
    }
}

/// A serial sensor: its link and the decoder of its protocol.
pub type SerialSource<D> = crate::link::StreamSource<SerialLink, D>;

impl ByteLink for SerialLink {
    fn read(&mut self, buf: &mut [u8]) -> Received {
        SerialLink::read(self, buf)
    }
    fn state(&self) -> LinkState {
        self.state
    }
    fn reconnects(&self) -> u64 {
        self.reconnects
    }
}
