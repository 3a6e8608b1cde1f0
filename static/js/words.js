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

/* How each kind is named ({kind, one, many, a}), as the server made it from the study
   (src/study/words.rs): the page hands over its data block's kindWords. */
const WORDS = {};
export function useKindWords(list) {
  (list || []).forEach(function (w) { WORDS[w.kind] = w; });
}
function wordsOf(kind) {
  return WORDS[kind] || { one: kind, many: kind + "s", a: (/^[aeiou]/i.test(kind) ? "an " : "a ") + kind };
}

/** "duck" for 1, "ducks" otherwise. */
export function plural(kind, n) { const w = wordsOf(kind); return n === 1 ? w.one : w.many; }
export function countText(kind, n) { return n + " " + plural(kind, n); }
/** "a duck", "an owl". */
export function article(kind) { return wordsOf(kind).a; }

/** "a", "a and b", "a, b and c" (`and` = "or" for a choice). */
export function listText(items, and) {
  if (items.length < 2) return items.join("");
  return items.slice(0, -1).join(", ") + " " + and + " " + items[items.length - 1];
}

/** "a duck, a lego or wait": the choices of a turn, from the study's kinds. */
export function choicesText(kinds) {
  return listText(kinds.map(article).concat(["wait"]), "or");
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
