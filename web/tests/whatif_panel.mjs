// Drives the web client's what-if panel in real headless Chromium (playwright-core): the button
// asks the hub's /xrdt/whatif service, the ranked strategies fill the table, a click on one
// chooses it (/xrdt/strategy), the decision and its reasons appear in the panel and in place
// (the overlays); then, in an emulated immersive-ar session (IWER, Quest 3), the controller's
// grip chooses the next strategy of the list. Run by tests/twin/test_web_browser.py:
//   node web/tests/whatif_panel.mjs URL OUTDIR CHOICE
// Prints one JSON line of what the page saw; the screenshot goes to OUTDIR/whatif.png.
import { drive } from "./browser.mjs";

const [url, out, choice] = process.argv.slice(2);
await drive(async (page, result) => {
  await page.goto(url);
  await page.waitForFunction(() => window.xrdt && window.xrdt.plan && window.xrdt.overlayIds
    && window.xrdt.overlayIds.some((i) => i.endsWith("/2sigma")), null, { timeout: 30000 });
  await page.click("#ask-whatif");
  await page.waitForFunction(() => document.querySelectorAll("#strategies tr.strategy").length > 0, null, { timeout: 90000 });
  result.rows = await page.evaluate(() => [...document.querySelectorAll("#strategies tr.strategy")]
    .map((tr) => [...tr.children].map((td) => td.textContent)));
  result.info = await page.evaluate(() => document.getElementById("whatif-info").textContent);
  await page.click(`#strategies tr[data-name="${choice}"]`);
  await page.waitForFunction((c) => window.xrdt.decision && window.xrdt.decision.strategy === c, choice, { timeout: 10000 });
  result.decision = await page.evaluate(() => document.getElementById("decision").textContent);
  result.chosenRow = await page.evaluate(() => document.querySelector("#strategies tr.chosen")?.dataset.name);
  await page.waitForFunction(() => window.xrdt.overlayIds.includes("decision/crossing"), null, { timeout: 10000 });
  result.overlayIds = await page.evaluate(() => window.xrdt.overlayIds);
  await page.waitForTimeout(300);
  // The crossing label, projected into the picture, to find it there.
  const label = await page.evaluate(() => {
    const c = window.xrdt.decision.reasons.crossing;
    return window.xrdtProject([[c.x, c.y, 1.8]])[0];
  });
  await page.evaluate(() => { window.xrdt.freeze = true; });
  await page.waitForTimeout(200);
  await page.screenshot({ path: `${out}/whatif.png` });
  await page.evaluate(() => { window.xrdt.freeze = false; });
  result.labelPx = label;
  // In the headset: the grip chooses the next-ranked strategy.
  await page.waitForFunction(() => !document.getElementById("enter-ar").disabled, null, { timeout: 10000 });
  await page.click("#enter-ar");
  await page.waitForFunction(() => window.xrdt.sessionStarted && window.xrdt.xrFrames > 5, null, { timeout: 20000 });
  const before = await page.evaluate(() => window.xrdt.strategiesChosen || 0);
  await page.evaluate(() => window.xrdtDevice.controllers.right.updateButtonValue("squeeze", 1));
  await page.waitForTimeout(300);
  await page.evaluate(() => window.xrdtDevice.controllers.right.updateButtonValue("squeeze", 0));
  await page.waitForFunction((n) => (window.xrdt.strategiesChosen || 0) > n, before, { timeout: 5000 });
  await page.waitForFunction((c) => window.xrdt.decision && window.xrdt.decision.strategy !== c, choice, { timeout: 10000 });
  result.squeezed = await page.evaluate(() => window.xrdt.decision.strategy);
  result.ranked = await page.evaluate(() => window.xrdt.whatif.strategies.map((s) => s.name));
  result.errors = await page.evaluate(() => window.xrdt.errors);
});
