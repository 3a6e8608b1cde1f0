/* The dashboard's changing figures, fetched again every 20 s (GET /admin/figures with the
   page's filter) and put in place without reloading the page: a reload loses the scroll
   position and the focus, and has a screen reader start the page again. Only a part that
   changed is replaced; when its summary (data-summary) changed too, the summary is said
   in the polite status line, so that the idle times ticking in the live monitor are not
   announced every time. */
(function () {
  "use strict";
  var EVERY_MS = 20000;
  var host = document.getElementById("dashboard-figures");
  var note = document.getElementById("figures-note");
  var status = document.getElementById("figures-status");
  if (!host || !window.fetch || !window.DOMParser) return;
  var url = host.getAttribute("data-src") + window.location.search;
  var timer = null;
  var stopped = false;
  var busy = false;
  var last = Date.now();

  function clock() {
    return new Date().toLocaleTimeString([], { hour: "2-digit", minute: "2-digit", second: "2-digit" });
  }

  function say(text) {
    if (note) note.textContent = "· " + text;
  }

  function later() {
    clearTimeout(timer);
    if (!stopped) timer = setTimeout(refresh, EVERY_MS);
  }

  /* The focused link or control of a part, found again in its replacement. */
  function focusKey(part) {
    var el = document.activeElement;
    if (!el || el === document.body || !part.contains(el)) return null;
    return el.id ? "#" + el.id : el.getAttribute("href");
  }

  function refocus(part, key) {
    if (!key) return;
    var found = key.charAt(0) === "#" ? document.getElementById(key.slice(1)) : part.querySelector('a[href="' + key.replace(/"/g, '\\"') + '"]');
    if (found && part.contains(found)) found.focus();
  }

  function apply(html) {
    var fresh = new DOMParser().parseFromString("<!doctype html><body>" + html, "text/html");
    var told = [];
    var parts = fresh.querySelectorAll("[data-part][id]");
    for (var i = 0; i < parts.length; i++) {
      var next = parts[i];
      var old = document.getElementById(next.id);
      if (!old || old.outerHTML === next.outerHTML) continue;
      var key = focusKey(old);
      var summary = next.getAttribute("data-summary");
      var changed = summary && summary !== old.getAttribute("data-summary");
      var placed = document.importNode(next, true);
      old.replaceWith(placed);
      refocus(placed, key);
      if (changed) told.push(summary);
    }
    if (told.length && status) status.textContent = told.join(". ") + ".";
  }

  function refresh() {
    if (document.hidden || busy || stopped) return; /* a hidden tab asks again when shown (below) */
    busy = true;
    last = Date.now();
    fetch(url, { credentials: "same-origin", headers: { Accept: "text/html" }, cache: "no-store" })
      .then(function (r) {
        if (r.status === 401) {
          stopped = true;
          say("not refreshed any more: the admin session ended; reload the page to log in again");
          return null;
        }
        if (!r.ok) throw new Error(String(r.status));
        return r.text();
      })
      .then(function (html) {
        if (html === null) return;
        apply(html);
        say("refreshes every 20 s, last at " + clock());
      })
      .catch(function () {
        say("not refreshed at " + clock() + ": the server did not answer; trying again in 20 s");
      })
      .then(function () {
        busy = false;
        later();
      });
  }

  document.addEventListener("visibilitychange", function () {
    if (document.hidden) return;
    if (Date.now() - last >= EVERY_MS) refresh();
    else later();
  });
  later();
})();
