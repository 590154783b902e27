// cpdmd web page: job list with live progress, submit form, job page. No build step.
"use strict";

const $ = (sel) => document.querySelector(sel);
const PAGE = 20;
const state = { presets: [], offset: 0, polling: false, jobId: null };

function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "class") e.className = v;
    else if (k === "text") e.textContent = v;
    else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c);
  return e;
}

function token() { return localStorage.getItem("cpdmd-token") || ""; }

async function api(method, url, body) {
  const headers = {};
  if (body !== undefined) headers["Content-Type"] = "application/json";
  if (method !== "GET" && token()) headers["Authorization"] = "Bearer " + token();
  const res = await fetch(url, { method, headers, body });
  const text = await res.text();
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch (_) { data = { detail: text }; }
  if (!res.ok) {
    const err = new Error((data && (data.detail || data.title)) || res.statusText);
    err.problem = data || {};
    err.status = res.status;
    throw err;
  }
  return data;
}

function describeProblem(err) {
  const p = err.problem || {};
  let s = `${err.status || ""} ${p.title || "Error"}: ${p.detail || err.message}`;
  if (p.field) s += `\nfield: ${p.field}`;
  return s.trim();
}

function fmtSeconds(s) {
  if (s === null || s === undefined || !isFinite(s)) return "";
  if (s < 60) return `${s.toFixed(1)} s`;
  if (s < 3600) return `${Math.floor(s / 60)} min ${Math.round(s % 60)} s`;
  return `${(s / 3600).toFixed(1)} h`;
}

// A job's throughput ({value, unit}, e.g. md.run's ns/day) to three significant digits.
function fmtRate(r) {
  if (!r || !isFinite(r.value)) return "";
  const digits = r.value > 0 ? Math.min(6, Math.max(0, 2 - Math.floor(Math.log10(r.value)))) : 2;
  return `${r.value.toFixed(digits)} ${r.unit}`;
}

function fmtTime(t) { return t ? new Date(t).toLocaleString() : ""; }

function fmtValue(v) {
  if (typeof v === "number") {
    if (Number.isInteger(v)) return String(v);
    const a = Math.abs(v);
    return (a !== 0 && (a < 1e-3 || a >= 1e5)) ? v.toExponential(4) : v.toPrecision(6).replace(/\.?0+$/, "");
  }
  return String(v);
}

// JSON with arrays of numbers kept on one line each (specs can hold long series).
function prettyJson(value) {
  return JSON.stringify(value, null, 2).replace(/\[\s*((?:-?[\d.eE+-]+,\s*)*-?[\d.eE+-]+)\s*\]/g,
    (_, inner) => "[" + inner.split(/,\s*/).join(", ") + "]");
}

function statusBadge(status) { return el("span", { class: "status " + status, text: status }); }

// ---- home view -------------------------------------------------------------------------------

async function loadPresets() {
  try {
    state.presets = await api("GET", "/api/presets");
  } catch (err) {
    showSubmitError(describeProblem(err));
    return;
  }
  const select = $("#preset");
  for (const p of state.presets) {
    select.append(el("option", { value: p.name, text: `${p.name} (${p.kind})` }));
  }
}

function onPresetChange() {
  const p = state.presets.find((x) => x.name === $("#preset").value);
  $("#preset-description").textContent = p ? p.description : "";
  if (p) $("#spec").value = prettyJson(p.spec);
}

function showSubmitError(msg) {
  const box = $("#submit-error");
  box.textContent = msg;
  box.hidden = !msg;
}

async function onSubmit(ev) {
  ev.preventDefault();
  showSubmitError("");
  const text = $("#spec").value;
  try { JSON.parse(text); } catch (e) { showSubmitError("The spec is not valid JSON: " + e.message); return; }
  $("#submit").disabled = true;
  try {
    const job = await api("POST", "/api/jobs", text);
    location.hash = "#/jobs/" + job.id;
  } catch (err) {
    showSubmitError(describeProblem(err));
  } finally {
    $("#submit").disabled = false;
  }
}

async function refreshJobs() {
  const status = $("#status-filter").value;
  let url = `/api/jobs?limit=${PAGE}&offset=${state.offset}`;
  if (status) url += `&status=${encodeURIComponent(status)}`;
  const page = await api("GET", url);
  const body = $("#jobs-table tbody");
  const rows = page.items.map((j) => {
    const bar = el("progress", { max: "1", value: String(j.progress) });
    return el("tr", { "data-id": j.id },
      el("td", {}, el("a", { href: "#/jobs/" + j.id, text: j.id.slice(0, 8) })),
      el("td", { text: j.kind }),
      el("td", {}, statusBadge(j.status)),
      el("td", {}, bar),
      el("td", { class: "num", text: j.status === "running" ? [fmtSeconds(j.eta_s), fmtRate(j.rate)].filter(Boolean).join(" · ") : "" }),
      el("td", { text: fmtTime(j.created_at) }),
      el("td", { class: "num", text: fmtSeconds(j.elapsed_s) }));
  });
  body.replaceChildren(...rows);
  $("#jobs-empty").hidden = page.total > 0;
  const last = Math.min(page.offset + page.items.length, page.total);
  $("#page-info").textContent = page.total ? `${page.offset + 1}–${last} of ${page.total}` : "";
  $("#prev-page").disabled = page.offset === 0;
  $("#next-page").disabled = page.next_offset === null;
}

// ---- job view --------------------------------------------------------------------------------

