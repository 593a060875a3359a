// Drives the web client in real headless Chromium (Debian's package) with playwright-core, IWER
// (Meta's WebXR emulation runtime, Quest 3 profile) installed by the page's ?emulate=quest3.
// Run by tests/twin/test_web_browser.py, which starts the hub and reads what reached it:
//   node web/tests/ar_session.mjs URL OUTDIR GOAL_X GOAL_Y
// Prints one JSON line of what the page saw; screenshots go to OUTDIR.
import { drive } from "./browser.mjs";

const [url, out, gx, gy] = process.argv.slice(2);
const goal = [Number(gx), Number(gy)];
await drive(async (page, result) => {
  await page.goto(url);
  // The desktop view: the twin with the operator's plan.
  await page.waitForFunction(() => window.xrdt && window.xrdt.overlays > 3 && window.xrdt.plan, null, { timeout: 30000 });
  await page.waitForTimeout(500);
  // The overlays are held still while the picture is taken, so that the plan projected into it
  // is the plan drawn in it.
  const shoot = async (name) => {
    await page.evaluate(() => { window.xrdt.freeze = true; });
    await page.waitForTimeout(200);
    const plan = await page.evaluate(() => window.xrdt.plan);
    await page.screenshot({ path: `${out}/${name}.png` });
    const px = await page.evaluate((p) => window.xrdtProject(p.map(([x, y]) => [x, y, 0.06])), plan);
    await page.evaluate(() => { window.xrdt.freeze = false; });
    return { plan, px };
  };
  await page.waitForFunction(() => window.xrdt.overlayIds && window.xrdt.overlayIds.some((i) => i.endsWith("/2sigma")), null, { timeout: 20000 });
  result.desktopPeople = await page.evaluate(() => window.xrdt.overlayIds.filter((i) => i.endsWith("/2sigma")).length);
  const desk = await shoot("desktop");
  result.desktopPlan = desk.plan;
  result.desktopPlanPx = desk.px;
  // immersive-ar after a real click (user activation).
  await page.waitForFunction(() => !document.getElementById("enter-ar").disabled, null, { timeout: 10000 });
  // The wearer stands at map (8, 1.2), out of the robot's way (local-floor (x, 1.6, -y)).
  await page.evaluate(() => window.xrdtDevice.position.set(8.0, 1.6, -1.2));
  await page.click("#enter-ar");
  await page.waitForFunction(() => window.xrdt.sessionStarted && window.xrdt.xrFrames > 10, null, { timeout: 20000 });
  const t0 = Date.now();
  const p0 = await page.evaluate(() => window.xrdt.posesSent);
  await page.waitForTimeout(3000);
  const p1 = await page.evaluate(() => window.xrdt.posesSent);
  result.pageRateHz = (p1 - p0) / ((Date.now() - t0) / 1000);
  result.arPoseWindow = [t0 / 1000, Date.now() / 1000];
  result.head = await page.evaluate(() => window.xrdt.lastHead);
  // A goal with the controller ray on the floor: without a calibration, map (x, y) is the
  // local-floor point (x, 0, -y). The controller 1 m above and 1 m behind it, pointing at it.
  const overlaysBefore = await page.evaluate(() => window.xrdt.overlays);
  await page.evaluate(([x, z]) => {
    const c = window.xrdtDevice.controllers.right;
    c.position.set(x, 1.0, z + 1.0);
    const a = -Math.PI / 4; // about x: -z turns down 45°
    c.quaternion.set(Math.sin(a / 2), 0, 0, Math.cos(a / 2));
  }, [goal[0], -goal[1]]);
  await page.waitForTimeout(300);
  await page.evaluate(() => window.xrdtDevice.controllers.right.updateButtonValue("trigger", 1));
  await page.waitForTimeout(300);
  await page.evaluate(() => window.xrdtDevice.controllers.right.updateButtonValue("trigger", 0));
  await page.waitForFunction(() => window.xrdt.goalsSent > 0, null, { timeout: 5000 });
  result.goalSent = await page.evaluate(() => window.xrdt.lastGoal);
  result.goalSentAt = Date.now() / 1000;
  // The plan turns to it: wait for overlays whose plan ends nearer the new goal.
  await page.waitForFunction(([x, y]) => {
    const p = window.xrdt.plan;
    if (!p) return false;
    const e = p[p.length - 1];
    return Math.hypot(e[0] - x, e[1] - y) < Math.hypot(p[0][0] - x, p[0][1] - y) - 0.5 && Math.abs(e[1] - y) < 1.5;
  }, goal, { timeout: 20000 });
  result.overlaysBetween = (await page.evaluate(() => window.xrdt.overlays)) - overlaysBefore;
  result.arPlan = await page.evaluate(() => window.xrdt.plan);
  result.planTurnedAt = Date.now() / 1000;
  // The wearer stands in the corridor behind the new goal, looking along it (map +x) and down
  // at the robot coming back, and the session's picture is taken.
  await page.evaluate(() => {
    const d = window.xrdtDevice;
    d.position.set(-2.0, 2.0, 0.6); // map (-2.0, -0.6), head 2.0 m up
    const yaw = -Math.PI / 2, a = -0.45; // face map +x, pitch down
    const cy = Math.cos(yaw / 2), sy = Math.sin(yaw / 2), cp = Math.cos(a / 2), sp = Math.sin(a / 2);
    d.quaternion.set(cy * sp, sy * cp, -sy * sp, cy * cp); // yaw about y, then pitch about x
  });
  await page.waitForTimeout(800);
  const arShot = await shoot("ar");
  result.arShotPlan = arShot.plan;
  result.arPlanPx = arShot.px;
  // Calibration: map points (from ?cal=) marked at two floor points.
  // IWER draws the session over the page, so the button is pressed through the DOM.
  await page.evaluate(() => document.getElementById("calibrate").click());
  for (const [x, z] of [[0, 0], [2, 0]]) {
    await page.evaluate(([x, z]) => {
      const c = window.xrdtDevice.controllers.right;
      c.position.set(x, 1.0, z + 1.0);
      const a = -Math.PI / 4;
      c.quaternion.set(Math.sin(a / 2), 0, 0, Math.cos(a / 2));
    }, [x, z]);
    await page.waitForTimeout(200);
    await page.evaluate(() => window.xrdtDevice.controllers.right.updateButtonValue("trigger", 1));
    await page.waitForTimeout(200);
    await page.evaluate(() => window.xrdtDevice.controllers.right.updateButtonValue("trigger", 0));
    await page.waitForTimeout(300);
  }
  result.calibration = await page.evaluate(() => window.xrdt.calibration || null);
  // The head straight above floor point (0, 0, 0): after calibration, above the first map point.
  await page.evaluate(() => window.xrdtDevice.position.set(0, 1.6, 0));
  await page.waitForTimeout(600);
  result.headCalibrated = await page.evaluate(() => window.xrdt.lastHead);
  result.calibratedAt = Date.now() / 1000;
  result.stored = await page.evaluate(() => Object.keys(localStorage));
  result.messages = await page.evaluate(() => window.xrdt.messages);
  result.errors = await page.evaluate(() => window.xrdt.errors);
});
