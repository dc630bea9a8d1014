// Progress pushed by the server: Server-Sent Events from /api/jobs/stream, read with fetch()
// (EventSource cannot send the bearer token), and polling every 2 s or more as the fallback
// while the stream is down.
//
// subscribe(path, {job, counts, open, poll}) keeps one stream open: `job(row)` and
// `counts(c)` for its events, `open()` each time it (re)connects (read a snapshot then, so
// nothing between two streams is missed), `poll()` every `fallbackMs` while it is down.

import { api, apiHeaders } from "./api.js";
import { plotRegistry } from "./util.js";

export const FALLBACK_MS = 2000;   // never poll faster than this
const RETRY_MS = 2000;
const FINAL = new Set(["succeeded", "failed", "cancelled"]);

function liveState() {
  const reg = plotRegistry();
  reg.live = reg.live || { mode: "connecting", events: 0, polls: 0, streams: 0 };
  return reg.live;
}

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

function parseBlock(block) {
  let event = "message";
  let data = "";
  for (const line of block.split("\n")) {
    if (line.startsWith("event:")) event = line.slice(6).trim();
    else if (line.startsWith("data:")) data += line.slice(5).trimStart();
  }
  return { event, data };
}

export function subscribe(path, handlers = {}, { fallbackMs = FALLBACK_MS } = {}) {
  const live = liveState();
  let closed = false;
  let ctrl = null;
  const interval = Math.max(FALLBACK_MS, fallbackMs);

  async function stream() {
    ctrl = new AbortController();
    const resp = await fetch(path, { headers: { Accept: "text/event-stream", ...apiHeaders() },
      signal: ctrl.signal, cache: "no-store" });
    if (!resp.ok || !resp.body) throw new Error(`HTTP ${resp.status}`);
    live.mode = "sse";
    live.streams += 1;
    if (handlers.open) await handlers.open();
    const reader = resp.body.pipeThrough(new TextDecoderStream()).getReader();
    let buf = "";
    for (;;) {
      const { value, done } = await reader.read();
      if (done) return;
      buf += value.replace(/\r\n/g, "\n");
      let i;
      while ((i = buf.indexOf("\n\n")) >= 0) {
        const { event, data } = parseBlock(buf.slice(0, i));
        buf = buf.slice(i + 2);
        if (!data) continue;
        let obj;
        try { obj = JSON.parse(data); } catch (e) { continue; }
        live.events += 1;
        if (handlers[event]) handlers[event](obj);
      }
    }
  }

  (async () => {
    while (!closed) {
      try { await stream(); } catch (e) { /* closed, refused or cut: fall back below */ }
      if (closed) return;
      live.mode = "polling";
      const until = Date.now() + RETRY_MS;
      do {
        live.polls += 1;
        try { if (handlers.poll) await handlers.poll(); } catch (e) { /* next round */ }
        await sleep(interval);
      } while (!closed && Date.now() < until);
    }
  })();

  return {
    close() { closed = true; if (ctrl) ctrl.abort(); },
  };
}

/**
 * Resolve with the job once it is final; `onUpdate(row)` on every change on the way
 * (pushed rows are the slim list rows; status, progress and message are what they carry).
 */
export function untilJobDone(jobId, onUpdate) {
  return new Promise((resolve) => {
    let sub = null;
    let finished = false;
    const seen = (j) => {
      if (finished || !j) return;
      onUpdate(j);
      if (FINAL.has(j.status)) { finished = true; if (sub) sub.close(); resolve(j); }
    };
    const read = async () => seen(await api(`/api/jobs/${jobId}`));
    sub = subscribe(`/api/jobs/stream?job_id=${encodeURIComponent(jobId)}`,
      { job: seen, open: read, poll: read });
    if (finished) sub.close();
  });
}
