// A real browser (Debian chromium, driven by playwright-core) takes four participants, one
// per condition, from the consent page to the completion code, side by side; one of them on
// a network throttled to DevTools' "Fast 3G". Every game is played with clicks; mid-step
// (demonstration and game) every object on the table must be drawn from the page's own
// figures; at 390x844 and at 200% zoom of 1280x800 the table and the buttons (and the
// explicit condition's score sheet) must be on screen together. A participant who switches
// ids in one browser and one who returns in a fresh browser are checked too; afterwards the
// database is read. Screenshots of every stage go to target/screenshots/.
//
// Run: cargo build --release && node --test tests/browser/   (tests/run.sh does both)

"use strict";
const { test } = require("node:test");
const assert = require("node:assert/strict");
const { execFileSync } = require("node:child_process");
const fs = require("node:fs");
const os = require("node:os");
const path = require("node:path");
const { chromium } = require("playwright-core");
const { REPO, startServer } = require("./server.js");

const SHOTS = path.join(REPO, "target", "screenshots");
const CHROMIUM = process.env.CHROMIUM || "/usr/bin/chromium";

/** Read-only queries on the study database through python3's sqlite3. */
function sql(db, query, params = []) {
  const py = "import json, sqlite3, sys\n" +
    "c = sqlite3.connect('file:' + sys.argv[1] + '?mode=ro', uri=True)\n" +
    "print(json.dumps(c.execute(sys.argv[2], json.loads(sys.argv[3])).fetchall()))";
  return JSON.parse(execFileSync("python3", ["-c", py, db, query, JSON.stringify(params)]).toString());
}

async function shot(page, name) {
  const original = page.viewportSize();
  for (const width of [1280, 390, 360]) {
    await page.setViewportSize({ width, height: width === 1280 ? 900 : 780 });
    await page.waitForTimeout(60);
    // Nothing sticks out sideways, down to the narrowest phones.
    const wide = await page.evaluate(() => document.documentElement.scrollWidth);
    assert.ok(wide <= width, `${name}: the page is ${wide} px wide at ${width} px`);
    if (width !== 360) await page.screenshot({ path: path.join(SHOTS, `${name}-${width}.png`), fullPage: true });
  }
  await page.setViewportSize(original);
}

/** What the game page shows, for failure messages. */
async function gameState(page) {
  return page.evaluate(() => JSON.stringify({
    url: location.pathname,
    said: document.getElementById("robot-said").textContent,
    steps: document.getElementById("steps-left").textContent,
    score: document.getElementById("score").textContent,
    retry: document.getElementById("retry").hidden ? null : document.getElementById("retry-message").textContent,
    enabled: Array.from(document.querySelectorAll(".choice:not([disabled])")).map((b) => b.dataset.action),
  })).catch((e) => String(e));
}


/** DevTools' "Fast 3G" preset, through CDP. */
async function throttle(context, page) {
  const cdp = await context.newCDPSession(page);
  await cdp.send("Network.enable");
  await cdp.send("Network.emulateNetworkConditions", {
    offline: false, latency: 562.5, downloadThroughput: (1.6 * 1024 * 1024 / 8) * 0.9, uploadThroughput: (750 * 1024 / 8) * 0.9,
  });
}

/**
 * Mid-step: every object on the table is drawn, from a figure that is in the page. The table
 * holds as many visible objects (the moving ones included) as its count labels say.
 */
async function assertEverythingDrawn(page, host, what) {
  const r = await page.evaluate((sel) => {
    const svg = document.querySelector(sel + " .table-svg");
    const fx = svg.querySelector(".fx");
    const uses = Array.from(svg.querySelectorAll("use"));
    const unresolved = uses.filter((u) => {
      const h = u.getAttribute("href") || "";
      return !(h.startsWith("#") && document.getElementById(h.slice(1)) && document.getElementById(h.slice(1)).tagName.toLowerCase() === "symbol");
    }).map((u) => u.getAttribute("href"));
    const onTable = uses.filter((u) => u.classList.contains("obj") && u.getAttribute("visibility") !== "hidden");
    const labels = Array.from(svg.querySelectorAll(".svg-count")).map((t) => t.textContent);
    const counted = labels.reduce((n, t) => n + (parseInt(t, 10) || 0), 0);
    return { animating: fx.childElementCount > 0, unresolved, drawn: onTable.length, counted, labels };
  }, host);
  assert.ok(r.animating, `${what}: sampled mid-step`);
  assert.deepEqual(r.unresolved, [], `${what}: every figure is an inline symbol`);
  assert.equal(r.drawn, r.counted, `${what}: ${r.drawn} objects drawn, the table holds ${r.counted} (${r.labels.join(", ")})`);
}

