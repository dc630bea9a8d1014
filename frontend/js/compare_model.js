// The numbers behind the comparison page, from GET /api/compare (no DOM here: unit-tested in
// Node by tests/frontend/test_js_units.py).
//
// * normalizeCompare(raw): the per-job answer (?job_ids= only) flattened to rows.
// * pairedModel(raw): the paired answer (?batch_id= / schedule_id= / baseline_design=) as the
//   tables and plots of the page: a design × channel DEL table with ratios to the baseline, the
//   per-event ratios (design vs baseline on the same event), and the per-event damage shares.
// * damageEquivalentLoad(D, settings, nEq): DEL = ref · (D / N_eq)^(1/k).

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

/** DEL = ref · (D / N_eq)^(1/k) [units of the channel]; null without a damage. */
export function damageEquivalentLoad(damage, settings = {}, nEq = 1e6) {
  if (typeof damage !== "number" || !Number.isFinite(damage) || damage < 0) return null;
  if (damage === 0) return 0;
  const k = Number(settings.k ?? 5), ref = Number(settings.ref ?? 1);
  return ref * (damage / nEq) ** (1 / k);
}

/** "PF 2.4 soft v1 (#3)", with " · thesis preset" (and the vehicle) when those vary. */
function columnLabel(design, group, varies) {
  const parts = [design.label];
  if (varies.includes("parameter_set")) parts.push(group.parameter_set.label);
  if (varies.includes("vehicle")) parts.push(group.vehicle.label);
  return parts.join(" · ");
}

/**
 * The paired answer as what the page draws.
 *
 * Returns {settings, schedule, channels: [{channel, units}], columns: [{key, group, design,
 * label, baseline, baselineLabel}], delRows: [{key, label, baseline, cells: {ch: {del, ratio,
 * damage}}}], events: [{group, event, event_id, label, baselineLabel, ratios: [{key, label,
 * values: {ch: ratio_del}}]}], shares: [{key, label, channel, shares: {event: pct}, total}],
 * scheduleEvents, warnings, skipped, varies}.
 */
export function pairedModel(raw) {
  const groups = asList(raw.groups);
  const multi = asList(raw.axes?.varies).filter((a) => a !== "design");
  const channels = asList(raw.channels).map((c) => ({ channel: c.channel, units: c.units ?? "" }));
  const columns = [];
  const delRows = [];
  const events = [];
  const shares = [];
  for (const g of groups) {
    const base = g.designs.find((d) => d.is_baseline) || null;
    const baseLabel = base ? columnLabel(base, g, multi) : null;
    const sched = new Map(asList(g.schedule).map((r) => [r.powertrain_id, r]));
    for (const d of g.designs) {
      const key = `${g.key}:${d.powertrain_id}`;
      const label = columnLabel(d, g, multi);
      columns.push({ key, group: g.key, design: d, label, baseline: !!d.is_baseline, baselineLabel: baseLabel,
        parameterSet: g.parameter_set.label, vehicle: g.vehicle.label });
      const row = sched.get(d.powertrain_id);
      const cells = {};
      for (const c of channels) {
        const v = row?.channels?.[c.channel];
        cells[c.channel] = v ? { del: v.del, damage: v.damage, ratio: v.ratio_del, ratioDamage: v.ratio_damage, units: v.units } : null;
        if (v) {
          const sh = v.shares || {};
          const vals = Object.values(sh).filter((x) => typeof x === "number");
          shares.push({ key, label, channel: c.channel, shares: sh,
            total: vals.length ? vals.reduce((a, b) => a + b, 0) : null });
        }
      }
      delRows.push({ key, label, baseline: !!d.is_baseline, group: g.key, cells });
    }
    for (const ev of asList(g.events)) {
      const ratios = [];
      for (const d of g.designs) {
        if (d.is_baseline) continue;
        const pe = asList(g.per_event).find((p) => p.event_id === ev.event_id && p.powertrain_id === d.powertrain_id);
        if (!pe) continue;
        const values = {};
        for (const c of channels) values[c.channel] = pe.channels?.[c.channel]?.ratio_del ?? null;
        ratios.push({ key: `${g.key}:${d.powertrain_id}`, label: columnLabel(d, g, multi), values, jobId: pe.job_id });
      }
      events.push({ group: g.key, event: ev.event, event_id: ev.event_id,
        label: [ev.event, ...(multi.includes("parameter_set") ? [g.parameter_set.label] : []), ...(multi.includes("vehicle") ? [g.vehicle.label] : [])].join(" · "), baselineLabel: baseLabel, ratios });
    }
  }
  return {
    settings: raw.settings ?? null, schedule: raw.schedule ?? null, channels, columns, delRows,
    events, shares, scheduleEvents: asList(raw.schedule?.events).map((e) => e.event),
    warnings: asList(raw.warnings), skipped: asList(raw.skipped), varies: raw.axes?.varies ?? [],
    groups: groups.map((g) => ({ key: g.key, vehicle: g.vehicle.label, parameterSet: g.parameter_set.label })),
  };
}
