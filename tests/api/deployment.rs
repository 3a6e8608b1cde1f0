//! What an experimenter meets on a fresh server: the binary copied alone to an empty folder
//! with a study file serves every page, script and style; the logs written to a file carry
//! no terminal colours, or one JSON object a line when asked; the analysis scripts run
//! beside the data they came with, given no directory.

use crate::common::*;
use coteach::simulate::driver;
use coteach::simulate::{BotKind, SimConfig};
use serde_json::Value;
use std::io::{BufRead, BufReader, Read};
use std::path::Path;
use std::process::{Command, Stdio};

/// `coteach serve` from `folder` with its defaults (`./study.toml`, `./coteach.db`,
/// `./teaching.json`) and `env`, on a free port; after its `listening on` line it is killed
/// and its standard error (never a terminal here) returned; `while_up` gets its base URL.
fn serve_then_kill(program: &Path, folder: &Path, env: &[(&str, &str)], while_up: impl FnOnce(&str)) -> String {
    let mut cmd = Command::new(program);
    cmd.arg("serve").current_dir(folder);
    for (k, _) in std::env::vars() {
        if k.starts_with("COTEACH_") {
            cmd.env_remove(k);
        }
    }
    let mut child =
        cmd.env("COTEACH_BIND", "127.0.0.1:0").env("COTEACH_ADMIN_TOKEN", ADMIN_TOKEN).envs(env.iter().copied()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.as_mut().unwrap()).read_line(&mut line).unwrap();
    let base = line.trim().strip_prefix("listening on ").map(str::to_string);
    let checked = base.as_deref().map(|base| std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| while_up(base))));
    child.kill().unwrap();
    child.wait().unwrap();
    let mut log = String::new();
    child.stderr.take().unwrap().read_to_string(&mut log).unwrap();
    match checked {
        None => panic!("first line was {line:?}; log:\n{log}"),
        Some(Err(panic)) => {
            eprintln!("server log:\n{log}");
            std::panic::resume_unwind(panic)
        }
        Some(Ok(())) => log,
    }
}

#[test]
fn the_binary_copied_to_an_empty_folder_serves_its_pages_scripts_and_styles() {
    let bin = Path::new(env!("CARGO_BIN_EXE_coteach"));
    // Nothing of the source tree is read at run time: the binary does not even name it.
    let bytes = std::fs::read(bin).unwrap();
    let tree = env!("CARGO_MANIFEST_DIR").as_bytes();
    assert!(!bytes.windows(tree.len()).any(|w| w == tree), "the binary names the source tree {}", env!("CARGO_MANIFEST_DIR"));
    drop(bytes);

    let server = tempfile::tempdir().unwrap();
    let coteach = server.path().join("coteach");
    std::fs::copy(bin, &coteach).unwrap();
    std::fs::copy(shipped_study(), server.path().join("study.toml")).unwrap();
    serve_then_kill(&coteach, server.path(), &[], |base| tokio::runtime::Runtime::new().unwrap().block_on(pages_and_assets(base)));
    for made in ["coteach.db", "teaching.json"] {
        assert!(server.path().join(made).is_file(), "{made} made in the server's folder");
    }
}

/// The consent page, the admin login page and every `/static/` file they name, as a browser
/// asks for them: versioned ones cached for a year, the others revalidated.
async fn pages_and_assets(base: &str) {
    let http = reqwest::Client::new();
    let mut assets = std::collections::BTreeSet::new();
    for page in ["/", "/admin/login"] {
        let r = http.get(format!("{base}{page}")).send().await.unwrap();
        assert_eq!(r.status(), 200, "{page}");
        let html = r.text().await.unwrap();
        for (i, _) in html.match_indices("\"/static/") {
            let url = &html[i + 1..];
            assets.insert(url[..url.find('"').unwrap()].replace("&amp;", "&"));
        }
    }
    for wanted in ["/static/css/site.css?v=", "/static/js/consent.js?v=", "/static/admin.css"] {
        assert!(assets.iter().any(|a| a.starts_with(wanted)), "{wanted} among {assets:?}");
    }
    for url in &assets {
        let r = http.get(format!("{base}{url}")).send().await.unwrap();
        assert_eq!(r.status(), 200, "{url}");
        let header = |name: &str| r.headers().get(name).and_then(|v| v.to_str().ok()).unwrap_or_default().to_string();
        let (kind, cache) = (header("content-type"), header("cache-control"));
        let expected = if url.contains(".css") {
            "text/css"
        } else if url.contains(".js") {
            "text/javascript"
        } else {
            "image/svg+xml"
        };
        assert!(kind.starts_with(expected), "{url}: {kind}");
        if url.contains("?v=") {
            assert_eq!(cache, "public, max-age=31536000, immutable", "{url}");
        } else {
            assert_eq!(cache, "no-cache", "{url}");
        }
        let path = url.trim_start_matches("/static/");
        let path = path.split('?').next().unwrap();
        let body = r.bytes().await.unwrap();
        let source = std::fs::read(repo_file("static").join(path)).unwrap();
        if !path.ends_with(".js") {
            assert_eq!(body.as_ref(), source.as_slice(), "{url} is static/{path}");
        } else {
            assert!(body.len() >= source.len(), "{url} is static/{path} (with versioned imports)");
        }
    }
}