function scalarRows(obj, prefix = "", out = []) {
  for (const [k, v] of Object.entries(obj || {})) {
    const key = prefix ? `${prefix}.${k}` : k;
    if (v === null || ["number", "string", "boolean"].includes(typeof v)) out.push([key, v]);
    else if (!Array.isArray(v) && typeof v === "object" && prefix.split(".").length < 3) scalarRows(v, key, out);
  }
  return out;
}

function kvRows(pairs) {
  return pairs.map(([k, v]) => el("tr", {}, el("th", { text: k }), el("td", { class: "num", text: fmtValue(v) })));
}

let shownArtifacts = "";

async function refreshJob() {
  const id = state.jobId;
  let job;
  try {
    job = await api("GET", "/api/jobs/" + encodeURIComponent(id));
  } catch (err) {
    $("#job-error").textContent = describeProblem(err);
    $("#job-error").hidden = false;
    return;
  }
  if (id !== state.jobId) return;
  $("#job-error").hidden = !job.error;
  $("#job-error").textContent = job.error || "";
  $("#job-title").textContent = `${job.kind} — ${job.id.slice(0, 8)}`;
  $("#job-status").replaceWith(Object.assign(statusBadge(job.status), { id: "job-status" }));
  $("#job-progress").value = job.progress;
  const eta = job.status === "running" && job.eta_s !== null ? `, ${fmtSeconds(job.eta_s)} left` : "";
  const rate = job.rate ? `, ${fmtRate(job.rate)}` : "";
  $("#job-progress-text").textContent = `${(job.progress * 100).toFixed(0)} %${eta}${rate}`;
  const times = [["id", job.id], ["created", fmtTime(job.created_at)], ["started", fmtTime(job.started_at)],
    ["finished", fmtTime(job.finished_at)], ["elapsed", fmtSeconds(job.elapsed_s)]].filter(([, v]) => v);
  $("#job-times tbody").replaceChildren(...kvRows(times));
  const finished = ["succeeded", "failed", "cancelled"].includes(job.status);
  $("#cancel-job").hidden = finished;
  $("#delete-job").hidden = !finished;
  const specText = prettyJson(job.spec);
  if ($("#job-spec").textContent !== specText) $("#job-spec").textContent = specText;

  const summary = scalarRows(job.summary);
  $("#summary-panel").hidden = summary.length === 0;
  $("#summary-table tbody").replaceChildren(...kvRows(summary));

  const list = await api("GET", `/api/jobs/${encodeURIComponent(id)}/artifacts`);
  const key = list.items.map((a) => `${a.name}:${a.bytes}`).join("|") + job.status;
  if (key !== shownArtifacts) {
    shownArtifacts = key;
    const svgs = list.items.filter((a) => a.content_type.startsWith("image/"));
    $("#plots").replaceChildren(...svgs.map((a) => el("figure", {},
      el("img", { class: "plot", src: `${a.url}?v=${a.bytes}`, alt: a.name }),
      el("figcaption", { text: a.name }))));
    $("#plots-panel").hidden = svgs.length === 0;
    $("#artifacts").replaceChildren(...list.items.map((a) => el("li", {},
      el("a", { href: a.url, text: a.name, download: a.name }),
      el("span", { class: "muted", text: ` ${a.content_type}, ${a.bytes} bytes` }))));
    $("#artifacts-panel").hidden = list.items.length === 0;
  }
}

async function onCancel() {
  try { await api("POST", `/api/jobs/${encodeURIComponent(state.jobId)}/cancel`); }
  catch (err) { $("#job-error").textContent = describeProblem(err); $("#job-error").hidden = false; }
  refreshJob();
}

async function onDelete() {
  if (!confirm("Delete this job and its artifacts?")) return;
  try {
    await api("DELETE", "/api/jobs/" + encodeURIComponent(state.jobId));
    location.hash = "#/";
  } catch (err) { $("#job-error").textContent = describeProblem(err); $("#job-error").hidden = false; }
}

// ---- routing and polling -----------------------------------------------------------------------

function route() {
  const m = location.hash.match(/^#\/jobs\/([^/]+)$/);
  state.jobId = m ? decodeURIComponent(m[1]) : null;
  shownArtifacts = "";
  $("#home-view").hidden = !!state.jobId;
  $("#job-view").hidden = !state.jobId;
  if (state.jobId) {
    $("#summary-panel").hidden = $("#plots-panel").hidden = $("#artifacts-panel").hidden = true;
    $("#plots").replaceChildren();
  }
  tick();
}

async function tick() {
  if (state.polling) return;
  state.polling = true;
  try {
    if (state.jobId) await refreshJob(); else await refreshJobs();
  } catch (err) {
    console.error(err);
  } finally {
    state.polling = false;
  }
}

function init() {
  $("#preset").addEventListener("change", onPresetChange);
  $("#submit-form").addEventListener("submit", onSubmit);
  $("#status-filter").addEventListener("change", () => { state.offset = 0; tick(); });
  $("#prev-page").addEventListener("click", () => { state.offset = Math.max(0, state.offset - PAGE); tick(); });
  $("#next-page").addEventListener("click", () => { state.offset += PAGE; tick(); });
  $("#cancel-job").addEventListener("click", onCancel);
  $("#delete-job").addEventListener("click", onDelete);
  $("#token").value = token();
  $("#token").addEventListener("change", (e) => localStorage.setItem("cpdmd-token", e.target.value.trim()));
  window.addEventListener("hashchange", route);
  loadPresets();
  route();
  setInterval(tick, 1000);
}

document.addEventListener("DOMContentLoaded", init);
