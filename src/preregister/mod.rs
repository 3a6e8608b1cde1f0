//! The pre-registration of a study, written from what the server runs: the study file (its
//! declared hypotheses, measures, conditions, checks, exclusion rules and sample), the
//! teaching bundle, the participants the database holds already, the power analysis of
//! `coteach simulate --power` and the hashes of the analysis scripts shipped with the
//! exports. Pure: `coteach preregister` (`src/cli/preregister.rs`) reads the inputs and
//! writes the files.
//!
//! The sections follow the AsPredicted questions in their order, each named with the part
//! of OSF's preregistration template it answers. Every sentence is built from an input, so
//! a pre-registration says what this server does with this study file.

pub mod document;
pub mod power;

use crate::analysis::results::{EXPLORATORY_BELOW, INTERACTION_FORMULA, PRIMARY_FORMULA, model_conditions};
use crate::app::questions::{EXPLICIT_STRATEGY_QUESTION, STRATEGY_QUESTION, UNTAUGHT_STRATEGY_QUESTION};
use crate::study::bundle::Bundle;
use crate::study::plan::{Bound, Correction, Measure, SamplePlan, TeachingMethod};
use crate::study::{Study, balanced_latin_square};
pub use document::{Block, Document, Section};
pub use power::PowerFile;
use serde::{Deserialize, Serialize};

/// The file names `coteach preregister` writes into its output directory.
pub const MARKDOWN_FILE: &str = "preregistration.md";
pub const HTML_FILE: &str = "preregistration.html";
pub const RECORD_FILE: &str = "preregistration.json";

/// Participants of one study version, by phase.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Tally {
    pub pilot: i64,
    pub live: i64,
    pub simulated: i64,
}

/// What the database holds already.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Collected {
    /// No database file at this path.
    NoDatabase(String),
    /// The database at `path`: this version's participants, and those of other versions
    /// (by fingerprint; `None` for participants from before versions were recorded).
    Database { path: String, this_version: Tally, other_versions: Vec<(Option<String>, Tally)> },
}

/// The record of a pre-registration, beside the document and in the database's settings:
/// what the dashboard compares the data's version with.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Record {
    /// The study version registered.
    pub fingerprint: String,
    /// When, in ISO-8601 UTC.
    pub registered_at: String,
    /// The analysis scripts shipped with the exports.
    pub scripts: Vec<ScriptHash>,
    /// The SHA-256 of the Markdown document written.
    pub document_sha256: String,
}

/// An analysis script shipped with the exports, by its hash.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ScriptHash {
    pub file: String,
    pub sha256: String,
}

/// What a pre-registration is written from.
pub struct Inputs<'a> {
    pub study: &'a Study,
    pub bundle: &'a Bundle,
    /// The study version's fingerprint (`study::version::version`).
    pub fingerprint: &'a str,
    pub collected: &'a Collected,
    pub power: Option<&'a PowerFile>,
    pub scripts: &'a [ScriptHash],
    /// When it is written, in ISO-8601 UTC.
    pub date: &'a str,
}

/// Why a study cannot be pre-registered as it stands.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Refusal {
    /// The study file declares no `[[hypotheses]]`.
    NoHypotheses,
    /// The study file declares no `[sample]`.
    NoSample,
    /// The power file is of another study (each difference in words).
    OtherPower(Vec<String>),
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Refusal::NoHypotheses => write!(
                f,
                "the study file declares no hypotheses: a pre-registration states the hypotheses it tests. Declare them as [[hypotheses]] tables (id, claim, measure, better, than or than_each; see the shipped study.toml) and run coteach preregister again"
            ),
            Refusal::NoSample => write!(
                f,
                "the study file declares no sample size: a pre-registration states how many participants it recruits and when it stops. Add a [sample] table with per_condition (completers per condition) and stopping_rule (in words); `coteach simulate --power` gives the n per condition for 80 % and 90 % power"
            ),
            Refusal::OtherPower(d) => {
                write!(f, "the power file is not of this study:")?;
                for line in d {
                    write!(f, "\n  - {line}")?;
                }
                write!(f, "\nRun `coteach simulate --power --power-out FILE` with this study file and give that FILE to --power")
            }
        }
    }
}

impl std::error::Error for Refusal {}

