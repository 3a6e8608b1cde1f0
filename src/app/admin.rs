//! The experimenter's use cases: summary, results with the tests of H1-H3, the participant
//! list and detail, and exclusion.

use super::enrolment::rounds_named;
use super::exclusions::Exclusions;
use super::{AppError, AppResult, Context};
use crate::analysis::descriptive::mean_se;
use crate::analysis::results::{ParticipantResult, Results, RoundResult, SimulatedFilter, results};
use crate::api::{
    Balance, ConditionSummary, Exclusion, Fluency, GameDetail, ParticipantDetail, ParticipantEntry, ParticipantList, PerKind, RuleBreach, Stat, StrategyDetail, Summary,
    SurveyDetail, TurnDetail,
};
use crate::game::{Counts, State as GameState};
use crate::store::{ParticipantRow, minutes_ago};
use crate::study::Phase;
use crate::study::selection::{PhaseChoice, Selection};
use serde::Deserialize;
use serde_json::Value;
use std::collections::{BTreeMap, HashMap};

#[derive(Debug, Clone, Deserialize, Default)]
pub struct FilterQuery {
    pub simulated: Option<String>,
    pub condition: Option<String>,
    pub stage: Option<String>,
    pub excluded: Option<String>,
    /// A study version (a fingerprint or its first characters), `current` (the default) or
    /// `all`.
    pub version: Option<String>,
    /// `live`, `pilot`, `simulated` or `all`; by default everyone but pilots (the simulated
    /// filter then decides about bots, so the analysis shows live people).
    pub phase: Option<String>,
    /// The participant list only: the participant who enrolled with this recruiting-platform
    /// id (a withdrawal arrives as one), whatever the other filters say.
    pub platform_id: Option<String>,
}

impl FilterQuery {
    pub fn simulated(&self) -> SimulatedFilter {
        SimulatedFilter::parse(self.simulated.as_deref())
    }

    /// The version shown: a fingerprint (prefix), or `None` for every version.
    pub fn version(&self, current: &str) -> Option<String> {
        crate::study::selection::version_choice(self.version.as_deref(), current)
    }

    /// Whether a participant of `phase` is shown. Bots are in the simulated phase; the live
    /// or pilot phase asked for keeps them when the simulated filter includes them, as
    /// `Selection::keeps` (the export's and the flow's rule) does.
    pub fn keeps_phase(&self, phase: Phase) -> bool {
        match (self.phase.as_deref().map(str::trim), phase) {
            (None | Some(""), p) => p != Phase::Pilot,
            (Some("all"), _) => true,
            (Some("live" | "pilot"), Phase::Simulated) => self.simulated() != SimulatedFilter::Exclude,
            (Some(x), p) => x == p.as_str(),
        }
    }

    /// The page's filter as a `Selection` (the flow's and the export's terms): the phase
    /// `simulated` is the simulated participants of every phase.
    pub fn selection(&self, current_version: &str) -> Selection {
        let phase = self.phase.as_deref().map(str::trim);
        let simulated = if phase == Some("simulated") { SimulatedFilter::Only } else { self.simulated() };
        let phase = match phase {
            None | Some("") | Some("live") => PhaseChoice::Live,
            Some("pilot") => PhaseChoice::Pilot,
            _ => PhaseChoice::All,
        };
        Selection { version: self.version(current_version), phase, simulated }
    }

    /// Whether a participant is in the version and phase shown.
    pub fn in_scope(&self, current_version: &str, p: &ParticipantRow) -> bool {
        let version_ok = match self.version(current_version) {
            None => true,
            // Unknown (a database `serve` has not opened since versions were recorded): shown.
            Some(v) => p.study_version.as_deref().is_none_or(|pv| pv.starts_with(&v)),
        };
        version_ok && self.keeps_phase(p.phase)
    }
}

fn stat(values: &[f64]) -> Stat {
    match mean_se(values) {
        Some((m, se)) => Stat { n: values.len(), mean: Some(m), se },
        None => Stat { n: 0, mean: None, se: None },
    }
}

/// A participant's status for enrolment: completed, active within the window, or abandoned.
pub fn status(p: &ParticipantRow, since: &str) -> &'static str {
    if p.completed_at.is_some() {
        "completed"
    } else if p.last_seen_at.as_str() >= since {
        "active"
    } else {
        "abandoned"
    }
}

