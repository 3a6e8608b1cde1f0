//! Kill the real server process mid-game, start it again: the participant goes on.

use crate::common::*;
use reqwest::StatusCode;
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};

pub struct ServerProcess {
    pub child: Child,
    pub base: String,
}

/// `coteach serve` (under `wrapper`, when one is given) on a free port over the shipped
/// study and `dir`'s database, bundle and the test admin token.
pub fn serve_command(dir: &std::path::Path, wrapper: &[&str]) -> Command {
    let bin = env!("CARGO_BIN_EXE_coteach");
    let mut cmd = match wrapper.split_first() {
        Some((program, args)) => {
            let mut c = Command::new(program);
            c.args(args).arg(bin);
            c
        }
        None => Command::new(bin),
    };
    cmd.arg("serve")
        .env("COTEACH_BIND", "127.0.0.1:0")
        .env("COTEACH_DB", dir.join("study.db"))
        .env("COTEACH_STUDY", repo_file("study.toml"))
        .env("COTEACH_BUNDLE", dir.join("teaching.json"))
        .env("COTEACH_ADMIN_TOKEN", ADMIN_TOKEN);
    cmd
}

/// Starts `coteach serve` on a free port and waits for its `listening on` line.
pub fn start_server(dir: &std::path::Path) -> ServerProcess {
    start_server_with(dir, &[], &[])
}

/// `start_server` run under a wrapper command (e.g. `prlimit --nofile=1024:1024 --`) and
/// with more settings in its environment.
pub fn start_server_with(dir: &std::path::Path, wrapper: &[&str], env: &[(&str, &str)]) -> ServerProcess {
    let mut child = serve_command(dir, wrapper).envs(env.iter().copied()).stdout(Stdio::piped()).stderr(Stdio::null()).spawn().unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.as_mut().unwrap()).read_line(&mut line).unwrap();
    let base = line.trim().strip_prefix("listening on ").unwrap_or_else(|| panic!("first line was {line:?}")).to_string();
    ServerProcess { child, base }
}

#[tokio::test]
async fn a_killed_server_resumes_mid_game() {
    let dir = tempfile::tempdir().unwrap();
    let study = coteach::study::Study::from_path(&repo_file("study.toml")).unwrap();
    let http = reqwest::Client::new();
    let mut server = start_server(dir.path());
    let anon = Client::new(server.base.clone(), None, http.clone());
    let (st, v) = anon.call(Call::Enrol(&consenting())).await;
    assert_eq!(st, StatusCode::CREATED);
    let token = v["token"].as_str().unwrap().to_string();
    let c = anon.with_token(Some(token.clone()));
    finish_practice(&c, &study).await;
    watch_teaching(&c, 0).await;
    c.call(Call::StartGame(Game::Round(0))).await;
    let (_, a) = c.call(Call::Turn(Game::Round(0), &a_turn(0, "none"))).await;
    let (_, before) = c.call(Call::Game(Game::Round(0))).await;
    // SIGKILL: no shutdown, no flush beyond what each commit did.
    server.child.kill().unwrap();
    server.child.wait().unwrap();

    let mut server = start_server(dir.path());
    let c = Client::new(server.base.clone(), Some(token), http);
    let (st, me) = c.call(Call::Me).await;
    assert_eq!(st, StatusCode::OK);
    assert_eq!((me["stage"].as_str(), me["round"].as_u64()), (Some("game"), Some(0)));
    assert_eq!(me["condition"], v["condition"]);
    let (_, after) = c.call(Call::Game(Game::Round(0))).await;
    assert_eq!(after, before);
    assert_eq!(after["turn"], 1);
    // The acknowledged turn is replayed from storage, and the game goes on to the end.
    let (_, again) = c.call(Call::Turn(Game::Round(0), &a_turn(0, "none"))).await;
    assert_eq!(again, a);
    let configs = configurations(&c).await;
    let cfg = configs[0].as_str();
    let last = play_game(&c, &study, Game::Round(0), cfg, Play::Optimal).await;
    assert_eq!(last["done"], true);
    server.child.kill().unwrap();
    server.child.wait().unwrap();
}
