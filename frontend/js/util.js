// Small DOM and formatting helpers shared by the pages.

import { getToken, onTokenNeeded, setToken } from "./api.js";

/** Create an element: el("td", {class: "num", text: "1.0"}, child, ...). */
export function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v == null || v === false) continue;
    if (k === "text") node.textContent = v;
    else if (k === "class") node.className = v;
    else if (k === "dataset") Object.assign(node.dataset, v);
    else if (k.startsWith("on") && typeof v === "function") node.addEventListener(k.slice(2), v);
    else if (v === true) node.setAttribute(k, "");
    else node.setAttribute(k, String(v));
  }
  for (const c of children.flat()) {
    if (c == null || c === false) continue;
    node.appendChild(typeof c === "string" || typeof c === "number" ? document.createTextNode(String(c)) : c);
  }
  return node;
}

export function $(sel, root = document) { return root.querySelector(sel); }
export function $all(sel, root = document) { return Array.from(root.querySelectorAll(sel)); }

/** Engineering number: 4 significant digits, exponent for very large/small values. */
export function fmt(x, digits = 4) {
  if (x == null || x === "") return "–";
  if (typeof x !== "number") {
    const n = Number(x);
    if (!Number.isFinite(n)) return String(x);
    x = n;
  }
  if (!Number.isFinite(x)) return String(x);
  if (x === 0) return "0";
  const a = Math.abs(x);
  if (a >= 1e6 || a < 1e-3) return x.toExponential(digits - 1);
  return Number(x.toPrecision(digits)).toString();
}

export function fmtDuration(seconds) {
  if (seconds == null || !Number.isFinite(seconds)) return "–";
  if (seconds < 60) return `${seconds.toFixed(seconds < 10 ? 1 : 0)} s`;
  const m = Math.floor(seconds / 60);
  const s = Math.round(seconds - 60 * m);
  if (m < 60) return `${m} min ${s} s`;
  return `${Math.floor(m / 60)} h ${m % 60} min`;
}

export function fmtBytes(n) {
  if (n < 1024) return `${n} B`;
  if (n < 1024 * 1024) return `${(n / 1024).toFixed(1)} kB`;
  return `${(n / 1024 / 1024).toFixed(1)} MB`;
}

/** A time (ms since the epoch) as local "YYYY-MM-DD HH:MM:SS": by hand, because the first
 * toLocaleString() of a page loads the locale's data (≈ 60 ms of a cold results page). */
export function fmtLocalTime(ms) {
  const d = new Date(ms);
  const p = (n) => String(n).padStart(2, "0");
  return `${d.getFullYear()}-${p(d.getMonth() + 1)}-${p(d.getDate())} ${p(d.getHours())}:${p(d.getMinutes())}:${p(d.getSeconds())}`;
}

/** Parse an ISO time (naive times are UTC, as the API stores them). */
export function parseTime(s) {
  if (!s) return null;
  if (typeof s === "number") return s > 1e12 ? s : s * 1000;
  const iso = /[zZ]|[+-]\d\d:?\d\d$/.test(s) ? s : `${s}Z`;
  const t = Date.parse(iso);
  return Number.isNaN(t) ? null : t;
}

/** A status line ("Loading events…", errors in words). kind: "info" | "error" | "ok". */
export function status(node, text, kind = "info") {
  if (!node) return;
  node.textContent = text || "";
  node.dataset.kind = kind;
  node.hidden = !text;
}

