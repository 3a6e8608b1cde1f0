//! Enrolment (consent, who may enrol, condition assignment, round order), the return of a
//! platform id, and the participant's own view.

use super::tokens::{hash_token, new_token};
use super::{AppError, AppResult, Context, position};
use crate::api::{Enrolment, Me, ParticipantRound, RoundRef};
use crate::store::{NewParticipant, ParticipantRow, PlatformHolder, minutes_ago};
use crate::study::{DEMOGRAPHIC_DESCRIPTION_MAX_CHARS, DemographicKind, Phase, Study, asks_for_description, assign_condition, description_key};
use rand::Rng;
use serde_json::{Map, Value};
use subtle::ConstantTimeEq;

/// A platform field as sent: trimmed, at most 64 letters, digits, '_' or '-'; `None` when empty.
fn platform_field(field: &str, v: Option<&str>) -> AppResult<Option<String>> {
    match v.map(str::trim) {
        None | Some("") => Ok(None),
        Some(s) if s.len() <= 64 && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') => Ok(Some(s.to_string())),
        Some(_) => Err(AppError::invalid("invalid_body", format!("{field} must be at most 64 letters, digits, '_' or '-'"))),
    }
}

/// A platform participant id as it is stored and looked up: trimmed and case-folded, so that
/// `ABC` and `abc` are one person (Prolific's ids are lower-case hexadecimal).
pub fn normalised_platform_id(v: Option<&str>) -> AppResult<Option<String>> {
    Ok(platform_field("prolific_pid", v)?.map(|s| s.to_ascii_lowercase()))
}

/// Prolific's participant ids: 24 hexadecimal digits.
pub fn is_prolific_id(id: &str) -> bool {
    id.len() == 24 && id.bytes().all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
}

/// The platform id a new participant enrols with, normalised, or why they may not enrol: in
/// the live phase a study that requires one admits only people with one, in the platform's
/// format (Prolific's, when it recruits there). Pilots, the lab and bots enter as they are.
pub fn admitted_platform_id(study: &Study, phase: Phase, v: Option<&str>) -> AppResult<Option<String>> {
    let id = normalised_platform_id(v)?;
    if phase == Phase::Live {
        match &id {
            None if study.require_platform_id => {
                return Err(AppError::invalid("platform_id_required", "this study is entered from the recruiting platform: enrol with its participant id (prolific_pid)"));
            }
            Some(id) if study.on_prolific() && !is_prolific_id(id) => {
                return Err(AppError::invalid("invalid_platform_id", "prolific_pid is not a Prolific ID (24 characters, 0-9 and a-f)"));
            }
            _ => {}
        }
    }
    Ok(id)
}

/// What a request shows of who is returning with a platform id: the platform session of its
/// entry link, and the participant token it holds (bearer or cookie), as a hash.
#[derive(Debug, Clone, Copy, Default)]
pub struct Proof<'a> {
    pub session_id: Option<&'a str>,
    pub token_hash: Option<&'a str>,
}

/// A platform id that comes back.
pub enum Return {
    /// Nobody enrolled with it.
    Unknown,
    /// Its participant, proven to be the same submission.
    Proven(Box<ParticipantRow>),
    /// Someone enrolled with it, and nothing shows that this is them.
    Unproven,
}

/// The refusal of a platform id that took part already, to someone who does not prove to be
/// its participant: nothing of that participant is shown or changed.
pub fn already_taken_part() -> AppError {
    AppError::AlreadyTakenPart(
        "this platform id has already taken part in this study; to continue, open the study from the same platform session, or send the participant's own token".into(),
    )
}

/// The participant whose token the request holds, if any (read before a write transaction
/// begins, so that the writer never waits for it).
async fn token_owner(state: &Context, proof: Proof<'_>) -> AppResult<Option<i64>> {
    match proof.token_hash {
        Some(h) => Ok(state.store.participant_id_by_token(h).await?),
        None => Ok(None),
    }
}

/// Whether a request proves to be the submission that enrolled: the same platform session
/// (compared as hashes, in constant time), or a token of that participant.
fn proves(holder: &PlatformHolder, proof: Proof<'_>, token_owner: Option<i64>) -> bool {
    if let (Some(stored), Some(Ok(Some(given)))) = (&holder.session_hash, proof.session_id.map(|s| platform_field("session_id", Some(s))))
        && bool::from(hash_token(&given).as_bytes().ct_eq(stored.as_bytes()))
    {
        return true;
    }
    token_owner == Some(holder.participant.id)
}

