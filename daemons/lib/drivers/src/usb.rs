//! The Phidgets Spatial 1044 over USB (libusb through `rusb`, built from source): find the
//! device, take interface 0 from the kernel's HID driver, read 64-byte interrupt reports
//! from endpoint 0x81, and survive unplug and replug by reopening with [`Backoff`].
//!
//! A non-root user needs the udev rule in `config/udev/` to open the device.

use std::time::{Duration, Instant};

use kestrel_types::clock;
use rusb::UsbContext;

use crate::link::{Backoff, LinkState};
use crate::phidgets::{self, Firmware};

/// What one [`PhidgetsLink::read`] gave.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Report {
    /// A report of `n` bytes, read at host time `t_ns`, from a device with `firmware`.
    Data {
        /// Bytes read.
        n: usize,
        /// When they arrived (monotonic clock), ns.
        t_ns: u64,
        /// The firmware the device reported.
        firmware: Firmware,
    },
    /// Nothing within the wait.
    Idle,
    /// The device just went away.
    Lost,
}

/// A self-healing link to one Phidgets 1044.
pub struct PhidgetsLink {
    context: Option<rusb::Context>,
    /// Only the device with this serial number string; `None` takes the first.
    serial: Option<String>,
    handle: Option<rusb::DeviceHandle<rusb::Context>>,
    firmware: Option<Firmware>,
    backoff: Backoff,
    state: LinkState,
    last_report: Instant,
    silence: Duration,
    opened_once: bool,
    reconnects: u64,
    quiet: bool,
}

impl std::fmt::Debug for PhidgetsLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PhidgetsLink").field("serial", &self.serial).field("state", &self.state).finish()
    }
}

/// Why a device could not be opened.
#[derive(Debug, thiserror::Error)]
enum OpenError {
    #[error("no Phidgets Spatial 1044 (06c2:0033){} is connected", .0.as_deref().map(|s| format!(" with serial {s}")).unwrap_or_default())]
    NotFound(Option<String>),
    #[error("{what}: {source}")]
    Usb { what: &'static str, source: rusb::Error },
    #[error("firmware version {0} has no known report layout")]
    Firmware(u32),
}

fn usb(what: &'static str) -> impl FnOnce(rusb::Error) -> OpenError {
    move |source| OpenError::Usb { what, source }
}

impl PhidgetsLink {
    /// A link to the device with serial `serial` (or any), reopened after `silence`
    /// without a report.
    pub fn new(serial: Option<String>, silence: Duration) -> Self {
        Self {
            context: None,
            serial,
            handle: None,
            firmware: None,
            backoff: Backoff::default(),
            state: LinkState::Closed,
            last_report: Instant::now(),
            silence,
            opened_once: false,
            reconnects: 0,
            quiet: false,
        }
    }

    /// The link's state.
    pub fn state(&self) -> LinkState {
        self.state
    }

    /// Times the device was reopened after it went away.
    pub fn reconnects(&self) -> u64 {
        self.reconnects
    }

    fn try_open(&mut self) -> Result<(), OpenError> {
        if self.context.is_none() {
            self.context = Some(rusb::Context::new().map_err(usb("initialising libusb"))?);
        }
        let Some(context) = self.context.as_ref() else { return Err(OpenError::NotFound(None)) };
        let devices = context.devices().map_err(usb("listing USB devices"))?;
        for device in devices.iter() {
            let Ok(desc) = device.device_descriptor() else { continue };
            if desc.vendor_id() != phidgets::VENDOR_ID || desc.product_id() != phidgets::PRODUCT_ID {
                continue;
            }
            let handle = device.open().map_err(usb("opening the device (see config/udev for permissions)"))?;
            if let Some(want) = &self.serial {
                let serial = handle.read_serial_number_string_ascii(&desc).unwrap_or_default();
                if &serial != want {
                    continue;
                }
            }
            let bcd = raw_bcd_device(&handle).unwrap_or_else(|| {
                let v = desc.device_version();
                (u16::from(v.major() / 10) << 12)
                    | (u16::from(v.major() % 10) << 8)
                    | (u16::from(v.minor()) << 4)
                    | u16::from(v.sub_minor())
            });
            let version = phidgets::firmware_version(bcd);
            let firmware = Firmware::from_version(version).ok_or(OpenError::Firmware(version))?;
            // The kernel's usbhid driver owns the interface; libusb must take it over.
            if handle.kernel_driver_active(0).unwrap_or(false) {
                handle.detach_kernel_driver(0).map_err(usb("detaching the kernel HID driver"))?;
            }
            handle.claim_interface(0).map_err(usb("claiming interface 0"))?;
            tracing::info!(firmware = version, "Phidgets Spatial 1044 open");
            self.handle = Some(handle);
            self.firmware = Some(firmware);
            return Ok(());
        }
        Err(OpenError::NotFound(self.serial.clone()))
    }

