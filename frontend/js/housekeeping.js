// Housekeeping on the pages: disk use of events, batches and jobs, deletion confirmed with
// what will go, and the storage card (where results live, free space, retention).
//
// API: GET /api/storage, GET /api/{events|batches|jobs}/{id}/usage,
// DELETE /api/jobs/{id}, DELETE /api/batches/{id}, DELETE /api/events/{id}?with_jobs=true.

import { api } from "./api.js";
import { $, el, fmtBytes, status } from "./util.js";

const listIds = (ids, max = 12) => ids.slice(0, max).map((i) => `#${i}`).join(", ") + (ids.length > max ? ` … (${ids.length} in all)` : "");

/** The text of the confirmation for deleting an event (and, with_jobs, its jobs). */
export function eventDeleteText(ev, u) {
  const jobs = u.jobs.map((j) => j.job_id);
  const jobBytes = u.jobs.reduce((a, j) => a + j.bytes, 0);
  let t = `Delete event "${ev.name}" (${fmtBytes(u.event?.bytes ?? 0)} of samples)?`;
  if (jobs.length) {
    t += `\n\nIt is used by ${jobs.length} job(s) ${listIds(jobs)}, holding ${fmtBytes(jobBytes)} of results:`
      + " they will be deleted too, with their results, reports and fatigue numbers.";
  }
  t += `\n\nThis frees ${fmtBytes(u.exclusive_bytes)} and cannot be undone.`;
  return t;
}

/** Ask, then delete an event (with its jobs when it has any). Resolves to the message
 * saying what went (truthy) when deleted, false otherwise. */
export async function deleteEventConfirmed(ev, statusNode) {
  try {
    const u = await api(`/api/events/${ev.id}/usage`);
    if (u.active_jobs?.length) {
      status(statusNode, `Event ${ev.name} is used by queued or running job(s) ${listIds(u.active_jobs)}: cancel them first.`, "error");
      return false;
    }
    if (!window.confirm(eventDeleteText(ev, u))) return false;
    await api(`/api/events/${ev.id}${u.jobs.length ? "?with_jobs=true" : ""}`, { method: "DELETE" });
    const msg = `Deleted event ${ev.name}${u.jobs.length ? ` and ${u.jobs.length} job(s)` : ""}; freed ${fmtBytes(u.exclusive_bytes)}.`;
    status(statusNode, msg, "ok");
    return msg;
  } catch (e) {
    status(statusNode, `Could not delete ${ev.name}: ${e.message}`, "error");
    return false;
  }
}

/** Ask, then delete one job. Resolves to the message (truthy) when deleted, else false. */
export async function deleteJobConfirmed(id, statusNode) {
  try {
    const u = await api(`/api/jobs/${id}/usage`);
    const shared = u.bytes - u.exclusive_bytes;
    const msg = `Delete job #${id} with its results (${fmtBytes(u.bytes)} in ${u.files} file(s)`
      + `${shared > 0 ? `, ${fmtBytes(shared)} of it shared with other jobs and kept` : ""})?`
      + `\n\nThis frees ${fmtBytes(u.exclusive_bytes)} and cannot be undone.`;
    if (!window.confirm(msg)) return false;
    const r = await api(`/api/jobs/${id}`, { method: "DELETE" });
    const text = `Deleted job #${id}; freed ${fmtBytes(r.bytes ?? 0)}.`;
    status(statusNode, text, "ok");
    return text;
  } catch (e) {
    status(statusNode, `Could not delete job #${id}: ${e.message}`, "error");
    return false;
  }
}

/** A "delete" link for a finished job's row; onDone runs after a deletion. */
export function deleteJobButton(id, statusNode, onDone) {
  return el("button", { type: "button", class: "link danger", title: "delete this job and its results",
    dataset: { deleteJob: id },
    onclick: async () => {
      const done = await deleteJobConfirmed(id, statusNode);
      if (done) onDone?.(done);
    } }, "delete");
}

// ------------------------------------------------------------------ the storage card

function ensureCard() {
  let card = $("#storage");
  if (card) return card;
  card = el("section", { id: "storage", class: "card" },
    el("h2", {}, "5 · Storage"),
    el("p", { id: "storage-summary", class: "small" }, "Loading…"),
    el("p", { id: "storage-status", class: "status", hidden: true }),
    el("div", { class: "table-scroll" },
      el("table", { id: "storage-table", class: "grid" },
        el("thead", {}, el("tr", {}, el("th", {}, "What"), el("th", {}, "Name"), el("th", { class: "num" }, "Jobs"),
          el("th", { class: "num" }, "Samples"), el("th", { class: "num" }, "Results"), el("th", { class: "num" }, "Freed by deleting"),
          el("th", {}, ""))),
        el("tbody", {}))));
  ($("main") || document.body).appendChild(card);
  return card;
}

