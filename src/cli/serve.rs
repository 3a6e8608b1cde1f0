use super::StudyArg;
use crate::startup::{Application, Config};
use std::io::Write;
use std::path::PathBuf;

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
    /// Take every request as sent over HTTPS: cookies Secure, HSTS. Behind a proxy named in
    /// COTEACH_TRUST_PROXY that sets X-Forwarded-Proto, each request says so itself.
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
    /// `full` (default): every commit waits until it is on disk (fsync), so an acknowledged
    /// answer survives a power cut or an operating-system crash too. `lose-on-power-cut`:
    /// commits are synced at checkpoints only; they survive a killed process, but the answers
    /// acknowledged in the last moments before a power cut can be lost.
    #[arg(long, env = "COTEACH_SYNC", default_value = "full", value_parser = ["full", "lose-on-power-cut"])]
    pub sync: String,
    /// Register a changed study file as a new version in this database (else `serve`
    /// refuses a database whose participants ran another version, with status 2).
    /// The variable takes 1/0, true/false, yes/no (on/off).
    #[arg(long, env = "COTEACH_NEW_VERSION", value_parser = clap::builder::BoolishValueParser::new())]
    pub new_version: bool,
    /// The reverse proxy's address or network (e.g. 127.0.0.1, 10.0.0.0/8; comma-separated
    /// for several): from it only, rate limits use the client address it forwards (last
    /// X-Forwarded-For entry, or Forwarded: for=) and X-Forwarded-Proto: https marks HTTPS.
    #[arg(long, env = "COTEACH_TRUST_PROXY", default_value = "")]
    pub trust_proxy: crate::web::limits::TrustedProxies,
    /// Requests handled at once; beyond, a request waits at most --queue-wait-ms, then 503.
    #[arg(long, env = "COTEACH_MAX_IN_FLIGHT", default_value_t = crate::web::overload::DEFAULT_MAX_IN_FLIGHT)]
    pub max_in_flight: usize,
    #[arg(long, env = "COTEACH_QUEUE_WAIT_MS", default_value_t = 1000)]
    pub queue_wait_ms: u64,
    /// Seconds a client has to send a request head; also how long an idle kept-alive
    /// connection stays open.
    #[arg(long, env = "COTEACH_HEADER_TIMEOUT_S", default_value_t = 10)]
    pub header_timeout_s: u64,
    /// Seconds a client has to send a request's body once its head arrived (then 408): a
    /// request takes one of the places in flight only once its body is in.
    #[arg(long, env = "COTEACH_BODY_TIMEOUT_S", default_value_t = crate::web::envelope::DEFAULT_BODY_TIMEOUT.as_secs())]
    pub body_timeout_s: u64,
}

impl ServeArgs {
    pub fn config(&self) -> Config {
        Config {
            study: self.study.study.clone(),
            bind: self.bind.clone(),
            db: self.db.clone(),
            bundle: self.bundle.clone(),
            admin_token: self.admin_token.clone(),
            secure_cookies: self.secure_cookies,
            seed: self.seed,
            busy_timeout_ms: self.busy_timeout_ms,
            max_pages: self.max_pages,
            sync_full: self.sync == "full",
            exclusive: true,
            new_version: self.new_version,
            trust_proxy: self.trust_proxy.clone(),
            max_in_flight: self.max_in_flight,
            queue_wait_ms: self.queue_wait_ms,
            header_read_timeout_s: self.header_timeout_s,
            body_timeout_s: self.body_timeout_s,
        }
    }
}

/// On a process allowed one core (`taskset`, a container's CPU set), a runtime on the
/// current thread: a multi-thread scheduler with its one worker pays for synchronisation
/// between workers that never happens. Blocking work (checkpoints, `COTEACH_SYNC=full`'s
/// fsyncs) goes to blocking threads either way.
fn runtime() -> std::io::Result<tokio::runtime::Runtime> {
    if std::thread::available_parallelism().is_ok_and(|n| n.get() == 1) {
        tokio::runtime::Builder::new_current_thread().enable_all().build()
    } else {
        tokio::runtime::Builder::new_multi_thread().enable_all().build()
    }
}

pub fn run(args: ServeArgs) -> anyhow::Result<()> {
    crate::init_tracing();
    let rt = runtime()?;
    rt.block_on(async move {
        let application = Application::build(args.config()).await?;
        let addr = application.address();
        // Scripts wait for this exact first line.
        println!("listening on http://{addr}");
        println!("participants: http://{addr}/");
        println!("admin:        http://{addr}/admin (log in with the admin token)");
        match application.new_admin_token() {
            Some(t) => println!("admin token:  {t}   (shown once; stored hashed. Set COTEACH_ADMIN_TOKEN to choose your own.)"),
            None => println!("admin token:  as printed at first start, or COTEACH_ADMIN_TOKEN"),
        }
        std::io::stdout().flush().ok();
        application.run_until_stopped(shutdown_signal()).await?;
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
