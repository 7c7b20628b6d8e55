use crate::tap::Tap;
use crate::{Context, Error, Ipc, Result, clock, state::SeqReservation};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as IoxPublisher;
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::prelude::{CallbackProgression, WaitSet, WaitSetAttachmentId};
use iceoryx2::sample::Sample;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use iceoryx2::waitset::WaitSetRunResult;
use ipc_types::{Invalid, Stage, Topic, TraceEvent};
use std::cell::Cell;
use std::time::Duration;

/// Enough nodes for every process, the tools and the tests on one topic.
const MAX_NODES: usize = 64;

/// The full service name and the pub-sub and event port factories of a topic.
type TopicServices<T> = (
    String,
    publish_subscribe::PortFactory<Ipc, T, ()>,
    event::PortFactory<Ipc>,
);

fn open_topic<T: Topic>(ctx: &Context) -> Result<TopicServices<T>> {
    let name = ctx.namespace().service(T::SERVICE);
    let service_err = |reason: String| Error::Service {
        service: name.clone(),
        reason,
    };
    let service_name = name
        .as_str()
        .try_into()
        .map_err(|e| service_err(format!("{e:?}")))?;
    let q = T::QOS;
    let pubsub = ctx
        .node()
        .service_builder(&service_name)
        .publish_subscribe::<T>()
        .history_size(q.history)
        .subscriber_max_buffer_size(q.subscriber_buffer.max(q.history).max(1))
        .subscriber_max_borrowed_samples(2)
        .max_publishers(q.max_publishers)
        .max_subscribers(q.max_subscribers)
        .max_nodes(MAX_NODES)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| service_err(e.to_string()))?;
    let events = ctx
        .node()
        .service_builder(&service_name)
        .event()
        .max_notifiers(q.max_publishers)
        .max_listeners(q.max_subscribers)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| service_err(format!("event service: {e}")))?;
    Ok((name, pubsub, events))
}

/// A typed publisher of one topic: sends a sample, then notifies the listeners.
///
/// It stamps `header.seq` (continuing after a restart, see [`SeqReservation`]) and, when the
/// context has a stage, appends the stage's `published` trace stamp just before sending.
#[derive(Debug)]
pub struct Publisher<T: Topic> {
    service: String,
    publisher: IoxPublisher<Ipc, T, ()>,
    notifier: Notifier<Ipc>,
    stage: Option<Stage>,
    seq: SeqReservation,
    tap: Option<Tap>,
}

impl<T: Topic> Publisher<T> {
    /// A publisher of `T`; every sample it sends goes to the context's tap, when one is on.
    pub fn new(ctx: &Context) -> Result<Self> {
        let mut p = Self::untapped(ctx)?;
        p.tap = ctx.tap().cloned();
        Ok(p)
    }

    /// A publisher whose samples are not tapped (the heartbeat: no stage's output).
    pub fn untapped(ctx: &Context) -> Result<Self> {
        let (service, pubsub, events) = open_topic::<T>(ctx)?;
        let port_err = |port, reason: String| Error::Port {
            service: service.clone(),
            port,
            reason,
        };
        let publisher = pubsub
            .publisher_builder()
            .max_loaned_samples(T::QOS.max_loans)
            .create()
            .map_err(|e| port_err("publisher", e.to_string()))?;
        let notifier = events
            .notifier_builder()
            .create()
            .map_err(|e| port_err("notifier", e.to_string()))?;
        let mut seq = SeqReservation::open(ctx.namespace(), ctx.process(), T::SERVICE);
        seq.reserve_ahead();
        Ok(Publisher {
            service,
            publisher,
            notifier,
            stage: ctx.stage(),
            seq,
            tap: None,
        })
    }

