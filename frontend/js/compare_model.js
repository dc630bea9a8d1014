// The comparison table behind the design-comparison bars, flattened from GET /api/compare.
// (No DOM here: unit-tested in Node by tests/frontend/test_js_units.py.)

import { asList } from "./api.js";

/** Flatten the /api/compare answer into rows of (channel, job) numbers. */
export function normalizeCompare(raw) {
  const jobs = asList(raw.jobs).map((j) => (typeof j === "object" ? j : { id: j }));
  let rows = [];
  const channels = raw.channels ?? raw.table ?? raw.rows ?? [];
  if (Array.isArray(channels)) {
    for (const c of channels) {
      const per = c.jobs ?? c.values ?? c.per_job;
      if (Array.isArray(per)) per.forEach((v) => rows.push({ channel: c.channel ?? c.name, units: c.units, ...v, job_id: v.job_id ?? v.id }));
      else if (per && typeof per === "object") Object.entries(per).forEach(([jid, v]) => rows.push({ channel: c.channel ?? c.name, units: c.units, ...v, job_id: v.job_id ?? jid }));
      else rows.push({ ...c, channel: c.channel ?? c.name });
    }
  } else if (channels && typeof channels === "object") {
    for (const [ch, per] of Object.entries(channels)) {
      const list = Array.isArray(per) ? per : Object.entries(per.jobs ?? per).map(([jid, v]) => ({ job_id: jid, ...v }));
      list.forEach((v) => rows.push({ channel: ch, units: per.units, ...v }));
    }
  }
  rows = rows.map((r) => ({ ...r, job_id: String(r.job_id) }));
  const jobIds = jobs.length ? jobs.map((j) => String(j.id ?? j.job_id)) : Array.from(new Set(rows.map((r) => r.job_id)));
  const jobsOut = jobIds.map((id) => {
    const j = jobs.find((x) => String(x.id ?? x.job_id) === id) || { id };
    const ev = j.event_name ?? j.event?.name ?? j.event ?? (j.event_id != null ? `event ${j.event_id}` : "");
    const pt = j.powertrain_name ?? j.powertrain?.name ?? j.powertrain ?? (j.powertrain_id != null ? `powertrain ${j.powertrain_id}` : "");
    return { ...j, id, event: typeof ev === "object" ? JSON.stringify(ev) : ev, powertrain: typeof pt === "object" ? JSON.stringify(pt) : pt,
      label: j.label ?? [pt, ev].filter(Boolean).join(" · ") ?? `job ${id}` };
  });
  const simtest = asList(raw.sim_vs_test ?? raw.simtest ?? raw.correlation ?? []);
  return { jobs: jobsOut, rows, simtest, settings: raw.settings ?? rows[0]?.settings ?? null, raw };
}
