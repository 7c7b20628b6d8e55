//! `door-relocation`: the door EKF (DESIGN.md section 5, "Door EKF" and "Hole detector") as a
//! process around [`stages::door_relocation::Relocator`] (what the stage decides is documented
//! there).
//!
//! Reads `door/vision` ([`DoorObservation`], per camera frame), `scan/planar` ([`PlanarScan`],
//! 1 Hz) and `odometry` ([`Odometry`], 10 Hz), in that order on every wake; odometry is waited
//! for with a deadline (`odometry_deadline_ms`, default 300 ms). Writes `door/estimate`
//! ([`DoorEstimate`], one per odometry sample, 10 Hz) with the odometry sample's trace plus this
//! stage's `received` and `published` stamps.
//!
//! Restart: the tracker state with the odometry pose it refers to, and the doors found closed
//! and forgotten (`closed_door = "search"`), is saved atomically
//! (`runtime::state::JsonState`, [`STATE_KEY`]) after every change from vision or a planar
//! scan and every `save_period_ms` of predictions, and at shutdown. On start a saved state of
//! this namespace, younger than `max_restore_age_ms`, is resumed: the first odometry sample
//! predicts from the saved pose to its own, so the first estimate after a SIGKILL continues the
//! last one. This assumes the odometry frame survived (motor-command keeps it across its own
//! restarts); a state from another boot or of another [`STATE_FORMAT`] is never resumed.
//!
//! Missed deadline (no odometry for `odometry_deadline_ms`): counted (`missed_deadlines`),
//! heartbeat degraded, and nothing is published: the navigator stops the robot once its newest
//! estimate is more than its `max_estimate_age_ms` older than the scan it steers by (checked at
//! every scan). Invalid samples are dropped by the subscribers, logged and counted as
//! `bad_input`.
#![forbid(unsafe_code)]

pub use stages::door_relocation::{
    Config, ObservationOutcome, PlanarOutcome, Relocator, RestoreError, Saved,
};

use anyhow::anyhow;
use ipc_types::{DoorEstimate, DoorObservation, Odometry, PlanarScan, ProcessState, Stage, Topic};
use runtime::logging::RateLimited;
use runtime::state::{JsonState, StateStore};
use runtime::{
    Context, Deadline, Health, Namespace, Publisher, Shutdown, Subscriber, clock, wait_once,
};

/// The process name: the node, the heartbeat, the state folder.
pub const PROCESS: &str = "door-relocation";

/// The key of the saved tracker state in the process's [`StateStore`] ...
pub const STATE_KEY: &str = "tracker.json";
/// ... and its format: raise it when [`Saved`]'s fields or their meaning change.
pub const STATE_FORMAT: u32 = 2;
use runtime::tap::events::RESTORE as RESTORE_EVENT;

/// Saves the tracker state, at most every `period_ns` plus after each planar scan.
#[derive(Debug)]
struct Persistence {
    state: JsonState,
    period_ns: u64,
    last_save_ns: u64,
}

impl Persistence {
    /// About 400 bytes of JSON; one small allocation.
    fn save(&mut self, saved: &Saved, now_ns: u64) {
        self.state.save(saved);
        self.last_save_ns = now_ns;
    }

    fn due(&self, now_ns: u64) -> bool {
        now_ns.saturating_sub(self.last_save_ns) >= self.period_ns
    }
}

