//! `coteach preregister`: the document and its record from the study file, the database and
//! a power file; the bad inputs it refuses; the dashboard's label of the pre-registered
//! version.

use crate::common::*;
use coteach::study::Study;
use reqwest::StatusCode;
use std::path::{Path, PathBuf};

/// The fingerprint of a study file's version, as the server computes it.
fn fingerprint(study: &Path) -> String {
    let study = Study::from_path(study).unwrap();
    let (bundle, _) = coteach::study::bundle::compute(&study, study.k_max, |_, _| {}).unwrap();
    coteach::study::version::version(&study, &bundle).0
}

/// The fixture power file (made by hand for the shipped study's hypotheses), for the
/// version of `study`.
fn power_for(study: &Path, dir: &Path) -> PathBuf {
    let mut power: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(repo_file("tests/fixtures/power_shipped.json")).unwrap()).unwrap();
    power["study_version"] = fingerprint(study).into();
    let path = dir.join("power.json");
    std::fs::write(&path, power.to_string()).unwrap();
    path
}

fn preregister(study: &Path, db: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_coteach"))
        .arg("preregister")
        .arg("--study")
        .arg(study)
        .arg("--db")
        .arg(db)
        .arg("--out")
        .arg(out)
        .args(extra)
        .env_remove("COTEACH_DB")
        .env_remove("COTEACH_STUDY")
        .output()
        .unwrap()
}

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The file `simulate --power` writes is one `preregister` takes for the same study: the two
/// name each hypothesis's test alike.
#[test]
fn a_power_run_of_the_study_is_accepted_by_its_preregistration() {
    let dir = tempfile::tempdir().unwrap();
    let study = repo_file("study.toml");
    let power = dir.path().join("power.json");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_coteach"))
        .current_dir(dir.path())
        .args(["simulate", "--power", "--grid", "4", "--replications", "3", "--pool", "4", "--seed", "2"])
        .arg("--study")
        .arg(&study)
        .arg("--power-out")
        .arg(&power)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", stderr(&run));
    let out = dir.path().join("prereg");
    let done = preregister(&study, &dir.path().join("none.db"), &out, &["--power", power.to_str().unwrap()]);
    assert!(done.status.success(), "{}", stderr(&done));
    let text = std::fs::read_to_string(out.join("preregistration.md")).unwrap();
    assert!(text.contains("R = 3 replications"), "the document cites the run: {text}");
}

#[test]
fn the_shipped_study_is_preregistered_with_its_record() {
    let dir = tempfile::tempdir().unwrap();
    let study = shipped_study();
    let power = power_for(&study, dir.path());
    let out = dir.path().join("prereg");
    let o = preregister(&study, &dir.path().join("none.db"), &out, &["--power", power.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!dir.path().join("none.db").exists(), "no database is made");
    let md = std::fs::read_to_string(out.join("preregistration.md")).unwrap();
    let html = std::fs::read_to_string(out.join("preregistration.html")).unwrap();
    let fp = fingerprint(&study);
    assert!(md.starts_with("# Pre-registration: Cleaning up the table with a robot\n"), "{md}");
    assert!(md.contains("No data have been collected: there is no database file at"), "{md}");
    assert!(md.contains(&format!("\n````\n{fp}\n````\n")));
    assert!(md.contains("- **Participants per condition:** 40\n"));
    assert!(html.contains(&format!("<pre><code>{fp}</code></pre>")) && html.contains("<dt>Participants per condition</dt><dd>40</dd>"));
    let record: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("preregistration.json")).unwrap()).unwrap();
    assert_eq!(record["fingerprint"], fp.as_str());
    assert_eq!(record["document_sha256"], sha256_hex(&md).as_str());
    let scripts = record["scripts"].as_array().unwrap();
    assert_eq!(scripts.iter().map(|s| s["file"].as_str().unwrap()).collect::<Vec<_>>(), ["analysis.py", "analysis.R"]);
    let r_hash = sha256_hex(&std::fs::read_to_string(repo_file("src/analysis/scripts/analysis.R")).unwrap());
    assert_eq!(scripts[1]["sha256"], r_hash.as_str());
    assert!(md.contains(&format!("| analysis.R | {r_hash} |")));
}

#[test]
fn bad_input_stops_with_a_clear_message() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(shipped_study()).unwrap();
    let no_hypotheses = dir.path().join("no-hypotheses.toml");
    std::fs::write(&no_hypotheses, text[..text.find("[[hypotheses]]").unwrap()].to_string() + &text[text.find("\n[sample]").unwrap()..]).unwrap();
    let o = preregister(&no_hypotheses, &dir.path().join("x.db"), dir.path(), &[]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("error: the study file declares no hypotheses: a pre-registration states the hypotheses it tests"), "{}", stderr(&o));

    let mut power: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(power_for(&shipped_study(), dir.path())).unwrap()).unwrap();
    power["grid"] = serde_json::json!([]);
    let empty = dir.path().join("empty.json");
    std::fs::write(&empty, power.to_string()).unwrap();
    let o = preregister(&shipped_study(), &dir.path().join("x.db"), dir.path(), &["--power", empty.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("the power file's grid is empty"), "{}", stderr(&o));

    // The fixture as it is: of another version than a changed study file.
    let changed = dir.path().join("changed.toml");
    std::fs::write(&changed, text.replacen("alpha = 0.05", "alpha = 0.01", 1)).unwrap();
    let stale = power_for(&shipped_study(), dir.path());
    let o = preregister(&changed, &dir.path().join("x.db"), dir.path(), &["--power", stale.to_str().unwrap()]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("the power file is not of this study:\n  - it simulated study version"), "{e}");
    assert!(e.contains("  - alpha 0.05 there, 0.01 in the study file"), "{e}");
    assert!(!dir.path().join("preregistration.md").exists(), "nothing written");
}

