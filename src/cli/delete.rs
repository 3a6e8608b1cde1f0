//! `coteach delete`: deletes a participant's data on their request (withdrawal), by
//! recruiting-platform id or participant code, on the database file; the audit log keeps
//! one line without the data. Safe while the server runs (one write transaction).

use super::StudyArg;
use crate::store::Store;
use crate::study::Study;
use anyhow::Context as _;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("who").required(true).args(["prolific_pid", "participant"])))]
pub struct DeleteArgs {
    #[command(flatten)]
    pub study: StudyArg,
    #[arg(long, env = "COTEACH_DB", default_value = "./coteach.db")]
    pub db: PathBuf,
    /// The participant's recruiting-platform id (PROLIFIC_PID).
    #[arg(long)]
    pub prolific_pid: Option<String>,
    /// The participant code of the exports and the dashboard (e.g. PABCDEFGH23).
    #[arg(long)]
    pub participant: Option<String>,
    /// The reason, kept in the audit log (no personal data).
    #[arg(long)]
    pub reason: Option<String>,
}

pub fn delete(args: DeleteArgs) -> anyhow::Result<()> {
    crate::init_tracing();
    anyhow::ensure!(args.db.exists(), "there is no database at {}", args.db.display());
    // The study file is read as `export` reads it, so a wrong path is caught the same way.
    Study::from_path(&args.study.study)?;
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    rt.block_on(async {
        // Exclusive: a running server keeps live games in memory, so it deletes through its
        // admin page, never behind its back.
        let opts = crate::store::StoreOptions { exclusive: true, ..Default::default() };
        let store = Store::open_with(&args.db, &opts).await.with_context(|| format!("cannot open {} (while the server runs, delete from its admin page)", args.db.display()))?;
        let p = match (&args.prolific_pid, &args.participant) {
            // As enrolment stores it (trimmed, case-folded); an id stored before ids were
            // normalised as it was given.
            (Some(pid), _) => match crate::app::enrolment::normalised_platform_id(Some(pid)).ok().flatten() {
                Some(id) => match store.platform_holder(&id).await? {
                    Some(h) => Some(h),
                    None => store.platform_holder(pid.trim()).await?,
                },
                None => store.platform_holder(pid.trim()).await?,
            }
            .map(|h| h.participant),
            (None, Some(code)) => store.participant_by_code(code).await?,
            (None, None) => None,
        };
        let Some(p) = p else {
            store.close().await;
            anyhow::bail!("no participant with that {} in {}", if args.prolific_pid.is_some() { "platform id" } else { "code" }, args.db.display());
        };
        let reason = args.reason.as_deref().map(str::trim).filter(|r| !r.is_empty());
        let code = store.delete_participant(p.id, reason).await?.context("the participant was deleted meanwhile")?;
        store.close().await;
        println!("deleted participant {code} and every row of theirs from {} (audit log: delete {code})", args.db.display());
        anyhow::Ok(())
    })
}