/** The part of `sel` on screen, as a share of its height (0 when off screen or covered). */
async function layout(page) {
  return page.evaluate(() => {
    const box = (s) => { const e = document.querySelector(s); if (!e) return null; const b = e.getBoundingClientRect(); return { top: b.top, bottom: b.bottom, left: b.left, right: b.right, height: b.height }; };
    return { vw: innerWidth, vh: innerHeight, table: box("#table .table-svg"), choices: box("#choices"), sheet: box(".game-sheet #score-sheet") };
  });
}

/** At phone size and at 200% zoom: buttons fully, table mostly, sheet fully on screen. */
async function assertInView(page, label, explicit) {
  const original = page.viewportSize();
  const out = [];
  for (const [w, h, name] of [[390, 844, "390x844"], [640, 400, "1280x800 at 200%"]]) {
    await page.setViewportSize({ width: w, height: h });
    await page.evaluate(() => document.querySelector(".game").scrollIntoView({ block: "end" }));
    await page.waitForTimeout(120);
    const l = await layout(page);
    const inside = (b) => b && b.top >= -0.5 && b.bottom <= l.vh + 0.5 && b.left >= -0.5 && b.right <= l.vw + 0.5;
    assert.ok(inside(l.choices), `${label} ${name}: buttons on screen ${JSON.stringify(l)}`);
    let top = Math.max(l.table.top, 0), bottom = Math.min(l.table.bottom, l.vh, l.choices.top);
    if (l.sheet && l.sheet.left < l.table.right && l.sheet.right > l.table.left) top = Math.max(top, l.sheet.bottom);
    const shown = Math.max(0, bottom - top) / l.table.height;
    assert.ok(shown >= 0.6, `${label} ${name}: ${Math.round(shown * 100)}% of the table on screen ${JSON.stringify(l)}`);
    if (explicit) assert.ok(inside(l.sheet), `${label} ${name}: score sheet on screen ${JSON.stringify(l)}`);
    await page.screenshot({ path: path.join(SHOTS, `${label}-05-game-${w}x${h}.png`) });
    out.push({ name, table: l.table, choices: l.choices, sheet: l.sheet, shown: Math.round(shown * 100) });
  }
  await page.setViewportSize(original);
  return out;
}

/** What the participant needs (`needed`, selectors) is inside the window and, unless it is
    in the sticky row itself, above that row (`sticky`), at 390x844, 1280x800 and 1280x800 at
    200% (640x400), with the page at its top and at its bottom (`scrolls`). */
async function assertNeededInView(page, label, what, needed, { sticky = null, scrolls = ["page", "bottom"] } = {}) {
  const original = page.viewportSize();
  for (const [w, h, name] of [[390, 844, "390x844"], [1280, 800, "1280x800"], [640, 400, "1280x800 at 200%"]]) {
    await page.setViewportSize({ width: w, height: h });
    for (const at of scrolls) {
      // "page": where the page itself keeps it after the window changed size.
      if (at !== "page") await page.evaluate((top) => window.scrollTo(0, top ? 0 : document.documentElement.scrollHeight), at === "top");
      await page.waitForTimeout(150);
      const l = await page.evaluate(([sels, st]) => {
        const box = (e) => { const b = e.getBoundingClientRect(); return { top: b.top, bottom: b.bottom, left: b.left, right: b.right, height: b.height }; };
        const row = st ? document.querySelector(st) : null;
        const out = { vw: innerWidth, vh: innerHeight, sticky: row ? box(row) : null, boxes: {} };
        for (const s of sels) {
          const e = document.querySelector(s);
          out.boxes[s] = e && e.getClientRects().length && e.textContent.trim() !== "" ? { ...box(e), inRow: !!(row && row.contains(e) && row !== e) || row === e } : null;
        }
        return out;
      }, [needed, sticky]);
      for (const s of needed) {
        const b = l.boxes[s];
        assert.ok(b, `${label} ${what} ${name} (${at}): ${s} is shown ${JSON.stringify(l)}`);
        assert.ok(b.top >= -0.5 && b.bottom <= l.vh + 0.5 && b.left >= -0.5 && b.right <= l.vw + 0.5, `${label} ${what} ${name} (${at}): ${s} in the window ${JSON.stringify(l)}`);
        if (l.sticky && !b.inRow) {
          const apart = b.bottom <= l.sticky.top + 0.5 || b.top >= l.sticky.bottom - 0.5;
          assert.ok(apart, `${label} ${what} ${name} (${at}): ${s} is not under the sticky row ${JSON.stringify(l)}`);
        }
      }
    }
    await page.screenshot({ path: path.join(SHOTS, `${label}-inview-${what}-${w}x${h}.png`) });
  }
  await page.setViewportSize(original);
}

