// The page's screenshot (assets/readme/web.jpg, this PNG shrunk to 1050 px as a JPEG): the page built and served by
// `cargo xtask web` (on 127.0.0.1:8000), the Aloe pair run in headless Chromium, the window
// captured once the result is drawn. Needs puppeteer-core from npm (not a dependency of the
// project; ES modules resolve it from the script's folder): `npm install --prefix /tmp/shot
// puppeteer-core && cp scripts/web_screenshot.mjs /tmp/shot/ && node /tmp/shot/web_screenshot.mjs OUT.png`.
import puppeteer from 'puppeteer-core';

const out = process.argv[2] || 'web.png';
const browser = await puppeteer.launch({
  executablePath: process.env.GASTEREO_CHROMIUM || '/usr/bin/chromium',
  // The flags of xtask/src/browser.rs (WEBGPU_FLAGS).
  args: ['--headless=new', '--no-sandbox', '--enable-unsafe-webgpu', '--enable-features=Vulkan'],
  defaultViewport: { width: 1400, height: 780 },
  // The page's script holds the main thread for seconds at a time on SwiftShader.
  protocolTimeout: 1800000,
});
const page = await browser.newPage();
await page.goto('http://127.0.0.1:8000/', { waitUntil: 'load' });
await page.waitForFunction(() => document.getElementById('status').textContent.startsWith('ready'), { timeout: 120000 });
await page.click('#aloe');
await page.waitForFunction(() => ['done', 'failed'].some((s) => document.getElementById('status').textContent.startsWith(s)),
  { timeout: 1800000, polling: 2000 });
await page.screenshot({ path: out });
await browser.close();