/** Minimal TOML writer for the setup files' shape (tables, arrays of scalars, scalars). */
export function toToml(obj) {
  const lines = [];
  const scalar = (v) => {
    if (typeof v === "string") return JSON.stringify(v);
    if (typeof v === "boolean") return v ? "true" : "false";
    if (typeof v === "number") {
      if (Number.isInteger(v)) return String(v);
      return String(v);
    }
    if (Array.isArray(v)) return `[${v.map(scalar).join(", ")}]`;
    if (v === null || v === undefined) return '""';
    return JSON.stringify(v);
  };
  const isTable = (v) => v && typeof v === "object" && !Array.isArray(v);
  const keyName = (k) => (/^[A-Za-z0-9_-]+$/.test(k) ? k : JSON.stringify(k));
  const walk = (o, path) => {
    const simple = Object.entries(o).filter(([, v]) => !isTable(v));
    const tables = Object.entries(o).filter(([, v]) => isTable(v));
    if (path.length && simple.length) lines.push(`[${path.map(keyName).join(".")}]`);
    for (const [k, v] of simple) lines.push(`${keyName(k)} = ${scalar(v)}`);
    if (path.length && simple.length) lines.push("");
    for (const [k, v] of tables) walk(v, [...path, k]);
  };
  walk(obj, []);
  if (lines.length && lines[lines.length - 1] !== "") lines.push("");
  return lines.join("\n").replace(/^(.*[^\n])\n\[/m, "$1\n\n[");
}

/** Header widget: API token entry (stored in sessionStorage, sent as a bearer token). */
export function initTokenWidget() {
  const box = $("#token-box");
  if (!box) return;
  const input = $("#token-input", box);
  const state = $("#token-state", box);
  const show = () => { state.textContent = getToken() ? "token set" : "no token"; };
  box.addEventListener("submit", (e) => {
    e.preventDefault();
    setToken(input.value.trim());
    input.value = "";
    show();
    box.classList.remove("needed");
    window.dispatchEvent(new CustomEvent("vmast-token"));
  });
  onTokenNeeded(() => {
    box.classList.add("needed");
    state.textContent = "this server needs an API token";
  });
  show();
}

/** Registry of rendered plots, read by the browser tests and the benchmark. */
export function plotRegistry() {
  if (!window.vmast) window.vmast = { plots: {}, pending: 0, errors: [], ready: false };
  return window.vmast;
}

/**
 * Parse the subset of TOML the setup files use: [table.headers], key = value with strings,
 * numbers, booleans and (possibly multi-line) arrays of those, # comments. Throws Error with the
 * line number on anything else; the server remains the judge of validity.
 */
export function parseToml(text) {
  const root = {};
  let cur = root;
  const lines = text.split(/\r?\n/);
  const stripComment = (s) => {
    let out = "", inStr = false, q = "";
    for (let i = 0; i < s.length; i++) {
      const c = s[i];
      if (inStr) { out += c; if (c === "\\" && q === '"') { out += s[++i] || ""; continue; } if (c === q) inStr = false; continue; }
      if (c === '"' || c === "'") { inStr = true; q = c; out += c; continue; }
      if (c === "#") break;
      out += c;
    }
    return out.trim();
  };
  const parseValue = (v, ln) => {
    v = v.trim();
    if (v.startsWith("[")) {
      const inner = v.slice(1, v.lastIndexOf("]"));
      const items = [];
      let depth = 0, buf = "", inStr = false, q = "";
      for (const c of inner) {
        if (inStr) { buf += c; if (c === q) inStr = false; continue; }
        if (c === '"' || c === "'") { inStr = true; q = c; buf += c; continue; }
        if (c === "[") depth++;
        if (c === "]") depth--;
        if (c === "," && depth === 0) { if (buf.trim()) items.push(parseValue(buf, ln)); buf = ""; continue; }
        buf += c;
      }
      if (buf.trim()) items.push(parseValue(buf, ln));
      return items;
    }
    if (v.startsWith('"')) return JSON.parse(v);
    if (v.startsWith("'")) return v.slice(1, -1);
    if (v === "true") return true;
    if (v === "false") return false;
    const n = Number(v.replace(/_/g, ""));
    if (v !== "" && Number.isFinite(n)) return n;
    if (/^[+-]?(inf|nan)$/.test(v)) return v.includes("nan") ? NaN : (v.startsWith("-") ? -Infinity : Infinity);
    throw new Error(`TOML line ${ln}: cannot read the value ${v}`);
  };
  const splitKey = (k) => k.split(".").map((p) => p.trim().replace(/^"(.*)"$/, "$1"));
  for (let i = 0; i < lines.length; i++) {
    let line = stripComment(lines[i]);
    if (!line) continue;
    const ln = i + 1;
    if (line.startsWith("[")) {
      if (line.startsWith("[[")) throw new Error(`TOML line ${ln}: arrays of tables are not used in setup files`);
      const path = splitKey(line.slice(1, line.indexOf("]")));
      cur = root;
      for (const p of path) { if (typeof cur[p] !== "object" || cur[p] === null) cur[p] = {}; cur = cur[p]; }
      continue;
    }
    const eq = line.indexOf("=");
    if (eq < 0) throw new Error(`TOML line ${ln}: expected key = value, got ${line}`);
    const keyPath = splitKey(line.slice(0, eq).trim());
    let value = line.slice(eq + 1).trim();
    // multi-line arrays: accumulate until the brackets balance
    const balance = (s) => (s.match(/\[/g) || []).length - (s.match(/\]/g) || []).length;
    while (value.startsWith("[") && balance(value) > 0 && i + 1 < lines.length) {
      value += " " + stripComment(lines[++i]);
    }
    let target = cur;
    for (const p of keyPath.slice(0, -1)) { if (typeof target[p] !== "object") target[p] = {}; target = target[p]; }
    target[keyPath[keyPath.length - 1]] = parseValue(value, ln);
  }
  return root;
}