/** Plays the game on the page with clicks until it ends; returns the number of moves. */
async function playGame(page, { prefer = [], check = null } = {}) {
  await page.waitForSelector(".choice:not([disabled])");
  let moves = 0;
  for (;;) {
    if (await page.locator("#game-over").isVisible()) break;
    // Pick the first preferred kind still on the table, else any object, else wait.
    const enabled = await page.$$eval(".choice:not([disabled])", (bs) => bs.map((b) => b.dataset.action));
    if (enabled.length === 0) { await page.waitForTimeout(50); continue; }
    const action = prefer.find((a) => enabled.includes(a)) || enabled.find((a) => a !== "none") || "none";
    const before = await page.textContent("#steps-left");
    await page.click(`.choice[data-action="${action}"]`);
    moves++;
    if (check && moves === 1) {
      await page.waitForFunction(() => document.querySelector("#table .fx").childElementCount > 0, null, { timeout: 30000, polling: 20 });
      await check();
    }
    await page.waitForFunction((b) => {
      const over = !document.getElementById("game-over").hidden;
      const ready = document.querySelector(".choice:not([disabled])");
      return over || (ready && document.getElementById("steps-left").textContent !== b);
    }, before, { timeout: 30000 }).catch(async (e) => { throw new Error(`${e.message}\n${await gameState(page)}`); });
    if (!(await page.locator("#game-over").isVisible())) {
      // Focus is back on the buttons: the next move is one key away.
      assert.ok(await page.evaluate(() => document.activeElement && document.activeElement.classList.contains("choice")), "focus on a choice button");
    }
    assert.ok(moves < 50, "the game does not end");
  }
  return moves;
}

async function watchDemonstrations(page, { label, screenshot = false, handStep = false, check = null } = {}) {
  const count = await page.locator(".dot").count();
  if (handStep) {
    // Stepping by hand to the end is rewatching, not watching: it does not count.
    await page.click('[data-role="forward"]');
    while (await page.isEnabled('[data-role="forward"]')) await page.click('[data-role="forward"]');
    await page.waitForTimeout(100);
    assert.equal(await page.locator(".dot.ok").count(), 0, "stepping by hand is not watching");
    assert.ok(await page.isDisabled("#continue"));
    await page.click('[data-role="replay"]');
    await page.click('[data-role="play"]'); // pause
  }
  await page.selectOption('[data-role="speed"]', "2");
  for (let j = 0; j < count; j++) {
    // With one demonstration there is nothing to choose between (the dots are hidden).
    if (count > 1) await page.click(`.dot[data-demo="${j}"]`);
    assert.equal(await page.textContent(".player-title"), `Demonstration ${j + 1} of ${count}`);
    await page.click('[data-role="play"]');
    if (j === 0 && (check || screenshot)) {
      await page.waitForFunction(() => document.querySelector("#player .fx").childElementCount > 0, null, { timeout: 30000, polling: 20 });
      if (check) await check();
      if (screenshot) await page.screenshot({ path: path.join(SHOTS, `${label}-04-teaching-playing-1280.png`) });
    }
    await page.waitForSelector(`.dot[data-demo="${j}"].ok`, { state: "attached", timeout: 90000 });
  }
  await page.waitForSelector("#continue:not([disabled])", { timeout: 20000 });
  return count;
}

async function enrol(browser, base, pid, { screenshots = false, demographics = false } = {}) {
  const context = await browser.newContext({ viewport: { width: 1280, height: 900 } });
  const page = await context.newPage();
  const errors = [];
  const requests = [];
  page.on("pageerror", (e) => errors.push(String(e)));
  page.on("console", (m) => { if (m.type() === "error") errors.push(m.text()); });
  page.on("request", (r) => requests.push({ url: r.url(), at: Date.now() }));
  await page.goto(`${base}/?PROLIFIC_PID=${pid}&STUDY_ID=study1&SESSION_ID=sess${pid}`);
  assert.equal(await page.inputValue('input[name="prolific_pid"]'), pid);
  assert.match(await page.textContent("#needs-js"), /needs JavaScript/);
  assert.ok(await page.isDisabled("#agree-button"), "I agree is disabled until all three boxes are ticked");
  await page.check('input[name="adult"]');
  await page.check('input[name="read"]');
  assert.ok(await page.isDisabled("#agree-button"));
  await page.check('input[name="agree"]');
  assert.ok(await page.isEnabled("#agree-button"));
  if (demographics) {
    await page.fill("#demo_age", "34");
    await page.selectOption("#demo_gender", "Woman");
  }
  if (screenshots) await shot(page, "01-consent");
  await Promise.all([page.waitForURL(/\/study\/instructions\/1$/), page.click("#agree-button")]);
  const me = await (await page.request.get(`${base}/api/v1/me`)).json();
  return { context, page, me, errors, requests, pid };
}

async function progress(page) { return Number(await page.getAttribute("#study-progress", "value")); }