    fn close(&mut self, why: &str) -> Report {
        if !self.quiet {
            tracing::warn!("Phidgets Spatial: {why}; reopening with backoff (logged again once reports flow)");
            self.quiet = true;
        }
        self.handle = None;
        self.state = LinkState::Closed;
        self.backoff.failed(Instant::now());
        Report::Lost
    }

    /// Reads one report into `buf` (64 bytes), waiting at most about 100 ms.
    pub fn read(&mut self, buf: &mut [u8]) -> Report {
        if self.handle.is_none() {
            let wait = self.backoff.wait_left(Instant::now());
            if !wait.is_zero() {
                std::thread::sleep(wait.min(Duration::from_millis(50)));
                return Report::Idle;
            }
            match self.try_open() {
                Ok(()) => {
                    if self.opened_once {
                        self.reconnects += 1;
                    }
                    self.opened_once = true;
                    self.backoff.succeeded();
                    self.state = LinkState::Opened;
                    self.last_report = Instant::now();
                }
                Err(e) => {
                    if !self.quiet {
                        tracing::warn!("{e}; retrying with backoff (logged again once it opens)");
                        self.quiet = true;
                    }
                    self.backoff.failed(Instant::now());
                    return Report::Idle;
                }
            }
        }
        let (Some(handle), Some(firmware)) = (self.handle.as_ref(), self.firmware) else { return Report::Idle };
        match handle.read_interrupt(phidgets::ENDPOINT_IN, buf, Duration::from_millis(100)) {
            Ok(n) => {
                let t_ns = clock::monotonic_ns();
                self.last_report = Instant::now();
                self.state = LinkState::Receiving;
                if self.quiet {
                    tracing::info!(reconnects = self.reconnects, "Phidgets Spatial reports flow again");
                    self.quiet = false;
                }
                Report::Data { n, t_ns, firmware }
            }
            Err(rusb::Error::Timeout | rusb::Error::Interrupted) => {
                if self.last_report.elapsed() >= self.silence {
                    return self.close(&format!("no report for {} ms", self.silence.as_millis()));
                }
                Report::Idle
            }
            Err(e) => self.close(&format!("read failed: {e}")),
        }
    }
}

/// `bcdDevice` as the device sends it: rusb's `Version` decodes BCD digits, which loses
/// Phidgets' plain-binary minor numbers (0x050A), so the descriptor is read raw.
fn raw_bcd_device(handle: &rusb::DeviceHandle<rusb::Context>) -> Option<u16> {
    let mut desc = [0u8; 18];
    let request_type = rusb::request_type(rusb::Direction::In, rusb::RequestType::Standard, rusb::Recipient::Device);
    // GET_DESCRIPTOR (6), type DEVICE (1) in the high byte.
    let n = handle.read_control(request_type, 6, 0x0100, 0, &mut desc, Duration::from_millis(200)).ok()?;
    (n >= 14).then(|| u16::from_le_bytes([desc[12], desc[13]]))
}

/// The Phidgets link and its report decoder: what `kestrel-imu` polls.
pub struct PhidgetsSource {
    link: PhidgetsLink,
    decoder: Option<phidgets::PhidgetsDecoder>,
    /// Counters of decoders replaced after a replug with other firmware.
    earlier: crate::ParseStats,
    sample_period_ns: u64,
    buf: [u8; 64],
    name: String,
}

impl PhidgetsSource {
    /// A source for `link` whose raw samples are `sample_period_ns` apart.
    pub fn new(link: PhidgetsLink, sample_period_ns: u64) -> Self {
        let name = match &link.serial {
            Some(s) => format!("phidgets:{s}"),
            None => "phidgets:usb".to_string(),
        };
        Self { link, decoder: None, earlier: crate::ParseStats::default(), sample_period_ns, buf: [0; 64], name }
    }

    /// Reads one report (waiting at most about 100 ms); samples go to `out`.
    pub fn poll(&mut self, out: &mut dyn FnMut(&kestrel_types::ImuSample)) {
        match self.link.read(&mut self.buf) {
            Report::Data { n, t_ns, firmware } => {
                if self.decoder.as_ref().is_some_and(|d| d.firmware() != firmware)
                    && let Some(old) = self.decoder.take()
                {
                    self.earlier.accumulate(&old.stats());
                }
                let period = self.sample_period_ns;
                let decoder = self.decoder.get_or_insert_with(|| phidgets::PhidgetsDecoder::new(firmware, period));
                // A bad report is counted by the decoder; the next one is independent.
                let _ = decoder.decode(&self.buf[..n], t_ns, out);
            }
            Report::Idle | Report::Lost => {}
        }
    }

    /// The source's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Link state, report counters, reconnects.
    pub fn status(&self) -> (LinkState, crate::ParseStats, u64) {
        let mut stats = self.earlier;
        if let Some(d) = &self.decoder {
            stats.accumulate(&d.stats());
        }
        (self.link.state(), stats, self.link.reconnects())
    }
}
