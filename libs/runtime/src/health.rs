use crate::{Context, Publisher, Result, clock, systemd};
use ipc_types::{Heartbeat, MAX_COUNTERS, ProcessState};
use std::time::Duration;

/// The process's health: its heartbeat on `health` (10 Hz), its event counters (bad input,
/// reconnects, missed deadlines...), and the systemd watchdog ping. Call [`Health::tick`] from
/// the loop after every wake-up; it publishes only when a period is due.
#[derive(Debug)]
pub struct Health {
    publisher: Publisher<Heartbeat>,
    process: String,
    state: ProcessState,
    reason: String,
    counters: Vec<(&'static str, u64)>,
    cycles: u64,
    period_ns: u64,
    next_beat_ns: u64,
    watchdog: Option<systemd::Watchdog>,
    /// Times each degraded reason was entered, for rate-limited logging (a link that flaps
    /// between degraded and running would otherwise log twice per flap).
    entered: Vec<(String, u64)>,
    /// Whether the last change was logged: a recovery is logged only after a logged degradation.
    logged: bool,
}

/// Distinct degraded reasons whose entries are counted; more are logged every time.
const MAX_COUNTED_REASONS: usize = 32;

impl Health {
    pub const PERIOD: Duration = Duration::from_millis(100);

    pub fn new(ctx: &Context) -> Result<Self> {
        Ok(Health {
            publisher: Publisher::untapped(ctx)?,
            process: ctx.process().to_owned(),
            state: ProcessState::Starting,
            reason: String::new(),
            counters: Vec::new(),
            cycles: 0,
            period_ns: Self::PERIOD.as_nanos() as u64,
            next_beat_ns: 0,
            watchdog: systemd::Watchdog::from_env(),
            entered: Vec::new(),
            logged: true,
        })
    }

    /// Marks the process ready: `READY=1` to systemd, and a `running` heartbeat at once, with
    /// no reason (what degraded the start, e.g. "connecting", is over).
    pub fn ready(&mut self) -> Result<()> {
        self.set_state(ProcessState::Running, "");
        systemd::notify_ready();
        self.beat()
    }

    /// Sets the state and the reason shown in the heartbeat; logs the change. Entering the same
    /// degraded reason again is logged the 1st, 2nd, 4th, 8th... time (with the count), and
    /// the recovery from an entry that was not logged is not logged either.
    pub fn set_state(&mut self, state: ProcessState, reason: &str) {
        if state != self.state || reason != self.reason {
            match state {
                ProcessState::Degraded => {
                    let times = self.entered(reason);
                    self.logged = times.is_power_of_two();
                    if self.logged {
                        tracing::warn!(reason, times, "degraded");
                    }
                }
                _ => {
                    if self.logged || self.state != ProcessState::Degraded {
                        tracing::info!(state = state.name(), reason, "state");
                    }
                    self.logged = true;
                }
            }
        }
        self.state = state;
        reason.clone_into(&mut self.reason);
    }

    /// Counts one entry into the degraded `reason`; the count so far.
    fn entered(&mut self, reason: &str) -> u64 {
        if let Some((_, n)) = self.entered.iter_mut().find(|(r, _)| r == reason) {
            *n += 1;
            return *n;
        }
        if self.entered.len() < MAX_COUNTED_REASONS {
            self.entered.push((reason.to_owned(), 1));
        }
        1
    }

    pub fn state(&self) -> ProcessState {
        self.state
    }

    /// Adds `n` to the counter `name`.
    pub fn count(&mut self, name: &'static str, n: u64) {
        match self.counters.iter_mut().find(|(k, _)| *k == name) {
            Some((_, v)) => *v += n,
            None => self.add_counter(name, n),
        }
    }

    /// Sets the counter `name` (for counters kept elsewhere, e.g. a subscriber's).
    pub fn set_counter(&mut self, name: &'static str, value: u64) {
        match self.counters.iter_mut().find(|(k, _)| *k == name) {
            Some((_, v)) => *v = value,
            None => self.add_counter(name, value),
        }
    }

    /// A new counter: kept and readable with [`Self::counter`], but the heartbeat carries only
    /// the first [`MAX_COUNTERS`], so each one beyond them says so once instead of vanishing.
    fn add_counter(&mut self, name: &'static str, value: u64) {
        if self.counters.len() >= MAX_COUNTERS {
            tracing::warn!(
                counter = name,
                max = MAX_COUNTERS,
                "counter not in the heartbeat: it carries the first {MAX_COUNTERS} only"
            );
        }
        self.counters.push((name, value));
    }

    pub fn counter(&self, name: &str) -> u64 {
        self.counters
            .iter()
            .find(|(k, _)| *k == name)
            .map_or(0, |(_, v)| *v)
    }

    /// Reports a missed deadline of `what`: counted, logged (rate limited by powers of two).
    pub fn missed_deadline(&mut self, what: &str) {
        self.count("missed_deadlines", 1);
        let n = self.counter("missed_deadlines");
        if n.is_power_of_two() {
            tracing::warn!(input = what, total = n, "missed deadline");
        }
    }

    /// One loop cycle done: pings the watchdog and publishes the heartbeat if it is due.
    pub fn tick(&mut self) -> Result<()> {
        self.cycles += 1;
        if clock::now_ns() >= self.next_beat_ns {
            self.beat()?;
        }
        Ok(())
    }

    fn beat(&mut self) -> Result<()> {
        let now = clock::now_ns();
        self.next_beat_ns = now + self.period_ns;
        if let Some(w) = &mut self.watchdog {
            w.ping(now);
        }
        let Health {
            process,
            state,
            reason,
            counters,
            cycles,
            ..
        } = self;
        self.publisher.send(|hb| {
            hb.header.stamp_ns = now;
            hb.set_process_name(process);
            hb.pid = std::process::id();
            hb.state = *state as u8;
            hb.cycles = *cycles;
            hb.set_reason(reason);
            for (name, value) in counters.iter() {
                hb.set_counter(name, *value);
            }
        })?;
        Ok(())
    }

    /// Publishes a last `stopping` heartbeat.
    pub fn stopping(&mut self, reason: &str) -> Result<()> {
        self.set_state(ProcessState::Stopping, reason);
        systemd::notify_stopping();
        self.beat()
    }
}
