//! The CSV exports: long, tidy tables with one header row, ISO-8601 UTC times, `NA` for
//! missing values, TRUE/FALSE for logicals, a random participant code instead of platform
//! ids, and text cells a spreadsheet would run as a formula neutralised. Each table is
//! written a page of rows at a time into a `Sink`, so neither the server nor the `export`
//! command holds a whole table in memory.

mod audit;
mod checks;
mod codebook;
pub mod datapackage;
pub mod flow;
mod items;
mod participants;
mod platform_ids;
mod platform_pay;
mod rounds;
mod stage_events;
mod survey;
mod teaching_plays;
mod teaching_views;
mod turns;

use crate::game::PolicyTable;
use crate::store::export_rows::Rows;
use crate::store::{Store, StoreResult, millis_between};
use crate::study::Study;
use crate::study::bundle::Bundle;
use crate::study::selection::Selection;
use std::collections::HashMap;

/// The zip of every analysis table, the codebook, the data package and the scripts.
pub const ZIP_NAME: &str = "coteach-export.zip";

/// The folder `coteach export --platform-ids` writes the platform's files into, apart from
/// the analysis files (and never into the zip).
pub const CONFIDENTIAL_DIR: &str = "confidential";

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Table {
    Participants,
    Rounds,
    Turns,
    Survey,
    Items,
    TeachingViews,
    TeachingPlays,
    StageEvents,
    Checks,
    Flow,
    Codebook,
    Audit,
    PlatformIds,
    ProlificApprovals,
    ProlificBonuses,
}

impl Table {
    /// The analysis tables and the codebook, as the zip holds them.
    pub const ANALYSIS: [Table; 12] = [
        Table::Participants,
        Table::Rounds,
        Table::Turns,
        Table::Survey,
        Table::Items,
        Table::TeachingViews,
        Table::TeachingPlays,
        Table::StageEvents,
        Table::Checks,
        Table::Flow,
        Table::Audit,
        Table::Codebook,
    ];

    /// What paying participants on the platform needs: confidential, never beside the
    /// analysis files.
    pub const CONFIDENTIAL: [Table; 3] = [Table::PlatformIds, Table::ProlificApprovals, Table::ProlificBonuses];

    /// Every table the codebook describes, itself included: the analysis files, then the
    /// confidential ones.
    pub fn documented() -> impl Iterator<Item = Table> {
        Table::ANALYSIS.into_iter().chain(Table::CONFIDENTIAL)
    }