    /// Loans a zeroed sample in shared memory, lets `fill` write it in place, stamps and sends
    /// it, and notifies. Returns the sequence number sent. Nothing is sent if `fill` fails.
    pub fn publish<E>(
        &mut self,
        fill: impl FnOnce(&mut T) -> std::result::Result<(), E>,
    ) -> Result<std::result::Result<u64, E>> {
        let publish_err = |reason: String| Error::Publish {
            service: self.service.clone(),
            reason,
        };
        let uninit = self
            .publisher
            .loan_uninit()
            .map_err(|e| publish_err(e.to_string()))?;
        let mut sample = ipc_types::loan_zeroed(uninit);
        if let Err(e) = fill(sample.payload_mut()) {
            return Ok(Err(e));
        }
        let seq = self.seq.take();
        let header = sample.payload_mut().header_mut();
        header.seq = seq;
        let now_ns = clock::now_ns();
        if let Some(stage) = self.stage {
            header.stamp(stage, TraceEvent::Published, now_ns);
        }
        if let Some(tap) = &self.tap {
            tap.output(now_ns, sample.payload());
        }
        sample.send().map_err(|e| publish_err(e.to_string()))?;
        self.notifier
            .notify()
            .map_err(|e| publish_err(format!("notify: {e}")))?;
        self.seq.reserve_ahead();
        Ok(Ok(seq))
    }

    /// [`Self::publish`] for a fill that cannot fail.
    pub fn send(&mut self, fill: impl FnOnce(&mut T)) -> Result<u64> {
        self.publish(|s| {
            fill(s);
            Ok::<(), std::convert::Infallible>(())
        })
        .map(|r| match r {
            Ok(seq) => seq,
            Err(never) => match never {},
        })
    }

    pub fn service(&self) -> &str {
        &self.service
    }
}

/// A received, validated sample.
pub type Received<T> = Sample<Ipc, T, ()>;

/// A typed subscriber of one topic with the listener of its event service.
///
/// Samples that fail `validate()` are counted in [`Subscriber::invalid`], logged with the
/// reason, and skipped: a subscriber never hands out an invalid sample.
#[derive(Debug)]
pub struct Subscriber<T: Topic> {
    service: String,
    subscriber: IoxSubscriber<Ipc, T, ()>,
    listener: Listener<Ipc>,
    invalid: Cell<u64>,
    last_invalid: Cell<Option<Invalid>>,
}

impl<T: Topic> Subscriber<T> {
    pub fn new(ctx: &Context) -> Result<Self> {
        let (service, pubsub, events) = open_topic::<T>(ctx)?;
        let port_err = |port, reason: String| Error::Port {
            service: service.clone(),
            port,
            reason,
        };
        let subscriber = pubsub
            .subscriber_builder()
            .create()
            .map_err(|e| port_err("subscriber", e.to_string()))?;
        let listener = events
            .listener_builder()
            .create()
            .map_err(|e| port_err("listener", e.to_string()))?;
        Ok(Subscriber {
            service,
            subscriber,
            listener,
            invalid: Cell::new(0),
            last_invalid: Cell::new(None),
        })
    }

    /// The listener to attach to a WaitSet.
    pub fn listener(&self) -> &Listener<Ipc> {
        &self.listener
    }

    /// The next valid sample, if any. Once none is left, it consumes the pending notifications,
    /// so that a WaitSet does not wake again for what was already read, and looks once more, for
    /// a sample sent before the notification it just consumed.
    ///
    /// Consuming is a syscall: done once the queue is empty, and not before every sample, it
    /// stays out of the latency of the sample the wake-up was for. So read until `None` (as
    /// [`Self::latest`] does): a WaitSet wakes again at once for a caller that stops earlier.
    pub fn receive(&self) -> Result<Option<Received<T>>> {
        if let Some(sample) = self.next_valid()? {
            return Ok(Some(sample));
        }
        let _ = self.listener.try_wait(|_| {});
        self.next_valid()
    }

    fn next_valid(&self) -> Result<Option<Received<T>>> {
        loop {
            let sample = self.subscriber.receive().map_err(|e| Error::Receive {
                service: self.service.clone(),
                reason: e.to_string(),
            })?;
            let Some(sample) = sample else {
                return Ok(None);
            };
            match sample.payload().validate() {
                Ok(()) => return Ok(Some(sample)),
                Err(why) => {
                    let total = self.invalid.get() + 1;
                    self.invalid.set(total);
                    if self.last_invalid.get() != Some(why) || total.is_power_of_two() {
                        tracing::warn!(service = %self.service, reason = %why, total, "invalid sample dropped");
                    }
                    self.last_invalid.set(Some(why));
                }
            }
        }
    }

    /// The newest valid sample, dropping older ones still buffered.
    pub fn latest(&self) -> Result<Option<Received<T>>> {
        let mut newest = None;
        while let Some(s) = self.receive()? {
            newest = Some(s);
        }
        Ok(newest)
    }

