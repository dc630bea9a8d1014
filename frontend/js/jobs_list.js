// The start page's job list for any number of jobs: keyset pages of /api/jobs/page (newest
// first), a pager with the counts per status, and live rows from the progress stream
// (live.js). index.js owns the table; this module hands it the rows of the page shown.

import { api } from "./api.js";
import { $, el, plotRegistry } from "./util.js";
import { subscribe } from "./live.js";

export const PAGE_SIZE = 50;
const STATUSES = ["queued", "running", "succeeded", "failed", "cancelled"];

const nf = new Intl.NumberFormat("en-US");

/**
 * createJobsFeed({pager, onJobs, onError, pageSize}) → {refresh(), first(), older(), newer(),
 * upsert(job), close()}. `onJobs(rows)` gets the rows of the page shown whenever they change.
 */
export function createJobsFeed({ pager, onJobs, onError = () => {}, pageSize = PAGE_SIZE }) {
  const st = { cursors: [null], page: 0, next: null, rows: new Map(), counts: null };
  const reg = plotRegistry();
  reg.jobsList = st;

  const emit = () => onJobs(Array.from(st.rows.values()).sort((a, b) => b.id - a.id));
  let firstLoad;
  const ready = new Promise((resolve) => { firstLoad = resolve; });

  async function load() {
    const q = new URLSearchParams({ limit: String(pageSize) });
    const cursor = st.cursors[st.page];
    if (cursor) q.set("cursor", cursor);
    if (!st.counts) q.set("counts", "true");
    try {
      const d = await api(`/api/jobs/page?${q}`);
      st.next = d.next_cursor;
      st.rows = new Map(d.items.map((j) => [j.id, j]));
      if (d.counts) st.counts = d.counts;
      emit();
      render();
    } catch (e) { onError(e); }
    firstLoad();
  }

  function upsert(j) {
    if (!j || j.id == null) return;
    const id = Number(j.id);
    const have = st.rows.get(id);
    if (have) {
      st.rows.set(id, { ...have, ...j });
    } else {
      // a job newer than the first page's newest belongs at its top
      const ids = Array.from(st.rows.keys());
      if (st.page !== 0 || (ids.length && id < Math.max(...ids))) return;
      st.rows.set(id, j);
      if (st.rows.size > pageSize) {
        st.rows.delete(Math.min(...st.rows.keys()));
        st.next = String(Math.min(...st.rows.keys()));  // the next page: below what is shown
      }
    }
    emit();
  }

  function render() {
    if (!pager) return;
    const c = st.counts;
    const n = st.rows.size;
    const from = st.page * pageSize + (n ? 1 : 0);
    const total = c ? c.total : null;
    pager.innerHTML = "";
    pager.append(
      el("span", { class: "pager-range" },
        total == null ? `Jobs ${from}–${st.page * pageSize + n}`
          : `Jobs ${nf.format(from)}–${nf.format(st.page * pageSize + n)} of ${nf.format(total)}`),
      c ? el("span", { class: "pager-counts small" }, STATUSES.filter((s) => c[s])
        .map((s) => el("span", { class: `badge ${s}` }, `${s} ${nf.format(c[s])}`))) : null,
      el("span", { class: "pager-buttons" },
        el("button", { type: "button", class: "link", disabled: st.page === 0, id: "jobs-first",
          onclick: () => first() }, "newest"),
        el("button", { type: "button", class: "link", disabled: st.page === 0, id: "jobs-newer",
          onclick: () => newer() }, "‹ newer"),
        el("button", { type: "button", class: "link", disabled: !st.next, id: "jobs-older",
          onclick: () => older() }, "older ›")));
  }

  async function older() {
    if (!st.next) return;
    st.cursors[st.page + 1] = st.next;
    st.page += 1;
    await load();
  }
  async function newer() { if (st.page > 0) { st.page -= 1; await load(); } }
  async function first() { st.page = 0; await load(); }

  const sub = subscribe("/api/jobs/stream", {
    job: upsert,
    counts: (c) => { st.counts = c; render(); },
    open: load,   // a snapshot each time the stream (re)connects: no change is missed
    poll: load,   // the stream is down: read the page every 2 s or more
  });

  // `ready`: the first page is shown (read when the stream opens, or by the first poll)
  return { ready, refresh: load, first, older, newer, upsert, close: () => sub.close(), state: st };
}

/** The pager's place, under the jobs table (created when the page has none). */
export function pagerElement() {
  let p = $("#jobs-pager");
  if (!p) {
    p = el("div", { id: "jobs-pager", class: "pager" });
    const table = $("#jobs-table");
    if (table) table.after(p);
  }
  return p;
}
