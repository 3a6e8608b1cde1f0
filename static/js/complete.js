/* The completion page: copy the code; on a lab computer, count down to the next person's
   consent page. The return to the recruiting platform is the participant's own click: the
   page never leaves before they have read it. */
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
