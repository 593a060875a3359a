// What the browser drivers share: Debian's chromium launched headless by playwright-core with
// swiftshader (three.js renders on the CPU), and a page that records its console and errors.
import { chromium } from "playwright-core";

export async function launch() {
  return chromium.launch({
    executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
    headless: true,
    args: [
      "--use-gl=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox", "--no-first-run",
      "--disable-background-networking", "--disable-component-update", "--disable-sync",
      "--disable-quic",
    ],
  });
}

// 1024x576: swiftshader renders every frame on the CPU, which the CI machine shares with tests.
export async function openPage(browser, result) {
  const page = await browser.newPage({ viewport: { width: 1024, height: 576 } });
  page.on("console", (m) => result.console.push(`${m.type()}: ${m.text()}`.slice(0, 300)));
  page.on("pageerror", (e) => result.pageErrors.push(String(e).slice(0, 300)));
  return page;
}

// Launch, open the page, run `steps(page, result)`, and print `result` as one JSON line whatever
// happens (a failure as result.failure); the browser is closed in every case.
export async function drive(steps) {
  const browser = await launch();
  const result = { console: [], pageErrors: [] };
  try {
    const page = await openPage(browser, result);
    await steps(page, result);
  } catch (e) {
    result.failure = String(e).slice(0, 2000);
  } finally {
    await browser.close();
  }
  console.log(JSON.stringify(result));
}
