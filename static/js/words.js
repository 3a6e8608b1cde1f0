/* Words of the participant pages: points, counts and the ONE sentence that says what a step
   did. Kinds' names come from the study (the page's data block), never from this file. */

/** "+3", "−1", "0". */
export function points(x) {
  const r = Math.round(x * 100) / 100;
  if (r > 0) return "+" + r;
  if (r < 0) return "\u2212" + Math.abs(r);
  return "0";
}

/** "+3 points", "−1 point". */
export function pointsWords(x) {
  const r = Math.round(x * 100) / 100;
  return points(r) + (Math.abs(r) === 1 ? " point" : " points");
}

export function plural(kind, n) { return n === 1 ? kind : kind + "s"; }
export function countText(kind, n) { return n + " " + plural(kind, n); }
/** "a duck", "an owl". */
export function article(kind) { return (/^[aeiou]/i.test(kind) ? "an " : "a ") + kind; }

/** "a duck, a lego or wait": the choices of a turn, from the study's kinds. */
export function choicesText(kinds) {
  const a = kinds.map(article);
  return a.length ? a.join(", ") + " or wait" : "wait";
}

/**
 * What one step did, in one sentence with its points: the demonstrations and the game both
 * say it this way. `step` = {human, robot, collision, reward}; actions are kind names or
 * "none". `humanLabel` names the human ("You" by default).
 */
export function describeStep(step, humanLabel) {
  const you = humanLabel && humanLabel !== "You" ? humanLabel : "You";
  const second = you === "You";
  const h = step.human, r = step.robot;
  let txt;
  if (step.collision) {
    txt = "Bump! " + you + " and the robot both reach for " + article(h) + ", so nobody picks it.";
  } else if (h === "none" && r === "none") {
    txt = you + " and the robot both wait.";
  } else if (h === "none") {
    txt = you + (second ? " wait" : " waits") + "; the robot picks " + article(r) + ".";
  } else if (r === "none") {
    txt = you + (second ? " pick " : " picks ") + article(h) + "; the robot waits.";
  } else {
    txt = you + (second ? " pick " : " picks ") + article(h) + " and the robot picks " + article(r) + ".";
  }
  return txt + " " + pointsWords(step.reward) + ".";
}
