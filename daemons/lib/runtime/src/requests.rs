//! Request-response ports: a tool asks a daemon to do something and waits for its answer
//! (`kestrel map save FILE` → the mapper). Settings live here, in one place, as for the
//! publish-subscribe topics.

use core::fmt::Debug;
use std::time::{Duration, Instant};

use iceoryx2::port::client::Client as IoxClient;
use iceoryx2::port::server::Server as IoxServer;
use iceoryx2::prelude::*;
use kestrel_types::{RequestService, request_service_name};

use crate::bus::{Bus, BusError, Ipc};
use crate::shutdown;

/// The settings of a request-response service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RequestSettings {
    /// Servers at once (one daemon answers).
    pub max_servers: usize,
    /// Clients at once.
    pub max_clients: usize,
    /// Requests one client may have open at once.
    pub max_active_requests_per_client: usize,
    /// Nodes that may open the service.
    pub max_nodes: usize,
}

/// The settings for `service`.
pub fn request_settings(service: RequestService) -> RequestSettings {
    match service {
        RequestService::MapSave => {
            RequestSettings { max_servers: 1, max_clients: 4, max_active_requests_per_client: 1, max_nodes: 8 }
        }
    }
}

use crate::bus::port_err as err;

type Factory<Req, Resp> = iceoryx2::service::port_factory::request_response::PortFactory<Ipc, Req, (), Resp, ()>;

fn open<Req, Resp>(bus: &Bus, service: RequestService) -> Result<(Factory<Req, Resp>, String), BusError>
where
    Req: Debug + ZeroCopySend + 'static,
    Resp: Debug + ZeroCopySend + 'static,
{
    let s = request_settings(service);
    let name = request_service_name(bus.prefix(), service);
    let iox_name =
        ServiceName::new(&name).map_err(|e| BusError::Name { service: name.clone(), source: Box::new(e) })?;
    let factory = bus
        .node()
        .service_builder(&iox_name)
        .request_response::<Req, Resp>()
        .max_servers(s.max_servers)
        .max_clients(s.max_clients)
        .max_active_requests_per_client(s.max_active_requests_per_client)
        .max_nodes(s.max_nodes)
        .open_or_create()
        .map_err(|e| err("opening the request-response service", &name, e))?;
    Ok((factory, name))
}

/// Answers requests of type `Req` with `Resp`.
pub struct RequestServer<Req: Debug + ZeroCopySend + 'static, Resp: Debug + ZeroCopySend + 'static> {
    port: IoxServer<Ipc, Req, (), Resp, ()>,
    service: String,
}

impl<Req: Debug + ZeroCopySend + 'static, Resp: Debug + ZeroCopySend + 'static> RequestServer<Req, Resp> {
    /// A server on `service`.
    pub fn new(bus: &Bus, service: RequestService) -> Result<Self, BusError> {
        let (factory, name) = open::<Req, Resp>(bus, service)?;
        let port = factory.server_builder().create().map_err(|e| err("creating the server", &name, e))?;
        Ok(Self { port, service: name })
    }

    /// Answers every waiting request with `answer(request)`; returns how many.
    pub fn serve(&self, mut answer: impl FnMut(&Req) -> Resp) -> Result<usize, BusError> {
        let mut n = 0;
        while let Some(request) = self.port.receive().map_err(|e| err("receiving a request", &self.service, e))? {
            let response = answer(request.payload());
            // A client that went away meanwhile is not an error of ours.
            if let Err(e) = request.send_copy(response) {
                tracing::warn!(service = %self.service, error = ?e, "cannot answer a request");
            }
            n += 1;
        }
        Ok(n)
    }
}

/// Sends requests of type `Req` and waits for `Resp`.
pub struct RequestClient<Req: Debug + ZeroCopySend + 'static, Resp: Debug + ZeroCopySend + 'static> {
    port: IoxClient<Ipc, Req, (), Resp, ()>,
    service: String,
}

impl<Req, Resp> RequestClient<Req, Resp>
where
    Req: Debug + ZeroCopySend + 'static,
    Resp: Debug + ZeroCopySend + Copy + 'static,
{
    /// A client on `service`.
    pub fn new(bus: &Bus, service: RequestService) -> Result<Self, BusError> {
        let (factory, name) = open::<Req, Resp>(bus, service)?;
        let port = factory.client_builder().create().map_err(|e| err("creating the client", &name, e))?;
        Ok(Self { port, service: name })
    }

    /// Sends `request` and waits up to `timeout` for the answer; `Ok(None)` on timeout
    /// (no server, or a server too busy to answer).
    pub fn call(&self, request: Req, timeout: Duration) -> Result<Option<Resp>, BusError> {
        let pending = self.port.send_copy(request).map_err(|e| err("sending a request", &self.service, e))?;
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(response) = pending.receive().map_err(|e| err("receiving the answer", &self.service, e))? {
                return Ok(Some(*response.payload()));
            }
            if Instant::now() >= deadline || shutdown::requested() {
                return Ok(None);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}
