//! `robotctl info TOPIC`: what a topic carries and who is connected to it: the sample type, its
//! fixed layout (size, alignment), the QoS every port opens it with, and the publishers and
//! subscribers with their processes and pids (from iceoryx2's node records).

use anyhow::{Result, bail};
use ipc_types::Topic;
use runtime::{Context, Endpoint};
use serde_json::{Value, json};

#[derive(Debug, clap::Args)]
pub struct InfoArgs {
    /// The topic below the namespace, as `robotctl list` shows it, e.g. `lidar/scan`.
    pub topic: String,
    /// One JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

pub fn run(ctx: &Context, args: &InfoArgs) -> Result<()> {
    crate::with_topic!(&args.topic, T => show::<T>(ctx, args), _ => bail!(
        "unknown topic {}: the topics are {}",
        args.topic,
        ipc_types::ALL_SERVICES.join(", ")
    ))
}

/// The type's name without its module path.
fn short_type_name<T>() -> &'static str {
    let full = std::any::type_name::<T>();
    full.rsplit("::").next().unwrap_or(full)
}

fn show<T: Topic>(ctx: &Context, args: &InfoArgs) -> Result<()> {
    let q = T::QOS;
    let endpoints = runtime::topic_endpoints::<T>(ctx)?;
    let service = ctx.namespace().service(T::SERVICE);
    let (size, align) = (size_of::<T>(), align_of::<T>());
    if args.json {
        let list = |v: &[Endpoint]| -> Vec<Value> {
            v.iter()
                .map(|e| json!({"process": e.process, "pid": e.pid, "buffer": e.buffer}))
                .collect()
        };
        let (publishers, subscribers) = match &endpoints {
            Some((p, s)) => (Value::from(list(p)), Value::from(list(s))),
            None => (Value::Null, Value::Null),
        };
        println!(
            "{}",
            json!({
                "service": service,
                "type": short_type_name::<T>(),
                "size_bytes": size,
                "align_bytes": align,
                "qos": {
                    "history": q.history,
                    "subscriber_buffer": q.subscriber_buffer,
                    "max_publishers": q.max_publishers,
                    "max_subscribers": q.max_subscribers,
                    "max_loans": q.max_loans,
                },
                "created": endpoints.is_some(),
                "publishers": publishers,
                "subscribers": subscribers,
            })
        );
        return Ok(());
    }
    println!("service      {service}");
    println!(
        "type         {} (ipc-types, fixed layout)",
        short_type_name::<T>()
    );
    println!("layout       {size} bytes, aligned to {align}");
    println!(
        "qos          history {}, subscriber buffer {}, max publishers {}, max subscribers {}, \
         max loans {}",
        q.history, q.subscriber_buffer, q.max_publishers, q.max_subscribers, q.max_loans
    );
    let Some((publishers, subscribers)) = endpoints else {
        println!("not created  no process has opened this topic in the namespace");
        return Ok(());
    };
    let row = |e: &Endpoint| {
        let pid = e.pid.map_or("?".to_owned(), |p| p.to_string());
        match e.buffer {
            Some(b) => format!("  {} (pid {pid}, buffer {b})", e.process),
            None => format!("  {} (pid {pid})", e.process),
        }
    };
    println!("publishers   {}", publishers.len());
    publishers.iter().for_each(|e| println!("{}", row(e)));
    println!("subscribers  {}", subscribers.len());
    subscribers.iter().for_each(|e| println!("{}", row(e)));
    Ok(())
}
