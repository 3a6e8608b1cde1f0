//! The experimenter's figures and answers, cached by what they depend on: the filter and
//! the store's change counter (`Store::changes`), which every committed change of a row
//! advances. A view with nothing changed since the figures were read is served from the
//! cache, however old they are; so at 10,000 finished participants only the first view of
//! a filter reads the rows and refits the REML mixed model.
//!
//! The dashboard and the analysis page (`figures`) are bounded by time too: under live play
//! the counter moves at every turn, and a page reloaded every second must not refit the model
//! at every turn, so figures younger than `MAX_AGE` are shown even after changes, and older
//! ones while a refresh runs behind (on the experimenter's own database connection and a
//! low-priority thread, so that reloading pages does not slow participants down). The JSON
//! answers (`answer`) are exact instead: whoever reads the API (a script, a test) reads what
//! is stored now, so they are read again whenever the counter moved.
//!
//! Besides the counter, a figure depends on the clock in one way: an unfinished participant
//! is active until the active window has passed since their last action, then abandoned,
//! with no write. Each entry keeps the earliest last action among the participants active
//! when it was read, and holds only while that one is still active.

use super::admin::{FilterQuery, balance_phase, participant_list, participant_results, participants_and_results, summary, summary_of};
use super::{AppError, AppResult, Context};
use crate::analysis::flow::Flow;
use crate::analysis::results::{ParticipantResult, Results, SimulatedFilter, results};
use crate::api::Summary;
use crate::store::{ParticipantRow, millis_between, minutes_ago};
use bytes::Bytes;
use std::collections::HashMap;
use std::hash::Hash;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How old the dashboard's figures may get, while participants keep changing them, before
/// the next view refreshes them.
pub const MAX_AGE: Duration = Duration::from_secs(5);

/// Entries kept per kind before they are dropped all at once: each filter an experimenter
/// asked for is one, so this is reached only by someone trying every combination.
const MAX_ENTRIES: usize = 256;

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

/// When cached figures were read, and what they hold.
#[derive(Debug, Clone)]
pub struct Stamp {
    /// The store's change counter, read before the rows were.
    pub changes: u64,
    /// The earliest last action of the participants then active.
    oldest_active: Option<String>,
    pub computed_at: Instant,
}

impl Stamp {
    /// The stamp of rows about to be read: the counter first, so that a change committed
    /// while they are read makes the entry stale rather than lost.
    async fn take(c: &Context) -> AppResult<Stamp> {
        let changes = c.store.changes();
        let oldest_active = c.store.oldest_active_since(&minutes_ago(c.study.active_window_minutes)).await?;
        Ok(Stamp { changes, oldest_active, computed_at: Instant::now() })
    }

    /// Nothing an entry of this stamp shows has changed: no committed change since, and
    /// everyone then active still is (whoever was not active cannot become so without a write).
    pub fn holds(&self, c: &Context) -> bool {
        self.changes == c.store.changes() && self.oldest_active.as_deref().is_none_or(|t| t >= minutes_ago(c.study.active_window_minutes).as_str())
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
    pub stamp: Stamp,
    /// How long reading and fitting took.
    pub took: Duration,
}

/// An admin JSON answer as the API sends it.
pub struct Answer {
    pub json: Bytes,
    pub stamp: Stamp,
}

trait Stamped {
    fn stamp(&self) -> &Stamp;
}

impl Stamped for Figures {
    fn stamp(&self) -> &Stamp {
        &self.stamp
    }
}

impl Stamped for Answer {
    fn stamp(&self) -> &Stamp {
        &self.stamp
    }
}

/// The entry of one key, and a lock held by whoever is refreshing it.
struct Slot<T> {
    current: Mutex<Option<Arc<T>>>,
    refreshing: Arc<tokio::sync::Mutex<()>>,
}

impl<T> Default for Slot<T> {
    fn default() -> Self {
        Slot { current: Mutex::new(None), refreshing: Arc::default() }
    }
}

impl<T> Slot<T> {
    fn current(&self) -> Option<Arc<T>> {
        self.current.lock().expect("figure slot").clone()
    }
    fn set(&self, value: Arc<T>) {
        *self.current.lock().expect("figure slot") = Some(value);
    }
}

struct Slots<K, T>(Mutex<HashMap<K, Arc<Slot<T>>>>);

impl<K, T> Default for Slots<K, T> {
    fn default() -> Self {
        Slots(Mutex::new(HashMap::new()))
    }
}

impl<K: Hash + Eq + Clone, T> Slots<K, T> {
    fn slot(&self, key: &K) -> Arc<Slot<T>> {
        let mut map = self.0.lock().expect("figure cache");
        if map.len() >= MAX_ENTRIES && !map.contains_key(key) {
            map.clear();
        }
        map.entry(key.clone()).or_default().clone()
    }
    fn clear(&self) {
        self.0.lock().expect("figure cache").clear();
    }
}

/// Which admin answer, of which filter.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum AnswerKey {
    /// `GET /api/v1/admin/summary`.
    Summary(FigureKey),
    /// `GET /api/v1/admin/results`.
    Results(FigureKey),
    /// `GET /api/v1/admin/flow`.
    Flow(FigureKey),
    /// `GET /api/v1/admin/participants` without a platform id: the list's filters as given
    /// (simulated, version, phase, condition, stage, excluded).
    Participants([Option<String>; 6]),
}