    pub fn file_name(self) -> &'static str {
        match self {
            Table::Participants => "participants.csv",
            Table::Rounds => "rounds.csv",
            Table::Turns => "turns.csv",
            Table::Survey => "survey.csv",
            Table::Items => "items.csv",
            Table::TeachingViews => "teaching_views.csv",
            Table::TeachingPlays => "teaching_plays.csv",
            Table::StageEvents => "stage_events.csv",
            Table::Checks => "checks.csv",
            Table::Flow => "flow.csv",
            Table::Codebook => "codebook.csv",
            Table::Audit => "audit.csv",
            Table::PlatformIds => "platform_ids_CONFIDENTIAL.csv",
            Table::ProlificApprovals => "prolific_approvals.csv",
            Table::ProlificBonuses => "prolific_bonuses.csv",
        }
    }

    /// Prolific's bulk-bonus box takes bare `id,amount` lines.
    fn has_header(self) -> bool {
        self != Table::ProlificBonuses
    }

    pub fn parse(name: &str) -> Option<Table> {
        Table::documented().find(|t| t.file_name() == name || t.file_name().trim_end_matches(".csv") == name.trim_end_matches(".csv"))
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
pub(super) struct Column(&'static str, &'static str, &'static str);

/// Every per-participant file says which study version and phase its rows come from, so
/// that no analysis mixes versions or pilots in by accident.
pub(super) const STUDY_VERSION: Column =
    Column("study_version", "string", "fingerprint (sha256) of the study version the participant ran: the parsed study file and its teaching bundle; NA when not recorded");
pub(super) const PHASE: Column = Column("phase", "factor", "pilot or live (the study's phase when the participant enrolled), or simulated (a bot)");

/// The columns that lead every per-participant file after participants.csv.
const WHO: &[Column] = &[
    Column("participant", "string", "random participant code"),
    Column("condition", "factor", "between-subjects condition"),
    Column("excluded", "logical", "participant excluded by a declared exclusion rule or by the experimenter (participants.csv says which); statistics leave them out"),
    Column("simulated", "logical", "simulated participant (bot)"),
    STUDY_VERSION,
    PHASE,
];

/// `WHO`, then a table's own columns.
fn with_who(cols: &[Column]) -> Vec<(String, &'static str, String)> {
    let mut v = fixed(WHO);
    v.extend(fixed(cols));
    v
}

/// The cells of `WHO`.
fn who(w: &crate::store::export_rows::Who) -> Vec<String> {
    vec![text(&w.code), text(&w.condition), logical(w.excluded), logical(w.simulated), opt_text(&w.study_version), text(w.phase.as_str())]
}

/// A table's columns as the header and the codebook name them.
fn fixed(cols: &[Column]) -> Vec<(String, &'static str, String)> {
    cols.iter().map(|c| (c.0.to_string(), c.1, c.2.to_string())).collect()
}

/// A text cell a spreadsheet would evaluate gets a leading apostrophe. Invisible characters
/// before the formula's sign (a zero-width space, a byte-order mark) do not stop every
/// spreadsheet from evaluating it, and some fold the full-width and small forms of the signs
/// to ASCII, so the sign is looked for past the invisible ones and in those forms too. NUL
/// bytes are dropped: no participant types one, and some readers end the cell there.
pub fn neutralise(s: &str) -> String {
    let s = if s.contains('\0') { s.replace('\0', "") } else { s.to_string() };
    match s.chars().find(|c| !is_invisible(*c)) {
        Some('=' | '+' | '-' | '@' | '\t' | '\r' | '|' | '%' | '＝' | '＋' | '－' | '＠' | '｜' | '％' | '﹦' | '﹢' | '﹣' | '﹫' | '﹪') => format!("'{s}"),
        _ => s,
    }
}

/// Characters that show nothing: zero-width spaces and joiners, direction marks and
/// overrides, word joiners and the byte-order mark, the soft hyphen.
fn is_invisible(c: char) -> bool {
    matches!(c, '\u{00AD}' | '\u{200B}'..='\u{200F}' | '\u{202A}'..='\u{202E}' | '\u{2060}'..='\u{2064}' | '\u{2066}'..='\u{2069}' | '\u{FEFF}')
}

fn text(s: &str) -> String {
    neutralise(s)
}
fn opt_text(s: &Option<String>) -> String {
    s.as_deref().map(neutralise).unwrap_or_else(|| "NA".into())
}
/// Full precision (the shortest text that reads back as the same number): a rank test on
/// the CSV must find the ties the server finds in the database.
fn num(x: f64) -> String {
    if x.is_finite() { format!("{x}") } else { "NA".into() }
}
fn opt_num(x: Option<f64>) -> String {
    x.map(num).unwrap_or_else(|| "NA".into())
}
fn logical(b: bool) -> String {
    if b { "TRUE".into() } else { "FALSE".into() }
}

pub struct Exporter<'a> {
    pub store: &'a Store,
    pub study: &'a Study,
    pub bundle: &'a Bundle,
    pub robots: &'a HashMap<String, PolicyTable>,
    /// The participants whose rows are exported: the version, the phase and the simulated
    /// ones, as the dashboard's filter chooses them. The audit log is always whole, and the
    /// platform's files list everyone the platform must hear of, whatever the selection.
    pub selection: Selection,
    /// The other versions' studies, read from the files kept with them (`kept_studies`): a
    /// participant's answers are read against their own version's questionnaire.
    pub older: &'a [(String, Study)],
}

/// The studies of every kept version but `current`, oldest first; a kept file this code
/// cannot read is left out (its participants' answers are read against `current`'s study).
pub async fn kept_studies(store: &Store, current: &str) -> StoreResult<Vec<(String, Study)>> {
    Ok(store
        .version_sources(current)
        .await?
        .into_iter()
        .filter_map(|v| match Study::parse(&v.study_file) {
            Ok(study) => Some((v.fingerprint, study)),
            Err(e) => {
                tracing::warn!(version = %v.fingerprint, error = %e, "a kept study file cannot be read by this code");
                None
            }
        })
        .collect())
}

fn rows_to_csv(rows: Vec<Vec<String>>) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::WriterBuilder::new().from_writer(Vec::new());
    // A writer's row of nothing stands for a row it leaves out.
    for r in rows.into_iter().filter(|r| !r.is_empty()) {
        w.write_record(&r)?;
    }
    w.into_inner().map_err(|e| anyhow::anyhow!("csv: {e}"))
}