/// Checks what a pre-registration needs of the study file, before anything is computed.
pub fn check_study(study: &Study) -> Result<&SamplePlan, Refusal> {
    if !study.hypotheses_declared || study.hypotheses.is_empty() {
        return Err(Refusal::NoHypotheses);
    }
    study.sample.as_ref().ok_or(Refusal::NoSample)
}

/// The pre-registration document.
pub fn write(i: &Inputs) -> Result<Document, Refusal> {
    let sample = check_study(i.study)?;
    if let Some(p) = i.power {
        let d = p.differences(i.study, i.fingerprint);
        if !d.is_empty() {
            return Err(Refusal::OtherPower(d));
        }
    }
    let study = i.study;
    let mut preface = vec![Block::Paragraph(format!(
        "Written by coteach preregister on {} from the study file of study version {} (sha256 of its text {}), its teaching bundle (engine {}){}{}.",
        i.date,
        i.fingerprint,
        study.hash,
        i.bundle.engine,
        match i.collected {
            Collected::NoDatabase(path) => format!(", no database (none at {path})"),
            Collected::Database { path, .. } => format!(", the database {path}"),
        },
        match i.power {
            Some(p) => format!(" and the power analysis of coteach simulate --power (seed {}, {} replications)", p.seed, p.replications),
            None => " and no power analysis".into(),
        }
    ))];
    preface.push(Block::Paragraph(format!(
        "Design: {} conditions between participants ({}); within participants, {} rounds, one per configuration of the robot's rewards, in an order balanced by a Latin square.",
        study.conditions.len(),
        study.conditions.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(", "),
        study.configurations.len()
    )));
    Ok(Document {
        title: format!("Pre-registration: {}", study.title),
        preface,
        sections: vec![
            data_collected(i),
            hypotheses(study),
            dependent_variables(study),
            conditions(study, i.bundle),
            analyses(study),
            exclusions(study),
            sample_size(study, sample, i.power),
            other(i),
        ],
    })
}

fn plural(n: i64, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

fn tally_text(t: &Tally) -> String {
    format!("{} in the pilot, {} live and {} simulated", t.pilot, t.live, t.simulated)
}

fn data_collected(i: &Inputs) -> Section {
    let mut blocks = Vec::new();
    match i.collected {
        Collected::NoDatabase(path) => blocks.push(Block::Paragraph(format!("No data have been collected: there is no database file at {path}."))),
        Collected::Database { path, this_version, other_versions } => {
            let t = this_version;
            blocks.push(Block::Paragraph(if t.live > 0 {
                format!(
                    "Yes, live data: the database {path} holds {} of this study version ({}).",
                    plural(t.live, "live participant", "live participants"),
                    tally_text(t)
                )
            } else if t.pilot > 0 {
                format!(
                    "Pilot data only: the database {path} holds {} of this study version and no live participant. Pilot participants are kept apart from the live ones (their own phase, balanced apart) and are not part of the confirmatory analysis.",
                    plural(t.pilot, "pilot participant", "pilot participants")
                )
            } else {
                format!("No data have been collected: the database {path} holds no pilot or live participant of this study version.")
            }));
            if t.simulated > 0 {
                blocks.push(Block::Paragraph(format!(
                    "It also holds {} of this version (bots run through the server's API): they are not data and never count towards balance.",
                    plural(t.simulated, "simulated participant", "simulated participants")
                )));
            }
            if !other_versions.is_empty() {
                let rows = other_versions
                    .iter()
                    .map(|(v, t)| {
                        vec![
                            v.as_deref().map(crate::study::version::short).unwrap_or("(before versions were recorded)").to_string(),
                            t.pilot.to_string(),
                            t.live.to_string(),
                            t.simulated.to_string(),
                        ]
                    })
                    .collect();
                blocks.push(Block::Paragraph("Participants of other study versions, who ran another design and are not data of this pre-registration:".into()));
                blocks.push(Block::Table { head: vec!["study version".into(), "pilot".into(), "live".into(), "simulated".into()], rows });
            }
        }
    }
    Section { title: "1. Data collection: have any data been collected for this study already? (OSF: existing data)".into(), blocks }
}

fn correction_words(c: Correction) -> &'static str {
    match c {
        Correction::Holm => "Holm's step-down correction",
        Correction::Bonferroni => "the Bonferroni correction",
        Correction::None => "no correction for multiple testing",
    }
}

