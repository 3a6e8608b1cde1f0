/* The completion page: copy the code; go back to the recruiting platform automatically
   (after the time to read the debriefing); on a lab computer, count down to the next
   person's consent page. */
{
  try {
    Object.keys(localStorage).forEach(function (k) { if (k.indexOf("coteach-survey-") === 0) localStorage.removeItem(k); });
  } catch (e) { /* storage off */ }
  var copy = document.getElementById("copy-code");
  var copyStatus = document.getElementById("copy-status");
  if (copy) {
    copy.hidden = false;
    copy.addEventListener("click", function () {
      var code = copy.getAttribute("data-code");
      function done() { copyStatus.textContent = "Copied: " + code; copy.textContent = "Copied \u2713"; }
      function manual() {
        var out = document.getElementById("completion-code");
        var range = document.createRange();
        range.selectNodeContents(out);
        var sel = window.getSelection();
        sel.removeAllRanges();
        sel.addRange(range);
        copyStatus.textContent = "The code is selected: press Ctrl+C (or \u2318+C) to copy it.";
      }
      if (navigator.clipboard && navigator.clipboard.writeText) {
        navigator.clipboard.writeText(code).then(done, manual);
      } else {
        manual();
      }
    });
  }
  var link = document.getElementById("redirect-link");
  if (link) {
    var status = document.getElementById("redirect-status");
    var left = parseInt(link.getAttribute("data-seconds"), 10) || 10;
    var stopped = false;
    var stop = document.createElement("button");
    stop.type = "button";
    stop.className = "button link small";
    stop.textContent = "Stay on this page";
    stop.addEventListener("click", function () { stopped = true; status.textContent = "You stay on this page. Use the button above when you are ready."; });
    status.parentNode.appendChild(stop);
    (function tick() {
      if (stopped) { stop.remove(); return; }
      if (left <= 0) { location.href = link.getAttribute("data-redirect"); return; }
      status.textContent = "Taking you back automatically in " + left + " s.";
      left--;
      setTimeout(tick, 1000);
    })();
  }
  var lab = document.getElementById("lab-status");
  if (lab) {
    var n = parseInt(lab.getAttribute("data-seconds"), 10) || 30;
    (function count() {
      if (n <= 0) { location.href = "/"; return; }
      lab.textContent = "The consent page for the next person opens in " + n + " s.";
      n--;
      setTimeout(count, 1000);
    })();
  }
}
