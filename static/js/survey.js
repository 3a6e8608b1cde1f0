/* The questionnaire: answers are kept in localStorage, so a reload halfway loses nothing;
   the form itself is a plain HTML form and works without this script. */
(function () {
  "use strict";
  var form = document.getElementById("survey-form");
  if (!form) return;
  var key = form.getAttribute("data-storage-key");
  var status = document.getElementById("survey-status");
  var groups = Array.prototype.slice.call(form.querySelectorAll(".likert"));
  function load() {
    try { return JSON.parse(localStorage.getItem(key) || "{}") || {}; } catch (e) { return {}; }
  }
  function save(a) { try { localStorage.setItem(key, JSON.stringify(a)); } catch (e) { /* storage off */ } }
  var saved = load();
  Object.keys(saved).forEach(function (name) {
    var r = form.querySelector('input[type="radio"][name="' + CSS.escape(name) + '"][value="' + CSS.escape(String(saved[name])) + '"]');
    if (r && !form.querySelector('input[name="' + CSS.escape(name) + '"]:checked')) r.checked = true;
  });
  function answered() { return groups.filter(function (g) { return g.querySelector("input:checked"); }).length; }
  function update() {
    var n = answered();
    status.textContent = n + " of " + groups.length + " answered";
    groups.forEach(function (g) { if (g.querySelector("input:checked")) g.classList.remove("missing"); });
  }
  form.addEventListener("change", function (e) {
    if (e.target && e.target.type === "radio") {
      var a = load();
      a[e.target.name] = parseInt(e.target.value, 10);
      save(a);
      update();
    }
  });
  form.addEventListener("submit", function (e) {
    var first = null;
    groups.forEach(function (g) {
      if (!g.querySelector("input:checked")) { g.classList.add("missing"); if (!first) first = g; }
    });
    if (first) {
      e.preventDefault();
      status.textContent = "Please answer every statement: " + (groups.length - answered()) + " still without an answer (marked in red).";
      first.scrollIntoView({ block: "center" });
      var r = first.querySelector("input");
      if (r) r.focus({ preventScroll: true });
      return;
    }
    document.getElementById("survey-submit").disabled = true;
  });
  // The browser's own "required" bubbles would interrupt; the script marks the missing ones.
  form.setAttribute("novalidate", "");
  update();
})();
