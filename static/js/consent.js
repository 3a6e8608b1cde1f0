/* The consent form: "I agree" is enabled once all three boxes are ticked. */
(function () {
  "use strict";
  var form = document.getElementById("consent-form");
  if (!form) return;
  var boxes = ["adult", "read", "agree"].map(function (n) { return form.elements[n]; });
  var button = document.getElementById("agree-button");
  var hint = document.getElementById("agree-hint");
  function update() {
    var all = boxes.every(function (b) { return b.checked; });
    button.disabled = !all;
    hint.hidden = all;
  }
  boxes.forEach(function (b) { b.addEventListener("change", update); });
  form.addEventListener("submit", function () { button.disabled = true; button.textContent = "Starting…"; });
  update();
})();

/* A choice that asks for a self-description shows its text box (without JavaScript the box
   is always there). */
(function () {
  "use strict";
  Array.prototype.forEach.call(document.querySelectorAll(".self-describe"), function (box) {
    var select = document.getElementById(box.getAttribute("data-for"));
    if (!select) return;
    function update() { box.hidden = select.value !== box.getAttribute("data-choice"); }
    select.addEventListener("change", update);
    update();
  });
})();
