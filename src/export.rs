//! The CSV exports: long, tidy tables with one header row, ISO-8601 UTC times, `NA` for
//! missing values, TRUE/FALSE for logicals, a random participant code instead of platform
//! ids, and text cells a spreadsheet would run as a formula neutralised. Each table is
//! written a page of rows at a time into a `Sink`, so neither the server nor the `export`
//! command holds a whole table in memory.

use crate::game::{Counts, PolicyTable, State};
use crate::store::Store;
use crate::study::Study;
use crate::study::bundle::Bundle;
use crate::study::results::SimulatedFilter;
use std::collections::HashMap;

const PAGE: i64 = 500;

/// The zip of every analysis table and the codebook.
pub const ZIP_NAME: &str = "coteach-export.zip";

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Table {
    Participants,
    Rounds,
    Turns,
    Survey,
    Codebook,
    PlatformIds,
}

impl Table {
    /// The analysis tables and the codebook, as the zip holds them.
    pub const ANALYSIS: [Table; 5] = [Table::Participants, Table::Rounds, Table::Turns, Table::Survey, Table::Codebook];

    pub fn file_name(self) -> &'static str {
        match self {
            Table::Participants => "participants.csv",
            Table::Rounds => "rounds.csv",
            Table::Turns => "turns.csv",
            Table::Survey => "survey.csv",
            Table::Codebook => "codebook.csv",
            Table::PlatformIds => "platform_ids_CONFIDENTIAL.csv",
        }
    }

    pub fn parse(name: &str) -> Option<Table> {
        [Table::Participants, Table::Rounds, Table::Turns, Table::Survey, Table::Codebook, Table::PlatformIds]
            .into_iter()
            .find(|t| t.file_name() == name || t.file_name().trim_end_matches(".csv") == name.trim_end_matches(".csv"))
    }
}

/// Where CSV bytes go: an HTTP body channel or a file.
pub enum Sink {
    Channel(tokio::sync::mpsc::Sender<Result<Vec<u8>, std::io::Error>>),
    File(std::fs::File),
}

impl Sink {
    async fn send(&mut self, bytes: Vec<u8>) -> anyhow::Result<()> {
        match self {
            Sink::Channel(tx) => tx.send(Ok(bytes)).await.map_err(|_| anyhow::anyhow!("the client went away")),
            Sink::File(f) => {
                use std::io::Write;
                f.write_all(&bytes)?;
                Ok(())
            }
        }
    }
}

