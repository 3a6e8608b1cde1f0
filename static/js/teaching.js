/* The teaching page: the demonstration player (or the score sheet) and the way on to the game. */
(function () {
  "use strict";
  var cfg = Coteach.data("teaching-data");
  var cont = document.getElementById("continue");
  var hint = document.getElementById("continue-hint");
  var errBox = document.getElementById("teaching-error");
  var confirmed = {};
  (cfg.viewed || []).forEach(function (j) { confirmed[j] = true; });
  var total = (cfg.demonstrations || []).length;

  function showError(msg) {
    errBox.textContent = msg;
    errBox.hidden = !msg;
  }
  function allWatched() {
    for (var j = 0; j < total; j++) if (!confirmed[j]) return false;
    return true;
  }
  function update() {
    if (cfg.kind !== "demonstrations") return;
    var left = 0;
    for (var j = 0; j < total; j++) if (!confirmed[j]) left++;
    cont.disabled = left > 0;
    hint.textContent = left === 0 ? "All demonstrations watched. You can watch them again, or start the game."
      : (left === 1 ? "1 demonstration still to watch to the end." : left + " demonstrations still to watch to the end.");
  }

  /** Tells the server that demonstration j was watched, retrying until it answers. */
  function report(j, attempt) {
    attempt = attempt || 0;
    Coteach.api("POST", cfg.viewedApi, { demonstration: j }).then(function (res) {
      if (res.ok) { confirmed[j] = true; showError(""); update(); return; }
      if (Coteach.errorCode(res) === "wrong_stage") { location.href = "/study"; return; }
      showError(Coteach.errorMessage(res));
    }, function () {
      showError("Could not reach the server to save your progress. Retrying…");
      setTimeout(function () { report(j, attempt + 1); }, Math.min(8000, 1000 * Math.pow(2, attempt)));
    });
  }

  if (cfg.kind === "demonstrations" && total === 0) {
    // Nothing to watch (a study whose teaching set is empty): straight on to the game.
    cont.disabled = false;
    hint.textContent = "";
  } else if (cfg.kind === "demonstrations") {
    CoteachTable.mountPlayer(document.getElementById("player"), cfg.demonstrations, {
      kinds: cfg.kinds,
      viewed: cfg.viewed,
      onFinished: function (j) { if (!confirmed[j]) report(j); }
    });
    update();
  } else {
    cont.disabled = false;
  }

  cont.addEventListener("click", function () {
    if (cont.disabled) return;
    cont.disabled = true;
    showError("");
    Coteach.api("POST", cfg.startApi).then(function (res) {
      if (res.ok) { location.href = cfg.gameUrl; return; }
      if (Coteach.errorCode(res) === "wrong_stage" && cfg.kind !== "demonstrations") { location.href = "/study"; return; }
      showError(Coteach.errorMessage(res));
      cont.disabled = false;
    }, function () {
      showError("Could not reach the server. Check your connection and press the button again.");
      cont.disabled = false;
    });
  });
})();
