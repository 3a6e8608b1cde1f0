//! `coteach export` and `coteach backup`: work on the database file, no server needed.

use super::StudyArg;
use crate::export::{Exporter, zip_files};
use crate::game::{Solver, TIE_TOLERANCE};
use crate::startup::load_or_compute_bundle;
use crate::store::Store;
use crate::study::Study;
use crate::study::selection::Selection;
use anyhow::Context as _;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    #[command(flatten)]
    pub study: StudyArg,
    #[arg(long, env = "COTEACH_DB", default_value = "./coteach.db")]
    pub db: PathBuf,
    /// The teaching bundle, read when it fits the study file, else computed; never written.
    #[arg(long, env = "COTEACH_BUNDLE", default_value = "./teaching.json")]
    pub bundle: PathBuf,
    /// Directory to write the CSV files, the codebook and the zip into.
    #[arg(long, default_value = "./export")]
    pub out: PathBuf,
    /// The phase whose participants are exported: `live` (the default: the live study, as
    /// the dashboard shows it), `pilot`, or `all`.
    #[arg(long, default_value = "live", value_parser = ["live", "pilot", "all"])]
    pub phase: String,
    /// Simulated participants: `exclude` (the default), `include` (with the live or pilot
    /// phase: its people and the bots) or `only`.
    #[arg(long, default_value = "exclude", value_parser = ["exclude", "include", "only"])]
    pub simulated: String,
    /// The study version exported: `current` (the study file's, the default), `all`, or a
    /// fingerprint (or its first characters) as the dashboard lists them. `--study-version`
    /// is the same flag.
    #[arg(long = "version", visible_alias = "study-version", default_value = "current", value_name = "FINGERPRINT|current|all")]
    pub study_version: String,
    /// Also write the recruiting platform's files (platform ids, approvals, bonuses) into
    /// OUT/confidential/, apart from the analysis files and never into the zip.
    #[arg(long)]
    pub platform_ids: bool,
}

#[derive(Debug, clap::Args)]
pub struct BackupArgs {
    #[arg(long, env = "COTEACH_DB", default_value = "./coteach.db")]
    pub db: PathBuf,
    /// The copy to write (must not exist yet).
    #[arg(long)]
    pub to: PathBuf,
}

pub fn export(args: ExportArgs) -> anyhow::Result<()> {
    crate::init_tracing();
    anyhow::ensure!(args.db.exists(), "there is no database at {}", args.db.display());
    let study = Study::from_path(&args.study.study)?;
    // Read, or computed for the study file given: never written, since the file may be the
    // running server's bundle of another study file.
    let (bundle, _) = load_or_compute_bundle(&study, &args.bundle)?;
    let robots = std::iter::once(&study.practice)
        .chain(&study.configurations)
        .map(|c| (c.name.clone(), Solver::covering([&c.game]).solve(&c.weights, study.gamma, TIE_TOLERANCE)))
        .collect();
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    rt.block_on(async {
        let store = Store::open(&args.db).await.with_context(|| format!("cannot open {}", args.db.display()))?;
        let current = crate::study::version::version(&study, &bundle).0;
        let selection = Selection::parse(&args.study_version, &args.phase, &args.simulated, &current).map_err(anyhow::Error::msg)?;
        let kept = store.count_selected(&selection).await?;
        println!("exporting {kept} participants: {}", selection.describe());
        let older = crate::export::kept_studies(&store, &current).await?;
        let ex = Exporter { store: &store, study: &study, bundle: &bundle, robots: &robots, selection, older: &older };
        let files = ex.write_dir(&args.out, args.platform_ids).await?;
        let zip = args.out.join(crate::export::ZIP_NAME);
        zip_files(&files.analysis, &zip)?;
        for f in files.analysis.iter().chain([&zip]) {
            println!("wrote {}", f.display());
        }
        for f in &files.confidential {
            println!("wrote {} (CONFIDENTIAL: platform ids, for paying participants only)", f.display());
        }
        store.close().await;
        anyhow::Ok(())
    })
}

pub fn backup(args: BackupArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.db.exists(), "there is no database at {}", args.db.display());
    anyhow::ensure!(!args.to.exists(), "{} exists already; choose a new file", args.to.display());
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    rt.block_on(async {
        let store = Store::open(&args.db).await?;
        store.backup_to(&args.to).await?;
        store.close().await;
        let copy = Store::open(&args.to).await?;
        let check = copy.integrity_check().await?;
        copy.close().await;
        anyhow::ensure!(check == "ok", "the copy failed its integrity check: {check}");
        println!("backed up {} to {} (integrity_check: ok)", args.db.display(), args.to.display());
        anyhow::Ok(())
    })
}
