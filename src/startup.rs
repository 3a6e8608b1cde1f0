//! Start-up in one place: the study file, the teaching bundle, the database and the admin
//! token become the server's state, and a listener serves it. The `serve` command, the
//! tests, `simulate` and `bench` all start the server through `Application::build`.

use crate::app::StudyVersion;
use crate::store::{Store, StoreOptions};
use crate::study::Study;
use crate::study::bundle::{self, Bundle};
use crate::web::auth::{hash_token, new_token};
use crate::web::{AppState, app};
use anyhow::Context as _;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// What the server is started with (the `serve` flags, or a test's choices).
#[derive(Debug, Clone)]
pub struct Config {
    pub study: PathBuf,
    /// Address to listen on; port 0 picks a free port.
    pub bind: String,
    pub db: PathBuf,
    pub bundle: PathBuf,
    /// When `None`, the stored hash is used, or a new token is made and printed once.
    pub admin_token: Option<String>,
    pub secure_cookies: bool,
    pub seed: Option<u64>,
    pub busy_timeout_ms: u64,
    pub max_pages: Option<u64>,
    /// fsync every commit (`COTEACH_SYNC=full`, the default): an acknowledged answer survives
    /// a power cut too, not only a killed process.
    pub sync_full: bool,
    /// Hold the lock beside the database file while serving, so that a second server on
    /// the same file is refused at start (`serve` does; in-process test servers need not).
    pub exclusive: bool,
    /// Register the study as a new version even when the database's participants ran
    /// another one (`--new-version`).
    pub new_version: bool,
    /// The reverse proxies (addresses or networks) whose `X-Forwarded-For` / `Forwarded` give
    /// the client address (for rate limits) and whose `X-Forwarded-Proto` says HTTPS.
    pub trust_proxy: crate::web::limits::TrustedProxies,
    /// Requests handled at once; one that cannot start within `queue_wait_ms` gets 503.
    pub max_in_flight: usize,
    pub queue_wait_ms: u64,
    /// Seconds a client has to send a request head (also the idle keep-alive timeout).
    pub header_read_timeout_s: u64,
    /// Seconds a client has to send a request's body once its head arrived (then 408).
    pub body_timeout_s: u64,
}

impl Config {
    /// A server on a free loopback port over the given files, with the default knobs: what
    /// tests, benchmarks and `simulate` start in-process.
    pub fn local(study: PathBuf, db: PathBuf, bundle: PathBuf, admin_token: String) -> Self {
        Config {
            study,
            bind: "127.0.0.1:0".into(),
            db,
            bundle,
            admin_token: Some(admin_token),
            secure_cookies: false,
            seed: None,
            busy_timeout_ms: 5000,
            max_pages: None,
            sync_full: true,
            exclusive: false,
            new_version: false,
            trust_proxy: Default::default(),
            max_in_flight: crate::web::overload::DEFAULT_MAX_IN_FLIGHT,
            queue_wait_ms: 1000,
            header_read_timeout_s: 10,
            body_timeout_s: crate::web::envelope::DEFAULT_BODY_TIMEOUT.as_secs(),
        }
    }
}

/// The teaching bundle for the study: the file when it fits, else computed, and whether it
/// was computed. Nothing is written here: the file may be a running server's, and only the
/// server that serves a bundle writes it (`write_bundle`, once its database and version are
/// its own), so that a refused `serve` or an `export --study OLD.toml` leaves it as it was.
pub fn load_or_compute_bundle(study: &Study, path: &Path) -> anyhow::Result<(Bundle, bool)> {
    match std::fs::read_to_string(path) {
        Ok(text) => {
            let reason = match serde_json::from_str::<Bundle>(&text) {
                Ok(b) => match b.fits(study) {
                    Ok(()) => {
                        tracing::info!(path = %path.display(), "teaching bundle loaded");
                        return Ok((b, false));
                    }
                    Err(why) => format!("the teaching bundle {} does not fit the study file: {why}", path.display()),
                },
                Err(e) => format!("the teaching bundle {} cannot be read ({e})", path.display()),
            };
            tracing::warn!("{reason}; computing it now");
        }
        // The normal first start, not a problem.
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => tracing::info!(path = %path.display(), "computing the teaching bundle for the first time"),
        Err(e) => tracing::warn!(path = %path.display(), error = %e, "cannot read the teaching bundle; computing it now"),
    }
    let (b, _) = bundle::compute(study, study.k_max, |_, _| {})?;
    Ok((b, true))
}

