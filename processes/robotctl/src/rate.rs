//! `robotctl hz TOPIC` and `robotctl bw TOPIC`: a topic's rate and bandwidth as they arrive
//! here, as `ros2 topic hz` and `ros2 topic bw` show them (the intervals between the samples'
//! send times, from their trace). Once a second (and at the end, on
//! SIGINT, `--duration` or `--count`) one
//! line over the last `--window` samples: the mean rate, the shortest, longest and standard
//! deviation of the intervals between arrivals; `bw` adds bytes per second (samples are of a
//! fixed layout: the rate times the sample's size).

use anyhow::{Result, bail};
use ipc_types::{Topic, TraceEvent};
use runtime::{Context, Subscriber, clock, topic_ports, wait_once};
use std::collections::VecDeque;
use std::io::Write as _;
use std::time::{Duration, Instant};

#[derive(Debug, clap::Args)]
pub struct RateArgs {
    /// The topic, e.g. `lidar/scan` (see `robotctl list`); the namespace is added.
    pub service: String,
    /// Samples the figures are taken over (the newest ones).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(2..=100_000))]
    pub window: u64,
    /// Stop after this many seconds (default: at SIGINT) ...
    #[arg(long, value_name = "SECONDS", value_parser = crate::seconds)]
    pub duration: Option<f64>,
    /// ... or after this many samples.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub count: Option<u64>,
}

/// The arrival times of the newest samples, and the figures of their intervals.
#[derive(Debug)]
pub struct Intervals {
    window: usize,
    arrivals: VecDeque<f64>,
}

/// What [`Intervals::figures`] gives: rates in Hz, intervals in seconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Figures {
    pub rate_hz: f64,
    pub min_s: f64,
    pub max_s: f64,
    pub std_s: f64,
    /// Intervals the figures are over.
    pub intervals: usize,
}

impl Intervals {
    pub fn new(window: usize) -> Self {
        Intervals {
            window: window.max(2),
            arrivals: VecDeque::with_capacity(window.max(2)),
        }
    }

    /// A sample arrived at `t_s` (seconds on any monotonic clock).
    pub fn arrived(&mut self, t_s: f64) {
        if self.arrivals.len() == self.window {
            self.arrivals.pop_front();
        }
        self.arrivals.push_back(t_s);
    }

    /// The figures over the window; `None` before two samples.
    pub fn figures(&self) -> Option<Figures> {
        let n = self.arrivals.len().checked_sub(1).filter(|&n| n > 0)?;
        let gaps = || {
            self.arrivals
                .iter()
                .zip(self.arrivals.iter().skip(1))
                .map(|(a, b)| b - a)
        };
        let mean = gaps().sum::<f64>() / n as f64;
        let var = gaps().map(|g| (g - mean).powi(2)).sum::<f64>() / n as f64;
        Some(Figures {
            rate_hz: if mean > 0.0 {
                1.0 / mean
            } else {
                f64::INFINITY
            },
            min_s: gaps().fold(f64::INFINITY, f64::min),
            max_s: gaps().fold(0.0, f64::max),
            std_s: var.sqrt(),
            intervals: n,
        })
    }
}

/// `hz` (`bandwidth` false) or `bw`.
pub fn run(ctx: &Context, args: &RateArgs, bandwidth: bool) -> Result<()> {
    let known = ipc_types::ALL_SERVICES.join(", ");
    crate::with_topic!(args.service.as_str(), T => watch::<T>(ctx, args, bandwidth), _ => bail!("unknown service {:?}; the topics are: {known}", args.service))
}

