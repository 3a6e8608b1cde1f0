/*
 * The demonstration player (an ES module): the table of table.js, playback controls and
 * the rule of what counts as watching.
 *
 *   const player = mountPlayer(element, demonstrations, {
 *       kinds,                         // kind names, in the study's order (from the page's data)
 *       kindWords,                     // how the sentences name them (the page's data)
 *       viewed: [0],                   // demonstrations already watched (shown as watched)
 *       stepMs: 1500, gapMs: 450,      // a step's animation and the pause after it, at 1x
 *       onPlayStart: (j, speed) => {}, // a play from the first step started
 *       onPlayEnd: (j, ms, speed) => {},   // that play stopped counting (stepped by hand, left)
 *       onFinished: (j, first, {watchedMs, speed}) => {},  // j was played first to last step;
 *                                      // with it, the page says when j counts (setWatched)
 *       humanLabel: "You"});           // the name under the human figure
 *     player.watched()  -> indices watched to the end (including `viewed`)
 *     player.setWatched(j, on, note) marks j watched or not (note: the caption's sentence)
 *     player.show(j)    switches to demonstration j
 *     player.destroy()
 *
 * A demonstration counts as watched only when one play ran from its first step to its last
 * at 2x or slower, pauses allowed, and the server recorded it so; stepping by hand stays for
 * rewatching.
 * Each demonstration is as the server sends it:
 *   {counts: {duck: 2, lego: 1}, horizon: 3, steps: [{counts, steps_left, human, robot, collision, reward, score}]}
 */
import { createTable, apply, figureId, html } from "./table.js";
import { describeStep, points, countText, listText, useKindWords } from "./words.js";