/// Enrolment, balance and results by condition. Excluded participants are counted in
/// enrolment but left out of every statistic; simulated ones as the filter says.
pub async fn summary(s: &Context, q: &FilterQuery) -> AppResult<Summary> {
    let (participants, records) = participants_and_results(s, q).await?;
    let phase = balance_phase(s, q).await?;
    Ok(summary_of(s, &participants, &records, q.simulated(), phase))
}

/// Balance is what assignment sees: the phase asked for, else the bots when only bots are
/// shown, else the study's phase now (people are balanced within their phase).
pub async fn balance_phase(s: &Context, q: &FilterQuery) -> AppResult<Phase> {
    Ok(match q.phase.as_deref().and_then(Phase::parse) {
        Some(ph) => ph,
        None if q.simulated() == SimulatedFilter::Only => Phase::Simulated,
        None => s.store.phase().await?,
    })
}

/// The summary from rows read already (the dashboard reads them once for both).
pub fn summary_of(s: &Context, participants: &[ParticipantRow], records: &[ParticipantResult], filter: SimulatedFilter, balance_phase: Phase) -> Summary {
    let since = minutes_ago(s.study.active_window_minutes);
    let mut out = Vec::new();
    let mut counted = Vec::new();
    for c in &s.study.conditions {
        let all: Vec<&ParticipantRow> = participants.iter().filter(|p| p.condition == c.name).collect();
        let members: Vec<&ParticipantRow> = all.iter().copied().filter(|p| filter.keeps(p.simulated)).collect();
        let mut by_stage: BTreeMap<String, usize> = BTreeMap::new();
        for p in &members {
            *by_stage.entry(p.stage.as_str().to_string()).or_default() += 1;
        }
        let count = |st: &str| members.iter().filter(|p| status(p, &since) == st).count();
        counted.push(all.iter().filter(|p| p.phase == balance_phase && status(p, &since) != "abandoned").count());
        // The condition means are of finishers, as on the analysis page: a participant who stopped
        // after one round would weigh as much as one who played every round.
        let included: Vec<&ParticipantResult> = records.iter().filter(|r| r.condition == c.name && !r.excluded && r.finished() && filter.keeps(r.simulated)).collect();
        let per_participant: Vec<f64> = included.iter().filter_map(|r| r.mean_ratio()).collect();
        let accuracy: Vec<f64> = included.iter().filter_map(|r| r.accuracy()).collect();
        out.push(ConditionSummary {
            condition: c.name.clone(),
            complexity: c.complexity(),
            total: members.len(),
            completed: count("completed"),
            active: count("active"),
            abandoned: count("abandoned"),
            excluded: members.iter().filter(|p| p.excluded).count(),
            simulated: members.iter().filter(|p| p.simulated).count(),
            by_stage,
            performance_ratio: stat(&per_participant),
            strategy_accuracy: stat(&accuracy),
        });
    }
    let spread = counted.iter().max().unwrap_or(&0) - counted.iter().min().unwrap_or(&0);
    let shown = participants.iter().filter(|p| filter.keeps(p.simulated)).count();
    Summary {
        study_hash: s.study.hash.clone(),
        simulated: filter.as_str().to_string(),
        participants: shown,
        conditions: out,
        balance: Balance { conditions: s.study.conditions.iter().map(|c| c.name.clone()).collect(), counted, spread, active_window_minutes: s.study.active_window_minutes },
    }
}

/// One analysis record per participant of the version and phase asked for.
pub async fn participant_results(s: &Context, q: &FilterQuery) -> AppResult<Vec<ParticipantResult>> {
    Ok(participants_and_results(s, q).await?.1)
}

