//! What runs in a namespace, from iceoryx2's own records: its nodes (one per process, named
//! `{namespace}-{process}`, with the owner's pid), its services, and who is connected to a topic.
//! What `robotctl status`, `list` and `info` show when no supervisor runs (under systemd).

use crate::{Context, Error, Ipc, Result};
use iceoryx2::identifiers::UniqueNodeId;
use iceoryx2::node::{NodeState, NodeView as _};
use iceoryx2::prelude::{CallbackProgression, Node};
use iceoryx2::service::Service as _;
use iceoryx2::service::static_config::messaging_pattern::MessagingPattern;

/// A live node of the namespace.
#[derive(Debug, Clone)]
pub struct NodeEntry {
    /// The process name (the node's name without the namespace).
    pub process: String,
    pub pid: i32,
    pub(crate) id: UniqueNodeId,
}

/// A service of the namespace.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceEntry {
    /// The name below the namespace (`lidar/scan`).
    pub name: String,
    /// `publish-subscribe`, `event`, `request-response`, `blackboard`.
    pub pattern: &'static str,
    /// Nodes registered at the service.
    pub nodes: usize,
}

fn list_err(what: &str, e: impl std::fmt::Debug) -> Error {
    Error::Service {
        service: what.to_owned(),
        reason: format!("{e:?}"),
    }
}

/// The live nodes of `ctx`'s namespace but its own, by process name.
pub fn nodes(ctx: &Context) -> Result<Vec<NodeEntry>> {
    let prefix = format!("{}-", ctx.namespace());
    let own = *ctx.node().id();
    let mut out = Vec::new();
    Node::<Ipc>::list(ctx.node().config(), |state| {
        if let NodeState::Alive(view) = state
            && *view.id() != own
            && let Some(details) = view.details()
            && let Some(process) = details.name().as_str().strip_prefix(&prefix)
        {
            out.push(NodeEntry {
                process: process.to_owned(),
                pid: details.process_id().value(),
                id: *view.id(),
            });
        }
        CallbackProgression::Continue
    })
    .map_err(|e| list_err("the node list", e))?;
    out.sort_by(|a, b| a.process.cmp(&b.process).then(a.pid.cmp(&b.pid)));
    Ok(out)
}

/// Every service of `ctx`'s namespace, sorted by name then pattern.
pub fn services(ctx: &Context) -> Result<Vec<ServiceEntry>> {
    let prefix = format!("{}/", ctx.namespace());
    let mut out = Vec::new();
    Ipc::list(ctx.node().config(), |details| {
        if let Some(name) = details.static_details.name().as_str().strip_prefix(&prefix) {
            out.push(ServiceEntry {
                name: name.to_owned(),
                pattern: match details.static_details.messaging_pattern() {
                    MessagingPattern::PublishSubscribe(_) => "publish-subscribe",
                    MessagingPattern::Event(_) => "event",
                    MessagingPattern::RequestResponse(_) => "request-response",
                    _ => "blackboard",
                },
                nodes: details.dynamic_details.map_or(0, |d| d.nodes.len()),
            });
        }
        CallbackProgression::Continue
    })
    .map_err(|e| list_err("the service list", e))?;
    out.sort_by(|a, b| a.name.cmp(&b.name).then(a.pattern.cmp(b.pattern)));
    Ok(out)
}

/// The process a node id belongs to, among `nodes` (`?` for a node that is gone or is not of
/// the namespace).
pub(crate) fn process_of(nodes: &[NodeEntry], id: &UniqueNodeId) -> (String, Option<i32>) {
    nodes
        .iter()
        .find(|n| n.id == *id)
        .map_or(("?".to_owned(), None), |n| (n.process.clone(), Some(n.pid)))
}