impl AnswerKey {
    /// The participant list's key; `None` for a search by platform id, a point read not
    /// worth keeping.
    pub fn participants(q: &FilterQuery) -> Option<AnswerKey> {
        if q.platform_id.as_deref().is_some_and(|t| !t.trim().is_empty()) {
            return None;
        }
        Some(AnswerKey::Participants([q.simulated.clone(), q.version.clone(), q.phase.clone(), q.condition.clone(), q.stage.clone(), q.excluded.clone()]))
    }
}

#[derive(Default)]
pub struct FigureCache {
    figures: Slots<FigureKey, Figures>,
    answers: Slots<AnswerKey, Answer>,
}

impl FigureCache {
    /// Forgets every cached figure and answer (after an exclusion, a deletion or a phase
    /// switch, so that the experimenter sees their own change on the next view at once,
    /// even within `MAX_AGE`).
    pub fn invalidate(&self) {
        self.figures.clear();
        self.answers.clear();
    }
}

/// Reads and fits the figures of a filter now.
async fn compute(ctx: &Arc<impl AsRef<Context> + Send + Sync + 'static>, key: &FigureKey) -> AppResult<Figures> {
    let started = Instant::now();
    let c: &Context = (**ctx).as_ref();
    let stamp = Stamp::take(c).await?;
    let q = key.query();
    let (participants, records) = participants_and_results(c, &q).await?;
    let filter = key.filter();
    let summary = summary_of(c, &participants, &records, filter, balance_phase(c, &q).await?);
    let finish_seconds = finish_seconds(&participants, filter);
    drop(participants);
    let flow = super::flow::compute(&c.store, &c.study, &q.selection(&c.version)).await?;
    let results = fit_aside(ctx, records, filter).await?;
    Ok(Figures { summary, results, finish_seconds, flow, stamp, took: started.elapsed() })
}

/// The results of the records, fitted (the REML model is CPU work) on a thread of its own at
/// a lower priority than the server's.
async fn fit_aside(ctx: &Arc<impl AsRef<Context> + Send + Sync + 'static>, records: Vec<ParticipantResult>, filter: SimulatedFilter) -> AppResult<Results> {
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
    rx.await.map_err(|e| AppError::internal("figures thread", e))
}

/// An admin JSON answer: the cached one while its stamp holds, else read (and fitted) now.
pub async fn answer<S: AsRef<Context> + Send + Sync + 'static>(ctx: &Arc<S>, key: AnswerKey) -> AppResult<Arc<Answer>> {
    let c: &Context = (**ctx).as_ref();
    let slot = c.figures.answers.slot(&key);
    if let Some(a) = slot.current().filter(|a| a.stamp().holds(c)) {
        return Ok(a);
    }
    // One reader at a time per answer: those who asked meanwhile get what it read.
    let _guard = slot.refreshing.lock().await;
    if let Some(a) = slot.current().filter(|a| a.stamp().holds(c)) {
        return Ok(a);
    }
    let stamp = Stamp::take(c).await?;
    let json = match &key {
        AnswerKey::Summary(k) => to_json(&summary(c, &k.query()).await?)?,
        AnswerKey::Results(k) => to_json(&fit_aside(ctx, participant_results(c, &k.query()).await?, k.filter()).await?)?,
        AnswerKey::Flow(k) => to_json(&super::flow::compute(&c.store, &c.study, &k.query().selection(&c.version)).await?)?,
        AnswerKey::Participants(f) => {
            let [simulated, version, phase, condition, stage, excluded] = f.clone();
            to_json(&participant_list(c, &FilterQuery { simulated, version, phase, condition, stage, excluded, platform_id: None }).await?)?
        }
    };
    let a = Arc::new(Answer { json, stamp });
    slot.set(a.clone());
    Ok(a)
}

fn to_json(v: &impl serde::Serialize) -> AppResult<Bytes> {
    serde_json::to_vec(v).map(Bytes::from).map_err(|e| AppError::internal("admin answer", e))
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

/// The figures of a filter: cached ones while nothing changed, or younger than `MAX_AGE`;
/// older ones while a refresh runs in the background; read now only when there are none.
pub async fn figures<S: AsRef<Context> + Send + Sync + 'static>(ctx: &Arc<S>, key: FigureKey) -> AppResult<Arc<Figures>> {
    let c: &Context = (**ctx).as_ref();
    let slot = c.figures.figures.slot(&key);
    match slot.current() {
        Some(f) if f.stamp.computed_at.elapsed() < MAX_AGE || f.stamp.holds(c) => Ok(f),
        Some(stale) => {
            // Answer with the previous figures; one refresh at a time runs behind.
            if let Ok(guard) = slot.refreshing.clone().try_lock_owned() {
                let ctx = ctx.clone();
                tokio::spawn(async move {
                    match compute(&ctx, &key).await {
                        Ok(f) => slot.set(Arc::new(f)),
                        Err(e) => tracing::warn!(err = ?e, "figures not refreshed"),
                    }
                    drop(guard);
                });
            }
            Ok(stale)
        }
        None => {
            let _guard = slot.refreshing.lock().await;
            if let Some(f) = slot.current() {
                return Ok(f);
            }
            let f = Arc::new(compute(ctx, &key).await?);
            slot.set(f.clone());
            Ok(f)
        }
    }
}
