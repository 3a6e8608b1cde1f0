//! `coteach preregister`: writes the study's pre-registration (Markdown and HTML) and its
//! record, from the study file, its teaching bundle (computed as `teach` computes it), the
//! database's participants and a power file of `coteach simulate --power`.

use super::StudyArg;
use crate::preregister::{self, Collected, Inputs, PowerFile, Tally};
use crate::store::Store;
use crate::study::{Phase, Study, bundle, size, version};
use anyhow::Context as _;
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct PreregisterArgs {
    #[command(flatten)]
    pub study: StudyArg,
    /// The study's database: what data were collected already; the pre-registration is
    /// recorded in it for the dashboard. A path with no file: no data yet, nothing recorded.
    #[arg(long, env = "COTEACH_DB", default_value = "./coteach.db")]
    pub db: PathBuf,
    /// The power analysis of `coteach simulate --power --power-out FILE` for this study file.
    #[arg(long)]
    pub power: Option<PathBuf>,
    /// Directory to write preregistration.md, preregistration.html and preregistration.json into.
    #[arg(long, default_value = ".")]
    pub out: PathBuf,
    /// Pre-register a changed study file although the database's participants ran another
    /// version (the server then needs `serve --new-version` to serve it).
    #[arg(long)]
    pub new_version: bool,
}

/// The database's participants ran another version than the study file's, and
/// `--new-version` was not given.
fn older_version(db: &Path, stored: &crate::store::VersionRow, current: &str, changes: &[String]) -> anyhow::Error {
    let mut msg = format!(
        "the study file is not the study the {} participant(s) of {} ran (version {} there, {} now). What changed:",
        stored.participants,
        db.display(),
        version::short(&stored.fingerprint),
        version::short(current)
    );
    for c in changes {
        msg += &format!("\n  - {c}");
    }
    msg += "\nA pre-registration is of the version the participants will run. Two ways on:\n  1. pre-register the version they ran: the study file of that version, or\n  2. --new-version to pre-register the changed study (serve it with --new-version too, or into a new database with --db NEW.db)";
    anyhow::anyhow!(msg)
}

pub fn run(args: PreregisterArgs) -> anyhow::Result<()> {
    let study = Study::from_path(&args.study.study)?;
    // Before the teaching sets are computed: what the document cannot be written without.
    preregister::check_study(&study)?;
    let power = match &args.power {
        None => None,
        Some(path) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("cannot read the power file {}", path.display()))?;
            Some(PowerFile::parse(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?)
        }
    };
    size::estimate(&study, study.k_max).check(size::Bounds::of(&study))?;
    let (bundle, _) = bundle::compute(&study, study.k_max, |_, _| {})?;
    for loss in bundle::check_teaching_loss(&study, &bundle)? {
        eprintln!("warning: {loss} (accepted by accept_teaching_loss = true)");
    }
    let (fingerprint, summary) = version::version(&study, &bundle);
    let scripts = preregister::script_hashes();
    let date = crate::store::now();

    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    rt.block_on(async {
        let store = if args.db.exists() { Some(Store::open(&args.db).await.with_context(|| format!("cannot open {}", args.db.display()))?) } else { None };
        let collected = match &store {
            None => Collected::NoDatabase(args.db.display().to_string()),
            Some(store) => {
                let versions = store.versions().await?;
                if !args.new_version
                    && !versions.iter().any(|v| v.fingerprint == fingerprint)
                    && let Some(last) = versions.iter().rev().find(|v| v.participants > 0)
                {
                    let old: serde_json::Value = serde_json::from_str(&last.summary).unwrap_or_default();
                    return Err(older_version(&args.db, last, &fingerprint, &version::changes(&old, &summary)));
                }
                collected(&args.db, &fingerprint, store.phase_counts().await?)
            }
        };
        let inputs = Inputs { study: &study, bundle: &bundle, fingerprint: &fingerprint, collected: &collected, power: power.as_ref(), scripts: &scripts, date: &date };
        let document = preregister::write(&inputs)?;
        let markdown = document.markdown();
        let record = preregister::record(&inputs, &markdown);
        let record_json = serde_json::to_string_pretty(&record)?;
        std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
        for (name, text) in [(preregister::MARKDOWN_FILE, &markdown), (preregister::HTML_FILE, &document.html()), (preregister::RECORD_FILE, &format!("{record_json}\n"))] {
            let path = args.out.join(name);
            std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
            println!("wrote {}", path.display());
        }
        if let Some(store) = store {
            store.record_preregistration(&serde_json::to_string(&record)?).await?;
            store.close().await;
            println!("recorded the pre-registration of version {} in {}", version::short(&fingerprint), args.db.display());
        }
        if power.is_none() {
            eprintln!("note: no --power file: the sample size is stated without a power analysis");
        }
        anyhow::Ok(())
    })
}

fn collected(db: &Path, fingerprint: &str, counts: Vec<crate::store::PhaseCount>) -> Collected {
    let mut this_version = Tally::default();
    let mut other_versions: Vec<(Option<String>, Tally)> = Vec::new();
    for c in counts {
        let tally = if c.study_version.as_deref() == Some(fingerprint) {
            &mut this_version
        } else {
            match other_versions.iter().position(|(v, _)| *v == c.study_version) {
                Some(i) => &mut other_versions[i].1,
                None => {
                    other_versions.push((c.study_version.clone(), Tally::default()));
                    &mut other_versions.last_mut().expect("pushed").1
                }
            }
        };
        match c.phase {
            Phase::Pilot => tally.pilot += c.participants,
            Phase::Live => tally.live += c.participants,
            Phase::Simulated => tally.simulated += c.participants,
        }
    }
    Collected::Database { path: db.display().to_string(), this_version, other_versions }
}