fn hypotheses(study: &Study) -> Section {
    let n = study.hypotheses.len();
    let mut blocks = vec![Block::Paragraph(format!(
        "{} confirmatory {}, as the study file declares {}. Each is tested one-sided in its stated direction at alpha {}, the family of {} adjusted by {}.",
        n,
        if n == 1 { "hypothesis" } else { "hypotheses" },
        if n == 1 { "it" } else { "them" },
        study.analysis.alpha,
        n,
        correction_words(study.analysis.correction)
    ))];
    for h in &study.hypotheses {
        blocks.push(Block::Heading(h.id.clone()));
        let mut fields = vec![
            ("Claim".to_string(), h.claim.clone()),
            ("Measure".to_string(), h.measure.describe()),
            ("Predicted higher".to_string(), h.better.join(", ")),
            (if h.than.len() > 1 { "Than each of" } else { "Than" }.to_string(), h.than.iter().map(|g| g.join(", ")).collect::<Vec<_>>().join("; ")),
            ("Test".to_string(), h.test_text()),
            ("Alpha".to_string(), study.analysis.alpha.to_string()),
            ("Correction".to_string(), study.analysis.correction.word().to_string()),
        ];
        if h.than.len() > 1 {
            fields.push((
                "Intersection-union test".to_string(),
                format!("{} supported only if every one of its {} one-sided comparisons is; its p is the largest of theirs", h.id, h.than.len()),
            ));
        }
        blocks.push(Block::Fields(fields));
    }
    Section { title: "2. Hypotheses: what is the main question being asked or hypothesis being tested? (OSF: hypotheses)".into(), blocks }
}

fn dependent_variables(study: &Study) -> Section {
    let rounds = study.configurations.len();
    let s = &study.survey;
    let mut blocks = vec![
        Block::Heading("performance_ratio".into()),
        Block::Paragraph(format!(
            "Performance ratio: in each round's game, the team's score over the optimal score of that game (the best joint play for the round's rewards, discount {}); a participant's measure is the mean over their {} round games, the practice game left out.",
            study.gamma.value(),
            rounds
        )),
        Block::Heading("strategy_accuracy".into()),
        Block::Paragraph(format!(
            "Strategy accuracy: after each round's game the participant chooses the strategy of the round among the {} configurations' strategy sentences, in an order seeded per participant; a participant's measure is the share of their {} answers that name the round's configuration. The question reads \"{}\" after demonstrations, \"{}\" after the score sheet alone and \"{}\" without teaching.",
            rounds, rounds, STRATEGY_QUESTION, EXPLICIT_STRATEGY_QUESTION, UNTAUGHT_STRATEGY_QUESTION
        )),
        Block::Table {
            head: vec!["configuration".into(), "strategy sentence".into()],
            rows: study.configurations.iter().map(|c| vec![c.name.clone(), c.strategy.clone()]).collect(),
        },
        Block::Heading("Questionnaire scales".into()),
        Block::Paragraph(format!(
            "At the end, agreement items on a scale from {} ({}) to {} ({}), in an order seeded per participant. Reversed items are scored ({} + {}) - answer, i.e. {} - answer. A participant's score on a scale is the mean of its items' scores; a hypothesis on several scales compares the mean of those scales.",
            s.min,
            s.min_label,
            s.max,
            s.max_label,
            s.min,
            s.max,
            s.min + s.max
        )),
    ];
    let mut rows = Vec::new();
    for scale in s.scales() {
        for it in s.items.iter().filter(|it| !it.is_attention() && it.scale == scale) {
            rows.push(vec![scale.clone(), it.id.clone(), it.text.clone(), if it.reverse { "yes".into() } else { "no".into() }]);
        }
    }
    blocks.push(Block::Table { head: vec!["scale".into(), "item".into(), "text".into(), "reversed".into()], rows });
    let attention: Vec<_> = s.items.iter().filter_map(|it| Some((it, it.attention.as_ref()?))).collect();
    if !attention.is_empty() {
        blocks.push(Block::Paragraph(format!(
            "{} attention {}, shown among the others and counted in no scale; an answer outside the passing answers fails it:",
            attention.len(),
            if attention.len() == 1 { "item" } else { "items" }
        )));
        blocks.push(Block::Table {
            head: vec!["item".into(), "text".into(), "passing answers".into()],
            rows: attention.iter().map(|(it, pass)| vec![it.id.clone(), it.text.clone(), pass.iter().map(|p| p.to_string()).collect::<Vec<_>>().join(", ")]).collect(),
        });
    }
    let used: Vec<String> = study
        .hypotheses
        .iter()
        .map(|h| {
            format!(
                "{}: {}",
                h.id,
                match &h.measure {
                    Measure::PerformanceRatio => "performance_ratio".to_string(),
                    Measure::StrategyAccuracy => "strategy_accuracy".to_string(),
                    Measure::Scales(v) => v.join(" + "),
                }
            )
        })
        .collect();
    blocks.push(Block::Paragraph(format!("The hypotheses' measures: {}.", used.join("; "))));
    Section { title: "3. Dependent variables: describe the key dependent variable(s) and how they will be measured (OSF: measured variables, indices)".into(), blocks }
}

