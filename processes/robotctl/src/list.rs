//! `robotctl list`: every service of the namespace (its topics, their event services, the
//! supervisor's control service), with its pattern, the nodes registered at it and, for a
//! topic, its publishers and subscribers; then the known topics no process has created yet.
//! Columns are as wide as the longest name.

use anyhow::Result;
use runtime::{Context, topic_ports};

pub fn run(ctx: &Context) -> Result<()> {
    let services = runtime::introspect::services(ctx)?;
    let mut rows: Vec<[String; 5]> = Vec::new();
    for s in &services {
        let ports = if s.pattern == "publish-subscribe" {
            crate::with_topic!(&s.name, T => topic_ports::<T>(ctx)?, _ => None)
        } else {
            None
        };
        let (p, q) = ports.map_or(("-".into(), "-".into()), |(p, q)| {
            (p.to_string(), q.to_string())
        });
        rows.push([
            ctx.namespace().service(&s.name),
            s.pattern.to_owned(),
            s.nodes.to_string(),
            p,
            q,
        ]);
    }
    for topic in ipc_types::ALL_SERVICES {
        if !services
            .iter()
            .any(|s| s.name == topic && s.pattern == "publish-subscribe")
        {
            rows.push([
                ctx.namespace().service(topic),
                "not created".into(),
                "0".into(),
                "-".into(),
                "-".into(),
            ]);
        }
    }
    let header = ["SERVICE", "PATTERN", "NODES", "PUBLISHERS", "SUBSCRIBERS"];
    let w: Vec<usize> = (0..5)
        .map(|i| {
            rows.iter()
                .map(|r| r[i].len())
                .chain([header[i].len()])
                .max()
                .unwrap_or(0)
        })
        .collect();
    let line = |r: [&str; 5]| {
        println!(
            "{:<w0$}  {:<w1$}  {:>w2$}  {:>w3$}  {:>w4$}",
            r[0],
            r[1],
            r[2],
            r[3],
            r[4],
            w0 = w[0],
            w1 = w[1],
            w2 = w[2],
            w3 = w[3],
            w4 = w[4]
        )
    };
    line(header);
    for r in &rows {
        line([&r[0], &r[1], &r[2], &r[3], &r[4]]);
    }
    Ok(())
}