/// A platform id coming back, as it stands now (for the entry page and the enrolment limit).
pub async fn returning(state: &Context, prolific_pid: &str, proof: Proof<'_>) -> AppResult<Return> {
    let Some(pid) = normalised_platform_id(Some(prolific_pid))? else { return Ok(Return::Unknown) };
    let Some(holder) = state.store.platform_holder(&pid).await? else { return Ok(Return::Unknown) };
    let owner = token_owner(state, proof).await?;
    Ok(if proves(&holder, proof, owner) { Return::Proven(Box::new(holder.participant)) } else { Return::Unproven })
}

fn demographics(state: &Context, given: &Map<String, Value>) -> AppResult<String> {
    let mut out = Map::new();
    // Self-descriptions beside a choice that asks for one, kept only with that choice.
    let mut described = Vec::new();
    for (k, v) in given {
        if let Some(d) = state.study.demographics.iter().find(|d| !state.study.demographics.iter().any(|x| &x.id == k) && description_key(&d.id) == *k)
            && matches!(&d.kind, DemographicKind::Choice(c) if c.iter().any(|x| asks_for_description(x)))
        {
            let Some(text) = v.as_str() else {
                return Err(AppError::Invalid { code: "invalid_body", message: format!("{k}: a description is text"), field: Some(d.id.clone()) });
            };
            let text: String = text.chars().map(|c| if c.is_control() { ' ' } else { c }).collect::<String>().split_whitespace().collect::<Vec<_>>().join(" ");
            if text.chars().count() > DEMOGRAPHIC_DESCRIPTION_MAX_CHARS {
                return Err(AppError::Invalid { code: "invalid_body", message: format!("{k}: at most {DEMOGRAPHIC_DESCRIPTION_MAX_CHARS} characters"), field: Some(d.id.clone()) });
            }
            if !text.is_empty() {
                described.push((d.id.clone(), k.clone(), text));
            }
            continue;
        }
        let Some(d) = state.study.demographics.iter().find(|d| &d.id == k) else {
            return Err(AppError::invalid("invalid_body", format!("unknown demographic {k:?}")));
        };
        if v.is_null() || v.as_str() == Some("") {
            continue;
        }
        let ok = match &d.kind {
            DemographicKind::Number => v.as_i64().or_else(|| v.as_str().and_then(|s| s.trim().parse().ok())).filter(|n| (0..=150).contains(n)).map(Value::from),
            DemographicKind::Choice(c) => v.as_str().filter(|s| c.iter().any(|x| x == s)).map(Value::from),
        };
        match ok {
            Some(v) => {
                out.insert(k.clone(), v);
            }
            None => return Err(AppError::Invalid { code: "invalid_body", message: format!("{k}: not an allowed answer"), field: Some(k.clone()) }),
        }
    }
    for (id, key, text) in described {
        if out.get(&id).and_then(Value::as_str).is_some_and(asks_for_description) {
            out.insert(key, Value::from(text));
        }
    }
    Ok(Value::Object(out).to_string())
}

/// The outcome of enrolment: who, with which token, and whether they were new.
pub struct Enrolled {
    pub participant: ParticipantRow,
    pub token: String,
    pub created: bool,
}