fn method_words(m: TeachingMethod) -> String {
    match m {
        TeachingMethod::Demonstrations { complexity } => {
            format!(
                "demonstrations: before each round's game, the machine-teaching (SCOT) set of example games of complexity {complexity} (at most {complexity} objects of each kind)"
            )
        }
        TeachingMethod::ScoreSheet => {
            "score sheet: each agent's reward per kind and the step cost, shown before each round's game and kept visible during it; no demonstrations".into()
        }
        TeachingMethod::None => "no teaching: from each round's start straight to the game".into(),
        TeachingMethod::Random { complexity } => format!(
            "random demonstrations: as many example games as the SCOT set of complexity {complexity} has, of tables drawn at random among those of complexity {complexity} (a seed per participant and round)"
        ),
        TeachingMethod::DemonstrationsAndSheet { complexity } => {
            format!("demonstrations and the score sheet: the SCOT set of complexity {complexity}, and the score sheet kept visible during the game")
        }
    }
}

fn table_text(study: &Study, counts: &[u8]) -> String {
    study.kinds.names().iter().zip(counts).map(|(k, n)| format!("{n} {k}")).collect::<Vec<_>>().join(", ")
}

fn conditions(study: &Study, bundle: &Bundle) -> Section {
    let kinds = study.kinds.names();
    let mut blocks = vec![Block::Paragraph(format!(
        "{} conditions, between participants; each participant is assigned to one (section 8) and plays {} rounds in it:",
        study.conditions.len(),
        study.configurations.len()
    ))];
    blocks.push(Block::Table {
        head: vec!["condition".into(), "teaching method".into()],
        rows: study.conditions.iter().map(|c| vec![c.name.clone(), method_words(c.method)]).collect(),
    });
    let shown: Vec<_> = study.conditions.iter().filter(|c| c.method.complexity().is_some()).collect();
    if !shown.is_empty() {
        blocks.push(Block::Paragraph(format!(
            "The teaching sets, from the teaching bundle: per condition and configuration, the demonstrations shown, their steps, and the largest loss a learner of the shown demonstrations keeps over the tables of that complexity (0: the set teaches the strategy exactly; epsilon {}).",
            study.epsilon
        )));
        let mut rows = Vec::new();
        for c in &shown {
            let k = c.method.complexity().expect("filtered");
            for cfg in &bundle.configurations {
                let Some(level) = cfg.levels.iter().find(|l| l.k == k) else { continue };
                let random = matches!(c.method, TeachingMethod::Random { .. });
                rows.push(vec![
                    c.name.clone(),
                    cfg.name.clone(),
                    k.to_string(),
                    level.demonstrations.len().to_string(),
                    if random { "drawn per participant".into() } else { level.demonstrated_steps.to_string() },
                    if random { "not computed (random tables)".into() } else { format!("{:.4}", level.loss_max) },
                ]);
            }
        }
        blocks.push(Block::Table { head: vec!["condition".into(), "configuration".into(), "k".into(), "demonstrations".into(), "steps".into(), "max loss".into()], rows });
    }
    blocks.push(Block::Paragraph(format!(
        "The rounds (within participants), one per configuration: the robot's and the participant's rewards per object picked ({}), then the step cost; the table at the game's start; the steps of the game.",
        kinds.iter().flat_map(|k| [format!("human picks {k}")]).chain(kinds.iter().map(|k| format!("robot picks {k}"))).collect::<Vec<_>>().join(", ")
    )));
    blocks.push(Block::Table {
        head: vec!["configuration".into(), "weights".into(), "table".into(), "steps".into(), "strategy".into()],
        rows: study
            .configurations
            .iter()
            .map(|c| {
                vec![
                    c.name.clone(),
                    c.weights.as_slice().iter().map(|w| w.to_string()).collect::<Vec<_>>().join(", "),
                    table_text(study, &c.game.counts.0),
                    c.game.horizon.to_string(),
                    c.strategy.clone(),
                ]
            })
            .collect(),
    });
    let p = &study.practice;
    blocks.push(Block::Paragraph(format!(
        "Before the rounds everyone plays the practice game {} ({}, {} steps; weights {}), without teaching; it is not analysed.",
        p.name,
        table_text(study, &p.game.counts.0),
        p.game.horizon,
        p.weights.as_slice().iter().map(|w| w.to_string()).collect::<Vec<_>>().join(", ")
    )));
    Section { title: "4. Conditions: how many and which conditions will participants be assigned to? (OSF: manipulated variables, study design)".into(), blocks }
}