/** The shipped study's comprehension questions: id -> the correct option's text. */
function comprehensionKey() {
  const text = fs.readFileSync(path.join(REPO, "study.toml"), "utf8");
  const key = {};
  for (const block of text.split("[[checks.comprehension]]").slice(1)) {
    const id = /^id = "([^"]+)"/m.exec(block)[1];
    key[id] = /^correct = "([^"]+)"/m.exec(block)[1];
  }
  return key;
}

/** Answers the comprehension check's page: every question right, or the first one wrong. */
async function answerComprehension(page, { firstWrong }) {
  const key = comprehensionKey();
  const questions = await page.locator(".check-question").all();
  assert.ok(questions.length > 0, "the check asks at least one question");
  for (const [k, q] of questions.entries()) {
    const id = (await q.getAttribute("id")).replace(/^check-/, "");
    const labels = await q.locator("label.option").all();
    let chosen = null;
    for (const l of labels) {
      const right = (await l.textContent()).trim() === key[id];
      if (right !== (firstWrong && k === 0)) { chosen = l; break; }
    }
    assert.ok(chosen, `an option to choose for ${id}`);
    await chosen.locator("input").check();
  }
  await page.click("#comprehension-submit");
}

async function runParticipant(e, base, label, { screenshots, testRetry, testResume, testSecondTab, handStep, throttled }) {
  const page = e.page;
  const tag = (n) => `${label}-${n}`;
  const explicit = e.me.condition === "explicit";
  // Instructions: five screens; the progress bar moves on through them.
  const bar = [];
  for (let s = 1; s <= 5; s++) {
    await page.waitForURL(new RegExp(`/study/instructions/${s}$`));
    bar.push(await progress(page));
    if (screenshots && s === 1 || screenshots === "all") await shot(page, tag(`02-instructions-${s}`));
    await page.click("#next");
  }
  await page.waitForURL(/\/study\/practice$/);
  bar.push(await progress(page));
  assert.ok(bar.every((v, k) => k === 0 || v > bar[k - 1]), `the progress bar moves: ${bar}`);
  await page.waitForSelector(".choice:not([disabled])");
  if (screenshots) await shot(page, tag("03-practice-start"));
  if (screenshots) {
    // The outcome line ("Your move"), the hint and the buttons together, on screen.
    assert.match(await page.textContent("#robot-said"), /Your move/);
    assert.match(await page.textContent("#practice-hint"), /bump/i);
    await assertNeededInView(page, label, "practice", ["#robot-said", "#practice-hint", "#choices"], { sticky: "#choices" });
  }
  if (testRetry) {
    // The first move's request fails: Retry sends the same turn again.
    let failed = false;
    await page.route("**/api/v1/practice/game/turns", (route) => {
      if (!failed) { failed = true; return route.abort("failed"); }
      return route.continue();
    });
    await page.click('.choice[data-action="duck"]');
    await page.waitForSelector("#retry:not([hidden])");
    if (screenshots) await shot(page, tag("03-practice-retry"));
    await page.click("#retry-button");
    await page.waitForSelector("#retry", { state: "hidden" });
    await page.unroute("**/api/v1/practice/game/turns");
    await page.waitForFunction(() => document.getElementById("steps-left").textContent.startsWith("2 "), null, { timeout: 30000 });
  } else {
    // The keyboard works too: W waits.
    await page.keyboard.press("w");
    await page.waitForFunction(() => document.getElementById("steps-left").textContent.startsWith("2 "), null, { timeout: 30000 });
  }
  await playGame(page);
  assert.match(await page.textContent("#robot-said"), /robot/i);
  // The practice's end says why the score is what it is.
  assert.match(await page.textContent("#game-over-why"), /scored .* because/);
  if (screenshots) await shot(page, tag("03-practice-end"));
  await page.click("#continue");
  // The comprehension check; the participant who takes screenshots misses a question first
  // and gets its instruction screen again with the attempts left.
  await page.waitForURL(/\/study\/comprehension$/);
  if (screenshots) await shot(page, tag("03-check-1"));
  await answerComprehension(page, { firstWrong: !!screenshots });
  if (screenshots) {
    await page.waitForSelector("aside.instructions.again");
    assert.match(await page.textContent(".intro"), /attempt 2/);
    assert.match(await page.textContent(".intro"), /last attempt/);
    assert.equal(await page.locator(".check-question").count(), 1, "only the missed question is asked again");
    for (const [w, h] of [[390, 844], [1280, 800]]) {
      await page.setViewportSize({ width: w, height: h });
      await page.screenshot({ path: path.join(SHOTS, `${tag("03-check-again")}-${w}x${h}.png`), fullPage: true });
    }
    await page.setViewportSize({ width: 1280, height: 900 });
    await answerComprehension(page, { firstWrong: false });
  }

  const me = await (await page.request.get(`${base}/api/v1/me`)).json();
  const boxes = [];
  for (const r of me.rounds) {
    const i = r.index;
    await page.waitForURL(new RegExp(`/study/rounds/${i}/teaching$`));
    if (i === 0) {
      // /study sends the participant back to the same step.
      await page.goto(`${base}/study`);
      await page.waitForURL(new RegExp(`/study/rounds/${i}/teaching$`));
    }
    if (await page.locator("#player").count()) {
      assert.ok(await page.isDisabled("#continue"), "Continue waits for the demonstrations");
      await page.waitForSelector(".table-svg");
      if (screenshots && i === 0) await shot(page, tag("04-teaching-start"));
      if (i === 0) await assertNeededInView(page, label, "teaching", ['[data-role="play"]', ".player-caption"], { scrolls: ["page"] });
      const check = i === 0 ? async () => {
        const from = Date.now();
        await assertEverythingDrawn(page, "#player", `${label} demonstration`);
        return from;
      } : null;
      const from = e.requests.length;
      const n = await watchDemonstrations(page, { label, screenshot: screenshots && i === 0, handStep: handStep && i === 0, check });
      // While the demonstrations play, nothing but the API is asked for.
      const during = e.requests.slice(from).filter((r) => !/\/api\/v1\//.test(r.url)).map((r) => r.url);
      assert.deepEqual(during, [], `${label} round ${i}: fetched during the demonstrations`);
      e.demoRequests = (e.demoRequests || 0) + during.length;
      assert.ok(n >= 1);
      if (i === 0) {
        // The last demonstration counted: "Start the game" is on screen, with the focus.
        const c = await page.evaluate(() => { const b = document.getElementById("continue").getBoundingClientRect(); return { top: b.top, bottom: b.bottom, vh: innerHeight, focused: document.activeElement && document.activeElement.id }; });
        assert.ok(c.top >= 0 && c.bottom <= c.vh, `${label}: Start the game on screen ${JSON.stringify(c)}`);
        assert.equal(c.focused, "continue", `${label}: focus on Start the game`);
      }
      if (screenshots && i === 0) await shot(page, tag(`04-teaching-watched`));
      if (i === 0) {
        // A reload keeps the watched demonstrations watched.
        await page.reload();
        await page.waitForSelector("#continue:not([disabled])");
        assert.equal(await page.locator(".dot.ok").count(), n);
      }
    } else {
      assert.ok(await page.locator("#score-sheet").isVisible());
      if (screenshots && i === 0) await shot(page, tag("04-score-sheet"));
    }
    await Promise.all([page.waitForURL(new RegExp(`/study/rounds/${i}/game$`)), page.click("#continue")]);
    await page.waitForSelector(".choice:not([disabled])");
    if (i === 0) {
      if (screenshots) await shot(page, tag("05-game-start"));
      boxes.push(...await assertInView(page, label, explicit));
      assert.match(await page.textContent("#robot-said"), /Your move/);
      await assertNeededInView(page, label, "game", ["#robot-said", "#choices"], { sticky: "#choices" });
    }
    if (testResume && i === 1) {
      // One move, then a reload while it plays: the outcome is not said before the
      // animation (played again) has ended; the game continues where it was.
      await page.click('.choice[data-action="lego"]');
      await page.waitForFunction(() => document.querySelector("#table .fx").childElementCount > 0, null, { timeout: 30000, polling: 20 });
      await page.reload();
      await page.waitForFunction(() => document.querySelector("#table .fx") && document.querySelector("#table .fx").childElementCount > 0, null, { timeout: 30000, polling: 20 });
      assert.doesNotMatch(await page.textContent("#robot-said"), /point/, "no outcome before the animation ends");
      await page.waitForSelector(".choice:not([disabled])");
      assert.match(await page.textContent("#robot-said"), /point/);
      assert.ok((await page.textContent("#steps-left")).startsWith("5 "));
    }
    if (testSecondTab && i === 1) {
      // The same game in a second tab, left behind: a move there is not dropped silently;
      // the tab says so and shows the game as it stands.
      const other = await e.context.newPage();
      await other.goto(page.url());
      await other.waitForSelector(".choice:not([disabled])");
      await page.click('.choice[data-action="none"]');
      await page.waitForFunction(() => document.getElementById("steps-left").textContent.startsWith("5 ") && document.querySelector(".choice:not([disabled])"), null, { timeout: 30000 });
      const stale = await other.$$eval(".choice:not([disabled])", (bs) => bs.map((b) => b.dataset.action).filter((a) => a !== "none")[0]);
      await other.click(`.choice[data-action="${stale}"]`);
      await other.waitForFunction(() => /another tab or window/.test(document.getElementById("robot-said").textContent), null, { timeout: 30000 });
      assert.match(await other.textContent("#robot-said"), /was not played/);
      await other.waitForSelector(".choice:not([disabled])");
      assert.equal(await other.textContent("#steps-left"), await page.textContent("#steps-left"), "the stale tab shows the game as it stands");
      if (screenshots) await other.screenshot({ path: path.join(SHOTS, `${label}-05-game-second-tab-1280.png`) });
      await other.close();
    }
    const check = i === 0 ? () => assertEverythingDrawn(page, "#table", `${label} game`) : null;
    const from = e.requests.length;
    await playGame(page, { prefer: i % 2 ? ["lego", "duck"] : ["duck", "lego"], check });
    if (!(testResume && i === 1)) {
      const during = e.requests.slice(from).filter((r) => !/\/api\/v1\//.test(r.url)).map((r) => r.url);
      assert.deepEqual(during, [], `${label} round ${i}: fetched during the game`);
    }
    if (screenshots && i === 0) await shot(page, tag(`05-game-end`));
    await page.click("#continue");
    await page.waitForURL(new RegExp(`/study/rounds/${i}/strategy$`));
    const options = await page.locator('input[name="choice"]').count();
    assert.equal(options, 4);
    const question = await page.textContent("h1, legend, .question");
    if (i === 0) {
      const text = await page.textContent("main");
      if (explicit) assert.doesNotMatch(text, /robot teaching/, "the explicit condition is asked about the score sheet");
      else assert.match(text, /robot teaching/);
      if (screenshots) await shot(page, tag("06-strategy"));
    }
    void question;
    await page.check(`input[name="choice"] >> nth=${i % options}`);
    await page.click('button[type="submit"]');
  }

  // The questionnaire: half the answers, a reload keeps them, then the rest.
  await page.waitForURL(/\/study\/survey$/);
  const items = await page.locator(".likert").count();
  assert.ok(items >= 7);
  if (screenshots) await shot(page, tag("07-survey-empty"));
  const groups = await page.$$eval(".likert", (ls) => ls.map((l) => l.querySelector("input").name));
  const half = Math.floor(items / 2);
  for (let q = 0; q < half; q++) await page.click(`#item-${groups[q]} .likert-point:nth-child(${1 + (q % 7)})`);
  await page.reload();
  for (let q = 0; q < half; q++) {
    assert.equal(await page.$eval(`input[name="${groups[q]}"]:checked`, (x) => x.value), String(1 + (q % 7)), "kept after reload");
  }
  // Submitting with answers missing is refused in the page.
  await page.click("#survey-submit");
  assert.equal(await page.locator(".likert.missing").count(), items - half);
  if (screenshots) await shot(page, tag("07-survey-missing"));
  for (let q = half; q < items; q++) await page.click(`#item-${groups[q]} .likert-point:nth-child(${1 + (q % 7)})`);
  await Promise.all([page.waitForURL(/\/study\/complete$/), page.click("#survey-submit")]);
  const code = (await page.textContent("#completion-code")).trim();
  assert.match(code, /^[A-Z2-9]{8}$/);
  assert.ok(await page.locator("#debrief").isVisible(), "the debrief is on the completion page");
  await page.click("#copy-code");
  await page.waitForFunction(() => document.getElementById("copy-status").textContent.length > 0);
  if (screenshots) await shot(page, tag("08-complete"));
  // Coming back shows the same code.
  await page.goto(`${base}/study`);
  await page.waitForURL(/\/study\/complete$/);
  assert.equal((await page.textContent("#completion-code")).trim(), code);
  return { code, items, groups, boxes, throttled };
}

test("four participants, one per condition, go from consent to completion in the browser", { timeout: 290000 }, async () => {
  const t0 = Date.now();
  fs.mkdirSync(SHOTS, { recursive: true });
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), "coteach-browser-"));
  const { child, base } = await startServer(dir);
  const browser = await chromium.launch({
    executablePath: CHROMIUM,
    args: ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update", "--no-first-run"],
  });
  try {
    // The declined page and the 404 page, in the site's style.
    {
      const ctx = await browser.newContext();
      const page = await ctx.newPage();
      await page.goto(base + "/");
      await page.click("#decline-link");
      await page.waitForURL(/\/declined$/);
      assert.match(await page.textContent("h1"), /No problem/);
      await shot(page, "00-declined");
      const r = await page.goto(base + "/no/such/page");
      assert.equal(r.status(), 404);
      assert.ok(await page.locator(".topbar").isVisible());
      await shot(page, "00-not-found");
      await ctx.close();
    }
    // Arrivals get the four conditions in turn.
    const people = [];
    for (let k = 0; k < 4; k++) people.push(await enrol(browser, base, `PID${k}TEST`, { screenshots: k === 0, demographics: k === 0 }));
    const byCondition = Object.fromEntries(people.map((e) => [e.me.condition, e]));
    assert.deepEqual(Object.keys(byCondition).sort(), ["easy", "explicit", "hard", "medium"]);
    // The medium participant is on a Fast 3G network from the instructions on.
    await throttle(byCondition.medium.context, byCondition.medium.page);
    const plans = {
      easy: { screenshots: true, testRetry: false, testResume: true, handStep: true },
      medium: { screenshots: true, testRetry: false, testResume: false, throttled: true },
      hard: { screenshots: true, testRetry: false, testResume: false, testSecondTab: true },
      explicit: { screenshots: true, testRetry: true, testResume: false },
    };
    const results = Object.fromEntries(await Promise.all(Object.entries(plans).map(async ([c, plan]) => [c, await runParticipant(byCondition[c], base, c, plan)])));
    for (const [c, e] of Object.entries(byCondition)) {
      // The one failed request is the aborted move of the retry test.
      assert.deepEqual(e.errors.filter((m) => !(c === "explicit" && /ERR_FAILED/.test(m))), [], c);
      // Nothing is fetched for the figures: they are in the page.
      assert.deepEqual(e.requests.filter((r) => /figures\.svg/.test(r.url)).map((r) => r.url), [], `${c}: no figure fetched`);
    }
    const staticFetches = (e) => e.requests.filter((r) => /\/static\//.test(r.url)).length;
    console.log("static requests per participant (memory-cache hits included):", Object.fromEntries(people.map((e) => [e.me.condition, staticFetches(e)])));
    console.log("in view:", JSON.stringify(Object.fromEntries(Object.entries(results).map(([c, r]) => [c, r.boxes.map((b) => `${b.name}: table ${b.shown}% ${Math.round(b.table.top)}-${Math.round(b.table.bottom)}, buttons ${Math.round(b.choices.top)}-${Math.round(b.choices.bottom)}` + (b.sheet ? `, sheet ${Math.round(b.sheet.top)}-${Math.round(b.sheet.bottom)}` : ""))]))));

    // One browser, one person: another id's link in a finished participant's browser is
    // that person's consent page, not the finished person's completion page.
    {
      const page = byCondition.easy.page;
      await page.goto(`${base}/?PROLIFIC_PID=PIDSWITCH&STUDY_ID=study1&SESSION_ID=sessS`);
      assert.equal(await page.inputValue('input[name="prolific_pid"]'), "PIDSWITCH");
      assert.equal(await page.locator("#completion-code").count(), 0);
      await shot(page, "09-switching-consent");
    }
    // A returning id in a fresh browser is welcomed back and resumes without consenting.
    {
      const e = await enrol(browser, base, "PIDRETURN");
      await e.page.click("#next");
      await e.page.waitForURL(/\/study\/instructions\/2$/);
      await e.context.close();
      const ctx = await browser.newContext({ viewport: { width: 390, height: 844 } });
      const page = await ctx.newPage();
      // Another platform session with the same id is not proof of being that person.
      await page.goto(`${base}/?PROLIFIC_PID=PIDRETURN&STUDY_ID=study1&SESSION_ID=sessOTHER`);
      assert.match(await page.textContent("#taken-part"), /already taken part/);
      assert.equal(await page.locator("#resume-button").count(), 0);
      // The same submission's session is.
      await page.goto(`${base}/?PROLIFIC_PID=PIDRETURN&STUDY_ID=study1&SESSION_ID=sessPIDRETURN`);
      assert.match(await page.textContent("#resume-at"), /you are resuming at the instructions/);
      await shot(page, "09-welcome-back");
      await Promise.all([page.waitForURL(/\/study\/instructions\/1$/), page.click("#resume-button")]);
      const me = await (await page.request.get(`${base}/api/v1/me`)).json();
      assert.equal(me.participant_id, e.me.participant_id);
      await ctx.close();
    }

    // Without JavaScript: the forms work; the game says that it needs JavaScript.
    {
      const ctx = await browser.newContext({ javaScriptEnabled: false });
      const page = await ctx.newPage();
      await page.goto(base + "/");
      assert.match(await page.textContent("noscript"), /JavaScript is turned off/);
      for (const n of ["adult", "read", "agree"]) await page.check(`input[name="${n}"]`);
      await Promise.all([page.waitForURL(/\/study\/instructions\/1$/), page.click("#agree-button")]);
      await page.click("#next");
      await page.waitForURL(/\/study\/instructions\/2$/);
      await page.goto(base + "/study/practice");
      assert.match(await page.textContent("noscript"), /needs JavaScript/);
      await ctx.close();
    }

    // The database afterwards.
    const db = path.join(dir, "study.db");
    for (const [who, e] of Object.entries(byCondition)) {
      const done = results[who];
      const [[id, stage, code, condition]] = sql(db, "SELECT id, stage, completion_code, condition FROM participants WHERE code = ?", [e.me.participant_id]);
      assert.equal(stage, "done", who);
      assert.equal(code, done.code, who);
      assert.equal(condition, e.me.condition);
      const games = sql(db, "SELECT round, done, (SELECT COUNT(*) FROM turns t WHERE t.game_id = g.id), steps_left FROM games g WHERE participant_id = ? ORDER BY round", [id]);
      assert.equal(games.length, 5, `${who}: practice + 4 rounds`);
      for (const [round, isDone, turns] of games) {
        assert.equal(isDone, 1, `${who} round ${round} finished`);
        assert.ok(turns >= 1 && turns <= 6, `${who} round ${round}: ${turns} turns`);
      }
      const practiceTurns = sql(db, "SELECT t.turn FROM turns t JOIN games g ON g.id = t.game_id WHERE g.participant_id = ? AND g.round = -1 ORDER BY t.turn", [id]);
      assert.deepEqual(practiceTurns.map((r) => r[0]), practiceTurns.map((_, k) => k), `${who}: practice turns stored once each`);
      const noTime = sql(db, "SELECT COUNT(*) FROM turns t JOIN games g ON g.id = t.game_id WHERE g.participant_id = ? AND t.decision_ms IS NULL", [id]);
      assert.equal(noTime[0][0], 0, `${who}: every turn has a decision time`);
      const strategy = sql(db, "SELECT round FROM strategy_answers WHERE participant_id = ? ORDER BY round", [id]);
      assert.deepEqual(strategy.map((r) => r[0]), [0, 1, 2, 3], who);
      const survey = sql(db, "SELECT COUNT(*), MIN(value), MAX(value) FROM survey_answers WHERE participant_id = ?", [id]);
      assert.equal(survey[0][0], done.items, who);
      assert.ok(survey[0][1] >= 1 && survey[0][2] <= 7);
      // The questionnaire's order as shown is the order stored.
      const order = sql(db, "SELECT item_id FROM survey_item_orders WHERE participant_id = ? ORDER BY position", [id]).map((r) => r[0]);
      assert.deepEqual(order, done.groups, `${who}: item order stored as shown`);
      const views = sql(db, "SELECT COUNT(*) FROM demonstration_views WHERE participant_id = ?", [id])[0][0];
      const stages = sql(db, "SELECT COUNT(*) FROM stage_events WHERE participant_id = ?", [id])[0][0];
      // instructions, practice, comprehension, 4 x (teaching, game, strategy), survey, completion, done
      assert.equal(stages, 18, `${who}: every stage entered is stored`);
      // Each round's teaching page reported its first paint, no sooner than it was sent.
      const painted = sql(db, "SELECT round, painted_at IS NOT NULL AND painted_at >= shown_at FROM stage_pages WHERE participant_id = ? AND stage = 'teaching' ORDER BY round", [id]);
      assert.deepEqual(painted, [[0, 1], [1, 1], [2, 1], [3, 1]], `${who}: the teaching pages' first paint`);
      if (who === "explicit") {
        assert.equal(views, 4, "one score-sheet view per round");
      } else {
        assert.ok(views >= 4, "demonstrations watched");
        // Every watched demonstration has a complete play at 2x or slower that took at
        // least its steps x 500 ms after it was first served.
        const plays = sql(db, `SELECT v.round, v.demonstration, s.steps,
            (SELECT COUNT(*) FROM demonstration_plays p WHERE p.participant_id = v.participant_id AND p.round = v.round AND p.demonstration = v.demonstration AND p.complete = 1 AND p.speed <= 2 AND p.watched_ms >= s.steps * 500)
          FROM demonstration_views v JOIN demonstration_serves s ON s.participant_id = v.participant_id AND s.round = v.round AND s.demonstration = v.demonstration
          WHERE v.participant_id = ? AND v.demonstration >= 0`, [id]);
        assert.equal(plays.length, views, `${who}: every view was served`);
        for (const [round, d, steps, complete] of plays) assert.ok(complete >= 1, `${who} round ${round} demonstration ${d} (${steps} steps): a complete play`);
      }
    }
    // The first arrival gave the optional demographics; they are stored with the participant.
    const [[demoJson]] = sql(db, "SELECT demographics FROM participants WHERE code = ?", [people[0].me.participant_id]);
    assert.deepEqual(JSON.parse(demoJson), { age: 34, gender: "Woman" });
    const pids = sql(db, "SELECT COUNT(*) FROM platform_ids WHERE prolific_pid LIKE 'PID%TEST'")[0][0];
    assert.equal(pids, 4, "platform ids stored");
    console.log(`browser test: ${((Date.now() - t0) / 1000).toFixed(1)} s; screenshots in ${SHOTS}`);
  } finally {
    await browser.close().catch(() => {});
    child.kill("SIGTERM");
  }
});
