// The study server as the browser tests start it: the release binary on a free port with a
// fresh database in `dir`; resolves with the child process and the base URL it printed.

"use strict";
const { spawn } = require("node:child_process");
const path = require("node:path");
const readline = require("node:readline");

const REPO = path.resolve(__dirname, "..", "..");
const BIN = path.join(REPO, "target", "release", "coteach");

function startServer(dir, env = {}) {
  return new Promise((resolve, reject) => {
    const child = spawn(BIN, ["serve"], {
      env: {
        ...process.env,
        COTEACH_BIND: "127.0.0.1:0",
        COTEACH_DB: path.join(dir, "study.db"),
        COTEACH_BUNDLE: path.join(dir, "teaching.json"),
        COTEACH_STUDY: path.join(REPO, "study.toml"),
        COTEACH_ADMIN_TOKEN: "browser-test-admin-token-0123",
        RUST_LOG: "warn",
        ...env,
      },
      stdio: ["ignore", "pipe", "pipe"],
    });
    let stderr = "";
    child.stderr.on("data", (d) => { stderr += d; });
    const timer = setTimeout(() => reject(new Error("server did not start in 120 s:\n" + stderr)), 120000);
    child.on("exit", (code) => { clearTimeout(timer); reject(new Error(`server exited (${code}):\n${stderr}`)); });
    const lines = readline.createInterface({ input: child.stdout });
    lines.once("line", (line) => {
      clearTimeout(timer);
      const m = /^listening on (http:\/\/\S+)/.exec(line);
      if (!m) return reject(new Error("unexpected first line: " + line));
      child.removeAllListeners("exit");
      resolve({ child, base: m[1] });
    });
  });
}

module.exports = { REPO, BIN, startServer, ADMIN_TOKEN: "browser-test-admin-token-0123" };