fn analyses(study: &Study) -> Section {
    let reference = model_conditions(study).into_iter().next().unwrap_or_default();
    let blocks = vec![
        Block::Heading("Confirmatory".into()),
        Block::Paragraph(format!(
            "The declared hypotheses ({}), on the completers: participants of this study version in the live phase who finished every round and the questionnaire, excluded ones left out. The unit is the participant (their measure from section 3). Each side of a hypothesis is the equally weighted mean of its conditions' means; the sides are compared by a one-sided Welch-type contrast with Satterthwaite's degrees of freedom. A hypothesis against several groups is an intersection-union test: every comparison one-sided, the hypothesis's p the largest of theirs. The family's p values are adjusted by {} ({}); a hypothesis is supported when its estimate is in the predicted direction and its adjusted p is below alpha {}. An estimate of the other sign is reported as opposite to the prediction, whatever its p.",
            study.hypotheses.iter().map(|h| h.id.as_str()).collect::<Vec<_>>().join(", "),
            correction_words(study.analysis.correction),
            study.analysis.correction.word(),
            study.analysis.alpha
        )),
        Block::Heading("Exploratory".into()),
        Block::Paragraph("Everything else the dashboard and the analysis page show, reported as exploratory:".into()),
        Block::Paragraph(format!(
            "The linear mixed model of every finished round of the completers (REML; references the condition {reference}, the configuration first in byte order of its name, the first position), with Wald z tests and Satterthwaite t tests:"
        )),
        Block::Code(PRIMARY_FORMULA.to_string()),
        Block::Paragraph("The condition by configuration interaction, tested against that model by the likelihood ratio of both models refitted by maximum likelihood:".into()),
        Block::Code(INTERACTION_FORMULA.to_string()),
        Block::Paragraph("And:".into()),
        Block::List(vec![
            "for each hypothesis, the two-sided Welch, Mann-Whitney U, ANOVA and Kruskal-Wallis tests, and the effect sizes (Hedges' g for one condition against one, the standardised contrast otherwise)".into(),
            "the means by condition of every measure and scale with 95% t intervals (the dashboard's figures), Cronbach's alpha of each scale with Feldt's interval, the share of rounds at the ceiling (performance ratio 1), the participant flow and the attrition by condition".into(),
            format!("any result of a group with fewer than {EXPLORATORY_BELOW} participants, which the analysis page labels exploratory"),
        ]),
        Block::Paragraph(
            "The analysis scripts shipped with the exports (analysis.py and analysis.R, their SHA-256 in section 8) compute the same tests from the exported files; the mixed models as lme4/lmerTest and statsmodels fit them.".into(),
        ),
    ];
    Section {
        title: "5. Analyses: specify exactly which analyses you will conduct to examine the main question/hypothesis (OSF: analysis plan, inference criteria)".into(),
        blocks,
    }
}

