//! `coteach delete`: deletes a participant's data on their request (withdrawal), by
//! recruiting-platform id or participant code; the audit log keeps one line without the data,
//! and a finisher's payment line stays until paid (`--paid` removes it then).
//!
//! While a server runs on the database it deletes through that server's admin API (the
//! address the server wrote beside the file, or `--url`, with its admin token): the server
//! keeps what it knows of each participant in memory (who each token is, the live games), and
//! that memory stays right only because every write to a participant goes through it. A
//! deletion behind its back would leave it serving, and writing turns for, a participant who
//! is gone. With no server running it deletes on the file itself, in one write transaction.

use super::StudyArg;
use crate::store::{Store, StoreError};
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
    /// The participant's recruiting-platform id (PROLIFIC_PID), as in their message.
    #[arg(long)]
    pub prolific_pid: Option<String>,
    /// The participant code of the exports and the dashboard (e.g. PABCDEFGH23).
    #[arg(long)]
    pub participant: Option<String>,
    /// The reason, kept in the audit log (no personal data).
    #[arg(long)]
    pub reason: Option<String>,
    /// With --prolific-pid: the withdrawn participant of that id has been paid; removes the
    /// payment line their deletion kept in the confidential payment files.
    #[arg(long, requires = "prolific_pid")]
    pub paid: bool,
    /// The running server (http://ADDR) to delete through; by default the address the server
    /// holding the database wrote beside it.
    #[arg(long, env = "COTEACH_URL")]
    pub url: Option<String>,
    /// The running server's admin token (needed only while a server runs).
    #[arg(long, env = "COTEACH_ADMIN_TOKEN", hide_env_values = true)]
    pub admin_token: Option<String>,
}

pub fn delete(args: DeleteArgs) -> anyhow::Result<()> {
    crate::init_tracing();
    anyhow::ensure!(args.db.exists(), "there is no database at {}", args.db.display());
    // The study file is read as `export` reads it, so a wrong path is caught the same way.
    Study::from_path(&args.study.study)?;
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    rt.block_on(async {
        if args.paid {
            return forget_paid(&args).await;
        }
        if let Some(url) = &args.url {
            return through_server(&args, url.trim_end_matches('/')).await;
        }
        let opts = crate::store::StoreOptions { exclusive: true, ..Default::default() };
        match Store::open_with(&args.db, &opts).await {
            Ok(store) => on_the_file(&args, store).await,
            Err(StoreError::InUse(why)) => {
                let address = crate::store::announced_address(&args.db).with_context(|| format!("{why}; give the running server's address with --url"))?;
                through_server(&args, &base_of(&address)).await
            }
            Err(e) => Err(anyhow::Error::new(e).context(format!("cannot open {}", args.db.display()))),
        }
    })
}

/// The base URL of a server listening on `address`: one listening on every interface is
/// reached on the loopback one.
fn base_of(address: &str) -> String {
    match address.parse::<std::net::SocketAddr>() {
        Ok(mut a) => {
            if a.ip().is_unspecified() {
                a.set_ip(if a.is_ipv4() { std::net::Ipv4Addr::LOCALHOST.into() } else { std::net::Ipv6Addr::LOCALHOST.into() });
            }
            format!("http://{a}")
        }
        Err(_) => address.trim_end_matches('/').to_string(),
    }
}

fn reason(args: &DeleteArgs) -> Option<&str> {
    args.reason.as_deref().map(str::trim).filter(|r| !r.is_empty())
}

fn missing(args: &DeleteArgs, place: &str) -> anyhow::Error {
    anyhow::anyhow!("no participant with that {} in {place}", if args.prolific_pid.is_some() { "platform id" } else { "code" })
}

/// No server runs: the deletion in one write transaction on the file.
async fn on_the_file(args: &DeleteArgs, store: Store) -> anyhow::Result<()> {
    let found = match (&args.prolific_pid, &args.participant) {
        (Some(pid), _) => crate::app::admin::platform_id_holder(&store, pid).await,
        (None, Some(code)) => store.participant_by_code(code.trim()).await.map_err(Into::into),
        (None, None) => Ok(None),
    };
    let p = match found {
        Ok(Some(p)) => p,
        Ok(None) => {
            store.close().await;
            return Err(missing(args, &args.db.display().to_string()));
        }
        Err(e) => {
            store.close().await;
            return Err(anyhow::anyhow!("{e}"));
        }
    };
    let deleted = store.delete_participant(p.id, reason(args)).await;
    store.close().await;
    let code = deleted?.context("the participant was deleted meanwhile")?;
    println!("deleted participant {code} and every row of theirs from {} (audit log: delete {code})", args.db.display());
    Ok(())
}

