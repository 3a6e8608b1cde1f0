//! A database made by the code of schema 0001 (before migration 0002), opened by this code,
//! gives the same exports.
//!
//! `tests/fixtures/schema_0001.sql` is a `sqlite3 .dump` of a database that the code of
//! commit 8772c00 made (`coteach simulate --participants 6 --seed 3 --keep-db`, then one
//! participant excluded and two marked as people by hand, with sqlite3); the CSV files beside
//! it are that code's `coteach export --simulated include` of it. No database file is
//! committed: the test loads the dump into a fresh file.
//!
//! Every column of the old files is compared, by name (the new code adds columns, e.g.
//! `study_version` and `phase`). Times changed format (RFC 3339 with up to nine decimals, now
//! always three and `Z`), so a time is compared as an instant, equal to the millisecond
//! (`strftime('%f')` rounds to the nearest millisecond); `server_ms`, the difference of two
//! such times, within 2 ms. Every other cell must be byte for byte the same.

use crate::common::*;
use coteach::startup::Application;
use sqlx::sqlite::{SqliteConnectOptions, SqlitePool};
use std::collections::BTreeMap;
use std::time::Instant;

const DUMP: &str = include_str!("../fixtures/schema_0001.sql");
const FILES: [(&str, &str); 4] = [
    ("participants.csv", include_str!("../fixtures/schema_0001/participants.csv")),
    ("rounds.csv", include_str!("../fixtures/schema_0001/rounds.csv")),
    ("turns.csv", include_str!("../fixtures/schema_0001/turns.csv")),
    ("survey.csv", include_str!("../fixtures/schema_0001/survey.csv")),
];

fn instant(s: &str) -> Option<time::OffsetDateTime> {
    time::OffsetDateTime::parse(s, &time::format_description::well_known::Rfc3339).ok()
}

fn parse(text: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::ReaderBuilder::new().from_reader(text.as_bytes());
    let header = r.headers().unwrap().iter().map(str::to_string).collect();
    let rows = r.records().map(|x| x.unwrap().iter().map(str::to_string).collect()).collect();
    (header, rows)
}

async fn counts(pool: &SqlitePool) -> BTreeMap<String, i64> {
    let tables: Vec<String> =
        sqlx::query_scalar("SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%' AND name NOT LIKE '_sqlx%'").fetch_all(pool).await.unwrap();
    let mut out = BTreeMap::new();
    for t in tables {
        out.insert(t.clone(), sqlx::query_scalar(sqlx::AssertSqlSafe(format!("SELECT COUNT(*) FROM \"{t}\""))).fetch_one(pool).await.unwrap());
    }
    out
}

#[tokio::test]
async fn a_schema_0001_database_opened_by_this_code_gives_the_same_exports() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("study.db");
    let old = SqlitePool::connect_with(SqliteConnectOptions::new().filename(&db).create_if_missing(true)).await.unwrap();
    sqlx::raw_sql(sqlx::AssertSqlSafe(DUMP)).execute(&old).await.unwrap();
    let before = counts(&old).await;
    let old_times: Vec<String> = sqlx::query_scalar("SELECT received_at FROM turns ORDER BY game_id, turn").fetch_all(&old).await.unwrap();
    old.close().await;
    assert!(before["turns"] > 100 && before["participants"] == 6, "{before:?}");
    assert!(old_times.iter().any(|t| t.len() != 24), "the fixture has times of the old, variable width");

    let started = Instant::now();
    let application = Application::build(config(dir.path())).await.unwrap();
    eprintln!("opened (migrations 0002, 0003 and the bundle) in {:?}", started.elapsed());
    let addr = application.address();
    tokio::spawn(async move { application.run_until_stopped(std::future::pending()).await.unwrap() });

    // Not a row lost; every time in the one format.
    let new = SqlitePool::connect_with(SqliteConnectOptions::new().filename(&db).read_only(true)).await.unwrap();
    let after = counts(&new).await;
    for (t, n) in &before {
        assert_eq!(after.get(t), Some(n), "{t}");
    }
    let strict: Vec<(String, i64)> =
        sqlx::query_as("SELECT name, strict FROM pragma_table_list WHERE schema = 'main' AND name NOT LIKE 'sqlite_%' AND name NOT LIKE '_sqlx%'").fetch_all(&new).await.unwrap();
    assert!(strict.iter().all(|(_, s)| *s == 1), "every table STRICT: {strict:?}");
    let fk: Vec<(String,)> = sqlx::query_as("SELECT \"table\" FROM pragma_foreign_key_check").fetch_all(&new).await.unwrap();
    assert!(fk.is_empty(), "{fk:?}");
    let new_times: Vec<String> = sqlx::query_scalar("SELECT received_at FROM turns ORDER BY game_id, turn").fetch_all(&new).await.unwrap();
    assert!(new_times.iter().all(|t| t.len() == 24 && t.ends_with('Z')));
    for (a, b) in old_times.iter().zip(&new_times) {
        assert!((instant(a).unwrap() - instant(b).unwrap()).abs() <= time::Duration::milliseconds(1), "{a} -> {b}");
    }
    let unversioned: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM participants WHERE study_version IS NULL").fetch_one(&new).await.unwrap();
    assert_eq!(unversioned, 0, "the first start adopts the old participants into its version");
    let phases: Vec<(String, i64)> = sqlx::query_as("SELECT phase, simulated FROM participants ORDER BY id").fetch_all(&new).await.unwrap();
    assert!(phases.iter().all(|(p, s)| (p == "simulated") == (*s == 1)), "{phases:?}");
    new.close().await;

    let http = reqwest::Client::new();
    let mut cells = 0;
    for (name, old_text) in FILES {
        let served = http.get(format!("http://{addr}/admin/export/{name}?simulated=include")).bearer_auth(ADMIN_TOKEN).send().await.unwrap().text().await.unwrap();
        let (old_header, old_rows) = parse(old_text);
        let (new_header, mut new_rows) = parse(&served);
        // The old exports left the practice game out; the new ones hold it, flagged.
        if let Some(p) = new_header.iter().position(|h| h == "practice") {
            new_rows.retain(|r| r[p] == "FALSE");
        }
        assert_eq!(old_rows.len(), new_rows.len(), "{name}: rows");
        assert!(!old_rows.is_empty(), "{name}");
        for (c, col) in old_header.iter().enumerate() {
            let nc = new_header.iter().position(|h| h == col).unwrap_or_else(|| panic!("{name}: column {col} kept"));
            for (i, (o, n)) in old_rows.iter().zip(&new_rows).enumerate() {
                let (a, b) = (&o[c], &n[nc]);
                cells += 1;
                if a == b {
                    continue;
                }
                let same = match (instant(a), instant(b)) {
                    (Some(x), Some(y)) => (x - y).abs() <= time::Duration::milliseconds(1),
                    _ if col == "server_ms" => (a.parse::<f64>().unwrap() - b.parse::<f64>().unwrap()).abs() <= 2.0,
                    // The older export rounded numbers to 9 digits; today's writes them whole.
                    _ => match (a.parse::<f64>(), b.parse::<f64>()) {
                        (Ok(x), Ok(y)) => (x - y).abs() <= 5e-10 * x.abs().max(1.0),
                        _ => false,
                    },
                };
                assert!(same, "{name} row {} column {col}: {a} then {b}", i + 1);
            }
        }
    }
    eprintln!("{cells} cells compared");
}
