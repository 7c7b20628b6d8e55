use anyhow::Result;
use runtime::{Context, topic_ports};

pub fn run(ctx: &Context) -> Result<()> {
    println!(
        "{:<24} {:>10} {:>11}",
        "SERVICE", "PUBLISHERS", "SUBSCRIBERS"
    );
    for service in ipc_types::ALL_SERVICES {
        let ports = crate::with_topic!(service, T => topic_ports::<T>(ctx)?, _ => None);
        let full = ctx.namespace().service(service);
        match ports {
            Some((p, s)) => println!("{full:<24} {p:>10} {s:>11}"),
            None => println!("{full:<24} {:>10} {:>11}", "-", "-"),
        }
    }
    Ok(())
}
