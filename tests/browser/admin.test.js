// The experimenter's dashboard in a real browser: the Pareto and result tables fit their
// figures on a 1440 px monitor and on laptops, nothing sticks out sideways, and the live
// monitor lists a participant who is in the study. Screenshots go to target/screenshots/.
//
// Run: cargo build --release && node --test tests/browser/   (tests/run.sh does both)

"use strict";
const { test } = require("node:test");
const assert = require("node:assert/strict");
const fs = require("node:fs");
const os = require("node:os");
const path = require("node:path");
const { chromium } = require("playwright-core");
const { REPO, ADMIN_TOKEN, startServer } = require("./server.js");

const SHOTS = path.join(REPO, "target", "screenshots");
const CHROMIUM = process.env.CHROMIUM || "/usr/bin/chromium";

test("the dashboard's tables fit their figures and the live monitor shows who is in", { timeout: 180000 }, async () => {
  fs.mkdirSync(SHOTS, { recursive: true });
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), "coteach-admin-"));
  const { child, base } = await startServer(dir);
  const browser = await chromium.launch({
    executablePath: CHROMIUM,
    args: ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update", "--no-first-run"],
  });
  try {
    // A participant in the study, so the monitor has someone to show.
    const enrolled = await (await fetch(`${base}/api/v1/participants`, {
      method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify({ consent: true }),
    })).json();
    assert.ok(enrolled.participant_id, JSON.stringify(enrolled));

    const page = await browser.newPage({ viewport: { width: 1440, height: 900 } });
    await page.goto(`${base}/admin`);
    await page.fill("#token", ADMIN_TOKEN);
    await Promise.all([page.waitForURL(/\/admin$/), page.click("button[type=submit]")]);

    const live = page.locator("#live");
    await live.waitFor();
    assert.match(await live.textContent(), new RegExp(enrolled.participant_id));
    // Just enrolled: at the instructions, a stage of their own (issue 30).
    assert.match(await live.textContent(), /instructions/);

    // Someone enrols after the page loaded: the script shows them within its 20 s, in place
    // (the page is not loaded again), and the status line says what changed.
    assert.equal(await page.locator("meta[http-equiv]").count(), 0, "no meta refresh");
    await page.evaluate(() => { window.notReloaded = true; });
    const later = await (await fetch(`${base}/api/v1/participants`, {
      method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify({ consent: true }),
    })).json();
    await page.waitForFunction((code) => document.getElementById("live").textContent.includes(code), later.participant_id, { timeout: 30000 });
    assert.equal(await page.evaluate(() => window.notReloaded), true, "refreshed in place");
    assert.match(await page.locator("#figures-status").textContent(), /Live monitor: 2 active, 0 idle/);
    assert.match(await page.locator("#figures-note").textContent(), /last at/);

    // Monitor, laptops and a small laptop.
    for (const [width, height] of [[1440, 900], [1366, 768], [1280, 800], [1024, 768]]) {
      await page.setViewportSize({ width, height });
      await page.waitForTimeout(80);
      const report = await page.evaluate(() => {
        const out = { pageWidth: document.documentElement.scrollWidth, figures: [] };
        for (const fig of document.querySelectorAll(".figures > figure")) {
          const table = fig.querySelector("table");
          const svg = fig.querySelector("svg");
          const f = fig.getBoundingClientRect();
          out.figures.push({
            label: fig.getAttribute("aria-label") || (fig.querySelector("svg title, svg text") || {}).textContent || "",
            figure: Math.round(f.width),
            table: table ? Math.round(table.getBoundingClientRect().width) : 0,
            tableRight: table ? table.getBoundingClientRect().right - f.right : 0,
            svgRight: svg ? svg.getBoundingClientRect().right - f.right : 0,
          });
        }
        return out;
      });
      assert.ok(report.pageWidth <= width, `at ${width} px the page is ${report.pageWidth} px wide`);
      assert.ok(report.figures.length >= 8, `figures: ${report.figures.length}`);
      for (const f of report.figures) {
        assert.ok(f.table <= f.figure + 0.5 && f.tableRight <= 0.5, `at ${width} px the table of "${f.label}" is ${f.table} px in a ${f.figure} px figure`);
        assert.ok(f.svgRight <= 0.5, `at ${width} px the figure "${f.label}" sticks out by ${f.svgRight} px`);
      }
      await page.screenshot({ path: path.join(SHOTS, `admin-dashboard-${width}.png`), fullPage: true });
    }
  } finally {
    await browser.close();
    child.kill("SIGTERM");
  }
});
