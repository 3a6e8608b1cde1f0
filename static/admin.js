/* Admin pages: mounts the participant pages' demonstration player on every
   [data-demonstrations] host (teaching sets and game replays). */
(function () {
  "use strict";
  var kindsEl = document.getElementById("kinds");
  var kinds = kindsEl ? JSON.parse(kindsEl.textContent) : ["duck", "lego"];
  var hosts = document.querySelectorAll("[data-demonstrations]");
  for (var i = 0; i < hosts.length; i++) {
    var host = hosts[i];
    var data = document.getElementById(host.getAttribute("data-demonstrations"));
    if (!data || !window.CoteachTable) continue;
    var demos = JSON.parse(data.textContent);
    window.CoteachTable.mountPlayer(host, demos, { kinds: kinds, humanLabel: host.getAttribute("data-human-label") || "Human" });
  }
})();
