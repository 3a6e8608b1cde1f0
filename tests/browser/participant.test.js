// A real browser (Debian chromium, driven by playwright-core) takes participants from the
// consent page to the completion code: one in a demonstration condition, one in the explicit
// (score sheet) condition. Every game is played with clicks; afterwards the database is read.
// Screenshots of every page at 1280 px and 390 px go to target/screenshots/.
//
// Run: cargo build --release && node --test tests/browser/   (tests/run.sh does both)

"use strict";
const { test } = require("node:test");
const assert = require("node:assert/strict");
const { spawn, execFileSync } = require("node:child_process");
const fs = require("node:fs");
const os = require("node:os");
const path = require("node:path");
const readline = require("node:readline");
const { chromium } = require("playwright-core");

const REPO = path.resolve(__dirname, "..", "..");
const BIN = path.join(REPO, "target", "release", "coteach");
const SHOTS = path.join(REPO, "target", "screenshots");
const CHROMIUM = process.env.CHROMIUM || "/usr/bin/chromium";

function startServer(dir) {
  return new Promise((resolve, reject) => {
    const child = spawn(BIN, ["serve"], {
      env: {
        ...process.env,
        COTEACH_BIND: "127.0.0.1:0",
        COTEACH_DB: path.join(dir, "study.db"),
        COTEACH_BUNDLE: path.join(dir, "teaching.json"),
        COTEACH_STUDY: path.join(REPO, "study.toml"),
        COTEACH_ADMIN_TOKEN: "browser-test-admin-token-0123",
        RUST_LOG: "warn",
      },
      stdio: ["ignore", "pipe", "pipe"],
    });
    let stderr = "";
    child.stderr.on("data", (d) => { stderr += d; });
    const timer = setTimeout(() => reject(new Error("server did not start in 120 s:\n" + stderr)), 120000);
    child.on("exit", (code) => { clearTimeout(timer); reject(new Error(`server exited (${code}):\n${stderr}`)); });
    const lines = readline.createInterface({ input: child.stdout });
    lines.once("line", (line) => {
      clearTimeout(timer);
      const m = /^listening on (http:\/\/\S+)/.exec(line);
      if (!m) return reject(new Error("unexpected first line: " + line));
      child.removeAllListeners("exit");
      resolve({ child, base: m[1] });
    });
  });
}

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

/** Plays the game on the page with clicks until it ends; returns the number of moves. */
async function playGame(page, { prefer = [] } = {}) {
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
    await page.waitForFunction((b) => {
      const over = !document.getElementById("game-over").hidden;
      const ready = document.querySelector(".choice:not([disabled])");
      return over || (ready && document.getElementById("steps-left").textContent !== b);
    }, before, { timeout: 30000 }).catch(async (e) => { throw new Error(`${e.message}\n${await gameState(page)}`); });
    assert.ok(moves < 50, "the game does not end");
  }
  return moves;
}

async function watchDemonstrations(page, { screenshot = null } = {}) {
  if (screenshot) {
    // One picture in the middle of a step: both reaching at once.
    await page.selectOption('[data-role="speed"]', "0.5");
    await page.click('[data-role="play"]');
    await page.waitForTimeout(1600);
    await page.screenshot({ path: path.join(SHOTS, `${screenshot}-1280.png`) });
    await page.click('[data-role="play"]');
  }
  await page.selectOption('[data-role="speed"]', "4");
  const count = await page.locator(".dot").count();
  for (let j = 0; j < count; j++) {
    // With one demonstration there is nothing to choose between (the dots are hidden).
    if (count > 1) await page.click(`.dot[data-demo="${j}"]`);
    assert.equal(await page.textContent(".player-title"), `Demonstration ${j + 1} of ${count}`);
    await page.click('[data-role="play"]');
    await page.waitForSelector(`.dot[data-demo="${j}"].ok`, { state: "attached", timeout: 60000 });
  }
  await page.waitForSelector("#continue:not([disabled])", { timeout: 10000 });
  return count;
}

async function enrol(browser, base, pid, { screenshots = false, demographics = false } = {}) {
  const context = await browser.newContext({ viewport: { width: 1280, height: 900 } });
  const page = await context.newPage();
  const errors = [];
  page.on("pageerror", (e) => errors.push(String(e)));
  page.on("console", (m) => { if (m.type() === "error") errors.push(m.text()); });
  await page.goto(`${base}/?PROLIFIC_PID=${pid}&STUDY_ID=study1&SESSION_ID=sess${pid}`);
  assert.equal(await page.inputValue('input[name="prolific_pid"]'), pid);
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
  return { context, page, me, errors };
}