/// Writes the bundle a server serves, so that its next start loads it.
pub fn write_bundle(path: &Path, b: &Bundle) {
    if let Err(e) = std::fs::write(path, b.to_json()) {
        tracing::warn!(error = %e, "could not write the teaching bundle; serving the computed one from memory");
    }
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

/// `serve` refused: the database's participants ran another study version. `main` exits
/// with status 2 on it.
#[derive(Debug)]
pub struct VersionChanged {
    pub db: PathBuf,
    /// The version served before (its fingerprint) and its participants.
    pub stored: String,
    pub stored_participants: i64,
    pub current: String,
    /// What changed, one line each.
    pub changes: Vec<String>,
}

impl std::fmt::Display for VersionChanged {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        use crate::study::version::short;
        writeln!(
            f,
            "the study file is not the study the {} participant(s) of {} ran (version {} there, {} now). What changed:",
            self.stored_participants,
            self.db.display(),
            short(&self.stored),
            short(&self.current)
        )?;
        for c in &self.changes {
            writeln!(f, "  - {c}")?;
        }
        writeln!(f, "Two ways on:")?;
        writeln!(f, "  1. a new database file for the changed study: --db NEW.db (COTEACH_DB), or")?;
        write!(
            f,
            "  2. --new-version (COTEACH_NEW_VERSION=1) to register the new version in this database; the dashboard, analysis and exports then show the new version and offer the old one"
        )
    }
}

impl std::error::Error for VersionChanged {}

/// Registers the served study version, or refuses when the database's participants ran
/// another one and `new_version` is not given. Participants of a database from before
/// versions were recorded join the version served at the first start.
pub async fn check_version(store: &Store, study: &Study, study_file: &str, bundle: &Bundle, db: &Path, new_version: bool) -> anyhow::Result<()> {
    let (fingerprint, summary) = crate::study::version::version(study, bundle);
    let versions = store.versions().await?;
    let known = versions.iter().any(|v| v.fingerprint == fingerprint);
    if !known
        && !new_version
        && let Some(last) = versions.iter().rev().find(|v| v.participants > 0)
    {
        let old: serde_json::Value = serde_json::from_str(&last.summary).unwrap_or_default();
        return Err(VersionChanged {
            db: db.to_path_buf(),
            stored: last.fingerprint.clone(),
            stored_participants: last.participants,
            current: fingerprint,
            changes: crate::study::version::changes(&old, &summary),
        }
        .into());
    }
    // Kept with its file and bundle, also when it was registered before they were kept: its
    // participants are served under it after a newer version is.
    store.register_version(&fingerprint, &summary.to_string(), study_file, &serde_json::to_string(bundle)?).await?;
    if !known {
        tracing::info!(version = %fingerprint, "study version registered");
    }
    let adopted = store.adopt_unversioned(&fingerprint).await?;
    if adopted > 0 {
        tracing::info!(participants = adopted, version = %fingerprint, "participants from before versions were recorded joined the version served");
    }
    Ok(())
}

/// The older versions whose participants are still taking part, each from its kept study
/// file and bundle, so that they finish under the version they enrolled in.
pub async fn older_versions(store: &Store, current: &str) -> anyhow::Result<Vec<StudyVersion>> {
    use crate::study::version::short;
    let mut running: std::collections::BTreeMap<String, i64> =
        store.versions().await?.into_iter().filter(|v| v.fingerprint != current && v.unfinished > 0).map(|v| (v.fingerprint, v.unfinished)).collect();
    let mut out = Vec::new();
    for kept in store.version_sources(current).await? {
        let Some(unfinished) = running.remove(&kept.fingerprint) else { continue };
        let parsed = Study::parse(&kept.study_file).map_err(anyhow::Error::from).and_then(|study| Ok((study, serde_json::from_str::<Bundle>(&kept.bundle)?)));
        let (study, bundle) = match parsed {
            Ok(v) => v,
            Err(e) => {
                tracing::warn!(version = %kept.fingerprint, unfinished, error = %e, "the kept study file of an older version cannot be read by this server: its unfinished participants are served under the current version");
                continue;
            }
        };
        let mut v = StudyVersion::new(study, bundle);
        if v.version != kept.fingerprint {
            // Read by a newer parser, the same file may summarise differently; its participants
            // keep the fingerprint they were recorded under.
            tracing::warn!(version = %kept.fingerprint, read_as = %v.version, "an older version's kept study file reads as another fingerprint now; served as kept");
            v.version = kept.fingerprint;
        }
        tracing::info!(version = %short(&v.version), unfinished, "participants of an older version are served under it until they finish");
        out.push(v);
    }
    for (fingerprint, unfinished) in running {
        tracing::warn!(version = %fingerprint, unfinished, "an older version without its kept study file (served before files were kept): its unfinished participants are served under the current version");
    }
    Ok(out)
}