#[tokio::test]
async fn a_preregistration_of_another_version_than_the_participants_ran_names_the_difference() {
    let app = spawn_app().await;
    app.enrol().await;
    // The shipped study has exclusion rules the served copy lacks.
    let out = app.dir.path().join("prereg");
    let o = preregister(&shipped_study(), &app.db_path(), &out, &[]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("the study file is not the study the 1 participant(s) of"), "{e}");
    assert!(e.contains("  - exclusion rule attention added"), "{e}");
    assert!(e.contains("--new-version to pre-register the changed study"), "{e}");
    assert!(!out.exists());
}

#[tokio::test]
async fn the_dashboard_says_whether_the_served_version_is_the_preregistered_one() {
    let app = spawn_app().await;
    let (c, _) = app.enrol().await;
    run_participant(&c, &app.study, Play::Optimal).await;
    let page = |path: &'static str| {
        let (http, base) = (app.http.clone(), app.base.clone());
        async move {
            let r = http.get(format!("{base}{path}")).bearer_auth(ADMIN_TOKEN).send().await.unwrap();
            assert_eq!(r.status(), StatusCode::OK);
            r.text().await.unwrap()
        }
    };
    // Nothing recorded: no label.
    let before = page("/admin").await;
    assert!(!before.contains("id=\"preregistration-status\"") && !before.contains("results-exploratory"));
    assert!(!page("/admin/analysis").await.contains(">exploratory</span>"));

    let served = repo_file("study.toml");
    let out = app.dir.path().join("prereg");
    let o = preregister(&served, &app.db_path(), &out, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let md = std::fs::read_to_string(out.join("preregistration.md")).unwrap();
    assert!(md.contains("Yes, live data: the database"), "{md}");
    assert!(md.contains("holds 1 live participant of this study version (0 in the pilot, 1 live and 0 simulated)."), "{md}");
    let fp = fingerprint(&served);
    let short = &fp[..12];
    let dashboard = page("/admin").await;
    assert!(
        dashboard.contains(&format!(
            "<p id=\"preregistration-status\" data-matches=\"true\">The study version served, <code title=\"{fp}\">{short}</code>, <strong>matches the pre-registration</strong>"
        )),
        "{dashboard}"
    );
    assert!(dashboard.contains(&format!("{short} (current) (pre-registered)")), "{dashboard}");
    assert!(dashboard.contains("id=\"results-exploratory\""), "the dashboard's figures are exploratory");
    let figures = page("/admin/figures").await;
    assert!(figures.contains("id=\"results-exploratory\""), "and stay so when refreshed");
    let analysis = page("/admin/analysis").await;
    assert!(analysis.contains("data-confirmatory=\"true\""), "{analysis}");
    for h in &app.study.hypotheses {
        assert!(analysis.contains(&format!("<h2>{}: {} <span class=\"tag\">confirmatory</span></h2>", h.id, h.claim)), "{}", h.id);
    }
    assert!(analysis.contains("Scales and the ceiling <span class=\"tag\">exploratory</span>"));
    // The version shown is all versions: no longer the pre-registered one alone.
    let all = page("/admin/analysis?version=all").await;
    assert!(all.contains("data-confirmatory=\"false\"") && !all.contains(">confirmatory</span>"), "{all}");

    // A changed study pre-registered as a new version: the served one no longer matches.
    let changed = app.dir.path().join("changed.toml");
    std::fs::write(&changed, std::fs::read_to_string(&served).unwrap().replacen("per_condition = 40", "per_condition = 50", 1)).unwrap();
    let o = preregister(&changed, &app.db_path(), &out, &["--new-version"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let md = std::fs::read_to_string(out.join("preregistration.md")).unwrap();
    assert!(md.contains("No data have been collected: the database"), "{md}");
    assert!(md.contains(&format!("| {short} | 0 | 1 | 0 |")), "the served version's participant, as another version's: {md}");
    let dashboard = page("/admin").await;
    assert!(
        dashboard.contains(&format!(
            "<p id=\"preregistration-status\" data-matches=\"false\" class=\"off\"><strong>The study version served, <code>{short}</code>, is not the pre-registered one</strong>"
        )),
        "{dashboard}"
    );
    let analysis = page("/admin/analysis").await;
    assert!(analysis.contains("data-confirmatory=\"false\"") && analysis.contains("<span class=\"tag\">exploratory</span></h2>"));
}