async function runParticipant(page, base, label, { screenshots, testRetry, testResume }) {
  const tag = (n) => `${label}-${n}`;
  // Instructions: five screens.
  for (let s = 1; s <= 5; s++) {
    await page.waitForURL(new RegExp(`/study/instructions/${s}$`));
    if (screenshots) await shot(page, `02-instructions-${s}`);
    await page.click("#next");
  }
  await page.waitForURL(/\/study\/practice$/);
  await page.waitForSelector(".choice:not([disabled])");
  if (screenshots) await shot(page, "03-practice-start");
  if (testRetry) {
    // The first move's request fails: Retry sends the same turn again.
    let failed = false;
    await page.route("**/api/v1/practice/game/turns", (route) => {
      if (!failed) { failed = true; return route.abort("failed"); }
      return route.continue();
    });
    await page.click('.choice[data-action="duck"]');
    await page.waitForSelector("#retry:not([hidden])");
    if (screenshots) await shot(page, "03-practice-retry");
    await page.click("#retry-button");
    await page.waitForSelector("#retry", { state: "hidden" });
    await page.unroute("**/api/v1/practice/game/turns");
    await page.waitForFunction(() => document.getElementById("steps-left").textContent.startsWith("2 "));
  } else {
    // The keyboard works too: W waits.
    await page.keyboard.press("w");
    await page.waitForFunction(() => document.getElementById("steps-left").textContent.startsWith("2 "));
  }
  await playGame(page);
  assert.match(await page.textContent("#robot-said"), /robot/i);
  if (screenshots) await shot(page, "03-practice-end");
  await page.click("#continue");

  const me = await (await page.request.get(`${base}/api/v1/me`)).json();
  for (const r of me.rounds) {
    const i = r.index;
    await page.waitForURL(new RegExp(`/study/rounds/${i}/teaching$`));
    // /study sends the participant back to the same step.
    await page.goto(`${base}/study`);
    await page.waitForURL(new RegExp(`/study/rounds/${i}/teaching$`));
    if (await page.locator("#player").count()) {
      assert.ok(await page.isDisabled("#continue"), "Continue waits for the demonstrations");
      await page.waitForSelector(".table-svg");
      if (screenshots && i === 0) await shot(page, tag("04-teaching-start"));
      const n = await watchDemonstrations(page, { screenshot: screenshots && i === 0 ? tag("04-teaching-playing") : null });
      assert.ok(n >= 1);
      if (screenshots) await shot(page, tag(`04-teaching-round${i}`));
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
    if (screenshots && i === 0) await shot(page, tag("05-game-start"));
    if (testResume && i === 1) {
      // One move, then a reload: the game continues where it was.
      await page.click('.choice[data-action="lego"]');
      await page.waitForFunction(() => document.getElementById("steps-left").textContent.startsWith("5 "), null, { timeout: 20000 })
        .catch(async (e) => { throw new Error(`${e.message}\n${await gameState(page)}`); });
      const score = await page.textContent("#score");
      await page.reload();
      await page.waitForSelector(".choice:not([disabled])");
      assert.ok((await page.textContent("#steps-left")).startsWith("5 "));
      assert.equal(await page.textContent("#score"), score);
    }
    await playGame(page, { prefer: i % 2 ? ["lego", "duck"] : ["duck", "lego"] });
    if (screenshots) await shot(page, tag(`05-game-end-round${i}`));
    await page.click("#continue");
    await page.waitForURL(new RegExp(`/study/rounds/${i}/strategy$`));
    const options = await page.locator('input[name="choice"]').count();
    assert.equal(options, 4);
    if (screenshots && i === 0) await shot(page, tag("06-strategy"));
    await page.check(`input[name="choice"] >> nth=${i % options}`);
    await page.click('button[type="submit"]');
  }

  // The questionnaire: half the answers, a reload keeps them, then the rest.
  await page.waitForURL(/\/study\/survey$/);
  const items = await page.locator(".likert").count();
  assert.ok(items >= 7);
  if (screenshots) await shot(page, "07-survey-empty");
  const groups = await page.$$eval(".likert", (ls) => ls.map((l) => l.querySelector("input").name));
  const half = Math.floor(items / 2);
  for (let q = 0; q < half; q++) await page.click(`#item-${groups[q]} .likert-point:nth-child(${1 + (q % 7)})`);
  await page.reload();
  for (let q = 0; q < half; q++) {
    assert.equal(await page.$eval(`input[name="${groups[q]}"]:checked`, (e) => e.value), String(1 + (q % 7)), "kept after reload");
  }
  // Submitting with answers missing is refused in the page.
  await page.click("#survey-submit");
  assert.equal(await page.locator(".likert.missing").count(), items - half);
  if (screenshots) await shot(page, "07-survey-missing");
  for (let q = half; q < items; q++) await page.click(`#item-${groups[q]} .likert-point:nth-child(${1 + (q % 7)})`);
  await Promise.all([page.waitForURL(/\/study\/complete$/), page.click("#survey-submit")]);
  const code = (await page.textContent("#completion-code")).trim();
  assert.match(code, /^[A-Z2-9]{8}$/);
  await page.click("#copy-code");
  await page.waitForFunction(() => document.getElementById("copy-status").textContent.length > 0);
  if (screenshots) await shot(page, "08-complete");
  // Coming back shows the same code.
  await page.goto(`${base}/study`);
  await page.waitForURL(/\/study\/complete$/);
  assert.equal((await page.textContent("#completion-code")).trim(), code);
  return { code, items };
}

test("participants go from consent to completion in the browser", { timeout: 290000 }, async () => {
  const t0 = Date.now();
  fs.mkdirSync(SHOTS, { recursive: true });
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), "coteach-browser-"));
  const { child, base } = await startServer(dir);
  const browser = await chromium.launch({
    executablePath: CHROMIUM,
    args: ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update", "--no-first-run"],
  });
  try {
    // The declined page.
    {
      const ctx = await browser.newContext();
      const page = await ctx.newPage();
      await page.goto(base + "/");
      await page.click("#decline-link");
      await page.waitForURL(/\/declined$/);
      assert.match(await page.textContent("h1"), /No problem/);
      await shot(page, "00-declined");
      await ctx.close();
    }
    // Arrivals get the four conditions in turn; keep one demonstration and one explicit.
    let demo = null, explicit = null, first = null;
    const spare = [];
    for (let k = 0; k < 4 && !(demo && explicit); k++) {
      const e = await enrol(browser, base, `PID${k}TEST`, { screenshots: k === 0, demographics: k === 0 });
      if (k === 0) first = e;
      if (e.me.condition === "explicit" && !explicit) explicit = e;
      else if (e.me.condition !== "explicit" && !demo) demo = e;
      else spare.push(e);
    }
    assert.ok(demo && explicit, "a demonstration and an explicit participant");
    const a = await runParticipant(demo.page, base, "demo", { screenshots: true, testRetry: false, testResume: true });
    const b = await runParticipant(explicit.page, base, "explicit", { screenshots: true, testRetry: true, testResume: false });
    assert.deepEqual(demo.errors, []);
    // The one failed request is the aborted move of the retry test.
    assert.deepEqual(explicit.errors.filter((m) => !/ERR_FAILED/.test(m)), []);

    // Without JavaScript: the forms work; the game says that it needs JavaScript.
    {
      const ctx = await browser.newContext({ javaScriptEnabled: false });
      const page = await ctx.newPage();
      await page.goto(base + "/");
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
    for (const [who, e, done] of [["demo", demo, a], ["explicit", explicit, b]]) {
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
      const views = sql(db, "SELECT COUNT(*) FROM demonstration_views WHERE participant_id = ?", [id])[0][0];
      if (who === "explicit") assert.equal(views, 4, "one score-sheet view per round");
      else assert.ok(views >= 4, "demonstrations watched");
    }
    // The first arrival gave the optional demographics; they are stored with the participant.
    const [[demoJson]] = sql(db, "SELECT demographics FROM participants WHERE code = ?", [first.me.participant_id]);
    assert.deepEqual(JSON.parse(demoJson), { age: 34, gender: "Woman" });
    const pids = sql(db, "SELECT COUNT(*) FROM platform_ids WHERE prolific_pid LIKE 'PID%TEST'")[0][0];
    assert.ok(pids >= 2, "platform ids stored");
    console.log(`browser test: ${((Date.now() - t0) / 1000).toFixed(1)} s; screenshots in ${SHOTS}`);
  } finally {
    await browser.close().catch(() => {});
    child.kill("SIGTERM");
  }
});