/// A server runs on the file: the deletion through its admin API, so its memory of the
/// participant goes with the rows.
async fn through_server(args: &DeleteArgs, base: &str) -> anyhow::Result<()> {
    let token = args.admin_token.as_deref().map(str::trim).filter(|t| !t.is_empty()).with_context(|| {
        format!("a server at {base} is running on {}: deleting goes through it; give its admin token with --admin-token or COTEACH_ADMIN_TOKEN", args.db.display())
    })?;
    let http = reqwest::Client::new();
    let unreachable = |e: reqwest::Error| anyhow::anyhow!("cannot reach the server at {base} ({e}); give its address with --url");
    let code = match (&args.prolific_pid, &args.participant) {
        (Some(pid), _) => {
            let r = http.get(format!("{base}/api/v1/admin/participants")).query(&[("platform_id", pid.as_str())]).bearer_auth(token).send().await.map_err(unreachable)?;
            let list: serde_json::Value = answer(r, base).await?;
            match list["participants"].as_array().and_then(|l| l.first()).and_then(|p| p["participant_id"].as_str()) {
                Some(code) => code.to_string(),
                None => return Err(missing(args, &format!("the study served at {base}"))),
            }
        }
        (None, Some(code)) => code.trim().to_string(),
        (None, None) => unreachable!("clap requires one of them"),
    };
    // A code is letters and digits: anything else names nobody, and must not become a path.
    if code.is_empty() || !code.chars().all(|c| c.is_ascii_alphanumeric()) {
        return Err(missing(args, &format!("the study served at {base}")));
    }
    let r = http
        .post(format!("{base}/api/v1/admin/participants/{code}/delete"))
        .bearer_auth(token)
        .json(&serde_json::json!({ "reason": reason(args) }))
        .send()
        .await
        .map_err(unreachable)?;
    if r.status() == reqwest::StatusCode::NOT_FOUND {
        return Err(missing(args, &format!("the study served at {base}")));
    }
    let done: serde_json::Value = answer(r, base).await?;
    let code = done["deleted"].as_str().unwrap_or(&code);
    println!("deleted participant {code} and every row of theirs through the server at {base}, from {} (audit log: delete {code})", args.db.display());
    Ok(())
}

/// The JSON of a successful answer, or what the server said.
async fn answer(r: reqwest::Response, base: &str) -> anyhow::Result<serde_json::Value> {
    let status = r.status();
    let body: serde_json::Value = r.json().await.unwrap_or_default();
    match status {
        s if s.is_success() => Ok(body),
        reqwest::StatusCode::UNAUTHORIZED | reqwest::StatusCode::FORBIDDEN => anyhow::bail!("the server at {base} refused the admin token"),
        s => anyhow::bail!("the server at {base} answered {s}: {}", body["error"]["message"].as_str().unwrap_or("no message")),
    }
}

/// The withdrawn participant is paid: their payment line goes. The server keeps nothing of
/// these lines in memory, so this writes on the file also while it runs (waiting for its
/// writes, as every opener does, up to the busy timeout).
async fn forget_paid(args: &DeleteArgs) -> anyhow::Result<()> {
    let pid = args.prolific_pid.as_deref().unwrap_or_default();
    let store = Store::open(&args.db).await.with_context(|| format!("cannot open {}", args.db.display()))?;
    let normalised = crate::app::enrolment::normalised_platform_id(Some(pid)).ok().flatten();
    let mut n = 0;
    for id in normalised.iter().map(String::as_str).chain([pid.trim()]) {
        match store.forget_withdrawn_payment(id).await {
            Ok(k) => n += k,
            Err(e) => {
                store.close().await;
                return Err(e.into());
            }
        }
    }
    store.close().await;
    anyhow::ensure!(n > 0, "no payment line of a withdrawn participant with that platform id in {}", args.db.display());
    println!("removed {n} payment line(s) of a withdrawn participant from {} (paid)", args.db.display());
    Ok(())
}