/// Consent, then either the returning participant of a platform id (who proves to be them)
/// or a new one, admitted by the study's rule and assigned to the least-filled condition,
/// inside one write transaction so that simultaneous arrivals see each other. `token_hash`
/// is the participant token the request holds, if any.
pub async fn enrol(state: &Context, e: &Enrolment, token_hash: Option<&str>) -> AppResult<Enrolled> {
    if e.consent != Some(true) {
        return Err(AppError::invalid("consent_required", "taking part needs consent: send \"consent\": true"));
    }
    let prolific_pid = normalised_platform_id(e.prolific_pid.as_deref())?;
    let study_id = platform_field("study_id", e.study_id.as_deref())?;
    let session_id = platform_field("session_id", e.session_id.as_deref())?;
    let demographics = demographics(state, &e.demographics)?;
    let token = new_token();
    let token_hash_new = hash_token(&token);
    let proof = Proof { session_id: session_id.as_deref(), token_hash };
    let owner = token_owner(state, proof).await?;

    let mut tx = state.store.begin().await?;
    if let Some(pid) = &prolific_pid
        && let Some(holder) = tx.platform_holder(pid).await?
    {
        if !proves(&holder, proof, owner) {
            tx.end_read().await?;
            return Err(already_taken_part());
        }
        let p = holder.participant;
        tx.insert_session(p.id, &token_hash_new).await?;
        tx.touch(p.id).await?;
        tx.commit().await?;
        return Ok(Enrolled { participant: p, token, created: false });
    }
    // Bots are balanced among bots; people within the study's phase (pilot or live).
    let phase = if e.simulated { Phase::Simulated } else { tx.phase().await? };
    let prolific_pid = match admitted_platform_id(&state.study, phase, prolific_pid.as_deref()) {
        Ok(id) => id,
        Err(refused) => {
            tx.end_read().await?;
            return Err(refused);
        }
    };
    let counts = tx.balance_counts(&minutes_ago(state.study.active_window_minutes), &state.version, phase).await?;
    let per_condition: Vec<u64> = state.study.conditions.iter().map(|c| counts.iter().find(|(n, _)| n == &c.name).map_or(0, |(_, k)| *k as u64)).collect();
    let (chosen, option_seed) = {
        let mut rng = state.study_rng.lock().expect("study rng");
        (assign_condition(&per_condition, &mut *rng), rng.random::<i64>())
    };
    let condition = &state.study.conditions[chosen].name;
    // Rows of the Latin square go to a condition's participants in turn.
    let latin_row = tx.assigned_to(condition, &state.version, phase).await? as usize % state.latin_square.len();
    let round_order = state.latin_square[latin_row].iter().map(|&i| state.study.configurations[i].name.clone()).collect();
    let new = NewParticipant {
        code: participant_code(),
        token_hash: token_hash_new,
        round_order,
        option_seed,
        demographics,
        simulated: e.simulated,
        prolific_pid,
        study_id,
        session_hash: session_id.as_deref().map(hash_token),
        study_version: state.version.clone(),
        phase,
    };
    let id = tx.insert_participant(&new, condition, latin_row as i64).await?;
    let participant = tx.participant(id).await?;
    // The random control's draws are fixed at enrolment, as the order of the rounds is.
    for (round, name) in participant.rounds().iter().enumerate() {
        let Some(cfg) = state.study.configuration(name) else { continue };
        if let Some((seed, contexts)) = state.round_teaching(&participant, round as i64, cfg).draw {
            let counts: Vec<Vec<u8>> = contexts.iter().map(|c| c.counts.0.clone()).collect();
            tx.record_random_draw(id, round as i64, seed, &counts).await?;
        }
    }
    tx.commit().await?;
    tracing::info!(participant = %participant.code, condition = %participant.condition, "participant enrolled");
    Ok(Enrolled { participant, token, created: true })
}

/// A random code for exports and the admin side: never the platform id.
pub fn participant_code() -> String {
    const ALPHABET: &[u8] = b"ABCDEFGHJKLMNPQRSTUVWXYZ23456789";
    let mut rng = rand::rng();
    let s: String = (0..10).map(|_| ALPHABET[rng.random_range(0..ALPHABET.len())] as char).collect();
    format!("P{s}")
}

/// The rounds as the participant's own answers list them: numbered; named only for a
/// simulated participant, since a name gives away the answer to the strategy question.
pub fn rounds(p: &ParticipantRow) -> Vec<ParticipantRound> {
    p.rounds().iter().enumerate().map(|(index, configuration)| ParticipantRound { index, configuration: p.simulated.then(|| configuration.clone()) }).collect()
}

/// The rounds with their configurations, for the experimenter.
pub fn rounds_named(p: &ParticipantRow) -> Vec<RoundRef> {
    p.rounds().iter().enumerate().map(|(index, configuration)| RoundRef { index, configuration: configuration.clone() }).collect()
}

pub fn me_of(state: &Context, p: &ParticipantRow) -> Me {
    let pos = position(p);
    Me {
        participant_id: p.code.clone(),
        condition: p.condition.clone(),
        stage: pos.stage.as_str().to_string(),
        round: pos.stage.has_round().then_some(pos.round),
        rounds: rounds(p),
        progress: pos.progress(state.of(p).study.flow(p.rounds().len())),
        completion_code: p.completion_code.clone(),
        redirect_url: p.completion_code.as_ref().and_then(|c| state.of(p).study.completion_url.as_ref().map(|u| u.replace("{code}", c))),
    }
}

/// The participant holding a token (given as its hash), if any.
pub async fn participant_of_token(state: &Context, token_hash: &str) -> AppResult<Option<ParticipantRow>> {
    Ok(state.store.participant_by_token(token_hash).await?)
}

/// The participant as stored now (after a use case moved them on).
pub async fn participant_now(state: &Context, p: &ParticipantRow) -> AppResult<ParticipantRow> {
    state.store.participant_by_code(&p.code).await?.ok_or_else(|| AppError::not_found("no such participant"))
}

