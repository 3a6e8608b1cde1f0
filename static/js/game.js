/* The interactive game (practice and rounds). The server is the authority: it answers each
   move with the robot's choice and the new state. A failed request shows Retry, which sends
   the SAME turn again; the server answers a resent turn with the stored answer. */
(function () {
  "use strict";
  var cfg = Coteach.data("game-data");
  var REDUCED_MOTION = window.matchMedia && window.matchMedia("(prefers-reduced-motion: reduce)").matches;
  var kinds = cfg.kinds;
  var buttons = Array.prototype.slice.call(document.querySelectorAll(".choice"));
  var said = document.getElementById("robot-said");
  var scoreEl = document.getElementById("score");
  var stepsEl = document.getElementById("steps-left");
  var retryBox = document.getElementById("retry");
  var retryMsg = document.getElementById("retry-message");
  var retryBtn = document.getElementById("retry-button");
  var over = document.getElementById("game-over");
  var table = CoteachTable.createTable(document.getElementById("table"), { kinds: kinds });

  var game = null;      // {counts, steps_left, turn, score, done, horizon}
  var state = null;     // table state {counts, trays}
  var shownAt = 0;
  var busy = true;
  var pendingTurn = null;

  function fmt(x) { return CoteachTable.points(x).replace("+", ""); }

  function updateBoard() {
    scoreEl.textContent = fmt(game.score);
    stepsEl.textContent = game.steps_left + " of " + game.horizon;
  }

  function enable(on) {
    busy = !on;
    buttons.forEach(function (b) {
      var a = b.getAttribute("data-action");
      var legal = a === "none" || (state && state.counts[a] > 0);
      b.disabled = !on || !legal;
      b.title = legal ? "" : "No " + a + "s left on the table";
    });
  }

  function finish() {
    enable(false);
    document.getElementById("choices").hidden = true;
    document.getElementById("final-score").textContent = fmt(game.score);
    var clear = kinds.every(function (k) { return (state.counts[k] || 0) === 0; });
    document.getElementById("game-over-title").textContent = clear ? "The table is clear!" : "No steps left: the game is over";
    over.hidden = false;
    var c = document.getElementById("continue");
    c.focus();
  }

  /** Rebuilds the table from a game state and its history (after a reload too). */
  function load(g) {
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
    if (g.done) {
      said.textContent = "This game is finished.";
      finish();
    } else {
      said.textContent = g.turn === 0 ? "Your move: choose a duck, a lego or wait. The robot chooses at the same time."
        : "Welcome back. Your move: step " + (g.turn + 1) + ".";
      enable(true);
      shownAt = performance.now();
    }
  }

  function start() {
    said.textContent = "Loading the game…";
    Coteach.api("POST", cfg.api).then(function (res) {
      if (res.ok) { hideRetry(); load(res.body); return; }
      if (Coteach.errorCode(res) === "wrong_stage") { location.href = "/study"; return; }
      showRetry(Coteach.errorMessage(res), start);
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
    Coteach.api("POST", cfg.api + "/turns", req).then(function (res) {
      if (res.ok) { hideRetry(); pendingTurn = null; reveal(res.body); return; }
      var code = Coteach.errorCode(res);
      if (code === "wrong_stage") { location.href = "/study"; return; }
      if (code === "wrong_turn" || code === "illegal_action") {
        // Out of step with the server (e.g. another tab): take the server's state.
        pendingTurn = null;
        hideRetry();
        Coteach.api("GET", cfg.api).then(function (r) { if (r.ok) load(r.body); else location.reload(); }, function () { location.reload(); });
        return;
      }
      showRetry(Coteach.errorMessage(res) + " Your choice was kept; press Retry to send it again.", send);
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
    said.textContent = "You chose " + (action === "none" ? "to wait" : "a " + action) + ". Waiting for the robot…";
    pendingTurn = { turn: game.turn, action: action, decision_ms: ms };
    send();
  }

  /** What happened, robot first: the line screen readers hear. */
  function sentence(a) {
    var pts = CoteachTable.points(a.reward) + (Math.abs(a.reward) === 1 ? " point" : " points");
    if (a.collision) return "Bump! The robot reached for a " + a.robot + " too, so nobody picked. " + pts + ".";
    var robot = a.robot === "none" ? "The robot waited" : "The robot picked a " + a.robot;
    var you = a.human === "none" ? "you waited" : "you picked a " + a.human;
    return robot + "; " + you + ". " + pts + ".";
  }

  function reveal(a) {
    var before = state;
    said.textContent = sentence(a);
    table.animate(before, a, REDUCED_MOTION ? 500 : 1300).then(function () {
      state = CoteachTable.apply(before, a);
      // The server's counts are the truth.
      kinds.forEach(function (k) { state.counts[k] = a.counts[k]; });
      table.draw(state);
      game.turn = a.turn + 1;
      game.score = a.score;
      game.steps_left = a.steps_left;
      game.counts = a.counts;
      game.done = a.done;
      updateBoard();
      said.textContent = sentence(a) + (a.done ? "" : " Your move.");
      buttons.forEach(function (b) { b.classList.remove("chosen"); });
      if (a.done) { finish(); return; }
      enable(true);
      shownAt = performance.now();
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
})();