/// One column: name, type, description (the codebook is made from these).
struct Column(&'static str, &'static str, &'static str);

const PARTICIPANT_COLUMNS: &[Column] = &[
    Column("participant", "string", "random participant code (never a recruiting-platform id)"),
    Column("condition", "factor", "between-subjects condition: a demonstration complexity (e.g. easy, medium, hard) or explicit (score sheet)"),
    Column("latin_row", "integer", "row of the balanced Latin square that ordered the rounds (0-based)"),
    Column("round_order", "string", "configurations in the order played, separated by |"),
    Column("stage", "factor", "where the participant is or ended: practice, teaching, game, strategy, survey, completion, done"),
    Column("current_round", "integer", "round of the current stage (0-based); NA outside rounds"),
    Column("status", "factor", "completed, active (seen within the active window) or abandoned"),
    Column("simulated", "logical", "TRUE for a simulated participant (bot)"),
    Column("excluded", "logical", "TRUE when the experimenter excluded the participant; statistics leave them out"),
    Column("exclusion_reason", "string", "the experimenter's reason for excluding; NA when not excluded"),
    Column("created_at", "datetime", "consent given (ISO-8601, UTC)"),
    Column("completed_at", "datetime", "completion code issued (ISO-8601, UTC); NA when not completed"),
    Column("last_seen_at", "datetime", "last request that changed the participant's data (ISO-8601, UTC)"),
    Column("rounds_finished", "integer", "round games finished (practice not counted)"),
    Column("mean_performance_ratio", "number", "mean over finished rounds of team score / optimal score"),
    Column("strategy_accuracy", "number", "share of strategy questions answered with the round's configuration"),
];

const ROUND_COLUMNS: &[Column] = &[
    Column("participant", "string", "random participant code"),
    Column("condition", "factor", "between-subjects condition"),
    Column("excluded", "logical", "participant excluded by the experimenter"),
    Column("simulated", "logical", "simulated participant"),
    Column("round", "integer", "round index (0-based); the practice game is not in this table"),
    Column("configuration", "factor", "reward configuration of the round (within-subjects)"),
    Column("complexity", "integer", "objects per kind at most in the demonstrations shown; NA in the explicit condition"),
    Column("demonstrations", "integer", "demonstrations shown before the game; 0 in the explicit condition"),
    Column("demonstrated_steps", "integer", "steps in those demonstrations"),
    Column("team_score", "number", "sum of the rewards of the game's turns"),
    Column("optimal_score", "number", "score of the optimal joint policy on the game's context"),
    Column("performance_ratio", "number", "team_score / optimal_score; NA until the game ends"),
    Column("turns", "integer", "turns played"),
    Column("human_idle_share", "number", "share of turns the human chose none (Hoffman 2019, turn-based)"),
    Column("robot_idle_share", "number", "share of turns the robot chose none"),
    Column("concurrent_share", "number", "share of turns both agents reached for an object"),
    Column("collisions", "integer", "turns both reached for the same kind (nobody picks)"),
    Column("mean_decision_ms", "number", "mean client-reported decision time per turn, milliseconds; NA when not reported"),
    Column("strategy_choice", "factor", "configuration whose strategy sentence the participant chose; NA before answering"),
    Column("strategy_correct", "logical", "strategy_choice is the round's configuration"),
    Column("started_at", "datetime", "game started (ISO-8601, UTC)"),
    Column("finished_at", "datetime", "game finished (ISO-8601, UTC); NA when unfinished"),
];

const TURN_COLUMNS_HEAD: &[Column] = &[
    Column("participant", "string", "random participant code"),
    Column("condition", "factor", "between-subjects condition"),
    Column("excluded", "logical", "participant excluded by the experimenter"),
    Column("simulated", "logical", "simulated participant"),
    Column("round", "integer", "round index (0-based); practice turns are not in this table"),
    Column("configuration", "factor", "reward configuration of the round"),
    Column("turn", "integer", "turn index within the game (0-based)"),
];

const TURN_COLUMNS_TAIL: &[Column] = &[
    Column("steps_left_before", "integer", "steps of the horizon left before the turn"),
    Column("human", "factor", "the participant's action: none or a kind"),
    Column("robot", "factor", "the robot's action (its part of the optimal joint policy for the state)"),
    Column("optimal_human", "factor", "the human's part of the optimal joint action in the state before the turn"),
    Column("human_optimal", "logical", "human equals optimal_human"),
    Column("collision", "logical", "both chose the same kind, so nobody picked"),
    Column("reward", "number", "reward of the turn under the round's configuration"),
    Column("score", "number", "team score after the turn"),
    Column("shown_at", "datetime", "server time the state before the turn was shown (ISO-8601, UTC)"),
    Column("received_at", "datetime", "server time the action arrived (ISO-8601, UTC)"),
    Column("server_ms", "number", "received_at - shown_at in milliseconds"),
    Column("decision_ms", "number", "decision time reported by the client, milliseconds; NA when not reported"),
];

const SURVEY_COLUMNS: &[Column] = &[
    Column("participant", "string", "random participant code"),
    Column("condition", "factor", "between-subjects condition"),
    Column("excluded", "logical", "participant excluded by the experimenter"),
    Column("simulated", "logical", "simulated participant"),
    Column("item", "factor", "questionnaire item id (study file)"),
    Column("scale", "factor", "scale the item belongs to"),
    Column("reverse", "logical", "reverse-scored item"),
    Column("raw", "integer", "answer as given, on the study file's scale (default 1-7)"),
    Column("scored", "integer", "answer scored so that higher means more of the scale (min + max - raw for reverse items)"),
    Column("answered_at", "datetime", "answer stored (ISO-8601, UTC)"),
];

const CODEBOOK_COLUMNS: &[Column] = &[
    Column("file", "string", "export file"),
    Column("column", "string", "column name"),
    Column("type", "factor", "string, factor, integer, number, logical (TRUE/FALSE) or datetime (ISO-8601 UTC); NA marks a missing value"),
    Column("description", "string", "what the column holds"),
];

const PLATFORM_COLUMNS: &[Column] = &[
    Column("participant", "string", "random participant code, as in the analysis tables"),
    Column("prolific_pid", "string", "recruiting-platform participant id: CONFIDENTIAL, for payment only"),
    Column("study_id", "string", "recruiting-platform study id"),
    Column("session_id", "string", "recruiting-platform session id"),
];

/// A text cell a spreadsheet would evaluate gets a leading apostrophe.
pub fn neutralise(s: &str) -> String {
    match s.chars().next() {
        Some('=' | '+' | '-' | '@' | '\t' | '\r' | '|' | '%') => format!("'{s}"),
        _ => s.to_string(),
    }
}

fn text(s: &str) -> String {
    neutralise(s)
}
fn opt_text(s: &Option<String>) -> String {
    s.as_deref().map(neutralise).unwrap_or_else(|| "NA".into())
}
fn num(x: f64) -> String {
    if x.is_finite() { format!("{}", (x * 1e9).round() / 1e9) } else { "NA".into() }
}
fn opt_num(x: Option<f64>) -> String {
    x.map(num).unwrap_or_else(|| "NA".into())
}
fn logical(b: bool) -> String {
    if b { "TRUE".into() } else { "FALSE".into() }
}

fn millis_between(a: &str, b: &str) -> Option<f64> {
    use time::format_description::well_known::Rfc3339;
    let a = time::OffsetDateTime::parse(a, &Rfc3339).ok()?;
    let b = time::OffsetDateTime::parse(b, &Rfc3339).ok()?;
    Some((b - a).as_seconds_f64() * 1000.0)
}

pub struct Exporter<'a> {
    pub store: &'a Store,
    pub study: &'a Study,
    pub bundle: &'a Bundle,
    pub robots: &'a HashMap<String, PolicyTable>,
    pub simulated: SimulatedFilter,
}