/// The rows and analysis records of the participants of the version and phase asked for,
/// read on the experimenter's connection.
pub async fn participants_and_results(s: &Context, q: &FilterQuery) -> AppResult<(Vec<ParticipantRow>, Vec<ParticipantResult>)> {
    let store = &s.store;
    let participants: Vec<ParticipantRow> = store.participants().await?.into_iter().filter(|p| q.in_scope(&s.version, p)).collect();
    let games = store.games().await?;
    let exclusions = Exclusions::read(store).await?;
    let strategies = store.strategy_answers().await?;
    let answers = store.survey_answers().await?;
    let since = minutes_ago(s.study.active_window_minutes);
    let mut by_id: HashMap<i64, ParticipantResult> = participants
        .iter()
        .map(|p| {
            let exclusions = exclusions.of(p);
            let record = ParticipantResult {
                id: p.id,
                code: p.code.clone(),
                condition: p.condition.clone(),
                excluded: !exclusions.is_empty(),
                exclusions,
                simulated: p.simulated,
                stage: p.stage.as_str().to_string(),
                round: p.round,
                active: status(p, &since) == "active",
                rounds: vec![],
                strategy_correct: vec![],
                scales: BTreeMap::new(),
                items: BTreeMap::new(),
            };
            (p.id, record)
        })
        .collect();
    for g in games.iter().filter(|g| g.round >= 0) {
        if let (Some(r), Some(p)) = (g.performance_ratio, by_id.get_mut(&g.participant_id))
            && r.is_finite()
        {
            p.rounds.push(RoundResult { position: g.round as usize, configuration: g.configuration.clone(), performance_ratio: r });
        }
    }
    for a in &strategies {
        if let Some(p) = by_id.get_mut(&a.participant_id) {
            p.strategy_correct.push(a.correct);
        }
    }
    let mut sums: HashMap<(i64, String), (f64, f64)> = HashMap::new();
    for a in &answers {
        if let Some(item) = s.study.survey.items.iter().find(|i| i.id == a.item_id) {
            if let Some(p) = by_id.get_mut(&a.participant_id) {
                p.items.insert(item.id.clone(), s.study.survey.scored(item, a.value) as f64);
            }
            let e = sums.entry((a.participant_id, item.scale.clone())).or_default();
            e.0 += s.study.survey.scored(item, a.value) as f64;
            e.1 += 1.0;
        }
    }
    for ((pid, scale), (sum, n)) in sums {
        if let Some(p) = by_id.get_mut(&pid) {
            p.scales.insert(scale, sum / n);
        }
    }
    let mut ids: Vec<i64> = by_id.keys().cloned().collect();
    ids.sort();
    let records = ids.into_iter().filter_map(|i| by_id.remove(&i)).collect();
    Ok((participants, records))
}

pub async fn study_results(s: &Context, q: &FilterQuery) -> AppResult<Results> {
    Ok(results(&s.study, &participant_results(s, q).await?, q.simulated()))
}

/// The participant who enrolled with a recruiting-platform id as the experimenter typed it:
/// normalised as enrolment stores it (trimmed, case-folded), else as typed but trimmed (an id
/// stored before ids were normalised, or one enrolment would not take). Exact matches only,
/// so a search reveals no id but the one typed.
pub async fn platform_id_holder(store: &crate::store::Store, typed: &str) -> AppResult<Option<ParticipantRow>> {
    let typed = typed.trim();
    if typed.is_empty() {
        return Ok(None);
    }
    if let Some(id) = super::enrolment::normalised_platform_id(Some(typed)).ok().flatten()
        && let Some(h) = store.platform_holder(&id).await?
    {
        return Ok(Some(h.participant));
    }
    Ok(store.platform_holder(typed).await?.map(|h| h.participant))
}

/// Participants with the list filters applied, newest first; with a platform id, only the
/// participant who enrolled with it (or nobody).
pub async fn filtered_participants(s: &Context, q: &FilterQuery) -> AppResult<Vec<ParticipantRow>> {
    if let Some(typed) = q.platform_id.as_deref().filter(|t| !t.trim().is_empty()) {
        return Ok(platform_id_holder(&s.store, typed).await?.into_iter().collect());
    }
    let since = minutes_ago(s.study.active_window_minutes);
    // The list shows everyone unless asked otherwise; statistics default to people only.
    let filter = q.simulated.as_deref().map_or(SimulatedFilter::Include, |f| SimulatedFilter::parse(Some(f)));
    let exclusions = Exclusions::read(&s.store).await?;
    let mut v: Vec<ParticipantRow> = s
        .store
        .participants()
        .await?
        .into_iter()
        .filter(|p| filter.keeps(p.simulated))
        // The list shows every phase unless asked otherwise.
        .filter(|p| FilterQuery { phase: Some(q.phase.clone().unwrap_or_else(|| "all".into())), ..q.clone() }.in_scope(&s.version, p))
        .filter(|p| q.condition.as_deref().is_none_or(|c| c.is_empty() || p.condition == c))
        .filter(|p| q.stage.as_deref().is_none_or(|st| st.is_empty() || p.stage.as_str() == st || status(p, &since) == st))
        .filter(|p| match q.excluded.as_deref() {
            Some("only") => p.excluded || !exclusions.rules_of(p.id).is_empty(),
            Some("hide") => !p.excluded && exclusions.rules_of(p.id).is_empty(),
            _ => true,
        })
        .collect();
    v.reverse();
    Ok(v)
}

