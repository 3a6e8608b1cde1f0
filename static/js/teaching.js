/* The teaching page: the demonstration player (or the score sheet) and the way on to the game.
   The server is told when a play starts, when it stops counting, and when one ran first to
   last step (`viewed`, refused as too_fast when sooner than the demonstration can play). */
import { data, api, errorCode, errorMessage } from "./common.js";
import { mountPlayer } from "./player.js";

const cfg = data("teaching-data");
const cont = document.getElementById("continue");
const hint = document.getElementById("continue-hint");
const errBox = document.getElementById("teaching-error");
const confirmed = {};
(cfg.viewed || []).forEach((j) => { confirmed[j] = true; });
const total = (cfg.demonstrations || []).length;

function showError(msg) {
  errBox.textContent = msg;
  errBox.hidden = !msg;
}
function update() {
  if (cfg.kind !== "demonstrations") return;
  let left = 0;
  for (let j = 0; j < total; j++) if (!confirmed[j]) left++;
  cont.disabled = left > 0;
  hint.textContent = left === 0 ? "All demonstrations watched. You can watch them again, or start the game."
    : (left === 1 ? "1 demonstration still to watch from start to end with \u25b6 Play." : left + " demonstrations still to watch from start to end with \u25b6 Play.");
}

/** Best effort: the record of plays; a lost one is not retried. */
function playEvent(body) { api("POST", cfg.playsApi, body).catch(() => {}); }

/** Tells the server that demonstration j was watched, retrying until it answers. */
function report(j, how, attempt) {
  attempt = attempt || 0;
  api("POST", cfg.viewedApi, { demonstration: j, watched_ms: how.watchedMs, speed: how.speed }).then((res) => {
    if (res.ok) { confirmed[j] = true; showError(""); update(); return; }
    if (errorCode(res) === "wrong_stage") { location.href = "/study"; return; }
    showError(errorMessage(res));
  }, () => {
    showError("Could not reach the server to save your progress. Retrying\u2026");
    setTimeout(() => report(j, how, attempt + 1), Math.min(8000, 1000 * Math.pow(2, attempt)));
  });
}

if (cfg.kind === "demonstrations" && total === 0) {
  // Nothing to watch (a study whose teaching set is empty): straight on to the game.
  cont.disabled = false;
  hint.textContent = "";
} else if (cfg.kind === "demonstrations") {
  mountPlayer(document.getElementById("player"), cfg.demonstrations, {
    kinds: cfg.kinds,
    viewed: cfg.viewed,
    onPlayStart: (j, speed) => playEvent({ demonstration: j, event: "start", speed: speed }),
    onPlayEnd: (j, ms, speed) => playEvent({ demonstration: j, event: "end", watched_ms: ms, speed: speed }),
    onFinished: (j, first, how) => { if (!confirmed[j]) report(j, how); else playEvent({ demonstration: j, event: "end", watched_ms: how.watchedMs, speed: how.speed }); }
  });
  update();
} else {
  cont.disabled = false;
}

cont.addEventListener("click", () => {
  if (cont.disabled) return;
  cont.disabled = true;
  showError("");
  api("POST", cfg.startApi).then((res) => {
    if (res.ok) { location.href = cfg.gameUrl; return; }
    if (errorCode(res) === "wrong_stage" && cfg.kind !== "demonstrations") { location.href = "/study"; return; }
    showError(errorMessage(res));
    cont.disabled = false;
  }, () => {
    showError("Could not reach the server. Check your connection and press the button again.");
    cont.disabled = false;
  });
});
