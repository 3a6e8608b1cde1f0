/* The interactive game (practice and rounds). The server is the authority: it answers each
   move with the robot's choice and the new state. A failed request shows Retry, which sends
   the SAME turn again; the server answers a resent turn with the stored answer.
   A step's outcome is said only once its animation has ended, also after a reload (the last
   step is played again first); focus goes back to the choice buttons after each move. The
   practice's hint for the next move comes with the server's answer and shows together with
   the buttons. */
import { data, api, errorCode, errorMessage } from "./common.js";
import { createTable, apply } from "./table.js";
import { describeStep, points, choicesText, article, plural, pointsWords, useKindWords } from "./words.js";

{
  var cfg = data("game-data");
  var REDUCED_MOTION = window.matchMedia && window.matchMedia("(prefers-reduced-motion: reduce)").matches;
  var kinds = cfg.kinds;
  useKindWords(cfg.kindWords);
  var buttons = Array.prototype.slice.call(document.querySelectorAll(".choice"));
  var said = document.getElementById("robot-said");
  var scoreEl = document.getElementById("score");
  var stepsEl = document.getElementById("steps-left");
  var retryBox = document.getElementById("retry");
  var retryMsg = document.getElementById("retry-message");
  var retryBtn = document.getElementById("retry-button");
  var over = document.getElementById("game-over");
  var table = createTable(document.getElementById("table"), { kinds: kinds });

  var game = null;      // {counts, steps_left, turn, score, done, horizon}
  var state = null;     // table state {counts, trays}
  var shownAt = 0;
  var busy = true;
  var pendingTurn = null;

  function fmt(x) { return points(x).replace("+", ""); }
  var lastChosen = null;

  function updateBoard() {
    scoreEl.textContent = fmt(game.score);
    stepsEl.textContent = game.steps_left + " of " + game.horizon;
  }

  // On a short window (a phone, 200% zoom) the page keeps the row of the outcome line, the
  // hint and the buttons in view: scrolled to when the game is ready and when the window
  // changes size, never while the participant scrolls.
  var dock = document.getElementById("dock");
  function keepDockInView() {
    if (!dock) return;
    var r = dock.getBoundingClientRect();
    if (r.bottom > window.innerHeight + 0.5 || r.top < -0.5) dock.scrollIntoView({ block: "nearest" });
  }
  window.addEventListener("resize", keepDockInView);

  function enable(on) {
    busy = !on;
    buttons.forEach(function (b) {
      var a = b.getAttribute("data-action");
      var legal = a === "none" || (state && state.counts[a] > 0);
      b.disabled = !on || !legal;
      b.title = legal ? "" : "No " + plural(a, 2) + " left on the table";
    });
  }

  function finish() {
    enable(false);
    document.getElementById("choices").hidden = true;
    document.getElementById("final-score").textContent = fmt(game.score);
    var clear = kinds.every(function (k) { return (state.counts[k] || 0) === 0; });
    document.getElementById("game-over-title").textContent = clear ? "The table is clear!" : "No steps left: the game is over";
    over.hidden = false;
    var why = document.getElementById("game-over-why");
    if (why) why.textContent = cfg.practice ? practiceWhy() : "";
    var c = document.getElementById("continue");
    c.focus();
  }

  var history = [];
  var hintEl = document.getElementById("practice-hint");
  /** The practice's hint for the next move, as the server made it from the game's state
      (the robot's next choice, what was tried): shown when the buttons are enabled. */
  function showHint(h) {
    if (!hintEl) return;
    hintEl.textContent = h && !game.done ? h.text : "";
  }
  /** Why the practice scored what it did, in one sentence. */
  function practiceWhy() {
    var cost = cfg.stepCost || 0, n = history.length;
    var picks = 0, bumps = 0, waits = 0, earned = 0;
    history.forEach(function (t) {
      if (t.collision) { bumps++; return; }
      if (t.human !== "none") picks++;
      if (t.robot !== "none") picks++;
      if (t.human === "none" && t.robot === "none") waits++;
      earned += t.reward - cost;
    });
    return "The team scored " + fmt(game.score) + " because its " + picks + (picks === 1 ? " pick" : " picks") + " earned " + pointsWords(earned) +
      " and each of the " + n + (n === 1 ? " step" : " steps") + " cost " + Math.abs(cost) + (Math.abs(cost) === 1 ? " point" : " points") + (bumps ? " (" + bumps + (bumps === 1 ? " bump" : " bumps") + " earned nothing)" : "") + ".";
  }

  /** Rebuilds the table from a game state and its history (after a reload too); the last
      step is played again before its outcome shows. */
  function load(g, note) {
    history = (g.history || []).slice();
    var last = history.length ? history[history.length - 1] : null;
    if (last && !load.replayed) {
      load.replayed = true;
      var before = { counts: {}, steps_left: g.steps_left + 1, turn: g.turn - 1, score: history.length > 1 ? history[history.length - 2].score : 0, done: false, history: history.slice(0, -1) };
      kinds.forEach(function (k) { before.counts[k] = g.counts[k] || 0; });
      if (!last.collision) ["human", "robot"].forEach(function (who) { if (last[who] !== "none") before.counts[last[who]] += 1; });
      loadState(before, true);
      said.textContent = "Welcome back. Your last step again…";
      history = (g.history || []).slice();
      reveal(last);
      return;
    }
    loadState(g, false, note);
  }
  function loadState(g, quiet, note) {
    var initial = {}, trays = { human: [], robot: [] };
    kinds.forEach(function (k) { initial[k] = g.counts[k] || 0; });
    (g.history || []).forEach(function (t) {
      if (!t || t.collision) return;
      ["human", "robot"].forEach(function (who) {
        if (t[who] && t[who] !== "none") { initial[t[who]] += 1; trays[who].push(t[who]); }
      });
    });
    var horizon = g.steps_left + (g.history || []).length;
    game = { counts: g.counts, steps_left: g.steps_left, turn: g.turn, score: g.score, done: g.done, horizon: horizon };
    state = { counts: {}, trays: trays };
    kinds.forEach(function (k) { state.counts[k] = g.counts[k] || 0; });
    table.setup(initial);
    table.draw(state);
    updateBoard();
    if (quiet) { enable(false); return; }
    if (g.done) {
      said.textContent = "This game is finished.";
      finish();
    } else {
      showHint(g.practice_hint);
      said.textContent = note ? note + " Your move: step " + (g.turn + 1) + "."
        : g.turn === 0 ? "Your move: choose " + choicesText(kinds) + ". The robot chooses at the same time."
        : "Welcome back. Your move: step " + (g.turn + 1) + ".";
      enable(true);
      shownAt = performance.now();
      focusChoice();
      keepDockInView();
    }
  }

  /** Focus on a choice button (the one chosen last when it can be chosen again), so that the
      next move is one key or one Tab away; the buttons stay on screen, so nothing scrolls. */
  function focusChoice() {
    var again = buttons.filter(function (b) { return b.getAttribute("data-action") === lastChosen && !b.disabled; })[0] ||
      buttons.filter(function (b) { return !b.disabled; })[0];
    if (again) again.focus({ preventScroll: true });
  }

  function start() {
    said.textContent = "Loading the game…";
    api("POST", cfg.api).then(function (res) {
      if (res.ok) { hideRetry(); load(res.body); return; }
      if (errorCode(res) === "wrong_stage") { location.href = "/study"; return; }
      showRetry(errorMessage(res), start);
    }, function () { showRetry("Could not reach the server to load the game.", start); });
  }

  var retryAction = null;
  function showRetry(msg, action) {
    retryMsg.textContent = msg;
    retryBox.hidden = false;
    retryAction = action;
    retryBtn.disabled = false;
    retryBtn.focus();
  }
  function hideRetry() { retryBox.hidden = true; retryAction = null; }
  retryBtn.addEventListener("click", function () { if (retryAction) { retryBtn.disabled = true; retryAction(); } });

  function send() {
    var req = pendingTurn;
    api("POST", cfg.api + "/turns", req).then(function (res) {
      if (res.ok) { hideRetry(); pendingTurn = null; reveal(res.body); return; }
      var code = errorCode(res);
      if (code === "wrong_stage") { location.href = "/study"; return; }
      if (code === "wrong_turn" || code === "illegal_action") {
        // Out of step with the server (the game went on in another tab or window): say that
        // this move was not played, and show the game as it stands.
        var lost = req.action;
        pendingTurn = null;
        hideRetry();
        buttons.forEach(function (b) { b.classList.remove("chosen"); });
        api("GET", cfg.api).then(function (r) {
          if (!r.ok) { location.reload(); return; }
          load.replayed = true;
          var note = "This game went on in another tab or window, so your choice (" + (lost === "none" ? "to wait" : article(lost)) + ") was not played. This is the game as it stands now.";
          if (r.body.done) { loadState(r.body, false); said.textContent = note + " It is finished."; return; }
          loadState(r.body, false, note);
        }, function () { location.reload(); });
        return;
      }
      showRetry(errorMessage(res) + " Your choice was kept; press Retry to send it again.", send);
    }, function () {
      showRetry("The connection failed and your move was not confirmed. Your choice was kept; press Retry to send it again.", send);
    });
  }

  function choose(action) {
    if (busy || game.done || pendingTurn) return;
    var legal = action === "none" || state.counts[action] > 0;
    if (!legal) return;
    var ms = Math.round(performance.now() - shownAt);
    enable(false);
    buttons.forEach(function (b) { b.classList.toggle("chosen", b.getAttribute("data-action") === action); });
    lastChosen = action;
    said.textContent = "You chose " + (action === "none" ? "to wait" : article(action)) + ". Waiting for the robot…";
    pendingTurn = { turn: game.turn, action: action, decision_ms: ms };
    send();
  }

  function reveal(a) {
    var before = state;
    // Nothing of the outcome before the animation has ended.
    said.textContent = "Step " + (a.turn + 1) + "…";
    table.animate(before, a, REDUCED_MOTION ? 500 : 1300).then(function () {
      if (history.indexOf(a) < 0) history.push(a);
      state = apply(before, a);
      // The server's counts are the truth.
      kinds.forEach(function (k) { state.counts[k] = a.counts[k]; });
      table.draw(state);
      game.turn = a.turn + 1;
      game.score = a.score;
      game.steps_left = a.steps_left;
      game.counts = a.counts;
      game.done = a.done;
      updateBoard();
      said.textContent = describeStep(a) + (a.done ? "" : " Your move.");
      buttons.forEach(function (b) { b.classList.remove("chosen"); });
      if (a.done) { if (hintEl) hintEl.textContent = ""; finish(); return; }
      // The next hint and the buttons together.
      showHint(a.practice_hint);
      enable(true);
      shownAt = performance.now();
      focusChoice();
    });
  }

  buttons.forEach(function (b) {
    b.addEventListener("click", function () { choose(b.getAttribute("data-action")); });
  });
  document.addEventListener("keydown", function (e) {
    if (e.ctrlKey || e.metaKey || e.altKey || e.repeat) return;
    var t = e.target;
    if (t && (t.tagName === "INPUT" || t.tagName === "SELECT" || t.tagName === "TEXTAREA")) return;
    var key = (e.key || "").toUpperCase();
    var b = buttons.filter(function (x) { return x.getAttribute("data-key") === key; })[0];
    if (b && !b.disabled) { e.preventDefault(); choose(b.getAttribute("data-action")); }
  });

  start();
}