/// Every table's writer: `row` gives a row's cells; each page of rows goes to the sink as
/// it is read, so no table is held in memory whole.
async fn stream<R>(sink: &mut Sink, mut rows: Rows<R>, row: impl Fn(&R) -> Vec<String>) -> anyhow::Result<()> {
    while let Some(page) = rows.next_page().await? {
        sink.send(rows_to_csv(page.iter().map(&row).collect())?).await?;
    }
    Ok(())
}

impl Exporter<'_> {
    /// The participants whose rows are exported.
    fn people(&self) -> &Selection {
        &self.selection
    }

    /// The fingerprint of the study exported as the current one.
    fn current_version(&self) -> String {
        crate::study::version::version(self.study, self.bundle).0
    }

    /// The study a participant of `version` ran: their kept version's, else the current one.
    fn study_of(&self, version: Option<&str>) -> &Study {
        version.and_then(|v| self.older.iter().find(|(f, _)| f == v)).map_or(self.study, |(_, s)| s)
    }

    /// Every version whose study is known here and that the selection keeps, oldest first
    /// and the current one last, with its full fingerprint.
    fn selected_studies(&self) -> Vec<(String, &Study)> {
        let current = self.current_version();
        let keeps = |f: &str| self.selection.version.as_deref().is_none_or(|v| f.starts_with(v));
        self.older.iter().map(|(f, s)| (f.clone(), s)).chain(std::iter::once((current, self.study))).filter(|(f, _)| keeps(f)).collect()
    }

    /// The header of a table, as its codebook rows name it.
    pub fn columns(&self, table: Table) -> Vec<(String, &'static str, String)> {
        match table {
            Table::Participants => participants::columns(self.study),
            Table::Rounds => with_who(rounds::COLUMNS),
            Table::Turns => turns::columns(self.study),
            Table::Survey => with_who(survey::COLUMNS),
            Table::Items => fixed(items::COLUMNS),
            Table::TeachingViews => with_who(teaching_views::COLUMNS),
            Table::TeachingPlays => with_who(teaching_plays::COLUMNS),
            Table::StageEvents => with_who(stage_events::COLUMNS),
            Table::Checks => with_who(checks::COLUMNS),
            Table::Flow => fixed(flow::COLUMNS),
            Table::Codebook => fixed(codebook::COLUMNS),
            Table::Audit => fixed(audit::COLUMNS),
            Table::PlatformIds => fixed(platform_ids::COLUMNS),
            Table::ProlificApprovals => fixed(platform_pay::APPROVAL_COLUMNS),
            Table::ProlificBonuses => fixed(platform_pay::BONUS_COLUMNS),
        }
    }

    pub async fn write(&self, table: Table, sink: &mut Sink) -> anyhow::Result<()> {
        if table.has_header() {
            let header: Vec<String> = self.columns(table).into_iter().map(|c| c.0).collect();
            sink.send(rows_to_csv(vec![header])?).await?;
        }
        match table {
            Table::Participants => participants::write(self, sink).await,
            Table::Rounds => rounds::write(self, sink).await,
            Table::Turns => turns::write(self, sink).await,
            Table::Survey => survey::write(self, sink).await,
            Table::Items => items::write(self, sink).await,
            Table::TeachingViews => teaching_views::write(self, sink).await,
            Table::TeachingPlays => teaching_plays::write(self, sink).await,
            Table::StageEvents => stage_events::write(self, sink).await,
            Table::Checks => checks::write(self, sink).await,
            Table::Flow => flow::write(self, sink).await,
            Table::Codebook => codebook::write(self, sink).await,
            Table::Audit => audit::write(self, sink).await,
            Table::PlatformIds => platform_ids::write(self, sink).await,
            Table::ProlificApprovals => platform_pay::write_approvals(self, sink).await,
            Table::ProlificBonuses => platform_pay::write_bonuses(self, sink).await,
        }
    }

    /// Writes every analysis table, the codebook, the data package and the analysis scripts
    /// into `dir` and returns their paths: what the zip holds. With `confidential`, the
    /// platform's files go into `dir/confidential/`, returned apart.
    pub async fn write_dir(&self, dir: &std::path::Path, confidential: bool) -> anyhow::Result<Written> {
        std::fs::create_dir_all(dir)?;
        let mut written = Written::default();
        for t in Table::ANALYSIS {
            written.analysis.push(self.write_file(t, dir).await?);
        }
        let package = dir.join(datapackage::FILE_NAME);
        std::fs::write(&package, serde_json::to_vec_pretty(&self.data_package().await?)?)?;
        written.analysis.push(package);
        // The scripts that reproduce the analysis page from these files travel with them.
        for (name, text) in crate::analysis::scripts::ANALYSIS_SCRIPTS {
            let path = dir.join(name);
            std::fs::write(&path, text)?;
            written.analysis.push(path);
        }
        if confidential {
            let dir = dir.join(CONFIDENTIAL_DIR);
            std::fs::create_dir_all(&dir)?;
            for t in Table::CONFIDENTIAL {
                written.confidential.push(self.write_file(t, &dir).await?);
            }
        }
        Ok(written)
    }

    async fn write_file(&self, table: Table, dir: &std::path::Path) -> anyhow::Result<std::path::PathBuf> {
        let path = dir.join(table.file_name());
        let mut sink = Sink::File(std::fs::File::create(&path)?);
        self.write(table, &mut sink).await?;
        Ok(path)
    }
}

