//! One filter everywhere (issue 28 item 4): on one database with pilots, dropouts, an
//! excluded participant, bots and two study versions, the dashboard's analysis
//! (`/api/v1/admin/results`), `/api/v1/admin/summary` and both shipped scripts run on
//! `coteach export` report the same participants by condition and the same means; the
//! export names its selection in `datapackage.json`, and `--phase pilot` exports the pilots.

use crate::common::*;
use coteach::simulate::driver;
use coteach::simulate::{BotKind, SimConfig};
use coteach::startup::Application;
use reqwest::StatusCode;
use serde_json::{Value, json};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The study file with its first questionnaire item reworded: another study version.
fn reworded_study(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(repo_file("study.toml")).unwrap();
    let study = coteach::study::Study::parse(&text).unwrap();
    let needle = format!("text = \"{}\"", study.survey.items[0].text);
    assert!(text.contains(&needle), "the first item's text is written as {needle}");
    let path = dir.join("reworded.toml");
    std::fs::write(&path, text.replacen(&needle, "text = \"A question asked differently.\"", 1)).unwrap();
    path
}

/// `coteach export` of the current version's participants, with `flags`.
fn export(db: &Path, bundle: &Path, out: &Path, flags: &[&str]) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_coteach"))
        .arg("export")
        .args(flags)
        .arg("--out")
        .arg(out)
        .env("COTEACH_DB", db)
        .env("COTEACH_STUDY", repo_file("study.toml"))
        .env("COTEACH_BUNDLE", bundle)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// A CSV's rows as column name to cell.
fn rows(path: &Path) -> Vec<BTreeMap<String, String>> {
    let mut rd = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
    rd.records().map(|r| header.iter().cloned().zip(r.unwrap().iter().map(String::from)).collect()).collect()
}

fn package(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("datapackage.json")).unwrap()).unwrap()
}