fn rows_to_csv(rows: Vec<Vec<String>>) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::WriterBuilder::new().from_writer(Vec::new());
    for r in rows {
        w.write_record(&r)?;
    }
    Ok(w.into_inner().map_err(|e| anyhow::anyhow!("csv: {e}"))?)
}

impl Exporter<'_> {
    /// The header of a table, as its codebook rows name it.
    pub fn columns(&self, table: Table) -> Vec<(String, &'static str, String)> {
        let fixed = |cols: &[Column]| cols.iter().map(|c| (c.0.to_string(), c.1, c.2.to_string())).collect::<Vec<_>>();
        match table {
            Table::Participants => {
                let mut v = fixed(PARTICIPANT_COLUMNS);
                for d in &self.study.demographics {
                    let ty = match d.kind {
                        crate::study::DemographicKind::Number => "integer",
                        crate::study::DemographicKind::Choice(_) => "factor",
                    };
                    v.push((format!("demographic_{}", d.id), ty, format!("{} (optional; NA when not given)", d.label)));
                }
                v
            }
            Table::Rounds => fixed(ROUND_COLUMNS),
            Table::Turns => {
                let mut v = fixed(TURN_COLUMNS_HEAD);
                for k in self.study.kinds.names() {
                    v.push((format!("{k}_before"), "integer", format!("{k} objects on the table before the turn")));
                }
                v.extend(fixed(TURN_COLUMNS_TAIL));
                v
            }
            Table::Survey => fixed(SURVEY_COLUMNS),
            Table::Codebook => fixed(CODEBOOK_COLUMNS),
            Table::PlatformIds => fixed(PLATFORM_COLUMNS),
        }
    }

    pub async fn write(&self, table: Table, sink: &mut Sink) -> anyhow::Result<()> {
        let header: Vec<String> = self.columns(table).into_iter().map(|c| c.0).collect();
        sink.send(rows_to_csv(vec![header])?).await?;
        let sim = self.simulated.as_str();
        match table {
            Table::Participants => {
                let since = crate::store::minutes_ago(self.study.active_window_minutes);
                let mut after = 0;
                loop {
                    let page = self.store.export_participants(after, sim, PAGE).await?;
                    let Some(last) = page.last() else { break };
                    after = last.p.id;
                    let rows = page
                        .iter()
                        .map(|r| {
                            let p = &r.p;
                            let status = if p.completed_at.is_some() {
                                "completed"
                            } else if p.last_seen_at >= since {
                                "active"
                            } else {
                                "abandoned"
                            };
                            let demo: serde_json::Value = serde_json::from_str(&p.demographics).unwrap_or_default();
                            let in_round = crate::study::Stage::parse(&p.stage).is_some_and(|s| s.has_round());
                            let mut row = vec![
                                text(&p.code),
                                text(&p.condition),
                                p.latin_row.to_string(),
                                text(&p.rounds().join("|")),
                                text(&p.stage),
                                if in_round { p.round.to_string() } else { "NA".into() },
                                status.into(),
                                logical(p.simulated),
                                logical(p.excluded),
                                opt_text(&p.exclusion_reason),
                                text(&p.created_at),
                                opt_text(&p.completed_at),
                                text(&p.last_seen_at),
                                r.rounds_finished.to_string(),
                                opt_num(r.mean_ratio),
                                opt_num(r.strategy_accuracy),
                            ];
                            for d in &self.study.demographics {
                                row.push(match &demo[&d.id] {
                                    serde_json::Value::Null => "NA".into(),
                                    serde_json::Value::String(s) => text(s),
                                    v => text(&v.to_string()),
                                });
                            }
                            row
                        })
                        .collect();
                    sink.send(rows_to_csv(rows)?).await?;
                }
            }
            Table::Rounds => {
                let mut after = 0;
                loop {
                    let page = self.store.export_rounds(after, sim, PAGE).await?;
                    let Some(last) = page.last() else { break };
                    after = last.g.id;
                    let rows = page
                        .iter()
                        .map(|r| {
                            let g = &r.g;
                            let k = self.study.condition(&r.condition).and_then(|c| c.complexity);
                            let level = k.and_then(|k| self.bundle.level(&g.configuration, k));
                            vec![
                                text(&r.code),
                                text(&r.condition),
                                logical(r.excluded),
                                logical(r.simulated),
                                g.round.to_string(),
                                text(&g.configuration),
                                k.map(|k| k.to_string()).unwrap_or_else(|| "NA".into()),
                                level.map_or(0, |l| l.demonstrations.len()).to_string(),
                                level.map_or(0, |l| l.demonstrated_steps).to_string(),
                                num(g.score),
                                num(g.optimal_score),
                                opt_num(g.performance_ratio),
                                r.turns.to_string(),
                                opt_num(g.human_idle_share),
                                opt_num(g.robot_idle_share),
                                opt_num(g.concurrent_share),
                                g.collisions.map(|c| c.to_string()).unwrap_or_else(|| "NA".into()),
                                opt_num(g.mean_decision_ms),
                                opt_text(&r.strategy_choice),
                                r.strategy_correct.map(logical).unwrap_or_else(|| "NA".into()),
                                text(&g.started_at),
                                opt_text(&g.finished_at),
                            ]
                        })
                        .collect();
                    sink.send(rows_to_csv(rows)?).await?;
                }
            }
            Table::Turns => {
                let mut after = (0, -1);
                loop {
                    let page = self.store.export_turns(after, sim, PAGE).await?;
                    let Some(last) = page.last() else { break };
                    after = (last.t.game_id, last.t.turn);
                    let rows = page
                        .iter()
                        .map(|r| {
                            let t = &r.t;
                            let counts: Vec<u8> = serde_json::from_str(&t.counts_before).unwrap_or_default();
                            let state = State { counts: Counts(counts.clone()), steps_left: t.steps_left_before as u32 };
                            let optimal = self
                                .robots
                                .get(&r.configuration)
                                .filter(|tab| tab.contains(&state))
                                .and_then(|tab| tab.policy(&state))
                                .map(|a| self.study.kinds.action_name(a.human).to_string());
                            let mut row = vec![text(&r.code), text(&r.condition), logical(r.excluded), logical(r.simulated), r.round.to_string(), text(&r.configuration), t.turn.to_string()];
                            for i in 0..self.study.kinds.len() {
                                row.push(counts.get(i).map(|c| c.to_string()).unwrap_or_else(|| "NA".into()));
                            }
                            row.extend([
                                t.steps_left_before.to_string(),
                                text(&t.human),
                                text(&t.robot),
                                optimal.clone().unwrap_or_else(|| "NA".into()),
                                optimal.map(|o| logical(o == t.human)).unwrap_or_else(|| "NA".into()),
                                logical(t.collision),
                                num(t.reward),
                                num(t.score),
                                text(&t.shown_at),
                                text(&t.received_at),
                                opt_num(millis_between(&t.shown_at, &t.received_at)),
                                opt_num(t.decision_ms),
                            ]);
                            row
                        })
                        .collect();
                    sink.send(rows_to_csv(rows)?).await?;
                }
            }
            Table::Survey => {
                let mut after: (i64, String) = (0, String::new());
                loop {
                    let page = self.store.export_survey((after.0, &after.1), sim, PAGE).await?;
                    let Some(last) = page.last() else { break };
                    after = (last.participant_id, last.item_id.clone());
                    let rows = page
                        .iter()
                        .map(|a| {
                            let item = self.study.survey.items.iter().find(|i| i.id == a.item_id);
                            vec![
                                text(&a.code),
                                text(&a.condition),
                                logical(a.excluded),
                                logical(a.simulated),
                                text(&a.item_id),
                                item.map(|i| text(&i.scale)).unwrap_or_else(|| "NA".into()),
                                item.map(|i| logical(i.reverse)).unwrap_or_else(|| "NA".into()),
                                a.value.to_string(),
                                item.map(|i| self.study.survey.scored(i, a.value).to_string()).unwrap_or_else(|| "NA".into()),
                                text(&a.answered_at),
                            ]
                        })
                        .collect();
                    sink.send(rows_to_csv(rows)?).await?;
                }
            }
            Table::Codebook => {
                let mut rows = Vec::new();
                for t in [Table::Participants, Table::Rounds, Table::Turns, Table::Survey, Table::PlatformIds] {
                    for (name, ty, description) in self.columns(t) {
                        rows.push(vec![t.file_name().to_string(), name, ty.to_string(), text(&description)]);
                    }
                }
                sink.send(rows_to_csv(rows)?).await?;
            }
            Table::PlatformIds => {
                let mut after = 0;
                loop {
                    let page = self.store.export_platform_ids(after, PAGE).await?;
                    let Some(last) = page.last() else { break };
                    after = last.id;
                    let rows = page.iter().map(|r| vec![text(&r.code), opt_text(&r.prolific_pid), opt_text(&r.study_id), opt_text(&r.session_id)]).collect();
                    sink.send(rows_to_csv(rows)?).await?;
                }
            }
        }
        Ok(())
    }

    /// Writes every analysis table and the codebook into `dir`; returns the paths.
    pub async fn write_dir(&self, dir: &std::path::Path, with_platform_ids: bool) -> anyhow::Result<Vec<std::path::PathBuf>> {
        std::fs::create_dir_all(dir)?;
        let mut tables = Table::ANALYSIS.to_vec();
        if with_platform_ids {
            tables.push(Table::PlatformIds);
        }
        let mut out = Vec::new();
        for t in tables {
            let path = dir.join(t.file_name());
            let mut sink = Sink::File(std::fs::File::create(&path)?);
            self.write(t, &mut sink).await?;
            out.push(path);
        }
        // The scripts that reproduce the analysis page from these files travel with them.
        for (name, text) in crate::study::scripts::ANALYSIS_SCRIPTS {
            let path = dir.join(name);
            std::fs::write(&path, text)?;
            out.push(path);
        }
        Ok(out)
    }
}

/// Zips the files into `zip_path` (deflate).
pub fn zip_files(files: &[std::path::PathBuf], zip_path: &std::path::Path) -> anyhow::Result<()> {
    let f = std::fs::File::create(zip_path)?;
    let mut z = zip::ZipWriter::new(f);
    let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
    for path in files {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("file.csv");
        z.start_file(name, opts)?;
        let mut src = std::fs::File::open(path)?;
        std::io::copy(&mut src, &mut z)?;
    }
    z.finish()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formulas_are_neutralised() {
        assert_eq!(neutralise("=HYPERLINK(\"x\")"), "'=HYPERLINK(\"x\")");
        assert_eq!(neutralise("+1"), "'+1");
        assert_eq!(neutralise("@SUM(A1)"), "'@SUM(A1)");
        assert_eq!(neutralise("duck"), "duck");
        assert_eq!(num(-1.0), "-1");
        assert_eq!(num(0.1 + 0.2), "0.3");
    }
}
