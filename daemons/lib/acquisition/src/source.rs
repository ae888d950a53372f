//! The [`Source`] trait and its implementation for the device sources of
//! `kestrel-drivers`.

use kestrel_drivers::link::{ByteLink, LinkState, StreamSource};
use kestrel_drivers::usb::PhidgetsSource;
use kestrel_drivers::{ParseStats, StreamDecoder};
use kestrel_types::ImuSample;

/// How a source is doing, for its `Health`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SourceStatus {
    /// Device link state.
    pub link: LinkState,
    /// Parser counters (totals).
    pub stats: ParseStats,
    /// Times the device was reopened.
    pub reconnects: u64,
}

/// A source of samples of type `T`.
pub trait Source<T: ?Sized> {
    /// Waits at most about 100 ms for data and hands every sample to `out` (its `seq` is
    /// set by the acquisition loop). Never fails: trouble is absorbed, counted and visible
    /// in [`Source::status`].
    fn poll(&mut self, out: &mut dyn FnMut(&T));
    /// Link state and counters.
    fn status(&self) -> SourceStatus;
    /// A short name for logs and health, e.g. `ydlidar:/dev/ttyUSB0`.
    fn name(&self) -> &str;
}

impl<L: ByteLink, D: StreamDecoder> Source<D::Item> for StreamSource<L, D> {
    fn poll(&mut self, out: &mut dyn FnMut(&D::Item)) {
        StreamSource::poll(self, out);
    }
    fn status(&self) -> SourceStatus {
        let (link, stats, reconnects) = StreamSource::status(self);
        SourceStatus { link, stats, reconnects }
    }
    fn name(&self) -> &str {
        StreamSource::name(self)
    }
}

impl Source<ImuSample> for PhidgetsSource {
    fn poll(&mut self, out: &mut dyn FnMut(&ImuSample)) {
        PhidgetsSource::poll(self, out);
    }
    fn status(&self) -> SourceStatus {
        let (link, stats, reconnects) = PhidgetsSource::status(self);
        SourceStatus { link, stats, reconnects }
    }
    fn name(&self) -> &str {
        PhidgetsSource::name(self)
    }
}
