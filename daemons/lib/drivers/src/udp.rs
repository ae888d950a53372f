//! A UDP socket as a byte link: MAVLink from a router (mavlink-router's `Mode = Normal`
//! endpoint, MAVProxy's `--out=udp:`), so kestrel-imu and kestrel-mavlink share one
//! flight-controller port. Reads never fail; a socket that cannot be bound is retried with
//! [`Backoff`], and a silence longer than the configured timeout is reported once as a lost
//! link (the decoder drops a half-read frame) until datagrams flow again.

use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use kestrel_types::clock;

use crate::link::{Backoff, ByteLink, LinkState, Received};

/// Largest UDP payload over IPv4.
const DATAGRAM_BYTES: usize = 65_507;

/// A socket bound to `listen`, receiving datagrams from anybody.
#[derive(Debug)]
pub struct UdpLink {
    listen: SocketAddr,
    silence_timeout: Duration,
    socket: Option<UdpSocket>,
    backoff: Backoff,
    state: LinkState,
    last_datagram: Instant,
    reconnects: u64,
    failure_logged: bool,
    /// A silence was logged and no datagram came since.
    quiet: bool,
}

impl UdpLink {
    /// A link that binds `listen` at its first read and reports a silence of
    /// `silence_timeout` as a lost link.
    pub fn new(listen: SocketAddr, silence_timeout: Duration) -> Self {
        Self {
            listen,
            silence_timeout,
            socket: None,
            backoff: Backoff::default(),
            state: LinkState::Closed,
            last_datagram: Instant::now(),
            reconnects: 0,
            failure_logged: false,
            quiet: false,
        }
    }

    /// The address the socket is bound to once it is (the configured one with port 0
    /// replaced by the one the system chose).
    pub fn local_addr(&self) -> Option<SocketAddr> {
        self.socket.as_ref().and_then(|s| s.local_addr().ok())
    }

    fn bind(&mut self) {
        let bound = UdpSocket::bind(self.listen).and_then(|s| {
            s.set_read_timeout(Some(Duration::from_millis(50)))?;
            Ok(s)
        });
        match bound {
            Ok(socket) => {
                tracing::info!(listen = %self.listen, "UDP socket open");
                self.socket = Some(socket);
                self.state = LinkState::Opened;
                self.last_datagram = Instant::now();
                self.backoff.succeeded();
            }
            Err(e) => {
                if !self.failure_logged {
                    tracing::warn!(listen = %self.listen, error = %e, "cannot bind the UDP socket; retrying with backoff");
                    self.failure_logged = true;
                }
                self.backoff.failed(Instant::now());
            }
        }
    }
}

impl ByteLink for UdpLink {
    fn read(&mut self, buf: &mut [u8]) -> Received {
        if self.socket.is_none() {
            let wait = self.backoff.wait_left(Instant::now());
            if !wait.is_zero() {
                std::thread::sleep(wait.min(Duration::from_millis(50)));
                return Received::Idle;
            }
            self.bind();
        }
        let Some(socket) = self.socket.as_ref() else { return Received::Idle };
        match socket.recv(buf) {
            Ok(n) => {
                let t_ns = clock::monotonic_ns();
                self.last_datagram = Instant::now();
                if self.quiet {
                    self.reconnects += 1;
                    tracing::info!(listen = %self.listen, reconnects = self.reconnects, "datagrams flow again");
                    self.quiet = false;
                }
                self.state = LinkState::Receiving;
                Received::Data { n, t_ns }
            }
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {
                if !self.quiet
                    && self.state == LinkState::Receiving
                    && self.last_datagram.elapsed() >= self.silence_timeout
                {
                    tracing::warn!(
                        listen = %self.listen,
                        "no datagram for {} ms; waiting (logged again once they flow)",
                        self.silence_timeout.as_millis()
                    );
                    self.quiet = true;
                    self.state = LinkState::Opened;
                    return Received::Lost;
                }
                Received::Idle
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => Received::Idle,
            // An ICMP error of an earlier send, or the like: the socket stays usable.
            Err(e) => {
                tracing::debug!(listen = %self.listen, error = %e, "UDP receive failed");
                Received::Idle
            }
        }
    }

    fn state(&self) -> LinkState {
        self.state
    }

    fn reconnects(&self) -> u64 {
        self.reconnects
    }

    const READ_BYTES: usize = DATAGRAM_BYTES;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read_until_data(link: &mut UdpLink, buf: &mut [u8]) -> usize {
        for _ in 0..100 {
            if let Received::Data { n, .. } = link.read(buf) {
                return n;
            }
        }
        panic!("no datagram");
    }

    #[test]
    fn datagrams_arrive_whole_and_a_silence_is_one_lost_link() {
        let mut link = UdpLink::new("127.0.0.1:0".parse().expect("address"), Duration::from_millis(150));
        let mut buf = vec![0u8; UdpLink::READ_BYTES];
        assert_eq!(link.read(&mut buf), Received::Idle);
        let to = link.local_addr().expect("bound");
        let sender = UdpSocket::bind("127.0.0.1:0").expect("sender");
        let big: Vec<u8> = (0..9000u32).map(|i| i as u8).collect();
        sender.send_to(&big, to).expect("send");
        let n = read_until_data(&mut link, &mut buf);
        assert_eq!(&buf[..n], &big[..]);
        assert_eq!(link.state(), LinkState::Receiving);
        // Silence: exactly one Lost, then idle reads.
        let mut lost = 0;
        let start = Instant::now();
        while start.elapsed() < Duration::from_millis(400) {
            if link.read(&mut buf) == Received::Lost {
                lost += 1;
            }
        }
        assert_eq!(lost, 1);
        assert_eq!(link.state(), LinkState::Opened);
        sender.send_to(b"again", to).expect("send");
        let n = read_until_data(&mut link, &mut buf);
        assert_eq!(&buf[..n], b"again");
        assert_eq!(link.reconnects(), 1);
    }

    #[test]
    fn an_address_in_use_is_retried_not_fatal() {
        let taken = UdpSocket::bind("127.0.0.1:0").expect("bind");
        let mut link = UdpLink::new(taken.local_addr().expect("address"), Duration::from_millis(100));
        let mut buf = [0u8; 16];
        for _ in 0..3 {
            assert_eq!(link.read(&mut buf), Received::Idle);
        }
        assert_eq!(link.state(), LinkState::Closed);
        drop(taken);
        let opened = (0..100).any(|_| {
            link.read(&mut buf);
            link.state() == LinkState::Opened
        });
        assert!(opened, "the link never bound once the address was free");
    }
}