fn watch<T: Topic>(ctx: &Context, args: &RateArgs, bandwidth: bool) -> Result<()> {
    let full = ctx.namespace().service(T::SERVICE);
    if topic_ports::<T>(ctx)?.is_none() {
        bail!(
            "service {full} does not exist: no process of namespace {} has opened it",
            ctx.namespace()
        );
    }
    let sub = Subscriber::<T>::new(ctx)?;
    let waitset = ctx.waitset()?;
    let _guard = waitset
        .attach_notification(sub.listener())
        .map_err(|e| anyhow::anyhow!("attaching {full} to the WaitSet: {e}"))?;
    let start = Instant::now();
    let end = args.duration.map(|d| start + Duration::from_secs_f64(d));
    let mut intervals = Intervals::new(usize::try_from(args.window).unwrap_or(usize::MAX));
    let mut received = 0u64;
    let mut next_line = start + Duration::from_secs(1);
    let mut out = std::io::stdout().lock();
    let size = std::mem::size_of::<T>();
    let done = |received: u64| args.count.is_some_and(|n| received >= n);
    while !ctx.shutdown().requested() && end.is_none_or(|e| Instant::now() < e) && !done(received) {
        wait_once(&waitset, Duration::from_millis(100), |_| {})?;
        while !done(received)
            && let Some(sample) = sub.receive()?
        {
            received += 1;
            intervals.arrived(sent_s(sample.payload().header()));
        }
        if Instant::now() >= next_line {
            next_line += Duration::from_secs(1);
            writeln!(
                out,
                "{}",
                line(&full, received, size, bandwidth, intervals.figures())
            )?;
        }
    }
    writeln!(
        out,
        "{}",
        line(&full, received, size, bandwidth, intervals.figures())
    )?;
    Ok(())
}

/// When a sample was sent (s, `CLOCK_MONOTONIC`): the publisher's `published` trace stamp, the
/// last one of the trace, or, for a publisher that stamps none, now. A subscriber gets the
/// publisher's last sample (its history) together with the next one, so receive times alone
/// would start the figures with an interval of zero.
fn sent_s(h: &ipc_types::Header) -> f64 {
    let published = TraceEvent::Published as u8;
    let t_ns = h
        .stamps()
        .iter()
        .rev()
        .find(|s| s.event == published)
        .map_or_else(clock::now_ns, |s| s.t_ns);
    t_ns as f64 * 1e-9
}

/// One line of `hz` or (`bandwidth`) `bw` for `service`, samples of `size` bytes.
fn line(service: &str, received: u64, size: usize, bandwidth: bool, f: Option<Figures>) -> String {
    match f {
        None => format!("{service}: {received} sample(s), no rate yet"),
        Some(f) if bandwidth => format!(
            "{service}: {:.1} KiB/s ({:.2} Hz x {size} B), over {} samples",
            f.rate_hz * size as f64 / 1024.0,
            f.rate_hz,
            f.intervals + 1
        ),
        Some(f) => format!(
            "{service}: average rate {:.3} Hz, min {:.4} s, max {:.4} s, std dev {:.5} s, window {}",
            f.rate_hz,
            f.min_s,
            f.max_s,
            f.std_s,
            f.intervals + 1
        ),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn figures_of_the_window() {
        let mut i = Intervals::new(4);
        assert_eq!(i.figures(), None);
        i.arrived(0.0);
        assert_eq!(i.figures(), None);
        for t in [0.1, 0.3, 0.4] {
            i.arrived(t);
        }
        let f = i.figures().unwrap();
        assert_eq!(f.intervals, 3);
        assert!((f.rate_hz - 7.5).abs() < 1e-9, "{f:?}");
        assert!(
            (f.min_s - 0.1).abs() < 1e-9 && (f.max_s - 0.2).abs() < 1e-9,
            "{f:?}"
        );
        // the window keeps the newest four: 0.1, 0.3, 0.4, 0.5
        i.arrived(0.5);
        let f = i.figures().unwrap();
        assert!((f.rate_hz - 7.5).abs() < 1e-9, "{f:?}");
        let mean: f64 = 0.4 / 3.0;
        let std = (((0.2 - mean) * (0.2 - mean) + 2.0 * (0.1 - mean) * (0.1 - mean)) / 3.0).sqrt();
        assert!((f.std_s - std).abs() < 1e-9, "{f:?}");
    }
}