    /// Invalid samples dropped so far.
    pub fn invalid(&self) -> u64 {
        self.invalid.get()
    }

    pub fn last_invalid(&self) -> Option<Invalid> {
        self.last_invalid.get()
    }

    pub fn service(&self) -> &str {
        &self.service
    }
}

/// One turn of a WaitSet loop: blocks until an attachment fires or `timeout` passes, and calls
/// `on_wake` for each attachment that fired (an event, a missed deadline or an interval).
///
/// A signal ends the wait early and returns normally: the caller checks its [`crate::Shutdown`]
/// flag in its loop condition.
pub fn wait_once(
    waitset: &WaitSet<Ipc>,
    timeout: Duration,
    mut on_wake: impl FnMut(WaitSetAttachmentId<Ipc>),
) -> Result<()> {
    match waitset.wait_and_process_once_with_timeout(
        |id| {
            on_wake(id);
            CallbackProgression::Continue
        },
        timeout,
    ) {
        Ok(
            WaitSetRunResult::AllEventsHandled
            | WaitSetRunResult::Interrupt
            | WaitSetRunResult::TerminationRequest
            | WaitSetRunResult::StopRequest,
        ) => Ok(()),
        Err(e) => Err(Error::Wait(e.to_string())),
    }
}

/// Publishers and subscribers currently connected to a topic, or `None` when no process has
/// created the topic's service in this namespace.
pub fn topic_ports<T: Topic>(ctx: &Context) -> Result<Option<(usize, usize)>> {
    use iceoryx2::prelude::{MessagingPattern, PortFactory, ServiceName};
    use iceoryx2::service::Service as _;
    let name = ctx.namespace().service(T::SERVICE);
    let service_err = |reason: String| Error::Service {
        service: name.clone(),
        reason,
    };
    let service_name: ServiceName = name
        .as_str()
        .try_into()
        .map_err(|e| service_err(format!("{e:?}")))?;
    let exists = Ipc::does_exist(
        &service_name,
        ctx.node().config(),
        MessagingPattern::PublishSubscribe,
    )
    .map_err(|e| service_err(format!("{e:?}")))?;
    if !exists {
        return Ok(None);
    }
    let (_, pubsub, _) = open_topic::<T>(ctx)?;
    let dc = pubsub.dynamic_config();
    Ok(Some((
        dc.number_of_publishers(),
        dc.number_of_subscribers(),
    )))
}

/// A port connected to a topic: the process that owns it and its pid (None for a node that is
/// gone or is not of the namespace), and for a subscriber its buffer size.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Endpoint {
    pub process: String,
    pub pid: Option<i32>,
    pub buffer: Option<usize>,
}

/// The publishers and subscribers connected to a topic, with their processes, or `None` when no
/// process has created the topic's service. `ctx`'s own ports are not among them.
pub fn topic_endpoints<T: Topic>(ctx: &Context) -> Result<Option<(Vec<Endpoint>, Vec<Endpoint>)>> {
    use iceoryx2::prelude::{CallbackProgression, PortFactory as _};
    if topic_ports::<T>(ctx)?.is_none() {
        return Ok(None);
    }
    let nodes = crate::introspect::nodes(ctx)?;
    let own = *ctx.node().id();
    let (_, pubsub, _) = open_topic::<T>(ctx)?;
    let dc = pubsub.dynamic_config();
    let endpoint = |id: iceoryx2::identifiers::UniqueNodeId, buffer| {
        let (process, pid) = crate::introspect::process_of(&nodes, &id);
        Endpoint {
            process,
            pid,
            buffer,
        }
    };
    let (mut publishers, mut subscribers) = (Vec::new(), Vec::new());
    dc.list_publishers(|p| {
        if p.node_id != own {
            publishers.push(endpoint(p.node_id, None));
        }
        CallbackProgression::Continue
    });
    dc.list_subscribers(|s| {
        if s.node_id != own {
            subscribers.push(endpoint(s.node_id, Some(s.buffer_size)));
        }
        CallbackProgression::Continue
    });
    publishers.sort_by(|a, b| a.process.cmp(&b.process));
    subscribers.sort_by(|a, b| a.process.cmp(&b.process));
    Ok(Some((publishers, subscribers)))
}
