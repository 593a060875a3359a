// The web client draws a lost person's region: open the page (a viewer's token), wait until an
// /xrdt/overlays message with a `lost/<id>/region` path has been drawn, hold the picture and
// take a screenshot. Usage: node lost_region.mjs URL OUTDIR
import { drive } from "./browser.mjs";

const [url, out] = process.argv.slice(2);

await drive(async (page, result) => {
  await page.goto(url);
  await page.waitForFunction(
    () => (window.xrdt.overlayIds || []).some((id) => id.startsWith("lost/") && id.endsWith("/region")),
    null,
    { timeout: 60000 },
  );
  await page.evaluate(() => (window.xrdt.freeze = true));
  await page.waitForTimeout(500); // a few frames of the frozen picture
  result.overlayIds = await page.evaluate(() => window.xrdt.overlayIds);
  // roslibjs's own introspection, through the hub's rosapi services
  result.topics = await page.evaluate(
    () => new Promise((ok) => window.xrdtRos.getTopics(ok, (e) => ok({ error: String(e) }))),
  );
  await page.screenshot({ path: `${out}/lost.png` });
});
