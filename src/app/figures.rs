//! The dashboard's and the analysis page's figures, cached per filter: computed at most
//! once every `MAX_AGE` per filter, read on the experimenter's own database connection and
//! fitted (the REML mixed model included) on a low-priority thread, so that experimenters
//! reloading pages do not slow participants down. A page asking while the figures are
//! being refreshed gets the previous ones at once; only the first view of a filter waits.

use super::admin::{FilterQuery, balance_phase, participants_and_results, summary_of};
use super::{AppError, AppResult, Context};
use crate::analysis::flow::Flow;
use crate::analysis::results::{Results, SimulatedFilter, results};
use crate::api::Summary;
use crate::store::{ParticipantRow, millis_between};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How old cached figures may get before the next view refreshes them.
pub const MAX_AGE: Duration = Duration::from_secs(5);

/// What the figures depend on: the dashboard's filter parameters (people or bots, the
/// study version and the phase shown).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct FigureKey {
    pub simulated: &'static str,
    pub version: Option<String>,
    pub phase: Option<String>,
}

impl FigureKey {
    pub fn of(q: &FilterQuery) -> Self {
        FigureKey { simulated: q.simulated().as_str(), version: q.version.clone(), phase: q.phase.clone() }
    }
    fn query(&self) -> FilterQuery {
        FilterQuery { simulated: Some(self.simulated.to_string()), version: self.version.clone(), phase: self.phase.clone(), ..Default::default() }
    }
    fn filter(&self) -> SimulatedFilter {
        SimulatedFilter::parse(Some(self.simulated))
    }
}

/// The figures of one filter at one moment.
pub struct Figures {
    pub summary: Summary,
    pub results: Results,
    /// The seconds from enrolment to completion code of the finished participants the
    /// filter keeps, sorted; excluded ones count, since they took the time too.
    pub finish_seconds: Vec<f64>,
    pub flow: Flow,
    pub computed_at: Instant,
    /// How long reading and fitting took.
    pub took: Duration,
}

/// The figures of one key, and a lock held by whoever is refreshing them.
#[derive(Default)]
struct Slot {
    current: Mutex<Option<Arc<Figures>>>,
    refreshing: Arc<tokio::sync::Mutex<()>>,
}

#[derive(Default)]
pub struct FigureCache {
    slots: Mutex<HashMap<FigureKey, Arc<Slot>>>,
}

impl FigureCache {
    fn slot(&self, key: &FigureKey) -> Arc<Slot> {
        self.slots.lock().expect("figure cache").entry(key.clone()).or_default().clone()
    }

    /// Forgets every cached figure (after an exclusion, so the experimenter sees it).
    pub fn invalidate(&self) {
        self.slots.lock().expect("figure cache").clear();
    }
}

/// Reads and fits the figures of a filter now.
async fn compute(ctx: &Arc<impl AsRef<Context> + Send + Sync + 'static>, key: &FigureKey) -> AppResult<Figures> {
    let started = Instant::now();
    let c: &Context = (**ctx).as_ref();
    let q = key.query();
    let (participants, records) = participants_and_results(c, &q).await?;
    let filter = key.filter();
    let summary = summary_of(c, &participants, &records, filter, balance_phase(c, &q).await?);
    let finish_seconds = finish_seconds(&participants, filter);
    drop(participants);
    let flow = super::flow::compute(&c.store, &c.study, &q.selection(&c.version)).await?;
    // The fit is CPU work: on its own thread at a lower priority than the server's.
    let (tx, rx) = tokio::sync::oneshot::channel();
    let owner = ctx.clone();
    std::thread::Builder::new()
        .name("coteach-figures".into())
        .spawn(move || {
            lower_priority();
            let c: &Context = (*owner).as_ref();
            let _ = tx.send(results(&c.study, &records, filter));
        })
        .map_err(|e| AppError::internal("figures thread", e))?;
    let results = rx.await.map_err(|e| AppError::internal("figures thread", e))?;
    Ok(Figures { summary, results, finish_seconds, flow, computed_at: Instant::now(), took: started.elapsed() })
}

/// The time to finish of the participants in scope (the caller filtered version and phase)
/// whom the simulated filter keeps, in seconds, sorted.
pub fn finish_seconds(in_scope: &[ParticipantRow], filter: SimulatedFilter) -> Vec<f64> {
    let mut seconds: Vec<f64> =
        in_scope.iter().filter(|p| filter.keeps(p.simulated)).filter_map(|p| millis_between(&p.created_at, p.completed_at.as_deref()?)).map(|ms| ms / 1000.0).collect();
    seconds.sort_by(f64::total_cmp);
    seconds
}

fn lower_priority() {
    // SAFETY: plain system calls on the calling thread (on Linux a thread id names one
    // thread for setpriority).
    #[cfg(target_os = "linux")]
    unsafe {
        let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
        libc::setpriority(libc::PRIO_PROCESS, tid, 10);
    }
}

/// The figures of a filter: cached ones when younger than `MAX_AGE`; older ones while a
/// refresh runs in the background; computed now only when there are none.
pub async fn figures<S: AsRef<Context> + Send + Sync + 'static>(ctx: &Arc<S>, key: FigureKey) -> AppResult<Arc<Figures>> {
    let slot = (**ctx).as_ref().figures.slot(&key);
    let current = slot.current.lock().expect("figure slot").clone();
    match current {
        Some(f) if f.computed_at.elapsed() < MAX_AGE => Ok(f),
        Some(stale) => {
            // Answer with the previous figures; one refresh at a time runs behind.
            if let Ok(guard) = slot.refreshing.clone().try_lock_owned() {
                let ctx = ctx.clone();
                tokio::spawn(async move {
                    match compute(&ctx, &key).await {
                        Ok(f) => *slot.current.lock().expect("figure slot") = Some(Arc::new(f)),
                        Err(e) => tracing::warn!(err = ?e, "figures not refreshed"),
                    }
                    drop(guard);
                });
            }
            Ok(stale)
        }
        None => {
            let _guard = slot.refreshing.lock().await;
            if let Some(f) = slot.current.lock().expect("figure slot").clone() {
                return Ok(f);
            }
            let f = Arc::new(compute(ctx, &key).await?);
            *slot.current.lock().expect("figure slot") = Some(f.clone());
            Ok(f)
        }
    }
}
