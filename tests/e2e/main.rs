//! End-to-end tests: one target that starts kestrel's real binaries against real iceoryx2
//! shared memory. Each area is a module; each test uses its own service prefix.

mod access;
mod bad_input;
mod bags;
mod bridge;
mod bus;
mod drivers;
mod export;
mod mapper;
mod mavlink;
mod noise;
mod pipeline;
mod python;
mod recording;
mod scan_match;
mod sim;
mod systemd;
mod viewer;
