//! The study's declared exclusion rules, applied to a participant when they finish and to
//! everyone again when the experimenter asks (after a version changed the rules).

use super::{AppResult, Context};
use crate::store::{ExclusionFacts, WriteTx, millis_between};
use crate::study::Study;
use crate::study::exclusions::{Measures, breaches};

/// What the rules measure, from the stored facts and the study file (which items are
/// attention checks, and their passing answers).
pub fn measures(study: &Study, f: &ExclusionFacts) -> Measures {
    let items = &study.survey.items;
    let item = |id: &str| items.iter().find(|i| i.id == id);
    Measures {
        simulated: f.simulated,
        attention_failed: f.survey.iter().filter(|(id, v)| item(id).is_some_and(|i| i.is_attention() && !i.passes(*v))).count() as u32,
        study_minutes: f.survey_answered_at.as_deref().and_then(|end| millis_between(&f.created_at, end)).map(|ms| ms / 60_000.0),
        decision_ms: f.decision_ms.clone(),
        survey_answers: f.survey.iter().filter(|(id, _)| item(id).is_some_and(|i| !i.is_attention())).map(|(_, v)| *v).collect(),
        unwatched_demonstrations: f.unwatched_demonstrations.max(0) as u32,
        strategy_ms: f.strategy_ms.clone(),
    }
}

/// Applies the rules to one participant inside the caller's transaction; whether the
/// exclusions changed.
pub async fn apply(tx: &mut WriteTx, study: &Study, participant_id: i64) -> AppResult<bool> {
    if study.exclusions.is_empty() {
        return Ok(false);
    }
    let Some(facts) = tx.exclusion_facts(participant_id).await? else { return Ok(false) };
    let found: Vec<(String, i64, f64, String)> = breaches(&study.exclusions, &measures(study, &facts)).into_iter().map(|b| (b.rule, b.rank as i64, b.value, b.bound)).collect();
    Ok(tx.set_rule_exclusions(participant_id, &found).await?)
}

/// Applies the rules again to every participant who finished, of the version served:
/// what the dashboard's button does after a version changed the rules. Returns how many
/// participants' exclusions changed.
pub async fn reapply(s: &Context) -> AppResult<usize> {
    let finished: Vec<i64> =
        s.store.participants().await?.into_iter().filter(|p| p.completed_at.is_some() && p.study_version.as_deref().is_none_or(|v| v == s.version)).map(|p| p.id).collect();
    let mut changed = 0;
    // A transaction per participant: a long study's thousands of finishers never hold the
    // writer for long at once.
    for id in finished {
        let mut tx = s.store.begin().await?;
        let c = apply(&mut tx, &s.study, id).await?;
        tx.commit().await?;
        changed += usize::from(c);
    }
    if changed > 0 {
        s.figures.invalidate();
        tracing::info!(changed, "exclusion rules applied again");
    }
    Ok(changed)
}

/// Every participant's exclusions, read once: the rules broken in the study file's order,
/// then `manual` for the experimenter's exclusion. What the lists, the flow and the
/// analysis all count as "excluded".
pub struct Exclusions(std::collections::HashMap<i64, Vec<String>>);

impl Exclusions {
    pub async fn read(store: &crate::store::Store) -> crate::store::StoreResult<Exclusions> {
        let mut by_participant: std::collections::HashMap<i64, Vec<String>> = std::collections::HashMap::new();
        // In participant and rule order, as the store answers them.
        for r in store.rule_exclusions().await? {
            by_participant.entry(r.participant_id).or_default().push(r.rule);
        }
        Ok(Exclusions(by_participant))
    }

    /// The rules a participant broke, in the study file's order.
    pub fn rules_of(&self, participant_id: i64) -> &[String] {
        self.0.get(&participant_id).map_or(&[], Vec::as_slice)
    }

    /// The rules, then `manual` when the experimenter excluded them.
    pub fn of(&self, p: &crate::store::ParticipantRow) -> Vec<String> {
        self.rules_of(p.id).iter().cloned().chain(p.excluded.then(|| "manual".to_string())).collect()
    }
}