/// Everything about one participant: games turn by turn beside the optimal joint action,
/// the measures, the strategy answers and the questionnaire.
pub async fn participant_detail(s: &Context, code: &str) -> AppResult<ParticipantDetail> {
    let p = s.store.participant_by_code(code).await?.ok_or_else(|| AppError::not_found("no such participant"))?;
    // Shown in the participant's own version: its robot, kinds and questionnaire.
    let v = s.of(&p);
    let kinds = &v.study.kinds;
    let mut games = Vec::new();
    for g in s.store.games_of(p.id).await? {
        let table = v.robots.get(&g.configuration);
        let turns = s.store.turns(g.id).await?;
        let rows = turns
            .into_iter()
            .map(|t| {
                let counts: Vec<u8> = t.counts_before.clone();
                let state = GameState { counts: Counts(counts.clone()), steps_left: t.steps_left_before as u32 };
                let optimal = table.filter(|tab| tab.contains(&state)).and_then(|tab| tab.policy(&state).map(|a| (a, tab.q(&state, a))));
                TurnDetail {
                    turn: t.turn,
                    counts: PerKind::new(kinds.names(), counts),
                    steps_left: t.steps_left_before,
                    human: t.human,
                    robot: t.robot,
                    collision: t.collision,
                    reward: t.reward,
                    score: t.score,
                    optimal_human: optimal.map(|(a, _)| kinds.action_name(a.human).to_string()),
                    optimal_robot: optimal.map(|(a, _)| kinds.action_name(a.robot).to_string()),
                    optimal_value: optimal.map(|(_, q)| q),
                    decision_ms: t.decision_ms,
                    shown_at: t.shown_at,
                    received_at: t.received_at,
                }
            })
            .collect();
        games.push(GameDetail {
            round: (g.round >= 0).then_some(g.round),
            practice: g.round < 0,
            configuration: g.configuration,
            score: g.score,
            optimal_score: g.optimal_score,
            performance_ratio: g.performance_ratio,
            done: g.done,
            fluency: Fluency {
                human_idle_share: g.human_idle_share,
                robot_idle_share: g.robot_idle_share,
                concurrent_share: g.concurrent_share,
                collisions: g.collisions,
                mean_decision_ms: g.mean_decision_ms,
            },
            turns: rows,
        });
    }
    let strategy = s
        .store
        .strategy_answers_of(p.id)
        .await?
        .into_iter()
        .map(|a| StrategyDetail { round: a.round, configuration: a.configuration, choice: a.choice, correct: a.correct, answered_at: a.answered_at })
        .collect();
    let survey = s
        .store
        .survey_answers_of(p.id)
        .await?
        .into_iter()
        .map(|a| {
            let item = v.study.survey.items.iter().find(|i| i.id == a.item_id);
            SurveyDetail {
                scale: item.map(|i| i.scale.clone()),
                text: item.map(|i| i.text.clone()),
                reverse: item.map(|i| i.reverse),
                scored: item.map(|i| v.study.survey.scored(i, a.value)),
                item: a.item_id,
                raw: a.value,
            }
        })
        .collect();
    let since = minutes_ago(s.study.active_window_minutes);
    Ok(ParticipantDetail {
        status: status(&p, &since).to_string(),
        rounds: rounds_named(&p),
        demographics: serde_json::from_str::<Value>(&p.demographics).unwrap_or_default(),
        phase: p.phase.as_str().to_string(),
        participant_id: p.code,
        condition: p.condition,
        stage: p.stage.as_str().to_string(),
        round: p.round,
        latin_row: p.latin_row,
        simulated: p.simulated,
        excluded: p.excluded,
        exclusion_reason: p.exclusion_reason,
        rule_exclusions: s
            .store
            .rule_exclusions()
            .await?
            .into_iter()
            .filter(|r| r.participant_id == p.id)
            .map(|r| RuleBreach {
                reason: s.study.exclusions.iter().find(|x| x.id == r.rule).map(|x| x.reason.clone()).unwrap_or_default(),
                rule: r.rule,
                value: r.value,
                bound: r.bound,
                applied_at: r.applied_at,
            })
            .collect(),
        created_at: p.created_at,
        completed_at: p.completed_at,
        completion_code: p.completion_code,
        games,
        strategy,
        survey,
    })
}