/// The files an export wrote: the analysis files (the zip's content) and, apart, the
/// confidential ones.
#[derive(Debug, Default)]
pub struct Written {
    pub analysis: Vec<std::path::PathBuf>,
    pub confidential: Vec<std::path::PathBuf>,
}

/// Zips the files into `zip_path` (deflate).
pub fn zip_files(files: &[std::path::PathBuf], zip_path: &std::path::Path) -> anyhow::Result<()> {
    let f = std::fs::File::create(zip_path)?;
    let mut z = zip::ZipWriter::new(f);
    // Deflate's fastest level: at the default one compressing was the longest part of a large
    // export, and CSV text (repeated codes, factors and timestamps) compresses well at any.
    let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated).compression_level(Some(1));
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
        // Past invisible characters, in full-width and small forms, and without NUL bytes.
        for hidden in ["\u{200B}=1+1", "\u{FEFF}=HYPERLINK(\"x\")", "\u{200D}\u{2060}+1", "＝1+1", "＠SUM(A1)", "﹦1", "\u{200B}－1"] {
            assert_eq!(neutralise(hidden), format!("'{hidden}"), "{hidden:?}");
        }
        assert_eq!(neutralise("=1\0+1"), "'=1+1");
        assert_eq!(neutralise("\0=1"), "'=1");
        assert_eq!(neutralise("du\0ck"), "duck");
        assert_eq!(neutralise("\u{200B}duck"), "\u{200B}duck");
        assert_eq!(neutralise("a=1"), "a=1");
        assert_eq!(num(-1.0), "-1");
        // Full precision: the text reads back as the same number, so ties found in the
        // database are the ties found in the CSV and no others.
        assert_eq!(num(0.1 + 0.2), "0.30000000000000004");
        assert_eq!(num(0.1 + 0.2).parse::<f64>().unwrap(), 0.1 + 0.2);
        assert_ne!(num(0.1 + 0.2), num(0.3));
    }
}
