use super::StudyArg;
use crate::store::Store;
use crate::study::Study;
use crate::study::bundle::{self, Bundle};
use crate::web::auth::{hash_token, new_token};
use crate::web::{AppState, app};
use anyhow::Context as _;
use std::io::Write;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;

#[derive(Debug, Clone, clap::Args)]
pub struct ServeArgs {
    #[command(flatten)]
    pub study: StudyArg,
    /// Address to listen on; port 0 picks a free port.
    #[arg(long, env = "COTEACH_BIND", default_value = "127.0.0.1:8080")]
    pub bind: String,
    /// The SQLite database file (created when missing).
    #[arg(long, env = "COTEACH_DB", default_value = "./coteach.db")]
    pub db: PathBuf,
    /// The teaching bundle; computed and written when missing or made for another study file.
    #[arg(long, env = "COTEACH_BUNDLE", default_value = "./teaching.json")]
    pub bundle: PathBuf,
    /// The admin token; when unset one is generated on first start, stored hashed, printed once.
    #[arg(long, env = "COTEACH_ADMIN_TOKEN", hide_env_values = true)]
    pub admin_token: Option<String>,
    /// Mark cookies Secure (set when the server is behind HTTPS).
    #[arg(long, env = "COTEACH_SECURE_COOKIES")]
    pub secure_cookies: bool,
    /// Seed for condition tie-breaks and strategy-option orders (reproducible pilots and bots).
    #[arg(long, env = "COTEACH_SEED")]
    pub seed: Option<u64>,
    /// Milliseconds a request waits for a database lock held by another process (then 503).
    #[arg(long, env = "COTEACH_BUSY_TIMEOUT_MS", default_value_t = 5000)]
    pub busy_timeout_ms: u64,
    /// Cap on the database size in 4 KiB pages (beyond it, writes answer 503).
    #[arg(long, env = "COTEACH_MAX_PAGES")]
    pub max_pages: Option<u64>,
}

impl ServeArgs {
    /// A server on a free loopback port over the given files, with the default knobs: what
    /// tests, benchmarks and `simulate` start in-process.
    pub fn local(study: PathBuf, db: PathBuf, bundle: PathBuf, admin_token: String) -> Self {
        ServeArgs {
            study: StudyArg { study },
            bind: "127.0.0.1:0".into(),
            db,
            bundle,
            admin_token: Some(admin_token),
            secure_cookies: false,
            seed: None,
            busy_timeout_ms: 5000,
            max_pages: None,
        }
    }
}

/// The teaching bundle for the study: the file when it fits, else computed and written.
pub fn load_or_compute_bundle(study: &Study, path: &Path) -> anyhow::Result<Bundle> {
    let reason = match std::fs::read_to_string(path) {
        Ok(text) => match serde_json::from_str::<Bundle>(&text) {
            Ok(b) => match b.fits(study) {
                Ok(()) => {
                    tracing::info!(path = %path.display(), "teaching bundle loaded");
                    return Ok(b);
                }
                Err(why) => format!("the teaching bundle {} does not fit the study file: {why}", path.display()),
            },
            Err(e) => format!("the teaching bundle {} cannot be read ({e})", path.display()),
        },
        Err(_) => format!("there is no teaching bundle at {}", path.display()),
    };
    tracing::warn!("{reason}; computing it now");
    let (b, _) = bundle::compute(study, study.k_max, |_, _| {})?;
    if let Err(e) = std::fs::write(path, b.to_json()) {
        tracing::warn!(error = %e, "could not write the teaching bundle; serving the computed one from memory");
    }
    Ok(b)
}

/// The admin token hash: from the flag or environment, else the stored one, else a new token
/// that is printed once.
async fn admin_token_hash(store: &Store, given: Option<String>) -> anyhow::Result<(String, Option<String>)> {
    if let Some(t) = given.filter(|t| !t.is_empty()) {
        anyhow::ensure!(t.len() >= 16, "COTEACH_ADMIN_TOKEN must be at least 16 characters");
        let h = hash_token(&t);
        store.set_setting("admin_token_hash", &h).await?;
        return Ok((h, None));
    }
    if let Some(h) = store.setting("admin_token_hash").await? {
        return Ok((h, None));
    }
    let t = new_token();
    let h = hash_token(&t);
    store.set_setting("admin_token_hash", &h).await?;
    Ok((h, Some(t)))
}

pub async fn build_state(args: &ServeArgs) -> anyhow::Result<(Arc<AppState>, Option<String>)> {
    let study = Study::from_path(&args.study.study)?;
    let bundle = load_or_compute_bundle(&study, &args.bundle)?;
    for loss in bundle::check_teaching_loss(&study, &bundle)? {
        tracing::warn!("teaching loss accepted by the study file: {loss}");
    }
    if let Some(dir) = args.db.parent().filter(|d| !d.as_os_str().is_empty()) {
        anyhow::ensure!(dir.is_dir(), "the database directory {} does not exist", dir.display());
    }
    let opts = crate::store::StoreOptions { busy_timeout: std::time::Duration::from_millis(args.busy_timeout_ms), max_pages: args.max_pages };
    let store = Store::open_with(&args.db, &opts).await.with_context(|| format!("cannot open the database {}", args.db.display()))?;
    let (hash, printed) = admin_token_hash(&store, args.admin_token.clone()).await?;
    Ok((Arc::new(AppState::new(study, bundle, store, hash, args.secure_cookies, args.seed)), printed))
}

pub fn run(args: ServeArgs) -> anyhow::Result<()> {
    crate::init_tracing();
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    rt.block_on(async move {
        let (state, new_token) = build_state(&args).await?;
        let listener = tokio::net::TcpListener::bind(&args.bind).await.with_context(|| format!("cannot listen on {}", args.bind))?;
        let addr = listener.local_addr()?;
        // Scripts wait for this exact first line.
        println!("listening on http://{addr}");
        println!("participants: http://{addr}/");
        println!("admin:        http://{addr}/admin (log in with the admin token)");
        match &new_token {
            Some(t) => println!("admin token:  {t}   (shown once; stored hashed. Set COTEACH_ADMIN_TOKEN to choose your own.)"),
            None => println!("admin token:  as printed at first start, or COTEACH_ADMIN_TOKEN"),
        }
        std::io::stdout().flush().ok();
        let store = state.store.clone();
        axum::serve(listener, app(state).into_make_service_with_connect_info::<SocketAddr>())
            .with_graceful_shutdown(shutdown_signal())
            .await?;
        store.close().await;
        tracing::info!("server stopped");
        Ok(())
    })
}

async fn shutdown_signal() {
    let ctrl_c = async {
        tokio::signal::ctrl_c().await.ok();
    };
    #[cfg(unix)]
    let term = async {
        if let Ok(mut s) = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            s.recv().await;
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! { _ = ctrl_c => {}, _ = term => {} }
    tracing::info!("shutting down");
}