/** Fill the storage card: totals, free space, retention; disk use per event and batch. */
export async function renderStorageCard({ events = [], jobs = [], onChange } = {}) {
  ensureCard();
  const node = $("#storage-status");
  try {
    const st = await api("/api/storage");
    const ret = st.retention_days ? `retention: ${st.retention_mode === "jobs" ? "jobs deleted" : "arrays dropped, summaries kept"} after ${st.retention_days} days`
      : "retention: off (VMAST_RETENTION_DAYS unset)";
    $("#storage-summary").textContent = `${st.storage} · results ${fmtBytes(st.results.bytes)} in ${st.results.files} file(s), `
      + `events ${fmtBytes(st.events.bytes)} in ${st.events.files} · disk ${st.disk}`
      + `${st.free_mb != null ? ` (${(st.free_mb / 1024).toFixed(1)} GB free)` : ""} · ${ret}`;
    $("#storage-summary").dataset.disk = st.disk;
  } catch (e) { status(node, `Could not read the storage status: ${e.message}`, "error"); return; }
  const tbody = $("#storage-table tbody");
  const rows = [];
  const evUse = await Promise.all(events.map((ev) => api(`/api/events/${ev.id}/usage`).then((u) => [ev, u], () => [ev, null])));
  for (const [ev, u] of evUse) {
    if (!u) continue;
    const jobBytes = u.jobs.reduce((a, j) => a + j.bytes, 0);
    rows.push(el("tr", { dataset: { usageEvent: ev.id, bytes: u.bytes } },
      el("td", {}, "event"), el("td", {}, ev.name), el("td", { class: "num" }, String(u.jobs.length)),
      el("td", { class: "num" }, fmtBytes(u.event?.bytes ?? 0)), el("td", { class: "num" }, fmtBytes(jobBytes)),
      el("td", { class: "num" }, fmtBytes(u.exclusive_bytes)),
      el("td", {}, el("button", { type: "button", class: "link danger", onclick: async () => {
        const done = await deleteEventConfirmed(ev, node);
        if (done) onChange?.(done);
      } }, u.jobs.length ? "delete with its jobs" : "delete"))));
  }
  const batches = [...new Set(jobs.map((j) => j.batch_id).filter((b) => b != null))].sort((a, b) => b - a).slice(0, 50);
  const bUse = await Promise.all(batches.map((b) => api(`/api/batches/${b}/usage`).then((u) => [b, u], () => [b, null])));
  for (const [b, u] of bUse) {
    if (!u) continue;
    const ids = u.jobs.map((j) => j.job_id);
    const active = jobs.filter((j) => j.batch_id === b && (j.status === "queued" || j.status === "running")).length;
    rows.push(el("tr", { dataset: { usageBatch: b, bytes: u.bytes } },
      el("td", {}, "batch"), el("td", {}, `#${b}: jobs ${listIds(ids, 6)}`), el("td", { class: "num" }, String(ids.length)),
      el("td", { class: "num" }, "–"), el("td", { class: "num" }, fmtBytes(u.bytes)), el("td", { class: "num" }, fmtBytes(u.exclusive_bytes)),
      el("td", {}, el("button", { type: "button", class: "link danger", disabled: active > 0,
        title: active ? "cancel its queued or running jobs first" : "delete the batch's jobs and results",
        onclick: async () => {
          const msg = `Delete batch #${b}: ${ids.length} job(s) ${listIds(ids)} with their results (${fmtBytes(u.bytes)})?`
            + `\n\nThis frees ${fmtBytes(u.exclusive_bytes)} and cannot be undone.`;
          if (!window.confirm(msg)) return;
          try {
            await api(`/api/batches/${b}`, { method: "DELETE" });
            const done = `Deleted batch #${b} (${ids.length} job(s)); freed ${fmtBytes(u.exclusive_bytes)}.`;
            status(node, done, "ok");
            onChange?.(done);
          } catch (e) { status(node, `Could not delete batch #${b}: ${e.message}`, "error"); }
        } }, "delete batch"))));
  }
  tbody.replaceChildren(...rows);
  if (!rows.length) tbody.appendChild(el("tr", {}, el("td", { colspan: 7, class: "small" }, "Nothing stored yet.")));
}

/** The job page: this job's disk use and a delete button (in the summary card). */
export async function jobStorageBox(jobId, job) {
  const box = el("div", { id: "job-storage", class: "row no-print small" });
  const anchor = $("#summary") || document.body;
  anchor.appendChild(box);
  const node = el("span", { class: "status", hidden: true });
  try {
    const u = await api(`/api/jobs/${jobId}/usage`);
    box.append(el("span", { dataset: { bytes: u.bytes } }, `Stored: ${fmtBytes(u.bytes)} in ${u.files} file(s)`
      + `${u.bytes > u.exclusive_bytes ? ` (${fmtBytes(u.bytes - u.exclusive_bytes)} shared with other jobs)` : ""}.`));
  } catch (e) { box.append(el("span", {}, `Disk use unknown: ${e.message}`)); }
  if (job && (job.status === "queued" || job.status === "running")) return;
  box.append(deleteJobButton(jobId, node, () => { window.location.href = "/"; }), node);
}
