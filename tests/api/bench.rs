//! `coteach bench load`, the tool behind docs/benchmarks.md: its tables (one whole study per
//! bot, and the steady state), in process and against a running server, with every
//! acknowledged turn found stored.

use crate::common::*;

/// The rows of the first table and of the per-endpoint table, by participant count.
fn check_output(stdout: &str, counts: &[usize]) {
    let header = stdout.lines().position(|l| {
        l.split_whitespace().collect::<Vec<_>>() == ["N", "turns", "wall_s", "turns/s(games)", "turns/s(study)", "requests/s", "p50_ms", "p99_ms", "max_ms", "errors", "lost"]
    });
    let header = header.unwrap_or_else(|| panic!("no table header in:\n{stdout}"));
    for (i, &n) in counts.iter().enumerate() {
        let row: Vec<&str> = stdout.lines().nth(header + 1 + i).unwrap().split_whitespace().collect();
        assert_eq!(row[0], n.to_string(), "{stdout}");
        assert!(row[1].parse::<usize>().unwrap() > 0, "{stdout}");
        assert_eq!(&row[9..], ["0", "0"], "no error and no acknowledged turn lost:\n{stdout}");
        let endpoint = |name: &str| {
            stdout
                .lines()
                .find(|l| l.split_whitespace().next() == Some(&n.to_string()) && l.contains(name))
                .unwrap_or_else(|| panic!("no {name} row for {n}:\n{stdout}"))
                .split_whitespace()
                .map(str::to_string)
                .collect::<Vec<_>>()
        };
        assert_eq!(endpoint("enrolment")[2], n.to_string(), "one enrolment a bot:\n{stdout}");
        assert!(endpoint("POST turn")[3].parse::<f64>().unwrap() > 0.0, "{stdout}");
    }
}

#[test]
fn bench_load_runs_in_process() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_coteach")).args(["bench", "load", "--participants", "2,8"]).current_dir(repo_file("")).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    check_output(&stdout, &[2, 8]);
}

#[tokio::test]
async fn bench_load_drives_a_running_server_and_finds_its_turns_stored() {
    let app = spawn_app().await;
    let (base, study) = (app.base.clone(), repo_file("study.toml"));
    // The server runs on this test's runtime: the client waits on a thread of its own.
    let out = tokio::task::spawn_blocking(move || {
        std::process::Command::new(env!("CARGO_BIN_EXE_coteach"))
            .args(["bench", "load", "--participants", "3", "--url", &base, "--admin-token", ADMIN_TOKEN, "--study"])
            .arg(study)
            .output()
            .unwrap()
    })
    .await
    .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    check_output(&stdout, &[3]);
    let db = app.db().await;
    let bots: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM participants WHERE simulated = 1 AND stage = 'done'").fetch_one(&db).await.unwrap();
    assert_eq!(bots, 3);
}

/// The steady-state table's rows by participant count, with the per-endpoint rows; returns
/// each row's participants and finished columns.
fn check_steady_output(stdout: &str, counts: &[usize], seconds: &str) -> Vec<(usize, usize)> {
    let header = stdout.lines().position(|l| {
        l.split_whitespace().collect::<Vec<_>>() == ["N", "participants", "finished", "turns", "window_s", "turns/s", "requests/s", "p50_ms", "p99_ms", "max_ms", "errors", "lost"]
    });
    let header = header.unwrap_or_else(|| panic!("no steady-state table header in:\n{stdout}"));
    let mut out = Vec::new();
    for (i, &n) in counts.iter().enumerate() {
        let row: Vec<&str> = stdout.lines().nth(header + 1 + i).unwrap().split_whitespace().collect();
        assert_eq!(row[0], n.to_string(), "{stdout}");
        let (participants, finished): (usize, usize) = (row[1].parse().unwrap(), row[2].parse().unwrap());
        // Each bot took a new participant when its first finished, within the warm-up alone.
        assert!(finished >= n && participants > n && participants >= finished, "{stdout}");
        assert!(row[3].parse::<usize>().unwrap() > 0, "turns answered in the measured seconds:\n{stdout}");
        assert_eq!(row[4], seconds, "{stdout}");
        assert!(row[5].parse::<f64>().unwrap() > 0.0, "{stdout}");
        assert_eq!(&row[10..], ["0", "0"], "no error and no acknowledged turn lost:\n{stdout}");
        let endpoint = |name: &str| {
            stdout
                .lines()
                .find(|l| l.split_whitespace().next() == Some(&n.to_string()) && l.contains(name))
                .unwrap_or_else(|| panic!("no {name} row for {n}:\n{stdout}"))
                .split_whitespace()
                .map(str::to_string)
                .collect::<Vec<_>>()
        };
        assert!(endpoint("POST turn")[3].parse::<usize>().unwrap() > 0, "{stdout}");
        assert!(endpoint("enrolment")[2].parse::<usize>().unwrap() <= participants, "{stdout}");
        out.push((participants, finished));
    }
    out
}

