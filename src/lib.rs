//! coteach: a study server for human-robot machine-teaching studies.
//!
//! `game` and `teaching` are pure computation; `study` holds the study as defined (the file,
//! the bundle, versions, assignment, stages, turns, the measures of one game) as plain
//! logic; `analysis` holds every statistic across participants (the hypotheses' tests, the
//! mixed model, the scripts shipped with the exports); `store` is the only place with SQL; `app` holds the study's use cases over
//! them, answering with the wire types of `api`; `web` turns HTTP and the pages into calls
//! of the use cases; `startup` builds and starts the server.

pub mod analysis;
pub mod api;
pub mod app;
pub mod cli;
pub mod export;
pub mod game;
pub mod simulate;
pub mod startup;
pub mod store;
pub mod study;
pub mod teaching;
pub mod web;

/// Logs to standard error (standard output carries the start-up lines scripts read).
pub fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_env("COTEACH_LOG").unwrap_or_else(|_| "coteach=info,tower_http=warn".into());
    let _ = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).try_init();
}