/// The server's state, and the admin token when one was made now (to be printed once).
pub async fn build_state(config: &Config) -> anyhow::Result<(Arc<AppState>, Option<String>)> {
    let (study, study_file) = Study::read(&config.study)?;
    let (bundle, computed) = load_or_compute_bundle(&study, &config.bundle)?;
    for loss in bundle::check_teaching_loss(&study, &bundle)? {
        tracing::warn!("teaching loss accepted by the study file: {loss}");
    }
    if let Some(dir) = config.db.parent().filter(|d| !d.as_os_str().is_empty()) {
        anyhow::ensure!(dir.is_dir(), "the database directory {} does not exist", dir.display());
    }
    let opts = StoreOptions {
        busy_timeout: std::time::Duration::from_millis(config.busy_timeout_ms),
        max_pages: config.max_pages,
        sync_full: config.sync_full,
        exclusive: config.exclusive,
    };
    let store = Store::open_with(&config.db, &opts).await.with_context(|| format!("cannot open the database {}", config.db.display()))?;
    check_version(&store, &study, &study_file, &bundle, &config.db, config.new_version).await?;
    if computed {
        write_bundle(&config.bundle, &bundle);
    }
    let current = crate::study::version::version(&study, &bundle).0;
    let older = older_versions(&store, &current).await?;
    let (hash, printed) = admin_token_hash(&store, config.admin_token.clone()).await?;
    let mut state = AppState::new(study, bundle, store, hash, config.secure_cookies, config.seed);
    state.app = state.app.with_older(older);
    state.trust_proxy = config.trust_proxy.clone();
    state.body_timeout = std::time::Duration::from_secs(config.body_timeout_s.max(1));
    state.in_flight = crate::web::overload::InFlight::new(config.max_in_flight, std::time::Duration::from_millis(config.queue_wait_ms));
    if !config.trust_proxy.is_empty() {
        tracing::info!(proxies = %config.trust_proxy, "from these peers only, client addresses are taken from X-Forwarded-For / Forwarded and HTTPS from X-Forwarded-Proto (COTEACH_TRUST_PROXY)");
    }
    if !config.sync_full {
        tracing::warn!("COTEACH_SYNC=lose-on-power-cut: a power cut or an operating-system crash can lose the answers acknowledged in the last moments before it");
    }
    Ok((Arc::new(state), printed))
}

/// A write past the file-size limit (`ulimit -f`, a container's) raises SIGXFSZ, whose default
/// action kills the process: every participant would lose the server over one write. Ignored,
/// the write fails with EFBIG instead, SQLite reports an I/O error, and the batch's requests
/// are answered 503 like those of a full disk.
fn ignore_file_size_signal() {
    // SAFETY: setting a signal's disposition to SIG_IGN runs no handler code.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
}

/// A built server: its state and a bound listener, not yet serving.
pub struct Application {
    listener: tokio::net::TcpListener,
    address: SocketAddr,
    state: Arc<AppState>,
    new_admin_token: Option<String>,
    limits: crate::web::serve::ConnLimits,
}

impl Application {
    pub async fn build(config: Config) -> anyhow::Result<Application> {
        ignore_file_size_signal();
        let (state, new_admin_token) = build_state(&config).await?;
        let listener = tokio::net::TcpListener::bind(&config.bind).await.with_context(|| format!("cannot listen on {}", config.bind))?;
        let address = listener.local_addr()?;
        // `coteach delete` deletes through this server while it holds the file (see src/cli/delete.rs).
        if let Err(e) = state.store.announce(&address.to_string()) {
            tracing::warn!(error = %e, "cannot write the server's address beside the database; `coteach delete` then needs --url");
        }
        let files = crate::web::serve::raise_open_file_limit();
        let limits = crate::web::serve::ConnLimits::from_file_limit(files, std::time::Duration::from_secs(config.header_read_timeout_s.max(1)));
        tracing::info!(open_file_limit = ?files, max_connections = limits.max_connections, "open connections capped below the open-file limit");
        Ok(Application { listener, address, state, new_admin_token, limits })
    }

    pub fn address(&self) -> SocketAddr {
        self.address
    }

    pub fn state(&self) -> Arc<AppState> {
        self.state.clone()
    }

    /// The admin token made at this start, when none was given or stored.
    pub fn new_admin_token(&self) -> Option<&str> {
        self.new_admin_token.as_deref()
    }

    /// Serves until `shutdown` completes, then closes the database.
    pub async fn run_until_stopped(self, shutdown: impl Future<Output = ()> + Send + 'static) -> anyhow::Result<()> {
        let store = self.state.store.clone();
        crate::web::serve::serve(self.listener, app(self.state), self.limits, shutdown).await?;
        store.close().await;
        Ok(())
    }
}
