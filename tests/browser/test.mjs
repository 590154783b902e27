// Browser test: starts cpdmd, opens the page in Debian's chromium (never a downloaded browser),
// picks a preset, submits it, waits for the job page to show an inline SVG plot and takes
// screenshots into tests/browser/out/.
import { spawn } from "node:child_process";
import fs from "node:fs";
import os from "node:os";
import path from "node:path";
import readline from "node:readline";
import { fileURLToPath } from "node:url";
import { chromium } from "playwright-core";

const here = path.dirname(fileURLToPath(import.meta.url));
const root = path.resolve(here, "..", "..");
const bin = process.env.CPDMD_BIN || path.join(root, "target", "debug", "cpdmd");
const chromiumPath = process.env.CHROMIUM || "/usr/bin/chromium";
const outDir = path.join(here, "out");
const TIMEOUT = 120_000;

function startServer(dataDir) {
  const env = { ...process.env, RUST_LOG: "warn" };
  for (const k of Object.keys(env)) if (k.startsWith("CPDMD_")) delete env[k];
  const child = spawn(bin, ["serve", "--addr", "127.0.0.1:0", "--data", dataDir, "--workers", "2"], {
    env, stdio: ["ignore", "pipe", "inherit"],
  });
  return new Promise((resolve, reject) => {
    const rl = readline.createInterface({ input: child.stdout });
    const timer = setTimeout(() => reject(new Error("server did not start")), 30_000);
    child.on("exit", (code) => reject(new Error(`server exited with ${code}`)));
    rl.once("line", (line) => {
      clearTimeout(timer);
      const m = line.match(/^cpdmd listening on (http:\/\/\S+)$/);
      if (!m) reject(new Error(`unexpected server output: ${line}`));
      else resolve({ child, base: m[1] });
    });
  });
}

async function main() {
  if (!fs.existsSync(bin)) throw new Error(`${bin} not found: build with cargo build first`);
  fs.mkdirSync(outDir, { recursive: true });
  const tmp = fs.mkdtempSync(path.join(os.tmpdir(), "cpdmd-browser-"));
  const { child, base } = await startServer(path.join(tmp, "data"));
  let context;
  try {
    context = await chromium.launchPersistentContext(path.join(tmp, "profile"), {
      executablePath: chromiumPath,
      headless: true,
      viewport: { width: 1280, height: 900 },
      args: ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"],
    });
    const page = context.pages()[0] || (await context.newPage());
    const consoleErrors = [];
    // The deliberate 422 below logs "Failed to load resource"; anything else is a bug.
    page.on("console", (m) => {
      if (m.type() === "error" && !m.text().startsWith("Failed to load resource")) consoleErrors.push(m.text());
    });
    page.on("pageerror", (e) => consoleErrors.push(String(e)));

    await page.goto(base + "/");
    await page.waitForFunction(() => document.querySelectorAll("#preset option").length > 1, null, { timeout: 30_000 });

    // A wrong spec shows the problem returned by the API.
    await page.fill("#spec", '{"kind": "no.such.kind"}');
    await page.click("#submit");
    await page.waitForSelector("#submit-error:not([hidden])", { timeout: 10_000 });
    const errText = await page.textContent("#submit-error");
    if (!/kind/.test(errText)) throw new Error(`unexpected error text: ${errText}`);

    // Pick a preset that draws a plot quickly: a fusion.curve one when there is one.
    const presets = await (await fetch(base + "/api/presets")).json();
    const preset = presets.find((p) => p.name === "spheres-S1")
      || presets.find((p) => p.kind === "fusion.curve") || presets[0];
    console.log(`preset: ${preset.name} (${preset.kind})`);
    await page.selectOption("#preset", preset.name);
    const specText = await page.inputValue("#spec");
    if (JSON.parse(specText).kind !== preset.kind) throw new Error("preset spec not loaded");
    await page.screenshot({ path: path.join(outDir, "home.png") });
    await page.click("#submit");

    await page.waitForURL(/#\/jobs\/[0-9a-f-]+$/, { timeout: 10_000 });
    await page.waitForFunction(
      () => [...document.querySelectorAll("#plots img.plot")].some((img) => img.complete && img.naturalWidth > 0),
      null, { timeout: TIMEOUT },
    );
    await page.waitForFunction(() => document.querySelector("#job-status")?.textContent === "succeeded", null, { timeout: TIMEOUT });
    await page.waitForSelector("#summary-table tbody tr", { timeout: 10_000 });
    const artifacts = await page.$$eval("#artifacts a", (as) => as.map((a) => a.textContent));
    console.log(`artifacts: ${artifacts.join(", ")}`);
    const shot = path.join(outDir, "job.png");
    await page.screenshot({ path: shot, fullPage: true });
    console.log(`screenshot: ${shot}`);

    // Back to the list: the job is there, succeeded.
    await page.click("text=← all jobs");
    await page.waitForFunction(() => document.querySelector("#jobs-table tbody tr .status")?.textContent === "succeeded", null, { timeout: 10_000 });
    await page.screenshot({ path: path.join(outDir, "list.png") });
    if (consoleErrors.length) throw new Error(`console errors: ${consoleErrors.join("\n")}`);
    console.log("browser test passed");
  } finally {
    if (context) await context.close().catch(() => {});
    child.kill("SIGKILL");
    fs.rmSync(tmp, { recursive: true, force: true });
  }
}

main().catch((e) => {
  console.error("browser test FAILED:", e);
  process.exit(1);
});
