/* The teaching page: the demonstration player and/or the score sheet (or nothing to watch)
   and the way on to the game.
   The server times each play itself: the start and the end of a play are sent as they happen
   (one after the other, never two plays at once), and a demonstration counts once the server
   has a play of it from its first step to its last that lasted as long as it takes at 2x.
   The end is sent no sooner than that long after the server acknowledged the start, so that a
   play at 2x counts whatever the network's delays. */
import { data, api, errorCode, errorMessage } from "./common.js";
import { mountPlayer } from "./player.js";

const cfg = data("teaching-data");
const cont = document.getElementById("continue");
const hint = document.getElementById("continue-hint");
const errBox = document.getElementById("teaching-error");
const confirmed = {};
(cfg.viewed || []).forEach((j) => { confirmed[j] = true; });
const total = (cfg.demonstrations || []).length;
const shortest = cfg.shortestPlayMs || [];
let player = null;

/** A server's sentence as the page says it: capitalised, with its full stop. */
function sentence(msg) {
  const m = String(msg || "").trim();
  if (!m) return "";
  return m.charAt(0).toUpperCase() + m.slice(1) + (/[.!?]$/.test(m) ? "" : ".");
}
function showError(msg) {
  errBox.textContent = sentence(msg);
  errBox.hidden = !msg;
}
function update() {
  if (total === 0) return;
  let left = 0;
  for (let j = 0; j < total; j++) if (!confirmed[j]) left++;
  const was = cont.disabled;
  cont.disabled = left > 0;
  hint.textContent = left === 0 ? "All demonstrations watched. You can watch them again, or start the game."
    : (left === 1 ? "1 demonstration still to watch from start to end with \u25b6 Play." : left + " demonstrations still to watch from start to end with \u25b6 Play.");
  if (was && !cont.disabled) {
    // The last one counted: the next useful control is the way on, unless the keyboard is elsewhere.
    const a = document.activeElement;
    if (!a || a === document.body || (player && document.getElementById("player").contains(a) && !a.closest("select"))) {
      // Into view with its line, then focus: the way on is never below the fold.
      document.querySelector(".actions").scrollIntoView({ block: "nearest" });
      cont.focus({ preventScroll: true });
    }
  }
}

const sleep = (ms) => new Promise((r) => setTimeout(r, Math.max(0, ms)));

/** A call, tried again (with a growing pause) while the network fails; resolves the answer. */
function send(path, body, attempts) {
  attempts = attempts === undefined ? 5 : attempts;
  return api("POST", path, body).catch((e) => {
    if (attempts <= 1) throw e;
    showError("Could not reach the server; trying again\u2026");
    return sleep(Math.min(8000, 1000 * Math.pow(2, 5 - attempts))).then(() => send(path, body, attempts - 1));
  });
}

// Play events one after the other: a start never overtakes the end before it.
let queue = Promise.resolve();
function inTurn(task) {
  const next = queue.then(task, task);
  queue = next.catch(() => {});
  return next;
}

// The play under way: its demonstration and when the server acknowledged its start
// (performance.now(); null when the start could not be recorded).
let current = null;

function startPlay(j, speed) {
  const acked = inTurn(() => send(cfg.playsApi, { demonstration: j, event: "start", speed: speed }).then(
    (res) => {
      if (res.ok) { showError(""); return performance.now(); }
      if (errorCode(res) === "wrong_stage") { location.href = "/study"; return null; }
      showError(errorMessage(res));
      return null;
    },
    () => null));
  current = { demo: j, acked: acked };
}

/** A play stopped before its end (stepped by hand, another demonstration chosen). */
function leftPlay(j, ms, speed) {
  const c = current;
  current = null;
  if (!c || c.demo !== j) return;
  inTurn(() => c.acked.then((at) => at === null ? null :
    send(cfg.playsApi, { demonstration: j, event: "end", reached_end: false, watched_ms: ms, speed: speed }).catch(() => null)));
}

/** A play reached the last step: its end, then (the first time) that it was watched. */
function finishedPlay(j, first, how) {
  const c = current;
  current = null;
  if (!c || c.demo !== j) {
    if (player && !confirmed[j]) player.setWatched(j, false, "That play could not be recorded. Please play it again from the start.");
    return;
  }
  const ended = inTurn(() => c.acked.then((at) => {
    if (at === null) return null;
    // Never sooner than the play can last on the server's clock.
    return sleep(at + (shortest[j] || 0) - performance.now()).then(() =>
      send(cfg.playsApi, { demonstration: j, event: "end", reached_end: true, watched_ms: how.watchedMs, speed: how.speed }));
  }));
  ended.then((res) => {
    if (confirmed[j]) return;
    if (!res) { player.setWatched(j, false, "That play could not be recorded (the connection failed). Please play it again from the start."); return; }
    if (!res.ok) { notCounted(j, res); return; }
    return send(cfg.viewedApi, { demonstration: j }).then((v) => {
      if (v.ok) { confirmed[j] = true; showError(""); player.setWatched(j, true); update(); return; }
      notCounted(j, v);
    });
  }).catch(() => {
    if (!confirmed[j]) player.setWatched(j, false, "Could not reach the server to save that you watched it. Please check your connection and play it again.");
  });
  void first;
}

function notCounted(j, res) {
  if (errorCode(res) === "wrong_stage") { location.href = "/study"; return; }
  player.setWatched(j, false, sentence(errorMessage(res)));
  showError(errorMessage(res));
}

if (total > 0) {
  player = mountPlayer(document.getElementById("player"), cfg.demonstrations, {
    kinds: cfg.kinds,
    kindWords: cfg.kindWords,
    viewed: cfg.viewed,
    stepMs: cfg.stepMs,
    gapMs: cfg.gapMs,
    onPlayStart: startPlay,
    onPlayEnd: leftPlay,
    onFinished: finishedPlay
  });
  update();
} else {
  // The score sheet alone, or nothing to watch: the game can start.
  cont.disabled = false;
}

// The first frame shown: the teaching stage's time starts here (two frames: the first
// callback runs before the browser paints). Lost reports are harmless: the send time stands.
requestAnimationFrame(() => requestAnimationFrame(() => { api("POST", cfg.paintedApi).catch(() => {}); }));

cont.addEventListener("click", () => {
  if (cont.disabled) return;
  cont.disabled = true;
  showError("");
  api("POST", cfg.startApi).then((res) => {
    if (res.ok) { location.href = cfg.gameUrl; return; }
    if (errorCode(res) === "wrong_stage" && total === 0) { location.href = "/study"; return; }
    showError(errorMessage(res));
    cont.disabled = false;
  }, () => {
    showError("Could not reach the server. Check your connection and press the button again.");
    cont.disabled = false;
  });
});
