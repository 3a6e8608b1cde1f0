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
pub mod preregister;
pub mod simulate;
pub mod startup;
pub mod store;
pub mod study;
pub mod teaching;
pub mod web;

/// Logs to standard error (standard output carries the start-up lines scripts read): plain
/// lines, with colours only when standard error is a terminal, or with
/// `COTEACH_LOG_FORMAT=json` one JSON object a line for journald or a log shipper.
pub fn init_tracing() {
    use std::io::IsTerminal;
    let filter = tracing_subscriber::EnvFilter::try_from_env("COTEACH_LOG").unwrap_or_else(|_| "coteach=info".into());
    let builder = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr);
    let _ = match log_format(std::env::var("COTEACH_LOG_FORMAT").ok().as_deref()) {
        LogFormat::Json => builder.json().with_current_span(false).try_init(),
        LogFormat::Text => builder.with_ansi(std::io::stderr().is_terminal()).try_init(),
    };
}

#[derive(Debug, PartialEq, Eq)]
enum LogFormat {
    Text,
    Json,
}

fn log_format(value: Option<&str>) -> LogFormat {
    match value.map(str::trim) {
        Some(v) if v.eq_ignore_ascii_case("json") => LogFormat::Json,
        _ => LogFormat::Text,
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_log_format_is_text_unless_json_is_asked_for() {
        use super::{LogFormat, log_format};
        assert_eq!(log_format(None), LogFormat::Text);
        assert_eq!(log_format(Some("json")), LogFormat::Json);
        assert_eq!(log_format(Some("JSON ")), LogFormat::Json);
        assert_eq!(log_format(Some("text")), LogFormat::Text);
    }
}