/// A returning participant of a platform id gets a new session (a new browser), once the
/// request proves to be them; `None` when no participant holds the id.
pub async fn resume(state: &Context, prolific_pid: &str, proof: Proof<'_>) -> AppResult<Option<Enrolled>> {
    let Some(pid) = normalised_platform_id(Some(prolific_pid))? else { return Ok(None) };
    let token = new_token();
    let owner = token_owner(state, proof).await?;
    let mut tx = state.store.begin().await?;
    let Some(holder) = tx.platform_holder(&pid).await? else {
        tx.end_read().await?;
        return Ok(None);
    };
    if !proves(&holder, proof, owner) {
        tx.end_read().await?;
        return Err(already_taken_part());
    }
    let p = holder.participant;
    tx.insert_session(p.id, &hash_token(&token)).await?;
    tx.touch(p.id).await?;
    tx.commit().await?;
    Ok(Some(Enrolled { participant: p, token, created: false }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn study(completion_url: &str, extra: &str) -> Study {
        let text = include_str!("../../study.toml")
            .replace("completion_url = \"\"", &format!("completion_url = \"{completion_url}\""))
            .replace("lab_mode = false", &format!("lab_mode = false\n{extra}"));
        Study::parse(&text).unwrap()
    }

    #[test]
    fn platform_ids_are_trimmed_and_case_folded() {
        assert_eq!(normalised_platform_id(Some("  5F1A2B3C4D5E6F7A8B9C0D1E ")).unwrap().as_deref(), Some("5f1a2b3c4d5e6f7a8b9c0d1e"));
        assert_eq!(normalised_platform_id(Some("PIDabc")).unwrap(), normalised_platform_id(Some("pidABC")).unwrap());
        assert_eq!(normalised_platform_id(Some("  ")).unwrap(), None);
        assert_eq!(normalised_platform_id(None).unwrap(), None);
        for bad in ["a b", "x\u{200b}", "<script>", &"a".repeat(65)] {
            assert!(normalised_platform_id(Some(bad)).is_err(), "{bad:?}");
        }
        assert!(is_prolific_id("5f1a2b3c4d5e6f7a8b9c0d1e"));
        for not in ["5f1a2b3c4d5e6f7a8b9c0d1e_x", "5f1a2b3c4d5e6f7a8b9c0d1", "5f1a2b3c4d5e6f7a8b9c0d1g", "5F1A2B3C4D5E6F7A8B9C0D1E"] {
            assert!(!is_prolific_id(not), "{not}");
        }
    }

    #[test]
    fn the_live_phase_admits_by_the_study_files_rule() {
        let prolific = study("https://app.prolific.com/submissions/complete?cc=C1", "");
        let code = |r: AppResult<Option<String>>| match r {
            Ok(id) => Ok(id),
            Err(AppError::Invalid { code, .. }) => Err(code),
            Err(e) => panic!("{e}"),
        };
        assert_eq!(code(admitted_platform_id(&prolific, Phase::Live, None)), Err("platform_id_required"));
        assert_eq!(code(admitted_platform_id(&prolific, Phase::Live, Some("5F1A2B3C4D5E6F7A8B9C0D1E"))), Ok(Some("5f1a2b3c4d5e6f7a8b9c0d1e".into())));
        // An id with something appended, or not Prolific's at all, is no Prolific id.
        assert_eq!(code(admitted_platform_id(&prolific, Phase::Live, Some("5f1a2b3c4d5e6f7a8b9c0d1e_x"))), Err("invalid_platform_id"));
        assert_eq!(code(admitted_platform_id(&prolific, Phase::Live, Some("tester"))), Err("invalid_platform_id"));
        // Pilots and bots enter as they are.
        assert_eq!(code(admitted_platform_id(&prolific, Phase::Pilot, None)), Ok(None));
        assert_eq!(code(admitted_platform_id(&prolific, Phase::Pilot, Some("Tester"))), Ok(Some("tester".into())));
        assert_eq!(code(admitted_platform_id(&prolific, Phase::Simulated, None)), Ok(None));
        // The lab: anonymous entry, by the file's choice.
        let lab = study("https://app.prolific.com/submissions/complete?cc=C1", "require_platform_id = false");
        assert_eq!(code(admitted_platform_id(&lab, Phase::Live, None)), Ok(None));
        // Without a platform nothing is required, and any id of the general form is taken.
        let plain = study("", "");
        assert_eq!(code(admitted_platform_id(&plain, Phase::Live, None)), Ok(None));
        assert_eq!(code(admitted_platform_id(&plain, Phase::Live, Some("Worker_7"))), Ok(Some("worker_7".into())));
        let other = study("https://sona.example/complete", "require_platform_id = true");
        assert_eq!(code(admitted_platform_id(&other, Phase::Live, None)), Err("platform_id_required"));
        assert_eq!(code(admitted_platform_id(&other, Phase::Live, Some("Worker_7"))), Ok(Some("worker_7".into())));
    }
}