#[test]
fn logs_to_a_file_carry_no_colours_and_json_gives_one_object_a_line() {
    let bin = Path::new(env!("CARGO_BIN_EXE_coteach"));
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(repo_file("study.toml"), dir.path().join("study.toml")).unwrap();

    // The first start: text lines, no escape sequence, and the missing bundle is no warning.
    let log = serve_then_kill(bin, dir.path(), &[], |_| {});
    assert!(!log.contains('\x1b'), "colour escapes in a log written to a pipe:\n{log:?}");
    let first = log.lines().find(|l| l.contains("computing the teaching bundle for the first time")).unwrap_or_else(|| panic!("{log}"));
    assert!(first.contains(" INFO "), "{first}");
    assert!(!log.lines().any(|l| l.contains(" WARN ")), "{log}");

    // A bundle made for another study file is a warning, here as one JSON object a line.
    let path = dir.path().join("teaching.json");
    let mut bundle: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    bundle["study_hash"] = "another study".into();
    std::fs::write(&path, bundle.to_string()).unwrap();
    let log = serve_then_kill(bin, dir.path(), &[("COTEACH_LOG_FORMAT", "json")], |_| {});
    assert!(!log.contains('\x1b'), "{log:?}");
    let lines: Vec<Value> = log.lines().map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not one JSON object: {l:?} ({e})"))).collect();
    assert!(lines.len() >= 3, "{log}");
    for l in &lines {
        assert!(l["timestamp"].is_string() && l["level"].is_string() && l["target"].is_string() && l["fields"]["message"].is_string(), "{l}");
    }
    let warn = lines.iter().find(|l| l["fields"]["message"].as_str().unwrap().contains("does not fit the study file")).unwrap_or_else(|| panic!("{log}"));
    assert_eq!(warn["level"], "WARN", "{warn}");
    assert!(lines.iter().any(|l| l["level"] == "INFO"), "{log}");
}

/// Both scripts, started with no directory from another folder and from their own, read the
/// export they sit in and give what they give with its folder named.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_scripts_read_the_export_they_sit_in_when_given_no_directory() {
    let app = spawn_app_with(|a| a.seed = Some(5)).await;
    let config = SimConfig { participants: 12, seed: 5, bot: BotKind::Learner, concurrency: 4, ..SimConfig::default() };
    driver::run(&app.base, &app.study, &config, |_| {}).await.unwrap();
    let export = tempfile::tempdir().unwrap();
    let http = reqwest::Client::new();
    for name in ["participants.csv", "rounds.csv", "survey.csv", "datapackage.json", "analysis.py", "analysis.R"] {
        let r = http.get(format!("{}/admin/export/{name}?simulated=include", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap();
        assert_eq!(r.status(), 200, "{name}");
        std::fs::write(export.path().join(name), r.bytes().await.unwrap()).unwrap();
    }
    let elsewhere = tempfile::tempdir().unwrap();
    for (program, script) in [("python3", "analysis.py"), ("Rscript", "analysis.R")] {
        let run = |cwd: &Path, script_path: &Path, directory: Option<&Path>| {
            let mut cmd = Command::new(program);
            cmd.current_dir(cwd).arg(script_path).args(directory).args(["--simulated", "only", "--json"]);
            let out = cmd.output().unwrap();
            assert!(out.status.success(), "{script} from {}: {}", cwd.display(), String::from_utf8_lossy(&out.stderr));
            serde_json::from_slice::<Value>(&out.stdout).unwrap_or_else(|e| panic!("{script}: {e}\n{}", String::from_utf8_lossy(&out.stdout)))
        };
        let named = run(elsewhere.path(), &export.path().join(script), Some(export.path()));
        assert_eq!(named["n"], 12, "{script}: {named}");
        assert_eq!(run(elsewhere.path(), &export.path().join(script), None), named, "{script} run from another folder");
        assert_eq!(run(export.path(), Path::new(script), None), named, "{script} run beside the data");
    }
}
