//! Study versions: a fingerprint of what a participant ran (the parsed study and its teaching
//! bundle), and a summary of it from which the changes between two versions are described.
//!
//! The fingerprint covers what changes the meaning of the data: the kinds, the discount,
//! epsilon and k_max, the conditions, the practice and every configuration (weights, start
//! counts, horizon, strategy sentence), the demographic questions, the survey (scale and
//! items) and the teaching bundle's demonstrations. Text that does not (the title, the
//! consent text, the completion URL, the estimated minutes, the active window) and the
//! file's bytes (comments, layout) are left out, so fixing a typo in the consent text does
//! not start a new version.

use super::bundle::Bundle;
use super::file::{Condition, Configuration, DemographicKind, Study, default_hypotheses};
use super::plan::{AnalysisPlan, TeachingMethod};
use serde_json::{Value, json};
use sha2::{Digest, Sha256};

fn configuration(c: &Configuration) -> Value {
    json!({
        "name": c.name,
        "weights": c.weights.as_slice(),
        "counts": c.game.counts.0,
        "horizon": c.game.horizon,
        "strategy": c.strategy,
    })
}

/// What a version is made of, as stored with it (`study_versions.summary`).
pub fn summary(study: &Study, bundle: &Bundle) -> Value {
    // What participants are shown: each teaching set's demonstrations. The engine's name, the
    // file's hash and the solver's figures (learner weights, objective) are left out, so that
    // a new engine that shows the same demonstrations is the same version.
    let teaching = serde_json::to_string(&json!(
        bundle
            .configurations
            .iter()
            .map(|c| json!({ "name": c.name, "levels": c.levels.iter().map(|l| json!({ "k": l.k, "demonstrations": l.demonstrations })).collect::<Vec<_>>() }))
            .collect::<Vec<_>>()
    ))
    .expect("bundle serialises");
    let mut v = json!({
        "kinds": study.kinds.names(),
        "gamma": study.gamma.value(),
        "epsilon": study.epsilon,
        "k_max": study.k_max,
        "conditions": study.conditions.iter().map(condition).collect::<Vec<_>>(),
        "practice": configuration(&study.practice),
        "configurations": study.configurations.iter().map(configuration).collect::<Vec<_>>(),
        "demographics": study.demographics.iter().map(|d| json!({
            "id": d.id,
            "choices": match &d.kind { DemographicKind::Number => Value::Null, DemographicKind::Choice(c) => json!(c) },
        })).collect::<Vec<_>>(),
        "survey": {
            "min": study.survey.min,
            "max": study.survey.max,
            "items": study.survey.items.iter().map(|i| {
                let mut item = json!({ "id": i.id, "scale": i.scale, "text": i.text, "reverse": i.reverse });
                if let Some(pass) = &i.attention {
                    item["attention"] = json!(pass);
                }
                item
            }).collect::<Vec<_>>(),
        },
        "teaching_bundle": hex::encode(Sha256::digest(teaching.as_bytes())),
    });
    // The declared plan, each part only where the file has one that differs from what a
    // file without a declared plan meant, so that such a file keeps its fingerprint.
    if let Some(c) = &study.comprehension {
        v["comprehension"] = json!(c);
    }
    if !study.exclusions.is_empty() {
        v["exclusions"] = json!(study.exclusions);
    }
    if study.hypotheses != default_hypotheses(&study.conditions, &study.survey) {
        v["hypotheses"] = json!(study.hypotheses);
    }
    if study.analysis != AnalysisPlan::default() {
        v["analysis"] = json!(study.analysis);
    }
    // The declared sample (`[sample]`) is part of the plan a pre-registration states; a file
    // without one keeps its fingerprint.
    if let Some(sample) = &study.sample {
        v["sample"] = json!(sample);
    }
    // Who may enrol changes who is in the data; a file that leaves it at its default (every
    // file written before the setting existed) keeps its fingerprint.
    if study.require_platform_id != study.requires_platform_id_by_default() {
        v["require_platform_id"] = json!(study.require_platform_id);
    }
    v
}

/// A condition as files before teaching methods wrote it (name and complexity, null for the
/// score sheet), with the method named for the methods they did not have.
fn condition(c: &Condition) -> Value {
    match c.method {
        TeachingMethod::Demonstrations { complexity } => json!({ "name": c.name, "complexity": complexity }),
        TeachingMethod::ScoreSheet => json!({ "name": c.name, "complexity": null }),
        m => json!({ "name": c.name, "method": m.word(), "complexity": m.complexity() }),
    }
}

/// The fingerprint of a summary: sha256 of its JSON text, in hex.
pub fn fingerprint_of(summary: &Value) -> String {
    hex::encode(Sha256::digest(summary.to_string().as_bytes()))
}

/// The study's version: its fingerprint and summary.
pub fn version(study: &Study, bundle: &Bundle) -> (String, Value) {
    let s = summary(study, bundle);
    (fingerprint_of(&s), s)
}

/// A short form of a fingerprint for pages and messages.
pub fn short(fingerprint: &str) -> &str {
    &fingerprint[..fingerprint.len().min(12)]
}

fn named(v: &Value, key: &str) -> Vec<(String, Value)> {
    v[key].as_array().map(|a| a.iter().map(|x| (x["name"].as_str().or(x["id"].as_str()).unwrap_or("").to_string(), x.clone())).collect()).unwrap_or_default()
}

