//! The server side of `{namespace}/supervisor/control` (see [`ipc_types::SupervisorRequest`]).
//!
//! Polled from the supervisor's loop (every tick, 50 ms), so a `robotctl` call is answered within
//! one tick; there is no event service because nothing else waits on it.

use anyhow::{Result, anyhow};
use iceoryx2::active_request::ActiveRequest;
use iceoryx2::port::server::Server;
use iceoryx2::service::port_factory::request_response::PortFactory;
use ipc_types::{SupervisorRequest, SupervisorResponse};
use runtime::{Context, Ipc};

type Factory = PortFactory<Ipc, SupervisorRequest, (), SupervisorResponse, ()>;

#[derive(Debug)]
pub struct ControlServer {
    service: String,
    server: Server<Ipc, SupervisorRequest, (), SupervisorResponse, ()>,
    _factory: Factory,
}

impl ControlServer {
    pub fn new(ctx: &Context) -> Result<Self> {
        let service = ctx.namespace().service(SupervisorRequest::SERVICE);
        let name: iceoryx2::prelude::ServiceName = service
            .as_str()
            .try_into()
            .map_err(|e| anyhow!("service name {service}: {e:?}"))?;
        let q = SupervisorRequest::QOS;
        let factory = ctx
            .node()
            .service_builder(&name)
            .request_response::<SupervisorRequest, SupervisorResponse>()
            .max_servers(q.max_servers)
            .max_clients(q.max_clients)
            .max_active_requests_per_client(q.max_active_requests_per_client)
            .max_response_buffer_size(q.max_response_buffer_size)
            .open_or_create()
            .map_err(|e| anyhow!("opening service {service}: {e:?}"))?;
        let server = factory
            .server_builder()
            .create()
            .map_err(|e| {
                anyhow!("creating the server of {service}: {e:?} (is another supervisor running in this namespace?)")
            })?;
        Ok(ControlServer {
            service,
            server,
            _factory: factory,
        })
    }

    /// The next pending request, validated (an invalid one is answered with an error here).
    pub fn next_request(&self) -> Option<Request> {
        loop {
            let request = match self.server.receive() {
                Ok(Some(r)) => r,
                Ok(None) => return None,
                Err(e) => {
                    tracing::warn!(service = %self.service, error = ?e, "receiving a control request");
                    return None;
                }
            };
            match request.payload().validate() {
                Ok(()) => return Some(Request(request)),
                Err(why) => {
                    tracing::warn!(service = %self.service, reason = %why, "invalid control request");
                    Request(request).respond(error_response(&why.to_string()));
                }
            }
        }
    }
}

/// A received, valid request; answer it with [`Request::respond`].
#[derive(Debug)]
pub struct Request(ActiveRequest<Ipc, SupervisorRequest, (), SupervisorResponse, ()>);

impl Request {
    pub fn payload(&self) -> &SupervisorRequest {
        self.0.payload()
    }

    pub fn respond(self, response: SupervisorResponse) {
        let sent = self
            .0
            .loan_uninit()
            .map_err(|e| format!("{e:?}"))
            .and_then(|u| {
                u.write_payload(response)
                    .send()
                    .map_err(|e| format!("{e:?}"))
            });
        if let Err(e) = sent {
            tracing::warn!(error = %e, "sending a control response");
        }
    }
}

/// A response refusing a request, with the reason.
pub fn error_response(message: &str) -> SupervisorResponse {
    let mut r = SupervisorResponse {
        status: ipc_types::ResponseStatus::Error as u8,
        ..SupervisorResponse::default()
    };
    r.set_message(message);
    r
}