/// A script on an export: its JSON, and its text output.
fn run_script(program: &str, dir: &Path, script: &str) -> (Value, String) {
    let run = |json: bool| {
        let mut cmd = Command::new(program);
        cmd.arg(dir.join(script)).arg(dir);
        if json {
            cmd.arg("--json");
        }
        let out = cmd.output().unwrap();
        assert!(out.status.success(), "{script}: {}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let json = run(true);
    let v = serde_json::from_str(&json).unwrap_or_else(|e| panic!("{script}: {e}\n{json}"));
    (v, run(false))
}

/// Each condition's participants and mean performance ratio, as one report gives them.
fn by_condition(conditions: &Value, what: &str) -> BTreeMap<String, (u64, f64)> {
    conditions
        .as_array()
        .unwrap_or_else(|| panic!("{what}: no conditions"))
        .iter()
        .filter(|c| c["performance_ratio"]["n"].as_u64().unwrap_or(0) > 0)
        .map(|c| {
            let p = &c["performance_ratio"];
            (c["condition"].as_str().unwrap().to_string(), (p["n"].as_u64().unwrap(), p["mean"].as_f64().unwrap_or_else(|| panic!("{what}: {c}"))))
        })
        .collect()
}

fn same(a: &BTreeMap<String, (u64, f64)>, b: &BTreeMap<String, (u64, f64)>, what: &str) {
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>(), "{what}: conditions");
    for (c, (n, mean)) in a {
        let (m, other) = b[c];
        assert_eq!(*n, m, "{what}: n of {c}");
        assert!((mean - other).abs() <= 1e-9, "{what}: mean of {c}: {mean} vs {other}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_the_summary_the_export_and_both_scripts_analyse_the_same_participants() {
    // Version B first (a reworded questionnaire): two people finish it.
    let scratch = tempfile::tempdir().unwrap();
    let reworded = reworded_study(scratch.path());
    let old = spawn_app_with(|c| c.study = reworded.clone()).await;
    for i in 0..2 {
        let (st, v) = old.client(None).call(Call::Enrol(&consenting_as(&format!("PIDOLD{i}")))).await;
        assert_eq!(st, StatusCode::CREATED, "{v}");
        run_participant(&old.client(v["token"].as_str()), &old.study, Play::Optimal).await;
    }
    // Then the study file as shipped, registered as a new version in the same database: the
    // current one, which every default below means.
    let mut config = config(old.dir.path());
    config.bundle = old.dir.path().join("teaching-current.json");
    config.new_version = true;
    let current = Application::build(config.clone()).await.expect("a new version");
    let (study, version) = (current.state().study.clone(), current.state().version.clone());
    let base = format!("http://{}", current.address());
    tokio::spawn(async move { current.run_until_stopped(std::future::pending()).await.unwrap() });
    let http = reqwest::Client::new();
    let client = |token: Option<&str>| Client::new(base.clone(), token.map(str::to_string), http.clone());
    let admin = client(Some(ADMIN_TOKEN));
    let enrol = |pid: String| async move {
        let (st, v) = client(None).call(Call::Enrol(&consenting_as(&pid))).await;
        assert_eq!(st, StatusCode::CREATED, "{v}");
        (client(v["token"].as_str()), v["participant_id"].as_str().unwrap().to_string())
    };
    let switch = |phase: &'static str| {
        let http = reqwest::Client::builder().redirect(reqwest::redirect::Policy::none()).build().unwrap();
        let base = base.clone();
        async move {
            let r = http
                .post(format!("{base}/admin/phase"))
                .bearer_auth(ADMIN_TOKEN)
                .header("origin", base.clone())
                .header("content-type", "application/x-www-form-urlencoded")
                .body(format!("phase={phase}"))
                .send()
                .await
                .unwrap();
            assert_eq!(r.status(), StatusCode::SEE_OTHER);
        }
    };

    // Three pilots who finish, one who drops out.
    switch("pilot").await;
    let mut pilots = BTreeSet::new();
    for i in 0..4 {
        let (c, code) = enrol(format!("PIDPILOT{i}")).await;
        if i == 3 {
            finish_practice(&c, &study).await;
        } else {
            run_participant(&c, &study, Play::Optimal).await;
        }
        pilots.insert(code);
    }
    // The live study: fourteen people finish, two drop out (one after the practice, one in
    // round 0), and the experimenter excludes one finisher.
    switch("live").await;
    let mut live = BTreeSet::new();
    let mut finishers = Vec::new();
    for i in 0..16 {
        let (c, code) = enrol(format!("PIDLIVE{i}")).await;
        match i {
            14 => finish_practice(&c, &study).await,
            15 => {
                finish_practice(&c, &study).await;
                watch_teaching(&c, 0).await;
            }
            _ => {
                run_participant(&c, &study, if i % 3 == 0 { Play::Greedy } else { Play::Optimal }).await;
                finishers.push(code.clone());
            }
        }
        live.insert(code);
    }
    let (st, v) = admin.post(&format!("/api/v1/admin/participants/{}/exclusion", finishers[4]), json!({"excluded": true, "reason": "asked to be left out"})).await;
    assert_eq!(st, StatusCode::NO_CONTENT, "{v}");
    // Bots, in their own phase.
    let sim = SimConfig { participants: 6, seed: 5, bot: BotKind::Learner, concurrency: 3, ..SimConfig::default() };
    driver::run(&base, &study, &sim, |_| {}).await.unwrap();
    // Every participant's ratios differ a little (played games give few distinct ones), so that
    // no condition mean is the same by construction; the server and the export read these rows.
    let db = sqlx::SqlitePool::connect_with(sqlx::sqlite::SqliteConnectOptions::new().filename(old.db_path())).await.unwrap();
    sqlx::query("UPDATE games SET performance_ratio = performance_ratio - 0.07 * (participant_id * 7 % 5) - 0.013 * ((id * 3 + round) % 4) WHERE round >= 0 AND performance_ratio IS NOT NULL")
        .execute(&db)
        .await
        .unwrap();
    let phases: Vec<(String, i64)> = sqlx::query_as("SELECT phase, COUNT(*) FROM participants GROUP BY phase ORDER BY phase").fetch_all(&db).await.unwrap();
    assert_eq!(phases, vec![("live".into(), 16 + 2), ("pilot".into(), 4), ("simulated".into(), 6)], "version B's two people are live");
    db.close().await;

    // The server's analysis and summary, by default: the current version's live people who
    // finished and were not excluded.
    let (st, results) = admin.get("/api/v1/admin/results").await;
    assert_eq!(st, StatusCode::OK, "{results}");
    assert_eq!(results["n"], 13, "14 live finishers, one excluded");
    let server = by_condition(&results["conditions"], "/results");
    assert_eq!(server.values().map(|v| v.0).sum::<u64>(), 13);
    let (st, summary) = admin.get("/api/v1/admin/summary").await;
    assert_eq!(st, StatusCode::OK, "{summary}");
    same(&by_condition(&summary["conditions"], "/summary"), &server, "/summary against /results");

    // `coteach export` with its defaults: the same participants, named in datapackage.json.
    let bundle = config.bundle.clone();
    let out = scratch.path().join("export");
    let said = export(&old.db_path(), &bundle, &out, &[]);
    assert!(said.contains(&format!("exporting 16 participants: study version {}, the live study, people only", &version[..12])), "{said}");
    let p = package(&out);
    assert_eq!(p["selection"]["version"], version.as_str());
    assert_eq!(p["selection"]["phase"], "live");
    assert_eq!(p["selection"]["simulated"], "exclude");
    assert_eq!(p["selection"]["participants"], 16, "every live person of the version, dropouts and the excluded one too");
    let people = rows(&out.join("participants.csv"));
    assert_eq!(people.iter().map(|r| r["participant"].clone()).collect::<BTreeSet<_>>(), live);
    for file in ["participants.csv", "rounds.csv", "turns.csv", "survey.csv", "teaching_views.csv", "stage_events.csv", "checks.csv"] {
        for r in rows(&out.join(file)) {
            assert!(r["phase"] == "live" && r["simulated"] == "FALSE" && r["study_version"] == version, "{file}: {r:?}");
            assert!(live.contains(&r["participant"]), "{file}: {r:?}");
        }
    }
    let flow = rows(&out.join("flow.csv"));
    let consented = flow.iter().find(|r| r["table"] == "flow" && r["step"] == "consented" && r["condition"] == "all").expect("the flow's first step");
    assert_eq!(consented["n"], "16", "the flow counts the exported participants");

    // Both scripts on that export: the same n by condition and the same means, and they say
    // which participants they analyse.
    for (program, script) in [("python3", "analysis.py"), ("Rscript", "analysis.R")] {
        let (r, text) = run_script(program, &out, script);
        assert_eq!(r["n"], 13, "{script}");
        same(&by_condition(&r["conditions"], script), &server, &format!("{script} against /results"));
        assert_eq!(r["selection"]["phase"], "live", "{script}: {}", r["selection"]);
        assert_eq!(r["selection"]["simulated_analysed"], "exclude", "{script}");
        let named = format!("Selection: study version {}, the live study, people only (16 participants exported)", &version[..12]);
        assert!(text.starts_with(&named), "{script}:\n{text}");
    }

    // The admin's download under the same (default) query: the same participants and package.
    let zip = http.get(format!("{base}/admin/export/coteach-export.zip")).bearer_auth(ADMIN_TOKEN).send().await.unwrap();
    assert_eq!(zip.status(), StatusCode::OK);
    let mut archive = zip::ZipArchive::new(std::io::Cursor::new(zip.bytes().await.unwrap())).unwrap();
    let mut text = String::new();
    std::io::Read::read_to_string(&mut archive.by_name("participants.csv").unwrap(), &mut text).unwrap();
    let downloaded = scratch.path().join("downloaded.csv");
    std::fs::write(&downloaded, text).unwrap();
    assert_eq!(rows(&downloaded).iter().map(|r| r["participant"].clone()).collect::<BTreeSet<_>>(), live, "the zip");
    let mut text = String::new();
    std::io::Read::read_to_string(&mut archive.by_name("datapackage.json").unwrap(), &mut text).unwrap();
    let zipped: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(zipped["selection"], p["selection"], "the zip's package names the same selection");

    // The pilot: `--phase pilot` exports the pilots and nobody else, and so does the dashboard's
    // download with `?phase=pilot`; the platform's files still pay everyone who is owed.
    let pilot = scratch.path().join("pilot");
    export(&old.db_path(), &bundle, &pilot, &["--phase", "pilot", "--platform-ids"]);
    let p = package(&pilot);
    assert_eq!((&p["selection"]["phase"], &p["selection"]["participants"]), (&json!("pilot"), &json!(4)));
    assert_eq!(rows(&pilot.join("participants.csv")).iter().map(|r| r["participant"].clone()).collect::<BTreeSet<_>>(), pilots);
    for file in ["rounds.csv", "turns.csv", "survey.csv", "stage_events.csv"] {
        let rs = rows(&pilot.join(file));
        assert!(!rs.is_empty() && rs.iter().all(|r| r["phase"] == "pilot" && pilots.contains(&r["participant"])), "{file}");
    }
    let (_, served) = admin.get("/admin/export/datapackage.json?phase=pilot").await;
    assert_eq!(served["selection"], p["selection"], "the dashboard's ?phase=pilot");
    let approvals = rows(&pilot.join("confidential/prolific_approvals.csv"));
    assert_eq!(approvals.len(), 3 + 14 + 2, "every finisher with a platform id, of every phase and version");
    let owed = |dir: &Path| std::fs::read_to_string(dir.join("confidential/prolific_bonuses.csv")).unwrap();
    export(&old.db_path(), &bundle, &out, &["--platform-ids"]);
    assert_eq!(owed(&pilot), owed(&out), "the bonuses do not depend on the selection");
    // `--phase all --version all --simulated include`: everyone.
    let all = scratch.path().join("all");
    export(&old.db_path(), &bundle, &all, &["--phase", "all", "--study-version", "all", "--simulated", "include"]);
    assert_eq!(package(&all)["selection"]["participants"], 4 + 16 + 2 + 6);
    assert_eq!(rows(&all.join("participants.csv")).len(), 4 + 16 + 2 + 6);
}