pub async fn set_exclusion(s: &Context, code: &str, e: &Exclusion) -> AppResult<()> {
    let p = s.store.participant_by_code(code).await?.ok_or_else(|| AppError::not_found("no such participant"))?;
    let reason = e.reason.as_deref().map(str::trim).filter(|r| !r.is_empty());
    if e.excluded && reason.is_none() {
        return Err(AppError::invalid("reason_required", "say why the participant is excluded"));
    }
    if reason.is_some_and(|r| r.chars().count() > 500) {
        return Err(AppError::invalid("invalid_body", "the reason is at most 500 characters"));
    }
    s.store.set_excluded(p.id, e.excluded, if e.excluded { reason } else { None }).await?;
    s.figures.invalidate();
    tracing::info!(participant = %p.code, excluded = e.excluded, "exclusion changed");
    Ok(())
}

/// Deletes a participant's data on their request (withdrawal): every row of theirs goes, an
/// audit line stays. Returns the code deleted.
pub async fn delete_participant(s: &Context, code: &str, reason: Option<&str>) -> AppResult<String> {
    let p = s.store.participant_by_code(code).await?.ok_or_else(|| AppError::not_found("no such participant"))?;
    let reason = reason.map(str::trim).filter(|r| !r.is_empty());
    if reason.is_some_and(|r| r.chars().count() > 500) {
        return Err(AppError::invalid("invalid_body", "the reason is at most 500 characters"));
    }
    let code = s.store.delete_participant(p.id, reason).await?.ok_or_else(|| AppError::not_found("no such participant"))?;
    s.live.forget(p.id);
    // A deleted participant is in no figure from now on.
    s.figures.invalidate();
    tracing::info!(participant = %code, "participant deleted");
    Ok(code)
}

/// Switches the study between pilot and live (new people enrol in the new phase);
/// `false` when it was in that phase already.
pub async fn switch_phase(s: &Context, phase: &str) -> AppResult<bool> {
    let Some(phase) = Phase::parse(phase).filter(|p| *p != Phase::Simulated) else {
        return Err(AppError::invalid("invalid_body", "the phase is pilot or live"));
    };
    let switched = s.store.switch_phase(phase, None).await?;
    if switched {
        s.figures.invalidate();
        tracing::info!(phase = phase.as_str(), "study phase switched");
    }
    Ok(switched)
}

/// The participant list as the API answers it.
pub async fn participant_list(s: &Context, q: &FilterQuery) -> AppResult<ParticipantList> {
    let since = minutes_ago(s.study.active_window_minutes);
    let list = filtered_participants(s, q).await?;
    let exclusions = Exclusions::read(&s.store).await?;
    let participants = list
        .into_iter()
        .map(|p| ParticipantEntry {
            excluded_by: exclusions.of(&p),
            status: status(&p, &since).to_string(),
            phase: p.phase.as_str().to_string(),
            participant_id: p.code,
            condition: p.condition,
            stage: p.stage.as_str().to_string(),
            round: p.round,
            excluded: p.excluded,
            exclusion_reason: p.exclusion_reason,
            simulated: p.simulated,
            created_at: p.created_at,
            completed_at: p.completed_at,
        })
        .collect();
    Ok(ParticipantList { participants })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The dashboard's figures (`in_scope`, then the simulated filter) and its downloads and
    /// flow (`Selection::keeps`) choose the same participants for every phase asked for.
    #[test]
    fn the_page_filter_and_the_selection_keep_the_same_participants() {
        for word in ["live", "pilot", "all"] {
            for sim in ["exclude", "include", "only"] {
                let q = FilterQuery { phase: Some(word.into()), simulated: Some(sim.into()), ..FilterQuery::default() };
                for phase in Phase::ALL {
                    let bot = phase == Phase::Simulated;
                    let page = q.keeps_phase(phase) && q.simulated().keeps(bot);
                    assert_eq!(page, q.selection("abc").keeps(Some("abc"), phase, bot), "phase={word} simulated={sim}: a {phase:?} participant");
                }
            }
        }
    }
}