#[test]
fn bench_load_steady_state_runs_in_process() {
    let out =
        std::process::Command::new(env!("CARGO_BIN_EXE_coteach")).args(["bench", "load", "--participants", "2,8", "--seconds", "1"]).current_dir(repo_file("")).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("2 s warm-up, then 1 s measured"), "{stdout}");
    check_steady_output(&stdout, &[2, 8], "1.00");
}

#[tokio::test]
async fn bench_load_steady_state_drives_a_running_server_and_finds_its_turns_stored() {
    let app = spawn_app().await;
    let (base, study) = (app.base.clone(), repo_file("study.toml"));
    // Paced (a mean 5 ms before each request), so that the bots' enrolments stay within
    // the test server's 600 a minute.
    let out = tokio::task::spawn_blocking(move || {
        std::process::Command::new(env!("CARGO_BIN_EXE_coteach"))
            .args(["bench", "load", "--participants", "3", "--seconds", "1", "--think-ms", "5", "--url", &base, "--admin-token", ADMIN_TOKEN, "--study"])
            .arg(study)
            .output()
            .unwrap()
    })
    .await
    .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    let [(participants, finished)] = check_steady_output(&stdout, &[3], "1.00")[..] else { panic!("one row") };
    let db = app.db().await;
    let count = |q: &'static str| {
        let db = db.clone();
        async move { sqlx::query_scalar::<_, i64>(q).fetch_one(&db).await.unwrap() as usize }
    };
    assert_eq!(count("SELECT COUNT(*) FROM participants WHERE simulated = 1").await, participants, "{stdout}");
    assert_eq!(count("SELECT COUNT(*) FROM participants WHERE simulated = 1 AND stage = 'done'").await, finished, "{stdout}");
}

/// `bench admin` builds its study from a few played participants and their copies, and
/// prints each admin answer cold and cached and the export's time and memory.
#[test]
fn bench_admin_copies_played_participants_and_times_each_admin_answer() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_coteach"))
        .args(["bench", "admin", "--participants", "12", "--played", "4", "--dashboards", "1", "--seconds", "1"])
        .current_dir(repo_file(""))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("played 4 in ") && stdout.contains("copied to 12 in "), "{stdout}");
    for path in ["/api/v1/admin/summary", "/api/v1/admin/results", "/api/v1/admin/flow", "/api/v1/admin/live", "/api/v1/admin/participants ", "/admin/analysis"] {
        let row: Vec<&str> = stdout.lines().find(|l| l.starts_with(path)).unwrap_or_else(|| panic!("no {path} row:\n{stdout}")).split_whitespace().collect();
        assert!(row[1..4].iter().all(|ms| ms.parse::<f64>().is_ok_and(|v| v >= 0.0)), "{stdout}");
    }
    assert!(stdout.contains("coteach export --phase all --simulated include: "), "{stdout}");
}