fn exclusions(study: &Study) -> Section {
    let mut blocks = Vec::new();
    if study.exclusions.is_empty() {
        blocks.push(Block::Paragraph("The study file declares no exclusion rules: every completer is analysed unless the experimenter excludes them by hand (below).".into()));
    } else {
        blocks.push(Block::Paragraph(format!(
            "{} exclusion rules, fixed in the study file and applied to every participant alike when they finish; a participant is excluded when they break any of them. The time measures apply to people only.",
            study.exclusions.len()
        )));
        blocks.push(Block::Table {
            head: vec!["rule".into(), "reason".into(), "excluded when".into()],
            rows: study
                .exclusions
                .iter()
                .map(|r| {
                    let when = match r.bound {
                        Bound::Flag => r.measure.describe().to_string(),
                        _ => format!("{}: {}", r.measure.describe(), r.bound_text()),
                    };
                    vec![r.id.clone(), r.reason.clone(), when]
                })
                .collect(),
        });
    }
    match &study.comprehension {
        Some(c) => {
            blocks.push(Block::Paragraph(format!(
                "Comprehension check ([checks]): after the practice game, {} multiple-choice questions on the game's rules. A wrong answer shows the instructions that explain it again; a participant who has not answered every question right after {} attempts is screened out: asked to return the submission{}, never counted towards balance, kept in the data as screened out and not analysed.",
                c.items.len(),
                c.max_attempts,
                c.screened_out_code.as_deref().map(|code| format!(" (completion code {code})")).unwrap_or_default()
            )));
            blocks.push(Block::Table {
                head: vec!["question".into(), "text".into(), "correct answer".into()],
                rows: c.items.iter().map(|q| vec![q.id.clone(), q.question.clone(), q.options[q.correct].clone()]).collect(),
            });
        }
        None => blocks.push(Block::Paragraph("The study file declares no comprehension check ([checks]).".into())),
    }
    blocks.push(Block::Paragraph(
        "Participants who stop part-way are not analysed; the attrition by condition is reported. The experimenter can exclude a participant by hand with a reason, which the audit log keeps and the exports show. Pilot and simulated participants are not analysed.".into(),
    ));
    Section { title: "6. Outliers and exclusions: describe exactly how outliers will be defined and handled (OSF: data exclusion, missing data)".into(), blocks }
}

fn sample_size(study: &Study, sample: &SamplePlan, power: Option<&PowerFile>) -> Section {
    let conditions = study.conditions.len() as u32;
    let mut blocks = vec![
        Block::Fields(vec![
            ("Participants per condition".into(), sample.per_condition.to_string()),
            ("Conditions".into(), conditions.to_string()),
            ("Participants in all".into(), (sample.per_condition * conditions).to_string()),
            ("Stopping rule".into(), sample.stopping_rule.clone()),
        ]),
        Block::Paragraph(format!(
            "The number counts completers per condition: participants who finished every round and the questionnaire and were not excluded (section 6). The server balances new participants across the {conditions} conditions (section 8)."
        )),
    ];
    match power {
        None => blocks.push(Block::Paragraph("No power analysis accompanies this pre-registration.".into())),
        Some(p) => {
            blocks.push(Block::Paragraph(format!(
                "Justification: a simulation of the declared plan (coteach simulate --power; seed {}; R = {} replications at each n; the declared hypotheses and exclusion rules, alpha {} after {} correction; {:.1} s). A pool of simulated participants took the study through the server (its assignment, teaching, games, questions and declared exclusions); each replication draws n of its finishers per condition with replacement and tests the hypotheses as the dashboard does; the table gives the share of replications that supported each hypothesis, with its Monte Carlo 95% interval:",
                p.seed, p.replications, p.alpha, p.correction, p.seconds
            )));
            let mut head = vec!["n per condition".to_string()];
            head.extend(p.hypotheses.iter().map(|h| h.id.clone()));
            let rows = p
                .grid
                .iter()
                .map(|n| {
                    let mut row = vec![n.to_string()];
                    row.extend(
                        p.hypotheses.iter().map(|h| h.support.iter().find(|s| s.n == *n).map(|s| format!("{:.2} [{:.2}, {:.2}]", s.share, s.low, s.high)).unwrap_or_default()),
                    );
                    row
                })
                .collect();
            blocks.push(Block::Table { head, rows });
            let largest = p.grid.iter().max().copied().unwrap_or(0);
            let reach = |n: Option<u32>| n.map(|n| n.to_string()).unwrap_or_else(|| format!("not reached up to {largest}"));
            blocks.push(Block::Table {
                head: vec!["hypothesis".into(), "n per condition for 80 % power".into(), "n per condition for 90 % power".into()],
                rows: p.hypotheses.iter().map(|h| vec![h.id.clone(), reach(h.n_for_80), reach(h.n_for_90)]).collect(),
            });
            if p.grid.contains(&sample.per_condition) {
                let at: Vec<String> =
                    p.hypotheses.iter().filter_map(|h| h.support.iter().find(|s| s.n == sample.per_condition).map(|s| format!("{} {:.2}", h.id, s.share))).collect();
                blocks.push(Block::Paragraph(format!("At the declared {} per condition the simulated power is {}.", sample.per_condition, at.join(", "))));
            }
            if !p.bots.is_empty() {
                blocks.push(Block::Paragraph("The simulated participants differ from each other: each draws its parameters from these distributions:".into()));
                blocks.push(Block::Table {
                    head: vec!["parameter".into(), "distribution".into()],
                    rows: p.bots.iter().map(|(k, v)| vec![k.clone(), v.as_str().map(str::to_string).unwrap_or_else(|| v.to_string())]).collect(),
                });
            }
        }
    }
    Section { title: "7. Sample size: how many observations will be collected and how will the number be determined? (OSF: sample size, rationale, stopping rule)".into(), blocks }
}