const global = window;

  // A play counts as watching at these speeds (2x at most); faster is not offered.
  var SPEEDS = [0.5, 1, 1.5, 2];

  function loadSpeed() {
    try { var s = parseFloat(global.localStorage.getItem("coteach-speed")); if (SPEEDS.indexOf(s) >= 0) return s; } catch (e) { /* storage off */ }
    // People who asked their system for less motion start faster (the animation is shorter).
    return global.matchMedia && global.matchMedia("(prefers-reduced-motion: reduce)").matches ? 2 : 1;
  }
  function saveSpeed(s) { try { global.localStorage.setItem("coteach-speed", String(s)); } catch (e) { /* storage off */ } }

  function statesOf(demo) {
    var s = { counts: {}, trays: { human: [], robot: [] } };
    for (var k in demo.counts) s.counts[k] = demo.counts[k];
    var out = [{ state: s, score: 0, stepsLeft: demo.horizon }];
    demo.steps.forEach(function (st) {
      s = apply(s, st);
      out.push({ state: s, score: st.score, stepsLeft: st.steps_left - 1 });
    });
    return out;
  }

  function mountPlayer(host, demos, opts) {
    opts = opts || {};
    var kinds = opts.kinds || Object.keys((demos[0] || {}).counts || {});
    useKindWords(opts.kindWords);
    var humanLabel = opts.humanLabel || "You";
    var STEP_MS = opts.stepMs || 1500, GAP_MS = opts.gapMs || 450;
    // With onFinished the page confirms each watch with the server before it counts.
    var confirms = typeof opts.onFinished === "function";
    var saving = {};
    var watched = {};
    (opts.viewed || []).forEach(function (j) { watched[j] = true; });
    var d = 0, i = 0, playing = false, pending = null, token = 0, speed = opts.speed || loadSpeed();
    // The play under way: it counts as watching when it started at the first step and ran
    // to the last by itself (pauses allowed, no stepping by hand), at 2x or slower.
    // {demo, from0, clean, ms (run time so far), since (when it last resumed), top speed}
    var run = null;
    var states = [];
    // What the page said about a play that did not count, per demonstration.
    var notes = {};

    host.innerHTML = "";
    var root = html("div", { "class": "player card" }, host);
    var head = html("div", { "class": "player-head" }, root);
    var prevBtn = html("button", { type: "button", "class": "button small", "data-role": "prev-demo", "aria-label": "Previous demonstration" }, head);
    prevBtn.innerHTML = '\u2039<span class="lbl"> Previous</span>';
    var titleWrap = html("div", { "class": "player-title-wrap" }, head);
    var titleEl = html("h2", { "class": "player-title", "aria-live": "polite" }, titleWrap, "");
    var badge = html("span", { "class": "badge" }, titleWrap, "");
    var nextBtn = html("button", { type: "button", "class": "button small", "data-role": "next-demo", "aria-label": "Next demonstration" }, head);
    nextBtn.innerHTML = '<span class="lbl">Next </span>\u203a';
    var dots = html("ol", { "class": "player-dots", "aria-label": "Demonstrations" }, root);
    var dotBtns = demos.map(function (_, j) {
      var li = html("li", null, dots);
      var b = html("button", { type: "button", "class": "dot", "data-demo": String(j) }, li, String(j + 1));
      b.addEventListener("click", function () { show(j); });
      return b;
    });
    var board = html("div", { "class": "scoreboard" }, root);
    function stat(label) {
      var s = html("div", { "class": "stat" }, board);
      html("span", { "class": "stat-label" }, s, label);
      s.appendChild(document.createTextNode(" "));
      return html("span", { "class": "stat-value" }, s, "");
    }
    var scoreEl = stat("Team score"), stepsEl = stat("Steps left"), stepEl = stat("Step");
    var tableHost = html("div", { "class": "table-host" }, root);
    var table = createTable(tableHost, { kinds: kinds, humanLabel: humanLabel });
    // The caption and the controls stay together at the bottom of the window while the
    // player is on screen (a short screen or 200% zoom): Play and what it says are never
    // below the fold.
    var dock = html("div", { "class": "player-dock" }, root);
    var caption = html("p", { "class": "player-caption", "aria-live": "polite" }, dock, "");
    var controls = html("div", { "class": "player-controls", role: "toolbar", "aria-label": "Playback" }, dock);
    var replayBtn = html("button", { type: "button", "class": "button", "data-role": "replay", title: "Watch from the start" }, controls, "\u21ba Replay");
    var backBtn = html("button", { type: "button", "class": "button", "data-role": "back", title: "One step back" }, controls, "\u25c0 Step");
    var playBtn = html("button", { type: "button", "class": "button primary play", "data-role": "play" }, controls, "\u25b6 Play");
    var fwdBtn = html("button", { type: "button", "class": "button", "data-role": "forward", title: "One step forward" }, controls, "Step \u25b6");
    var speedWrap = html("label", { "class": "speed" }, controls, "Speed ");
    var speedSel = html("select", { "data-role": "speed" }, speedWrap);
    SPEEDS.forEach(function (s) {
      var o = html("option", { value: String(s) }, speedSel, s + "\u00d7");
      if (s === speed) o.selected = true;
    });

    function demo() { return demos[d]; }
    function n() { return demo().steps.length; }

    function render() {
      var st = states[i];
      table.draw(st.state);
      scoreEl.textContent = points(st.score).replace("+", "");
      stepsEl.textContent = st.stepsLeft + " of " + demo().horizon;
      stepEl.textContent = Math.min(i + (i < n() ? 1 : 0), n()) + " of " + n();
      // Only real changes, so that screen readers do not repeat the title.
      var title = "Demonstration " + (d + 1) + " of " + demos.length;
      if (titleEl.textContent !== title) titleEl.textContent = title;
      badge.textContent = watched[d] ? "\u2713 Watched" : (saving[d] ? "Saving\u2026" : "Not watched yet");
      badge.className = "badge" + (watched[d] ? " ok" : "");
      var navFocused = document.activeElement === nextBtn || document.activeElement === prevBtn ? document.activeElement : null;
      prevBtn.disabled = d === 0;
      nextBtn.disabled = d === demos.length - 1;
      // A button that goes disabled under the keyboard hands focus on to Play, not to the page.
      if (navFocused && navFocused.disabled) playBtn.focus();
      nextBtn.classList.toggle("primary", i >= n() && d < demos.length - 1);
      dotBtns.forEach(function (b, j) {
        b.classList.toggle("on", j === d);
        b.classList.toggle("ok", !!watched[j]);
        b.setAttribute("aria-current", j === d ? "true" : "false");
        b.setAttribute("aria-label", "Demonstration " + (j + 1) + (watched[j] ? ", watched" : ", not watched yet"));
      });
      playBtn.textContent = playing ? "\u275a\u275a Pause" : (i >= n() ? "\u21ba Play again" : "\u25b6 Play");
      playBtn.setAttribute("aria-pressed", playing ? "true" : "false");
      backBtn.disabled = i === 0 && pending === null;
      fwdBtn.disabled = i >= n();
      if (i === 0 && !playing && pending === null && !run) {
        caption.textContent = "Start: " + listText(kinds.map(function (k) { return countText(k, demo().counts[k] || 0); }), "and") + ", " + demo().horizon + (demo().horizon === 1 ? " step" : " steps") + " allowed. Press Play.";
      } else if (i >= n() && pending === null) {
        var end = kinds.every(function (k) { return (states[i].state.counts[k] || 0) === 0; }) ? "the table is clear" : "no steps are left";
        caption.textContent = "End of demonstration " + (d + 1) + ": " + end + ". Team score " + points(states[i].score).replace("+", "") + "." +
          (saving[d] ? " Saving that you watched it\u2026" : (notes[d] ? " " + notes[d] : (d < demos.length - 1 ? " Go on to the next demonstration." : "")));
      }
    }

    function runClock() { if (run && run.since) { run.ms += performance.now() - run.since; run.since = 0; } }
    function spoil() {
      // Stepping by hand or jumping: fine for rewatching, but this play no longer counts.
      if (run && run.clean) {
        runClock();
        run.clean = false;
        if (typeof opts.onPlayEnd === "function") opts.onPlayEnd(run.demo, Math.round(run.ms), run.top);
      }
    }
    function finished() {
      runClock();
      var counted = run && run.demo === d && run.clean && run.from0 && run.top <= 2;
      if (counted) {
        var first = !watched[d];
        notes[d] = "";
        if (confirms) {
          if (first) saving[d] = true;
          opts.onFinished(d, first, { watchedMs: Math.round(run.ms), speed: run.top });
        } else {
          watched[d] = true;
        }
      } else if (!watched[d]) {
        notes[d] = "To count as watched, play it from the start with \u25b6 Play.";
      }
      run = null;
      // The next useful control after a play that reached the end is the next demonstration
      // (on the last one, the page hands focus on to "Start the game" once all count).
      if (document.activeElement === playBtn && d < demos.length - 1) nextBtn.focus({ preventScroll: true });
    }

    function stop() {
      token++;
      playing = false;
      table.cancel();
    }

    function runStep(my) {
      pending = i + 1;
      var step = demo().steps[i];
      caption.textContent = "Step " + (i + 1) + " of " + n() + ": " + describeStep(step, humanLabel);
      render();
      return table.animate(states[i].state, step, STEP_MS / speed).then(function (ok) {
        if (!ok || my !== token) return false;
        i = pending;
        pending = null;
        var wasEnd = i >= n();
        if (wasEnd) finished();
        render();
        if (!wasEnd) caption.textContent = "Step " + i + " of " + n() + ": " + describeStep(step, humanLabel);
        return true;
      });
    }

    function play() {
      stop();
      if (i >= n()) { i = 0; }
      pending = null;
      playing = true;
      if (!run || run.demo !== d || i === 0) {
        spoil();
        run = { demo: d, from0: i === 0, clean: i === 0, ms: 0, since: 0, top: speed };
        if (run.clean && typeof opts.onPlayStart === "function") opts.onPlayStart(d, speed);
      }
      run.since = performance.now();
      run.top = Math.max(run.top, speed);
      var my = token;
      render();
      (function loop() {
        if (my !== token || !playing) return;
        if (i >= n()) { playing = false; render(); return; }
        runStep(my).then(function (ok) {
          if (!ok || my !== token) return;
          if (i >= n()) { playing = false; render(); return; }
          setTimeout(loop, GAP_MS / speed);
        });
      })();
    }

    function pause() {
      var had = pending;
      runClock();
      stop();
      pending = null;
      render();
      if (had !== null) caption.textContent = "Paused before step " + (i + 1) + " of " + n() + ".";
    }

    function forward() {
      var had = pending;
      spoil();
      stop();
      if (had !== null) {
        // Finish the step that was playing at once.
        i = had;
        pending = null;
        if (i >= n()) finished();
        render();
        caption.textContent = "Step " + i + " of " + n() + ": " + describeStep(demo().steps[i - 1], humanLabel);
        return;
      }
      if (i >= n()) return;
      runStep(token).then(function () { render(); });
    }

    function back() {
      spoil();
      stop();
      pending = null;
      i = Math.max(0, i - 1);
      render();
      if (i > 0) caption.textContent = "Step " + i + " of " + n() + ": " + describeStep(demo().steps[i - 1], humanLabel);
    }

    function show(j) {
      if (j < 0 || j >= demos.length) return;
      spoil();
      run = null;
      stop();
      pending = null;
      d = j;
      i = 0;
      states = statesOf(demo());
      table.setup(demo().counts);
      render();
    }

    playBtn.addEventListener("click", function () { if (playing) pause(); else play(); });
    replayBtn.addEventListener("click", function () { i = 0; play(); });
    fwdBtn.addEventListener("click", forward);
    backBtn.addEventListener("click", back);
    prevBtn.addEventListener("click", function () { show(d - 1); });
    nextBtn.addEventListener("click", function () { show(d + 1); if (i === 0) play(); });
    speedSel.addEventListener("change", function () {
      speed = parseFloat(speedSel.value) || 1;
      saveSpeed(speed);
      if (run && playing) run.top = Math.max(run.top, speed);
    });

    if (demos.length === 1) {
      // One demonstration: nothing to navigate between.
      prevBtn.hidden = true;
      nextBtn.hidden = true;
      dots.hidden = true;
    }
    show(0);
    // On a short window (a phone, 200% zoom) the caption and Play are kept in view: scrolled
    // to when the player appears and when the window changes size.
    function keepDockInView() {
      var r = dock.getBoundingClientRect();
      if (r.bottom > global.innerHeight + 0.5 || r.top < -0.5) dock.scrollIntoView({ block: "nearest" });
    }
    keepDockInView();
    global.addEventListener("resize", keepDockInView);
    function setWatched(j, on, note) {
      saving[j] = false;
      if (on) watched[j] = true; else delete watched[j];
      notes[j] = note || "";
      if (!playing && pending === null) render();
      else if (j === d) badge.textContent = watched[d] ? "\u2713 Watched" : "Not watched yet";
    }

    return {
      watched: function () { return Object.keys(watched).map(Number).sort(function (a, b) { return a - b; }); },
      setWatched: setWatched,
      keepInView: keepDockInView,
      show: show,
      play: play,
      pause: pause,
      destroy: function () { stop(); global.removeEventListener("resize", keepDockInView); host.innerHTML = ""; }
    };
  }


export { mountPlayer };

// The experimenters' replay pages use the classic global.
global.CoteachTable = { createTable: createTable, mountPlayer: mountPlayer, apply: apply, describe: function (step, kinds, label) { return describeStep(step, label); }, points: points, figureId: figureId };
