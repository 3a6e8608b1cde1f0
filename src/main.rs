use clap::Parser;

#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> std::process::ExitCode {
    if let Err(code) = coteach::store::configure_sqlite() {
        eprintln!("warning: SQLite was initialised before its settings (code {code}); it runs with its defaults");
    }
    let cli = coteach::cli::Cli::parse();
    match coteach::cli::run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) if e.downcast_ref::<coteach::startup::VersionChanged>().is_some() => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::from(2)
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn sqlite_takes_its_settings_and_runs_on_them() {
        assert_eq!(coteach::store::configure_sqlite(), Ok(()));
        let db = rusqlite::Connection::open_in_memory().unwrap();
        db.execute_batch(
            "CREATE TABLE t (x TEXT); WITH RECURSIVE n(i) AS (SELECT 1 UNION ALL SELECT i + 1 FROM n WHERE i < 2000) INSERT INTO t SELECT printf('%0500d', i) FROM n;",
        )
        .unwrap();
        let n: i64 = db.query_row("SELECT COUNT(DISTINCT x) FROM t", [], |r| r.get(0)).unwrap();
        assert_eq!(n, 2000);
        // Memory statistics are off: SQLite counted nothing.
        assert_eq!(unsafe { rusqlite::ffi::sqlite3_memory_used() }, 0);
    }
}