fn other(i: &Inputs) -> Section {
    let study = i.study;
    let square = balanced_latin_square(study.configurations.len());
    let mut blocks = vec![
        Block::Heading("Assignment to conditions".into()),
        Block::Paragraph(format!(
            "Each new participant is assigned to the condition with the fewest participants who count for balance (completed, or active within the last {} minutes), counted among participants of the same study version and phase: pilot and live participants are balanced apart, and simulated participants never count. Ties are broken at random. A participant screened out by the comprehension check counts in neither.",
            study.active_window_minutes
        )),
        Block::Heading("Order of the rounds".into()),
        Block::Paragraph(format!(
            "The {} rounds follow a balanced Latin square (Williams design) of {} rows: every configuration is played once in each position and follows every other equally often. The participants of a condition get its rows in turn, in the order they are assigned.",
            study.configurations.len(),
            square.len()
        )),
        Block::Table {
            head: std::iter::once("row".to_string()).chain((1..=study.configurations.len()).map(|p| format!("round {p}"))).collect(),
            rows: square.iter().enumerate().map(|(r, row)| std::iter::once((r + 1).to_string()).chain(row.iter().map(|&c| study.configurations[c].name.clone())).collect()).collect(),
        },
        Block::Heading("Study version".into()),
        Block::Paragraph(
            "The fingerprint of the study version registered: the SHA-256 of what changes the meaning of the data (the game, the conditions, the configurations, the questionnaire, the declared plan and the teaching bundle's demonstrations). The server records it with every participant and refuses to serve a changed study file into the same database unless it is registered as a new version.".into(),
        ),
        Block::Code(i.fingerprint.to_string()),
        Block::Heading("Analysis scripts".into()),
        Block::Paragraph("The analysis scripts shipped with the exports, by SHA-256:".into()),
        Block::Table { head: vec!["script".into(), "SHA-256".into()], rows: i.scripts.iter().map(|h| vec![h.file.clone(), h.sha256.clone()]).collect() },
    ];
    if let Some(c) = &study.comprehension {
        blocks.push(Block::Heading("Before the rounds".into()));
        blocks.push(Block::Paragraph(format!(
            "Consent, the instructions, the practice game and the comprehension check of {} questions; after the rounds the questionnaire of {} items and the completion page.",
            c.items.len(),
            study.survey.items.len()
        )));
    }
    Section { title: "8. Anything else you would like to pre-register (OSF: randomization, other)".into(), blocks }
}

/// The record of a pre-registration written now.
pub fn record(i: &Inputs, markdown: &str) -> Record {
    use sha2::{Digest, Sha256};
    Record {
        fingerprint: i.fingerprint.to_string(),
        registered_at: i.date.to_string(),
        scripts: i.scripts.to_vec(),
        document_sha256: hex::encode(Sha256::digest(markdown.as_bytes())),
    }
}

/// The SHA-256 of each analysis script shipped with the exports.
pub fn script_hashes() -> Vec<ScriptHash> {
    use sha2::{Digest, Sha256};
    crate::analysis::scripts::ANALYSIS_SCRIPTS.iter().map(|(name, text)| ScriptHash { file: name.to_string(), sha256: hex::encode(Sha256::digest(text.as_bytes())) }).collect()
}

#[cfg(test)]
mod tests;
