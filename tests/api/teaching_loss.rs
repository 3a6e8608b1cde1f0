//! SPEC 2.6: a teaching set whose learner still loses reward stops `teach` and `serve`,
//! unless the study file accepts it, and then the experimenter sees it.

use crate::common::ADMIN_TOKEN;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

/// Four kinds; at k = 1 the final teaching set of `lossy` leaves the learner losing 1.0.
fn study_file(accept: bool) -> String {
    format!(
        r#"
[study]
title = "four kinds, one lossy teaching set"
kinds = ["duck", "lego", "cup", "ball"]
k_max = 2
consent = "test"
accept_teaching_loss = {accept}
[conditions]
easy = 1
medium = 2
[practice]
name = "practice"
weights = [1, 1, 1, 1, 1, 1, 1, 1, -0.5]
game = {{ duck = 1, lego = 1, cup = 1, ball = 1 }}
strategy = "anything"
[[configurations]]
name = "lossy"
weights = [3, 1, -2, 2, 1, 1, -2, 2, -1]
strategy = "A mix."
game = {{ duck = 2, lego = 2, cup = 2, ball = 2 }}
[survey]
min = 1
max = 7
[[survey.items]]
id = "a"
scale = "s"
text = "t"
"#
    )
}

fn coteach(dir: &std::path::Path, accept: bool) -> Command {
    let study = dir.join("study.toml");
    std::fs::write(&study, study_file(accept)).unwrap();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_coteach"));
    cmd.env("COTEACH_STUDY", &study)
        .env("COTEACH_BUNDLE", dir.join("teaching.json"))
        .env("COTEACH_DB", dir.join("study.db"))
        .env("COTEACH_BIND", "127.0.0.1:0")
        .env("COTEACH_ADMIN_TOKEN", ADMIN_TOKEN)
        .stdin(Stdio::null());
    cmd
}

#[test]
fn teach_prints_the_table_then_fails_on_a_lossy_teaching_set_without_writing_a_bundle() {
    let dir = tempfile::tempdir().unwrap();
    let out = coteach(dir.path(), false).arg("teach").output().unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert_eq!(out.status.code(), Some(1), "{stdout}\n{stderr}");
    assert!(stdout.contains("lossy") && stdout.contains("loss_max"), "the report is printed first: {stdout}");
    assert!(stderr.contains("configuration lossy at k = 1") && stderr.contains("loses up to 1 over C(1)"), "{stderr}");
    assert!(!dir.path().join("teaching.json").exists(), "no bundle the server would refuse");
}

#[test]
fn serve_refuses_a_study_with_a_lossy_teaching_set() {
    let dir = tempfile::tempdir().unwrap();
    let out = coteach(dir.path(), false).arg("serve").stdout(Stdio::piped()).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(!String::from_utf8_lossy(&out.stdout).contains("listening on"));
    assert!(stderr.contains("configuration lossy at k = 1") && stderr.contains("accept_teaching_loss = true"), "{stderr}");
}

#[test]
fn an_accepted_teaching_loss_is_served_and_shown_on_the_teaching_page() {
    let dir = tempfile::tempdir().unwrap();
    let teach = coteach(dir.path(), true).arg("teach").output().unwrap();
    assert!(teach.status.success(), "{}", String::from_utf8_lossy(&teach.stderr));
    assert!(String::from_utf8_lossy(&teach.stderr).contains("warning: configuration lossy at k = 1"));
    let mut child = coteach(dir.path(), true).arg("serve").stdout(Stdio::piped()).stderr(Stdio::null()).spawn().unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.as_mut().unwrap()).read_line(&mut line).unwrap();
    let base = line.trim().strip_prefix("listening on ").unwrap_or_else(|| panic!("no start line: {line:?}")).to_string();
    let page = tokio::runtime::Runtime::new().unwrap().block_on(async {
        let r = reqwest::Client::new().get(format!("{base}/admin/teaching")).bearer_auth(ADMIN_TOKEN).send().await.unwrap();
        assert_eq!(r.status(), 200);
        r.text().await.unwrap()
    });
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(page.contains("These teaching sets do not fully teach the reward"), "{page}");
    assert!(page.contains("configuration lossy at k = 1: the learner taught by the final set loses up to 1 over C(1)"), "{page}");
}