/// Runs the process until SIGTERM, SIGINT or SIGHUP (see the crate documentation).
pub fn run(cfg: Config, namespace: Namespace, shutdown: Shutdown) -> anyhow::Result<()> {
    let ctx = Context::new(namespace, PROCESS, Some(Stage::DoorRelocation), shutdown)?;
    let odometry = Subscriber::<Odometry>::new(&ctx)?;
    let planar = Subscriber::<PlanarScan>::new(&ctx)?;
    let vision = Subscriber::<DoorObservation>::new(&ctx)?;
    let mut estimates = Publisher::<DoorEstimate>::new(&ctx)?;
    let mut health = Health::new(&ctx)?;
    let waitset = ctx.waitset()?;
    let attach_err = |service: &str, e| anyhow!("attaching {service} to the WaitSet: {e:?}");
    let _odometry_guard = waitset
        .attach_notification(odometry.listener())
        .map_err(|e| attach_err(odometry.service(), e))?;
    let _planar_guard = waitset
        .attach_notification(planar.listener())
        .map_err(|e| attach_err(planar.service(), e))?;
    let _vision_guard = waitset
        .attach_notification(vision.listener())
        .map_err(|e| attach_err(vision.service(), e))?;

    let mut relocator = Relocator::new(&cfg)?;
    let mut persistence = Persistence {
        state: JsonState::new(
            StateStore::new(ctx.namespace(), PROCESS),
            STATE_KEY,
            STATE_FORMAT,
            "lose the door estimate",
        ),
        period_ns: cfg.save_period_ms * 1_000_000,
        last_save_ns: 0,
    };
    let dir = persistence.state.store().dir().display().to_string();
    match persistence.state.load::<Saved>() {
        None => {}
        Some(Err(e)) => tracing::warn!(%dir, reason = %e,
            "saved tracker state not resumed: waiting for a door observation"),
        Some(Ok(saved)) => {
            let now = clock::now_ns();
            if let Some(tap) = ctx.tap() {
                tap.event(
                    now,
                    RESTORE_EVENT,
                    &serde_json::to_vec(&saved).unwrap_or_default(),
                );
            }
            match relocator.restore(&saved, now) {
                Ok(()) => tracing::info!(
                    %dir,
                    door = ?relocator.tracker().map(|t| t.door()),
                    "resumed the saved tracker state"
                ),
                Err(e) => tracing::warn!(%dir, reason = %e,
                    "saved tracker state not resumed: waiting for a door observation"),
            }
        }
    }
    health.ready()?;
    tracing::info!(
        namespace = %ctx.namespace(),
        relocation = !cfg.no_relocation,
        deadline_ms = cfg.odometry_deadline_ms,
        "door-relocation running"
    );

    let mut deadline = Deadline::new(cfg.odometry_deadline(), clock::now_ns());
    let (mut rejected_observations, mut rejected_odometry) =
        (RateLimited::default(), RateLimited::default());
    while !ctx.shutdown().requested() {
        let timeout = deadline.remaining(clock::now_ns()).min(Health::PERIOD);
        wait_once(&waitset, timeout, |_| {})?;

        while let Some(o) = vision.receive()? {
            let o = o.payload();
            ctx.tap_input(clock::now_ns(), o);
            match relocator.on_observation(o) {
                Ok(ObservationOutcome::Ignored(why)) => {
                    health.count("ignored_observations", 1);
                    tracing::debug!(reason = why, "door observation ignored");
                }
                Ok(ObservationOutcome::Unconfirmed) => {
                    tracing::info!(door = ?o.door_in_robot, "door observation kept until the next one confirms it");
                }
                Ok(ObservationOutcome::Replaced) => {
                    health.count("confirmations_rejected", 1);
                    tracing::info!(door = ?o.door_in_robot,
                        "door observation disagrees with the one before: it replaces it until the next one confirms it");
                }
                Ok(outcome) => {
                    let in_odom = relocator
                        .newest_odometry()
                        .zip(relocator.tracker())
                        .map(|((_, robot), t)| robot.compose(&t.door()));
                    tracing::info!(?outcome, door = ?o.door_in_robot, door_in_odom = ?in_odom,
                        "door observation used: tracking this door");
                    if let Some(s) = relocator.saved() {
                        persistence.save(&s, clock::now_ns());
                    }
                }
                Err(e) => {
                    health.count("rejected", 1);
                    // Rate limited (1st, 2nd, 4th...): a bad source repeats at its rate.
                    if rejected_observations.should_log("rejected") {
                        tracing::warn!(error = %e, total = rejected_observations.total(),
                            "door observation rejected by the EKF");
                    }
                }
            }
        }

        // A state change is saved before the next estimate shows it, so an estimate is never
        // published from a state a crash could lose; predictions are saved only now and then
        // (the mean is recomputed exactly from the saved odometry pose).
        while let Some(scan) = planar.receive()? {
            ctx.tap_input(clock::now_ns(), scan.payload());
            let out = relocator.on_planar(scan.payload());
            if let Some(why) = out.skipped {
                health.count("skipped_planar", 1);
                tracing::debug!(reason = why, "planar scan skipped");
                continue;
            }
            tracing::debug!(holes = out.holes, relocated = out.relocated, d2 = ?out.d2_min, view = ?out.view, "planar scan");
            if out.forgot_closed_door {
                health.count("doors_found_closed", 1);
                tracing::warn!(
                    "the laser shows the tracked door closed: forgotten, looking for another door"
                );
            }
            if let Some(s) = relocator.saved() {
                persistence.save(&s, clock::now_ns());
            }
        }

        while let Some(o) = odometry.receive()? {
            let received_ns = clock::now_ns();
            deadline.met(received_ns);
            let o = o.payload();
            ctx.tap_input(received_ns, o);
            let estimate = match relocator.on_odometry(received_ns, o) {
                Ok(estimate) => estimate,
                Err(e) => {
                    health.count("rejected", 1);
                    if rejected_odometry.should_log("rejected") {
                        tracing::warn!(error = %e, total = rejected_odometry.total(),
                            "odometry sample rejected by the EKF");
                    }
                    continue;
                }
            };
            if let Some(anomaly) = estimate.anomaly {
                health.count("odometry_resets", 1);
                let total = health.counter("odometry_resets");
                if total.is_power_of_two() {
                    tracing::warn!(reason = anomaly, total, "odometry not continuous");
                }
            }
            estimates.send(|e| estimate.fill(e))?;
            health.set_state(ProcessState::Running, "");
            if persistence.due(received_ns)
                && let Some(s) = relocator.saved()
            {
                persistence.save(&s, received_ns);
            }
        }

        if deadline.missed(clock::now_ns()) {
            health.missed_deadline(Odometry::SERVICE);
            health.set_state(ProcessState::Degraded, "no odometry within the deadline");
        }
        health.set_counter(
            "bad_input",
            odometry.invalid() + planar.invalid() + vision.invalid(),
        );
        health.set_counter("state_saves", persistence.state.saves);
        health.set_counter("state_save_errors", persistence.state.errors);
        health.tick()?;
    }
    if let Some(s) = relocator.saved() {
        persistence.save(&s, clock::now_ns());
    }
    health.stopping("stop signal")?;
    tracing::info!(
        saves = persistence.state.saves,
        mean_save_us = persistence.state.total_us / persistence.state.saves.max(1),
        max_save_us = persistence.state.max_us,
        "door-relocation stopped"
    );
    Ok(())
}