fn list_changes(out: &mut Vec<String>, what: &str, old: &[(String, Value)], new: &[(String, Value)], fields: &[&str]) {
    for (name, _) in old.iter().filter(|(n, _)| !new.iter().any(|(m, _)| m == n)) {
        out.push(format!("{what} {name} removed"));
    }
    for (name, _) in new.iter().filter(|(n, _)| !old.iter().any(|(m, _)| m == n)) {
        out.push(format!("{what} {name} added"));
    }
    for (name, a) in old {
        if let Some((_, b)) = new.iter().find(|(m, _)| m == name) {
            for f in fields {
                if a[*f] != b[*f] {
                    out.push(format!("{what} {name}: {f} {} -> {}", a[*f], b[*f]));
                }
            }
        }
    }
    let order = |l: &[(String, Value)]| l.iter().map(|(n, _)| n.clone()).filter(|n| old.iter().any(|(m, _)| m == n) && new.iter().any(|(m, _)| m == n)).collect::<Vec<_>>();
    if order(old) != order(new) {
        out.push(format!("{what}s reordered"));
    }
}

/// The differences between two summaries, one line each (empty when they are the same).
pub fn changes(old: &Value, new: &Value) -> Vec<String> {
    let mut out = Vec::new();
    for key in ["kinds", "gamma", "epsilon", "k_max"] {
        if old[key] != new[key] {
            out.push(format!("{key}: {} -> {}", old[key], new[key]));
        }
    }
    list_changes(&mut out, "condition", &named(old, "conditions"), &named(new, "conditions"), &["method", "complexity"]);
    let cfg_fields = ["weights", "counts", "horizon", "strategy"];
    for f in cfg_fields {
        if old["practice"][f] != new["practice"][f] {
            out.push(format!("practice: {f} {} -> {}", old["practice"][f], new["practice"][f]));
        }
    }
    list_changes(&mut out, "configuration", &named(old, "configurations"), &named(new, "configurations"), &cfg_fields);
    list_changes(&mut out, "demographic", &named(old, "demographics"), &named(new, "demographics"), &["choices"]);
    for key in ["min", "max"] {
        if old["survey"][key] != new["survey"][key] {
            out.push(format!("survey scale {key}: {} -> {}", old["survey"][key], new["survey"][key]));
        }
    }
    list_changes(&mut out, "survey item", &named(&old["survey"], "items"), &named(&new["survey"], "items"), &["scale", "text", "reverse", "attention"]);
    if old["comprehension"] != new["comprehension"] {
        out.push("the comprehension check changed".into());
    }
    list_changes(&mut out, "exclusion rule", &named(old, "exclusions"), &named(new, "exclusions"), &["reason", "measure", "bound"]);
    list_changes(&mut out, "hypothesis", &named(old, "hypotheses"), &named(new, "hypotheses"), &["claim", "measure", "better", "than"]);
    if old["analysis"] != new["analysis"] {
        out.push(format!("analysis: {} -> {}", old["analysis"], new["analysis"]));
    }
    if old["sample"] != new["sample"] {
        out.push(format!("sample: {} -> {}", old["sample"], new["sample"]));
    }
    if old["teaching_bundle"] != new["teaching_bundle"] && out.is_empty() {
        out.push("the teaching bundle's demonstrations changed".into());
    }
    if out.is_empty() && old != new {
        out.push("the study changed".into());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn changes_name_what_changed() {
        let a = json!({"kinds": ["duck"], "gamma": 1.0, "conditions": [{"name": "easy", "complexity": 1}, {"name": "explicit", "complexity": null}],
            "practice": {}, "configurations": [{"name": "alpha", "weights": [1.0, 2.0]}], "survey": {"min": 1, "max": 7, "items": [{"id": "q1", "text": "x"}]}});
        let mut b = a.clone();
        assert!(changes(&a, &b).is_empty());
        b["configurations"][0]["weights"] = json!([1.0, 3.0]);
        b["conditions"].as_array_mut().unwrap().push(json!({"name": "hard", "complexity": 3}));
        b["survey"]["items"][0]["text"] = json!("y");
        let c = changes(&a, &b);
        assert!(c.iter().any(|l| l.starts_with("configuration alpha: weights")), "{c:?}");
        assert!(c.contains(&"condition hard added".to_string()), "{c:?}");
        assert!(c.iter().any(|l| l.starts_with("survey item q1: text")), "{c:?}");
        assert_ne!(fingerprint_of(&a), fingerprint_of(&b));
        let mut c = a.clone();
        c["sample"] = json!({"per_condition": 40, "stopping_rule": "at 40"});
        assert_eq!(changes(&a, &c), [r#"sample: null -> {"per_condition":40,"stopping_rule":"at 40"}"#]);
    }
}

#[cfg(test)]
mod shipped {
    use super::*;

    /// A study file without a declared plan (the shipped study before it had one), its fingerprint
    /// pinned: it parses to the same design under the declared-plan parser, with the paper's
    /// H1-H3 as its hypotheses, and what goes into a fingerprint may change only on purpose
    /// (a running study whose fingerprint changes must be registered again as a new version).
    #[test]
    fn a_study_file_of_the_second_round_keeps_its_fingerprint() {
        let study = Study::parse(include_str!("../../tests/fixtures/study_round2.toml")).unwrap();
        assert!(!study.hypotheses_declared);
        let ids: Vec<&str> = study.hypotheses.iter().map(|h| h.id.as_str()).collect();
        assert_eq!(ids, ["H1", "H2", "H3"]);
        assert_eq!(study.hypotheses[2].measure, crate::study::plan::Measure::Scales(vec!["learning".into()]));
        assert!(study.comprehension.is_none() && study.exclusions.is_empty());
        let (bundle, _) = crate::study::bundle::compute(&study, study.k_max, |_, _| {}).unwrap();
        let (fingerprint, _) = version(&study, &bundle);
        assert_eq!(fingerprint, "1a139b38212aa0c90127784ebb9860eca01519146da6fcc31f5a9a128bf22992");
    }
}
