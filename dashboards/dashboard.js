// espp-traffic dashboard: draws every chart from the embedded results (no network).
//
// Statistics recomputed here for filtered runs use the batch layer's definitions:
//   Wilson 95 % interval for k successes in n trials, z = 1.959964:
//     centre = (p + z^2 / (2n)) / (1 + z^2 / n),
//     half   = z / (1 + z^2 / n) * sqrt(p (1 - p) / n + z^2 / (4 n^2)),  p = k / n;
//   exact two-sided McNemar p-value on the discordant pairs b (a only), c (b only):
//     p = min(1, 2 * sum_{i <= min(b, c)} C(b + c, i) / 2^(b + c)), 1 when b + c = 0.
// A batch above the build's MAX_PAGE_RUNS embeds D.aggregated (counts, map cells and box
// statistics of every run, computed by the build) and only some rows (D.row_kind says
// why each is there); the charts then draw the counts, and only the planner filter applies.
// Holm's step-down adjustment of the m McNemar p-values of the comparison table:
//   sorted p_(1) <= ... <= p_(m): adj_(i) = max_{j <= i} min(1, (m - j + 1) p_(j)).
"use strict";

const D = JSON.parse(document.getElementById("dashboard-data").textContent);
const Z95 = 1.959964;
// Outcomes own red and green; planners get colours of neither family.
const OUTCOME_COLOR = { collision: "#d62728", safe_stop: "#2ca02c" };
const PALETTE = ["#1f77b4", "#9467bd", "#17becf", "#e377c2", "#bcbd22", "#7f7f7f",
  "#393b79", "#a6761d"];
const CUTTER_COLOR = "#ff7f0e";
const FOOTPRINT_EVERY_S = 1.0;
const PLOT_CONFIG = { displaylogo: false, responsive: true };
const OUTCOMES = ["collision", "safe_stop"];
const OUTCOME_LABEL = { collision: "collision rate", safe_stop: "safe-stop rate" };

// ------------------------------------------------------------------ data
const ROWS = D.runs.run_id.map((_, i) => {
  const row = {};
  for (const c of D.columns) row[c] = D.runs[c][i];
  return row;
});
const STATE = { planners: new Set(D.planners), ranges: {}, choices: {}, page: 0 };
const AGG = D.aggregated;
const TABLE_PAGE_ROWS = 50;

function label(col) { return D.labels[col] || col; }
// chart titles sit left, clear of the mode bar on the right
function chartTitle(text) { return { text, x: 0.02, xanchor: "left" }; }
function colorOf(planner) { return PALETTE[D.planners.indexOf(planner) % PALETTE.length]; }
function isNum(v) { return typeof v === "number" && Number.isFinite(v); }
// min/max without spreading (long traces exceed the engine's argument limit)
function minOf(xs, start = Infinity) { return xs.reduce((m, v) => (v < m ? v : m), start); }
function maxOf(xs, start = -Infinity) { return xs.reduce((m, v) => (v > m ? v : m), start); }

function wilson(k, n, z = Z95) {
  if (n <= 0) return { rate: null, lo: null, hi: null };
  const p = k / n;
  const z2 = z * z;
  const denom = 1 + z2 / n;
  const centre = (p + z2 / (2 * n)) / denom;
  const half = (z / denom) * Math.sqrt((p * (1 - p)) / n + z2 / (4 * n * n));
  return { rate: p, lo: Math.max(0, centre - half), hi: Math.min(1, centre + half) };
}

function mcnemarP(b, c) {
  const m = b + c;
  if (m === 0) return 1.0;
  const k = Math.min(b, c);
  // log C(m, i) - m log 2, summed with log-sum-exp to avoid underflow for large m
  const logs = [];
  let logC = 0;
  for (let i = 0; i <= k; i++) {
    if (i > 0) logC += Math.log(m - i + 1) - Math.log(i);
    logs.push(logC - m * Math.LN2);
  }
  const top = maxOf(logs);
  const tail = Math.exp(top) * logs.reduce((s, v) => s + Math.exp(v - top), 0);
  return Math.min(1, 2 * tail);
}

function holm(ps) {
  const m = ps.length;
  const order = ps.map((p, i) => i).sort((i, j) => ps[i] - ps[j]);
  const out = new Array(m);
  let running = 0;
  order.forEach((idx, rank) => {
    running = Math.max(running, Math.min(1, (m - rank) * ps[idx]));
    out[idx] = running;
  });
  return out;
}

// A step of about a hundredth of the range (a power of ten) and the decimals it needs.
function niceStep(lo, hi) {
  const span = Math.abs(hi - lo) || Math.abs(lo) || 1;
  const exp = Math.floor(Math.log10(span)) - 2;
  return { step: Math.pow(10, exp), decimals: Math.max(0, -exp) };
}

// The range [lo, hi] widened to the step's grid, so every value stays inside.
function roundedRange(lo, hi) {
  const { step, decimals } = niceStep(lo, hi);
  let a = parseFloat((Math.floor(lo / step) * step).toFixed(decimals));
  let b = parseFloat((Math.ceil(hi / step) * step).toFixed(decimals));
  if (a > lo) a = parseFloat((a - step).toFixed(decimals));
  if (b < hi) b = parseFloat((b + step).toFixed(decimals));
  return { lo: a, hi: b, step, decimals };
}

function passesParams(row) {
  for (const [p, r] of Object.entries(STATE.ranges)) {
    const v = row[p];
    if (isNum(v) && (v < r.min || v > r.max)) return false;
  }
  for (const [p, set] of Object.entries(STATE.choices)) {
    if (!set.has(String(row[p]))) return false;
  }
  return true;
}

function visiblePlanners() { return D.planners.filter((p) => STATE.planners.has(p)); }

function filtered() {
  const paramRows = ROWS.filter(passesParams);
  return {
    rows: paramRows.filter((r) => STATE.planners.has(r.planner)),
    paramActive: paramRows.length < ROWS.length,
  };
}

function plannerStats(rows, planner) {
  const mine = rows.filter((r) => r.planner === planner);
  const ok = mine.filter((r) => r.status === "ok");
  const out = { planner, n: ok.length, n_error: mine.length - ok.length };
  for (const o of OUTCOMES) {
    const w = wilson(ok.filter((r) => r[o] === true).length, ok.length);
    out[`${o}_rate`] = w.rate;
    out[`${o}_ci_low`] = w.lo;
    out[`${o}_ci_high`] = w.hi;
  }
  return out;
}

// plannerStats from the build's counts of every run (an aggregated page)
function plannerStatsFromCounts(planner) {
  const c = AGG.counts[planner];
  const out = { planner, n: c.n_ok, n_error: c.n_error };
  for (const o of OUTCOMES) {
    const w = wilson(c[o], c.n_ok);
    out[`${o}_rate`] = w.rate;
    out[`${o}_ci_low`] = w.lo;
    out[`${o}_ci_high`] = w.hi;
  }
  return out;
}

function pairStats(rows, a, b, outcome) {
  const byScenario = (p) => {
    const m = new Map();
    for (const r of rows) {
      if (r.planner === p && r.status === "ok" && !m.has(r.scenario_index)) {
        m.set(r.scenario_index, r);
      }
    }
    return m;
  };
  const ma = byScenario(a);
  const mb = byScenario(b);
  let n = 0, ka = 0, kb = 0, aOnly = 0, bOnly = 0;
  for (const [s, ra] of ma) {
    const rb = mb.get(s);
    if (!rb) continue;
    n += 1;
    const va = ra[outcome] === true;
    const vb = rb[outcome] === true;
    ka += va; kb += vb;
    if (va && !vb) aOnly += 1;
    if (vb && !va) bOnly += 1;
  }
  const rateA = n ? ka / n : null;
  const rateB = n ? kb / n : null;
  return {
    planner_a: a, planner_b: b, outcome, n_pairs: n, rate_a: rateA, rate_b: rateB,
    diff: n ? rateA - rateB : null, a_only: aOnly, b_only: bOnly,
    mcnemar_p: mcnemarP(aOnly, bOnly),
  };
}

// ------------------------------------------------------------------ formatting
function fmt(v, digits = 3) { return isNum(v) ? v.toFixed(digits) : "–"; }
function fmtP(v) { return isNum(v) ? (v < 1e-3 ? v.toExponential(2) : v.toFixed(4)) : "–"; }

function cell(tag, text, value, cls) {
  const el = document.createElement(tag);
  el.textContent = text;
  if (value !== undefined) el.dataset.value = value === null ? "" : String(value);
  if (cls) el.className = cls;
  return el;
}

function fillTable(table, header, rows) {
  table.replaceChildren();
  const thead = table.createTHead();
  for (const hr of header) {
    const tr = thead.insertRow();
    for (const h of hr) {
      const th = cell("th", h.text);
      if (h.colspan) th.colSpan = h.colspan;
      if (h.rowspan) th.rowSpan = h.rowspan;
      tr.appendChild(th);
    }
  }
  const tbody = table.createTBody();
  for (const r of rows) {
    const tr = tbody.insertRow();
    for (const c of r) tr.appendChild(c);
  }
}

// ------------------------------------------------------------------ exposure
// A summary.csv of exposure runs (docs/results-schema.md, "summary.csv of exposure
// runs") has exposure_km and rates per 1000 km; its "all" rows are shown as they are.
const EXPOSURE_RATES = [
  ["cutin_events", "cut-in events"], ["collisions", "collisions"],
  ["emergency_stops", "emergency stops"], ["false_emergencies", "false emergencies"]];
const PER_EVENT_RATES = [["collisions", "collisions"], ["emergency_stops", "emergency stops"]];

function renderExposure(planners) {
  const rows = planners
    .map((p) => D.summary.find((r) => r.planner === p && r.group === "all"))
    .filter((r) => r && isNum(r.exposure_km));
  document.getElementById("exposure").hidden = rows.length === 0;
  if (!rows.length) return;
  const header = [
    [{ text: "planner", rowspan: 2 }, { text: "km driven", rowspan: 2 },
      ...EXPOSURE_RATES.map(([, label]) => ({ text: `${label} per 1000 km`, colspan: 3 })),
      ...PER_EVENT_RATES.map(([, label]) => ({ text: `${label} per cut-in event`, colspan: 2 }))],
    [...EXPOSURE_RATES.flatMap(() => [{ text: "n" }, { text: "rate" }, { text: "95 % interval" }]),
      ...PER_EVENT_RATES.flatMap(() => [{ text: "share" }, { text: "95 % interval" }])],
  ];
  const interval = (lo, hi, digits) => `[${fmt(lo, digits)}, ${fmt(hi, digits)}]`;
  fillTable(document.getElementById("table-exposure"), header, rows.map((s) => [
    cell("th", s.planner),
    cell("td", fmt(s.exposure_km, 1), s.exposure_km),
    ...EXPOSURE_RATES.flatMap(([name]) => {
      const rate = `${name}_per_1000km`;
      return [
        cell("td", String(s[`${name}_n`]), s[`${name}_n`]),
        cell("td", fmt(s[rate], 2), s[rate]),
        cell("td", interval(s[`${rate}_ci_low`], s[`${rate}_ci_high`], 2)),
      ];
    }),
    ...PER_EVENT_RATES.flatMap(([name]) => {
      const rate = `${name}_per_event`;
      return [
        cell("td", fmt(s[rate]), s[rate]),
        cell("td", interval(s[`${rate}_ci_low`], s[`${rate}_ci_high`], 3)),
      ];
    }),
  ]));
}

// ------------------------------------------------------------------ outcome shares
// The closed set of the runs' outcome column (docs/results-schema.md, "Outcomes").
const RUN_OUTCOMES = ["collision", "safe_stop", "stopped_in_lane", "stopped_off_road",
  "stopped_straddling", "moving_at_time_limit", "error"];
const RUN_OUTCOME_COLOR = {
  collision: "#d62728", safe_stop: "#2ca02c", stopped_in_lane: "#8c564b",
  stopped_off_road: "#ff9896", stopped_straddling: "#c49c94",
  moving_at_time_limit: "#c7c7c7", error: "#000000",
};

function outcomeShares(rows, planner) {
  if (AGG) {
    const c = AGG.counts[planner];
    return { n: c.n, counts: Object.fromEntries(RUN_OUTCOMES.map((o) => [o, c.outcomes[o] || 0])) };
  }
  const mine = rows.filter((r) => r.planner === planner);
  const counts = Object.fromEntries(RUN_OUTCOMES.map((o) => [o, 0]));
  for (const r of mine) if (r.outcome in counts) counts[r.outcome] += 1;
  return { n: mine.length, counts };
}

function renderOutcomeShares(f) {
  const planners = visiblePlanners();
  const shares = planners.map((p) => outcomeShares(f.rows, p));
  const traces = RUN_OUTCOMES.map((o) => ({
    type: "bar", name: o.replace(/_/g, " "), x: planners,
    y: shares.map((s) => (s.n ? s.counts[o] / s.n : null)),
    customdata: shares.map((s) => [s.counts[o], s.n]),
    marker: { color: RUN_OUTCOME_COLOR[o] },
    hovertemplate: "%{x}: %{y:.3f} (%{customdata[0]} of %{customdata[1]} runs)<extra>"
      + o + "</extra>",
  }));
  const layout = {
    title: chartTitle("Outcome shares (every run of the planner, the outcome column)"),
    barmode: "stack",
    xaxis: { title: { text: "planner" }, type: "category" },
    yaxis: { title: { text: "share of runs (–)" }, range: [0, 1.0] },
    margin: { t: 50 },
  };
  return [Plotly.react("chart-outcomes", traces, layout, PLOT_CONFIG)];
}

// ------------------------------------------------------------------ headline
function renderHeadline(f) {
  const useFile = !f.paramActive && D.stale.length === 0;
  const planners = visiblePlanners();
  const stats = planners.map((p) => {
    if (!useFile) return AGG ? plannerStatsFromCounts(p) : plannerStats(f.rows, p);
    return D.summary.find((r) => r.planner === p && r.group === "all");
  });
  document.getElementById("headline-source").textContent = useFile
    ? "Rates and 95 % Wilson intervals from summary.csv; comparison from comparison.csv."
    : AGG ? "Rates recomputed from the counts of every run (95 % Wilson intervals); "
      + "comparison from comparison.csv."
      : "Recomputed in the page for the filtered runs (95 % Wilson intervals; exact McNemar).";
  const traces = OUTCOMES.map((o, j) => {
    const y = stats.map((s) => s[`${o}_rate`]);
    const lo = stats.map((s) => s[`${o}_ci_low`]);
    const hi = stats.map((s) => s[`${o}_ci_high`]);
    return {
      type: "bar", name: OUTCOME_LABEL[o], x: planners, y,
      marker: { color: OUTCOME_COLOR[o] },
      error_y: {
        type: "data", symmetric: false, visible: true,
        array: y.map((v, i) => (isNum(v) && isNum(hi[i]) ? hi[i] - v : null)),
        arrayminus: y.map((v, i) => (isNum(v) && isNum(lo[i]) ? v - lo[i] : null)),
      },
      customdata: stats.map((s, i) => [lo[i], hi[i], s.n]),
      hovertemplate: "%{x}: %{y:.3f} [%{customdata[0]:.3f}, %{customdata[1]:.3f}], n = %{customdata[2]}<extra>" + OUTCOME_LABEL[o] + "</extra>",
    };
  });
  const layout = {
    title: chartTitle("Collision and safe-stop rate (95 % Wilson intervals)"),
    barmode: "group",
    xaxis: { title: { text: "planner" }, type: "category" },
    yaxis: { title: { text: "rate (fraction of ok runs, –)" }, range: [0, 1.05] },
    margin: { t: 50 },
  };
  const promise = Plotly.react("chart-rates", traces, layout, PLOT_CONFIG);

  fillTable(document.getElementById("table-summary"),
    [[{ text: "planner" }, { text: "n ok" }, { text: "n error" }, { text: "collision rate" },
      { text: "95 % interval" }, { text: "safe-stop rate" }, { text: "95 % interval" }]],
    stats.map((s) => [
      cell("th", s.planner),
      cell("td", String(s.n), s.n),
      cell("td", String(s.n_error), s.n_error),
      cell("td", fmt(s.collision_rate), s.collision_rate),
      cell("td", `[${fmt(s.collision_ci_low)}, ${fmt(s.collision_ci_high)}]`),
      cell("td", fmt(s.safe_stop_rate), s.safe_stop_rate),
      cell("td", `[${fmt(s.safe_stop_ci_low)}, ${fmt(s.safe_stop_ci_high)}]`),
    ]));

  renderExposure(planners);

  const pairs = [];
  for (let i = 0; i < planners.length; i++) {
    for (let j = i + 1; j < planners.length; j++) {
      for (const o of OUTCOMES) {
        const a = planners[i];
        const b = planners[j];
        pairs.push(useFile || AGG
          ? D.comparison.find((r) => r.planner_a === a && r.planner_b === b && r.outcome === o)
            || D.comparison.find((r) => r.planner_a === b && r.planner_b === a && r.outcome === o)
          : pairStats(f.rows, a, b, o));
      }
    }
  }
  const shown = pairs.filter(Boolean);
  const adjusted = holm(shown.map((r) => (isNum(r.mcnemar_p) ? r.mcnemar_p : 1)));
  document.getElementById("comparison-note").textContent =
    "Each pair of planners met the same scenarios. a only: scenarios where the outcome "
    + "happened to planner a and not to planner b; b only: the reverse (the discordant pairs "
    + "McNemar's test compares). Holm p: the McNemar p-values adjusted by Holm's step-down "
    + `method over the ${shown.length} tests of this table (family-wise error rate).`;
  fillTable(document.getElementById("table-comparison"),
    [["planner a", "planner b", "outcome", "n pairs", "rate a", "rate b", "diff (a − b)",
      "a only", "b only", "McNemar p", "Holm p"].map((text) => ({ text }))],
    shown.map((r, i) => [
      cell("td", r.planner_a), cell("td", r.planner_b), cell("td", r.outcome),
      cell("td", String(r.n_pairs), r.n_pairs),
      cell("td", fmt(r.rate_a), r.rate_a), cell("td", fmt(r.rate_b), r.rate_b),
      cell("td", fmt(r.diff), r.diff),
      cell("td", String(r.a_only), r.a_only), cell("td", String(r.b_only), r.b_only),
      cell("td", fmtP(r.mcnemar_p), r.mcnemar_p),
      cell("td", fmtP(adjusted[i]), adjusted[i]),
    ]));
  return [promise];
}

// ------------------------------------------------------------------ outcome maps
function binIndex(param, v) {
  const b = D.bins[param];
  if (b.kind === "discrete") return b.values.findIndex((x) => x === v);
  if (!isNum(v)) return -1;
  // half-open [e_i, e_i+1), the last bin closed; values beyond the ends count in the end bins
  const e = b.edges;
  for (let i = e.length - 2; i >= 1; i--) if (v >= e[i]) return i;
  return 0;
}

function mapGrid(rows, planner, xp, yp, outcome) {
  const xl = D.bins[xp].labels;
  const yl = yp ? D.bins[yp].labels : ["all"];
  let k = yl.map(() => xl.map(() => 0));
  let n = yl.map(() => xl.map(() => 0));
  if (AGG) {
    const cells = AGG.maps[xp][yp || ""][planner];
    k = cells[outcome];
    n = cells.n;
    rows = [];
  }
  for (const r of rows) {
    if (r.planner !== planner || r.status !== "ok") continue;
    const xi = binIndex(xp, r[xp]);
    const yi = yp ? binIndex(yp, r[yp]) : 0;
    if (xi < 0 || yi < 0) continue;
    n[yi][xi] += 1;
    if (r[outcome] === true) k[yi][xi] += 1;
  }
  const z = n.map((row, yi) => row.map((m, xi) => (m ? k[yi][xi] / m : null)));
  const text = n.map((row, yi) => row.map((m, xi) => (m ? `${k[yi][xi]}/${m}` : "")));
  return { x: xl, y: yl, z, text };
}

function renderMaps(f) {
  const grid = document.getElementById("map-grid");
  const note = document.getElementById("maps-note");
  if (D.swept.length === 0) {
    note.textContent = "No scenario parameter varies in this batch.";
    grid.replaceChildren();
    return [];
  }
  const xp = document.getElementById("map-x").value;
  let yp = document.getElementById("map-y").value || null;
  if (yp === xp) yp = null;
  const outcome = document.getElementById("map-outcome").value;
  note.textContent = "Cells: " + OUTCOME_LABEL[outcome] + " of the ok runs in the cell (k/n). "
    + "Continuous parameters in equal-width bins over the batch's range."
    + (AGG ? ` Counted over all ${D.n_runs} runs when the page was built.` : "");
  const planners = visiblePlanners();
  const wanted = planners.map((p) => `map-${D.planners.indexOf(p)}`);
  for (const child of [...grid.children]) {
    if (!wanted.includes(child.id)) { Plotly.purge(child); child.remove(); }
  }
  const promises = [];
  planners.forEach((p, i) => {
    let div = document.getElementById(wanted[i]);
    if (!div) {
      div = document.createElement("div");
      div.id = wanted[i];
      div.className = "chart";
      div.dataset.planner = p;
      grid.appendChild(div);
    }
    const g = mapGrid(f.rows, p, xp, yp, outcome);
    const trace = {
      type: "heatmap", x: g.x, y: g.y, z: g.z, text: g.text, texttemplate: "%{text}",
      zmin: 0, zmax: 1, colorscale: outcome === "collision" ? "Reds" : "Greens",
      colorbar: { title: { text: "rate (–)" } }, hoverongaps: false,
      hovertemplate: "%{x} / %{y}: %{z:.3f} (%{text})<extra></extra>",
    };
    const layout = {
      title: chartTitle(`${p}: ${OUTCOME_LABEL[outcome]}`),
      xaxis: { title: { text: label(xp) }, type: "category", automargin: true },
      yaxis: { title: { text: yp ? label(yp) : "" }, type: "category", automargin: true },
      margin: { t: 45 },
    };
    promises.push(Plotly.react(div, [trace], layout, PLOT_CONFIG));
  });
  return promises;
}

// ------------------------------------------------------------------ reference drivers
// Per scenario, the planner's and the reference's outcome (1 collided, 0 not, null no ok
// run), as build.reference_panel embeds them; the counts are summary.csv's
// preventable_by_<ref>_* (the planner collides, the reference does not) and
// beyond_<ref>_* (the reference collides; avoided: the planner does not).
const REF_CATEGORIES = [
  { label: "only the planner collides (preventable)", color: "#d62728", a: 1, b: 0, size: 8 },
  { label: "only the reference collides (beyond it)", color: "#1f77b4", a: 0, b: 1, size: 8 },
  { label: "both collide", color: "#222222", a: 1, b: 1, size: 6 },
  { label: "neither collides", color: "#c7c7c7", a: 0, b: 0, size: 4 },
];

function renderReferences() {
  const R = D.references;
  if (!R) return [];
  const planner = document.getElementById("ref-planner").value;
  const ref = document.getElementById("ref-reference").value;
  const xp = document.getElementById("ref-x").value || null;
  let yp = document.getElementById("ref-y").value || null;
  if (yp === xp) yp = null;
  const S = R.scenarios;
  const a = R.codes[planner];
  const b = R.codes[ref];
  const xOf = (i) => (xp ? S[xp][i] : S.scenario_index[i]);
  const yOf = (i) => (yp ? S[yp][i] : (xp ? S.scenario_index[i] : 0));
  const traces = REF_CATEGORIES.map((c) => {
    const idx = S.scenario_index.map((_, i) => i).filter((i) => a[i] === c.a && b[i] === c.b);
    return {
      type: "scatter", mode: "markers", name: `${c.label}: ${idx.length}`,
      x: idx.map(xOf), y: idx.map(yOf),
      marker: { color: c.color, size: c.size, opacity: c.a || c.b ? 0.9 : 0.5 },
      customdata: idx.map((i) => S.scenario_index[i]),
      hovertemplate: `scenario %{customdata}: %{x}, %{y}<extra>${c.label}</extra>`,
    };
  });
  const layout = {
    title: chartTitle(`${planner} against ${ref}: where each collides (every scenario)`),
    xaxis: { title: { text: xp ? label(xp) : "scenario index" }, automargin: true },
    yaxis: { title: { text: yp ? label(yp) : (xp ? "scenario index" : "") }, automargin: true },
    legend: { orientation: "h", y: -0.2 },
    margin: { t: 50 },
  };
  const promise = Plotly.react("chart-reference", traces, layout, PLOT_CONFIG);

  const rows = R.pairs.map((r) => [
    cell("th", r.planner), cell("td", r.reference),
    cell("td", String(r.preventable_n), r.preventable_n),
    cell("td", String(r.preventable_collisions), r.preventable_collisions),
    cell("td", fmt(r.preventable_n ? r.preventable_collisions / r.preventable_n : null)),
    cell("td", `[${fmt(r.preventable_ci[0])}, ${fmt(r.preventable_ci[1])}]`),
    cell("td", String(r.beyond_n), r.beyond_n),
    cell("td", String(r.beyond_avoided), r.beyond_avoided),
    cell("td", fmt(r.beyond_n ? r.beyond_avoided / r.beyond_n : null)),
    cell("td", `[${fmt(r.beyond_ci[0])}, ${fmt(r.beyond_ci[1])}]`),
    cell("td", String(r.both), r.both),
  ]);
  const pre = "preventable_by_r157_formula";
  const beyond = "beyond_r157_formula";
  for (const p of D.planners.filter((q) => !R.references.includes(q))) {
    const s = D.summary.find((r) => r.planner === p && r.group === "all");
    if (!s || !(`${pre}_n` in s)) continue;
    rows.push([
      cell("th", p), cell("td", "R157 formula"),
      cell("td", String(s[`${pre}_n`]), s[`${pre}_n`]),
      cell("td", String(s[`${pre}_collisions`]), s[`${pre}_collisions`]),
      cell("td", fmt(s[`${pre}_collision_rate`])),
      cell("td", `[${fmt(s[`${pre}_collision_ci_low`])}, ${fmt(s[`${pre}_collision_ci_high`])}]`),
      cell("td", String(s[`${beyond}_n`]), s[`${beyond}_n`]),
      cell("td", String(s[`${beyond}_avoided`]), s[`${beyond}_avoided`]),
      cell("td", fmt(s[`${beyond}_avoided_rate`])),
      cell("td", `[${fmt(s[`${beyond}_avoided_ci_low`])}, ${fmt(s[`${beyond}_avoided_ci_high`])}]`),
      cell("td", String(s[`${beyond}_n`] - s[`${beyond}_avoided`])),
    ]);
  }
  fillTable(document.getElementById("table-reference"),
    [["planner", "reference", "preventable n", "collisions there", "rate", "95 % interval",
      "reference collided n", "avoided there", "rate", "95 % interval", "both collide"]
      .map((text) => ({ text }))],
    rows);
  return [promise];
}

function buildReferenceControls() {
  const R = D.references;
  if (!R) return;
  document.getElementById("references").hidden = false;
  document.getElementById("references-note").textContent =
    "Every scenario of the batch (the filters above do not apply here), placed by two swept "
    + "parameters and coloured by who collided: the planner where the reference driver did "
    + "not (the collisions R157 wants at zero), the reference where the planner did not "
    + "(what the planner does beyond it), both, or neither. Table: the counts of summary.csv's "
    + "all rows (preventable_by_<ref>_*, beyond_<ref>_*) with 95 % Wilson intervals; "
    + "R157 formula: the regulation's verdict of each cut-in (r157_formula_preventable)."
    + (R.shown < R.total ? ` The chart draws ${R.shown} of the ${R.total} scenarios, those `
      + "where someone collided first; the table counts every scenario." : "");
  const fill = (id, values, labels) => {
    const s = document.getElementById(id);
    values.forEach((v, i) => {
      const o = document.createElement("option");
      o.value = v;
      o.textContent = labels ? labels[i] : v;
      s.appendChild(o);
    });
    return s;
  };
  fill("ref-planner", D.planners.filter((p) => !R.references.includes(p)));
  fill("ref-reference", R.references);
  const params = ["", ...D.swept];
  const names = ["(scenario index)", ...D.swept.map(label)];
  const xs = fill("ref-x", params, names);
  const ys = fill("ref-y", params, names);
  const has = (p) => D.swept.includes(p);
  let pair = [D.swept[0] || "", D.swept[1] || ""];
  for (const [a, b] of [["gap_m", "lat_speed_mps"], ["ego_speed_mps", "cutter_rel_speed_mps"]]) {
    if (has(a) && has(b)) { pair = [a, b]; break; }
  }
  xs.value = pair[0];
  ys.value = pair[1];
  for (const id of ["ref-planner", "ref-reference", "ref-x", "ref-y"]) {
    document.getElementById(id).addEventListener("change", () => { track(renderReferences()); });
  }
}

// ------------------------------------------------------------------ distributions
function renderDistributions(f) {
  const grid = document.getElementById("dist-grid");
  const planners = visiblePlanners();
  const notes = [];
  const promises = D.metrics.map((m) => {
    const id = `dist-${m}`;
    let div = document.getElementById(id);
    if (!div) {
      div = document.createElement("div");
      div.id = id;
      div.className = "chart";
      grid.appendChild(div);
    }
    if (AGG) return renderBoxesFromStats(div, m, planners, notes);
    const traces = planners.map((p) => {
      const y = f.rows.filter((r) => r.planner === p && r.status === "ok" && isNum(r[m]))
        .map((r) => r[m]);
      return {
        type: "box", name: p, y, marker: { color: colorOf(p) },
        boxpoints: y.length <= 300 ? "all" : "outliers", jitter: 0.4, pointpos: 0,
        boxmean: true,
      };
    });
    const layout = {
      title: chartTitle(label(m)), showlegend: false,
      xaxis: { title: { text: "planner" }, type: "category" },
      yaxis: { title: { text: label(m) } }, margin: { t: 45 },
    };
    if (m === "min_ttc_s") {
      const all = traces.flatMap((t) => t.y);
      const above = all.filter((v) => v > D.ttc_clip_s).length;
      div.dataset.clipped = String(above);
      if (above > 0) {
        layout.yaxis.range = [Math.min(0, minOf(all, 0)), D.ttc_clip_s];
        const text = `${above} of ${all.length} runs above ${D.ttc_clip_s} s (not closing in) `
          + "lie above the chart; the boxes use every run.";
        layout.annotations = [{ text, xref: "paper", yref: "paper", x: 0, y: 1.0,
          xanchor: "left", yanchor: "bottom", showarrow: false, font: { size: 10 } }];
        layout.margin = { t: 60 };
        notes.push(`${label(m)}: ${text}`);
      }
    }
    return Plotly.react(div, traces, layout, PLOT_CONFIG);
  });
  document.getElementById("dist-note").textContent = notes.join(" ");
  return promises;
}

// box plots of an aggregated page: the build's quartiles, whiskers and means of every ok run
function renderBoxesFromStats(div, m, planners, notes) {
  const traces = planners.filter((p) => AGG.boxes[m][p]).map((p) => {
    const b = AGG.boxes[m][p];
    return {
      type: "box", name: p, x: [p], q1: [b.q1], median: [b.median], q3: [b.q3],
      lowerfence: [b.lowerfence], upperfence: [b.upperfence], mean: [b.mean],
      marker: { color: colorOf(p) }, boxpoints: false,
      hovertemplate: `${p}: n = ${b.n}, min ${fmt(b.min)}, max ${fmt(b.max)}<extra></extra>`,
    };
  });
  const layout = {
    title: chartTitle(label(m)), showlegend: false,
    xaxis: { title: { text: "planner" }, type: "category" },
    yaxis: { title: { text: label(m) } }, margin: { t: 45 },
  };
  if (m === "min_ttc_s") {
    const above = AGG.ttc_above_clip;
    const total = planners.reduce((s, p) => s + (AGG.boxes[m][p] ? AGG.boxes[m][p].n : 0), 0);
    div.dataset.clipped = String(above);
    if (above > 0) {
      layout.yaxis.range = [Math.min(0, isNum(AGG.ttc_min) ? AGG.ttc_min : 0), D.ttc_clip_s];
      const text = `${above} of ${total} runs above ${D.ttc_clip_s} s (not closing in) `
        + "lie above the chart; the boxes use every run.";
      layout.annotations = [{ text, xref: "paper", yref: "paper", x: 0, y: 1.0,
        xanchor: "left", yanchor: "bottom", showarrow: false, font: { size: 10 } }];
      layout.margin = { t: 60 };
      notes.push(`${label(m)}: ${text}`);
    }
  }
  return Plotly.react(div, traces, layout, PLOT_CONFIG);
}

// ------------------------------------------------------------------ run table
const TABLE_COLUMNS = ["impact_speed_mps", "min_distance_m", "min_ttc_s"];
function outcomeText(row) {
  return row.status !== "ok" ? "error" : String(row.outcome || "").replace(/_/g, " ");
}

function renderRunTable(f) {
  const passing = new Set(f.rows.map((r) => r.run_id));
  const order = D.table_order.map((i) => ROWS[i]).filter((r) => passing.has(r.run_id));
  const pages = Math.max(1, Math.ceil(order.length / TABLE_PAGE_ROWS));
  STATE.page = Math.min(Math.max(0, STATE.page), pages - 1);
  const rows = order.slice(STATE.page * TABLE_PAGE_ROWS, (STATE.page + 1) * TABLE_PAGE_ROWS);
  const kind = new Map(D.row_kind.map((k, i) => [D.runs.run_id[i], k]));
  const header = ["run", "planner", "outcome", ...TABLE_COLUMNS.map(label), ...D.swept.map(label)];
  if (AGG) header.push("shown as");
  fillTable(document.getElementById("table-runs"), [header.map((text) => ({ text }))],
    rows.map((r) => {
      const cells = [cell("td", r.run_id), cell("td", r.planner), cell("td", outcomeText(r)),
        ...TABLE_COLUMNS.map((c) => cell("td", fmt(r[c], 2), r[c])),
        ...D.swept.map((c) => (isNum(r[c]) ? cell("td", fmt(r[c], 3), r[c]) : cell("td", String(r[c]))))];
      if (AGG) cells.push(cell("td", kind.get(r.run_id) || ""));
      return cells;
    }));
  document.getElementById("runs-page").textContent = `page ${STATE.page + 1} of ${pages}`;
  document.getElementById("runs-prev").disabled = STATE.page === 0;
  document.getElementById("runs-next").disabled = STATE.page >= pages - 1;
  const worst = D.row_kind.filter((k) => k === "worst").length;
  const sample = D.row_kind.filter((k) => k === "sample").length;
  document.getElementById("runs-note").textContent = AGG
    ? `${ROWS.length} of the batch's ${D.n_runs} runs, worst first (collisions by impact speed, `
      + `errors, no safe stop, then by smallest distance and TTC): the ${worst} worst runs of `
      + `the batch, its traced runs the explorer draws, and a seeded sample of ${sample} `
      + `(${order.length} of them pass the planner filter). Every run is in runs.csv.`
    : `${order.length} runs pass the filters, worst first (collisions by impact speed, errors, `
      + "no safe stop, then by smallest distance and TTC).";
}

function buildRunTableControls() {
  document.getElementById("runs-prev").addEventListener("click", () => {
    STATE.page -= 1; renderRunTable(filtered());
  });
  document.getElementById("runs-next").addEventListener("click", () => {
    STATE.page += 1; renderRunTable(filtered());
  });
}

// ------------------------------------------------------------------ paper table
function renderPaper(f) {
  const section = document.getElementById("paper");
  section.hidden = !D.paper_table;
  if (!D.paper_table) return;
  const speeds = [...new Set(f.rows.map((r) => r.ego_speed_mps))].sort((a, b) => a - b);
  const header = [
    [{ text: "planner", rowspan: 2 }].concat(
      speeds.map((v) => ({ text: `ego speed ${v} m/s`, colspan: 4 }))),
    speeds.flatMap(() => ["AC (1/m)", "RT (s)", "CA", "SS"].map((text) => ({ text }))),
  ];
  const body = visiblePlanners().map((p) => {
    const cells = [cell("th", p)];
    for (const v of speeds) {
      const r = f.rows.find((x) => x.planner === p && x.ego_speed_mps === v);
      if (!r) {
        for (let i = 0; i < 4; i++) cells.push(cell("td", "–"));
      } else if (r.status !== "ok") {
        for (let i = 0; i < 4; i++) cells.push(cell("td", "error", null));
      } else {
        const ca = !r.collision;
        cells.push(cell("td", isNum(r.avg_curvature_1pm) ? r.avg_curvature_1pm.toExponential(1) : "–",
          r.avg_curvature_1pm));
        cells.push(cell("td", fmt(r.response_time_s, 2), r.response_time_s));
        cells.push(cell("td", ca ? "yes" : "no", ca, ca ? "yes" : "no"));
        cells.push(cell("td", r.safe_stop ? "yes" : "no", r.safe_stop, r.safe_stop ? "yes" : "no"));
      }
    }
    return cells;
  });
  fillTable(document.getElementById("table-paper"), header, body);
}

// ------------------------------------------------------------------ run explorer
function runLabel(row) {
  const what = row.collision ? `collision${isNum(row.impact_speed_mps) ? ` at ${row.impact_speed_mps.toFixed(1)} m/s` : ""}`
    : row.status !== "ok" ? "error" : row.safe_stop ? "safe stop" : "no safe stop";
  return `${row.run_id} (${what})`;
}

function renderExplorerOptions(f) {
  const select = document.getElementById("select-run");
  const passing = new Set(f.rows.map((r) => r.run_id));
  // worst first: the order the traces were embedded in
  const ids = D.trace_order.filter((id) => passing.has(id));
  const current = select.value;
  select.replaceChildren(...ids.map((id) => {
    const o = document.createElement("option");
    o.value = id;
    o.textContent = runLabel(ROWS.find((r) => r.run_id === id));
    return o;
  }));
  const note = document.getElementById("explorer-note");
  const total = D.trace_order.length;
  note.textContent = total === 0 ? "No traces in this results folder."
    : `${ids.length} of ${total} traced runs pass the filters, worst first (collisions by `
      + "impact speed, errors, no safe stop, then by smallest distance). Body outlines every "
      + `${FOOTPRINT_EVERY_S} s; the slider places every vehicle at one time.`;
  const slider = document.getElementById("time-slider");
  if (ids.length === 0) {
    for (const id of ["chart-path", "chart-signals", "chart-gap"]) Plotly.purge(id);
    document.getElementById("run-info").textContent = "";
    slider.disabled = true;
    return [];
  }
  slider.disabled = false;
  const keep = ids.includes(current);
  select.value = keep ? current : ids[0];
  return renderRun(select.value, keep ? Number(slider.value) : null);
}

function traceRows(tr) {
  return tr.t_s.map((_, i) => {
    const r = {};
    for (const c of Object.keys(tr)) r[c] = tr[c][i];
    return r;
  });
}

// corners of a body (centre x, y, heading, length, width), closed, then a gap
function outline(r) {
  const c = Math.cos(r.heading_rad || 0);
  const s = Math.sin(r.heading_rad || 0);
  const hl = (r.length_m || 0) / 2;
  const hw = (r.width_m || 0) / 2;
  const xs = [];
  const ys = [];
  for (const [a, b] of [[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw], [hl, hw]]) {
    xs.push(r.x_m + a * c - b * s);
    ys.push(r.y_m + a * s + b * c);
  }
  xs.push(null);
  ys.push(null);
  return [xs, ys];
}

function outlines(rows) {
  const x = [];
  const y = [];
  for (const r of rows) {
    if (!isNum(r.x_m) || !isNum(r.y_m)) continue;
    const [xs, ys] = outline(r);
    x.push(...xs);
    y.push(...ys);
  }
  return { x, y };
}

// the row of `rows` (sorted by t_s) at the last step at or before t (else the first)
function atTime(rows, t) {
  let best = rows[0];
  for (const r of rows) { if (r.t_s <= t + 1e-9) best = r; else break; }
  return best;
}

function everySeconds(rows, dt) {
  const out = [];
  let next = -Infinity;
  for (const r of rows) {
    if (r.t_s >= next - 1e-9) { out.push(r); next = r.t_s + dt; }
  }
  return out;
}

// gap (front of the ego to the rear of the cutter, along x) and TTC (gap over closing speed)
function gapSeries(ego, cutter) {
  const byT = new Map(cutter.map((r) => [r.t_s, r]));
  return ego.map((e) => {
    const c = byT.get(e.t_s);
    if (!c) return { t: e.t_s, gap: null, ttc: null };
    const gap = (c.x_m - c.length_m / 2) - (e.x_m + e.length_m / 2);
    const closing = e.speed_mps * Math.cos(e.heading_rad || 0)
      - c.speed_mps * Math.cos(c.heading_rad || 0);
    return { t: e.t_s, gap, ttc: gap > 0 && closing > 0 ? gap / closing : null };
  });
}

function timeLines(row) {
  const lines = [];
  if (isNum(row.trigger_time_s)) lines.push({ t: row.trigger_time_s, name: "trigger", color: "#1f77b4" });
  if (row.collision && isNum(row.collision_time_s)) {
    lines.push({ t: row.collision_time_s, name: "collision", color: OUTCOME_COLOR.collision });
  }
  return lines;
}

function renderRun(runId, timeIndex) {
  const row = ROWS.find((r) => r.run_id === runId);
  const rows = traceRows(D.traces[runId]);
  const ego = rows.filter((r) => r.role === "ego");
  const times = ego.map((r) => r.t_s);
  const slider = document.getElementById("time-slider");
  slider.max = String(Math.max(0, times.length - 1));
  const ti = timeIndex === null || timeIndex === undefined || timeIndex > times.length - 1
    ? times.length - 1 : timeIndex;
  slider.value = String(ti);
  const tNow = times[ti];
  document.getElementById("time-value").textContent = `t = ${fmt(tNow, 2)} s`;
  const events = [];
  if (isNum(row.trigger_time_s)) events.push(`trigger at ${fmt(row.trigger_time_s, 2)} s`);
  if (row.collision && isNum(row.collision_time_s)) {
    events.push(`collision at ${fmt(row.collision_time_s, 2)} s with ${row.collision_with || "?"}`);
  }
  document.getElementById("run-info").textContent =
    `planner ${row.planner}, status ${row.status}, end ${row.end_reason || "–"}, `
    + `collision ${row.collision ? "yes" : "no"}, safe stop ${row.safe_stop ? "yes" : "no"}`
    + (events.length ? `; ${events.join(", ")}` : "");

  const byVehicle = new Map();
  for (const r of rows) {
    if (r.role === "ego") continue;
    if (!byVehicle.has(r.vehicle_id)) byVehicle.set(r.vehicle_id, []);
    byVehicle.get(r.vehicle_id).push(r);
  }
  const egoColor = colorOf(row.planner);
  const traces = [{
    type: "scatter", mode: "lines", name: `ego (${row.planner})`, x: ego.map((r) => r.x_m),
    y: ego.map((r) => r.y_m), line: { color: egoColor, width: 3 },
  }];
  const egoBodies = outlines(everySeconds(ego, FOOTPRINT_EVERY_S));
  traces.push({
    type: "scatter", mode: "lines", name: `ego outline every ${FOOTPRINT_EVERY_S} s`,
    meta: "footprints-ego", x: egoBodies.x, y: egoBodies.y, fill: "toself",
    fillcolor: "rgba(31,119,180,0.08)", line: { color: egoColor, width: 1 }, hoverinfo: "skip",
  });
  let trafficLegend = true;
  const cutterRows = [];
  for (const [vid, vr] of byVehicle) {
    const cutter = vr[0].role === "cutter";
    if (cutter) cutterRows.push(...vr);
    traces.push({
      type: "scatter", mode: "lines", name: cutter ? (vid === "cutter" ? "cutter" : `cutter ${vid}`) : "traffic",
      legendgroup: cutter ? vid : "traffic", showlegend: cutter || trafficLegend,
      x: vr.map((r) => r.x_m), y: vr.map((r) => r.y_m),
      line: cutter ? { color: CUTTER_COLOR, width: 2, dash: "dash" } : { color: "#aaa", width: 1 },
    });
    if (cutter) {
      const b = outlines(everySeconds(vr, FOOTPRINT_EVERY_S));
      traces.push({
        type: "scatter", mode: "lines", name: `cutter outline every ${FOOTPRINT_EVERY_S} s`,
        meta: "footprints-cutter", legendgroup: vid, x: b.x, y: b.y, fill: "toself",
        fillcolor: "rgba(255,127,14,0.08)", line: { color: CUTTER_COLOR, width: 1 },
        hoverinfo: "skip",
      });
    }
    if (!cutter) trafficLegend = false;
  }
  // every vehicle at the slider's time
  const now = [atTime(ego, tNow)];
  for (const vr of byVehicle.values()) {
    const r = vr.find((x) => Math.abs(x.t_s - tNow) < 1e-9);
    if (r) now.push(r);
  }
  const nowBodies = outlines(now);
  traces.push({
    type: "scatter", mode: "lines", name: `bodies at t = ${fmt(tNow, 2)} s`, meta: "bodies-now",
    x: nowBodies.x, y: nowBodies.y, fill: "toself", fillcolor: "rgba(0,0,0,0.25)",
    line: { color: "#000", width: 1.5 },
  });
  if (isNum(row.trigger_time_s) && ego.length) {
    const r = atTime(ego, row.trigger_time_s);
    traces.push({ type: "scatter", mode: "markers", name: `trigger (t = ${fmt(row.trigger_time_s, 2)} s)`,
      meta: "trigger", x: [r.x_m], y: [r.y_m],
      marker: { symbol: "triangle-up", size: 13, color: "#1f77b4", line: { color: "#000", width: 1 } } });
  }
  if (row.collision && isNum(row.collision_time_s) && ego.length) {
    const r = atTime(ego, row.collision_time_s);
    traces.push({ type: "scatter", mode: "markers", name: `ego at collision (t = ${fmt(row.collision_time_s, 2)} s)`,
      meta: "collision", x: [r.x_m], y: [r.y_m],
      marker: { symbol: "x", size: 14, color: OUTCOME_COLOR.collision, line: { color: "#000", width: 1 } } });
  }
  if (isNum(row.stop_x_m) && isNum(row.stop_y_m)) {
    traces.push({ type: "scatter", mode: "markers", name: "stop point", meta: "stop",
      x: [row.stop_x_m], y: [row.stop_y_m], marker: { symbol: "square", size: 10, color: "#000" } });
  }
  const xs = rows.map((r) => r.x_m).filter(isNum);
  const x0 = minOf(xs);
  const x1 = maxOf(xs);
  const edges = [0];
  for (const w of D.lane_widths_m[row.network]) edges.push(edges[edges.length - 1] + w);
  const sw = isNum(row.shoulder_width_m) ? row.shoulder_width_m : 0;
  const ys = rows.map((r) => r.y_m).filter(isNum);
  const lowY = minOf(ys, -sw);
  const highY = maxOf(ys, edges[edges.length - 1]);
  const shapes = [{
    type: "rect", name: "shoulder", xref: "x", yref: "y", x0, x1, y0: -sw, y1: 0,
    fillcolor: "rgba(120,120,120,0.18)", line: { width: 0 }, layer: "below",
  }, {
    type: "line", name: "pavement edge", xref: "x", yref: "y", x0, x1, y0: -sw, y1: -sw,
    line: { color: "#444", width: 1 },
  }];
  edges.forEach((y, i) => {
    const outer = i === 0 || i === edges.length - 1;
    shapes.push({
      type: "line", name: outer ? "road edge" : "lane divider", xref: "x", yref: "y",
      x0, x1, y0: y, y1: y, line: { color: "#444", width: outer ? 1.5 : 1, dash: outer ? "solid" : "dash" },
    });
  });
  const pathLayout = {
    title: chartTitle(`Path of ${runId}`),
    xaxis: { title: { text: label("x_m") } },
    yaxis: { title: { text: label("y_m") }, range: [lowY - 1, highY + 1] },
    shapes, margin: { t: 45, b: 110 }, legend: { orientation: "h", y: -0.3 },
  };
  const p1 = Plotly.react("chart-path", traces, pathLayout, PLOT_CONFIG);

  const marks = timeLines(row).concat([{ t: tNow, name: "slider", color: "#000", dash: "dot" }]);
  const vlines = marks.map((m) => ({
    type: "line", name: m.name, xref: "x", yref: "paper", x0: m.t, x1: m.t, y0: 0, y1: 1,
    line: { color: m.color, width: 1.5, dash: m.dash || "dash" },
  }));
  const signals = [["steer_rad", "y"], ["speed_mps", "y2"], ["ay_mps2", "y3"]].map(
    ([c, ax]) => ({ type: "scatter", mode: "lines", name: c, x: times, y: ego.map((r) => r[c]),
      xaxis: "x", yaxis: ax, line: { color: egoColor } }));
  const sigLayout = {
    title: chartTitle(`Ego signals of ${runId} (dashed: trigger, collision; dotted: slider)`),
    grid: { rows: 3, columns: 1, pattern: "coupled", roworder: "top to bottom" },
    xaxis: { title: { text: label("t_s") } },
    yaxis: { title: { text: label("steer_rad") } },
    yaxis2: { title: { text: label("speed_mps") } },
    yaxis3: { title: { text: label("ay_mps2") } },
    shapes: vlines, showlegend: false, margin: { t: 45 },
  };
  const p2 = Plotly.react("chart-signals", signals, sigLayout, PLOT_CONFIG);

  const g = gapSeries(ego, cutterRows.sort((a, b) => a.t_s - b.t_s));
  const ttcs = g.map((r) => r.ttc).filter(isNum);
  const gapTraces = [
    { type: "scatter", mode: "lines", name: "gap", meta: "gap", x: g.map((r) => r.t), y: g.map((r) => r.gap),
      xaxis: "x", yaxis: "y", line: { color: CUTTER_COLOR } },
    { type: "scatter", mode: "lines", name: "TTC", meta: "ttc", x: g.map((r) => r.t), y: g.map((r) => r.ttc),
      xaxis: "x", yaxis: "y2", line: { color: CUTTER_COLOR }, connectgaps: false },
  ];
  const ttcTop = ttcs.length && maxOf(ttcs) > D.ttc_clip_s ? D.ttc_clip_s : null;
  const gapLayout = {
    title: chartTitle(cutterRows.length
      ? `Gap (ego front to cutter rear, along x) and TTC (gap / closing speed) in ${runId}`
      + (ttcTop ? ` (TTC clipped at ${D.ttc_clip_s} s)` : "") : `No cutter in the trace of ${runId}`),
    grid: { rows: 2, columns: 1, pattern: "coupled", roworder: "top to bottom" },
    xaxis: { title: { text: label("t_s") } },
    yaxis: { title: { text: label("gap_to_cutter_m") } },
    yaxis2: { title: { text: label("ttc_to_cutter_s") }, rangemode: "tozero",
      ...(ttcTop ? { range: [0, ttcTop] } : {}) },
    shapes: vlines, showlegend: false, margin: { t: 45 },
  };
  const p3 = Plotly.react("chart-gap", gapTraces, gapLayout, PLOT_CONFIG);
  return [p1, p2, p3];
}

// ------------------------------------------------------------------ filters and set-up
function buildFilters() {
  const box = document.getElementById("filter-planners");
  D.planners.forEach((p, i) => {
    const lab = document.createElement("label");
    const input = document.createElement("input");
    input.type = "checkbox";
    input.id = `filter-planner-${i}`;
    input.dataset.planner = p;
    input.checked = true;
    input.addEventListener("change", () => {
      if (input.checked) STATE.planners.add(p); else STATE.planners.delete(p);
      render();
    });
    lab.append(input, " " + p);
    box.appendChild(lab);
  });
  const params = document.getElementById("filter-params");
  if (AGG) {
    const note = document.createElement("p");
    note.className = "meta";
    note.id = "filter-params-note";
    note.textContent = `The batch holds ${D.n_runs} runs: the charts draw counts of every run `
      + "made when the page was built, so only the planner filter applies. The outcome maps "
      + "split the runs by parameter; runs.csv holds every run.";
    params.appendChild(note);
  }
  for (const p of AGG ? [] : D.swept) {
    const fs = document.createElement("fieldset");
    const legend = document.createElement("legend");
    legend.textContent = label(p);
    fs.appendChild(legend);
    const values = ROWS.map((r) => r[p]);
    if (values.every((v) => v === null || typeof v === "number")) {
      const nums = values.filter(isNum);
      // shown rounded to a hundredth of the range, widened so every run stays inside
      const r = roundedRange(minOf(nums), maxOf(nums));
      const lo = r.lo;
      const hi = r.hi;
      STATE.ranges[p] = { min: lo, max: hi, lo, hi };
      for (const [end, v] of [["min", lo], ["max", hi]]) {
        const lab = document.createElement("label");
        const input = document.createElement("input");
        input.type = "number";
        input.step = "any";
        input.id = `filter-${p}-${end}`;
        input.value = v.toFixed(r.decimals);
        input.dataset.default = input.value;
        input.addEventListener("change", () => {
          const x = parseFloat(input.value);
          STATE.ranges[p][end] = Number.isFinite(x) ? x : (end === "min" ? -Infinity : Infinity);
          render();
        });
        lab.append(end + " ", input);
        fs.appendChild(lab);
      }
    } else {
      const distinct = [...new Set(values.map(String))].sort();
      STATE.choices[p] = new Set(distinct);
      distinct.forEach((v, i) => {
        const lab = document.createElement("label");
        const input = document.createElement("input");
        input.type = "checkbox";
        input.id = `filter-${p}-${i}`;
        input.dataset.value = v;
        input.checked = true;
        input.addEventListener("change", () => {
          if (input.checked) STATE.choices[p].add(v); else STATE.choices[p].delete(v);
          render();
        });
        lab.append(input, " " + v);
        fs.appendChild(lab);
      });
    }
    params.appendChild(fs);
  }
  document.getElementById("filter-reset").addEventListener("click", () => {
    STATE.planners = new Set(D.planners);
    for (const input of document.querySelectorAll("#filters input")) {
      if (input.type === "checkbox") input.checked = true;
      else input.value = input.dataset.default;
    }
    for (const r of Object.values(STATE.ranges)) { r.min = r.lo; r.max = r.hi; }
    for (const p of Object.keys(STATE.choices)) {
      STATE.choices[p] = new Set(ROWS.map((r) => String(r[p])));
    }
    render();
  });
}

function buildMapControls() {
  const xs = document.getElementById("map-x");
  const ys = document.getElementById("map-y");
  const none = document.createElement("option");
  none.value = "";
  none.textContent = "(none)";
  ys.appendChild(none);
  for (const p of D.swept) {
    for (const s of [xs, ys]) {
      const o = document.createElement("option");
      o.value = p;
      o.textContent = label(p);
      s.appendChild(o);
    }
  }
  const has = (p) => D.swept.includes(p);
  let pair = [D.swept[0], D.swept[1] || ""];
  for (const [a, b] of [["gap_m", "lat_speed_mps"], ["ego_speed_mps", "mu"]]) {
    if (has(a) && has(b)) { pair = [a, b]; break; }
  }
  if (D.swept.length) { xs.value = pair[0]; ys.value = pair[1]; }
  for (const s of [xs, ys, document.getElementById("map-outcome")]) {
    s.addEventListener("change", () => { track(renderMaps(filtered())); });
  }
  document.getElementById("select-run").addEventListener("change", (e) => {
    track(renderRun(e.target.value, null));
  });
  document.getElementById("time-slider").addEventListener("input", (e) => {
    const id = document.getElementById("select-run").value;
    if (id) track(renderRun(id, Number(e.target.value)));
  });
}

window.dashboardRenders = 0;
function track(promises) {
  return Promise.all(promises || []).then(() => { window.dashboardRenders += 1; });
}

function render() {
  const f = filtered();
  const shownRuns = AGG ? visiblePlanners().reduce((s, p) => s + AGG.counts[p].n, 0)
    : f.rows.length;
  document.getElementById("filter-count").textContent =
    `${shownRuns} of ${D.n_runs} runs shown.`;
  renderRunTable(f);
  const promises = [
    ...renderHeadline(f), ...renderOutcomeShares(f), ...renderMaps(f), ...renderDistributions(f),
    ...renderExplorerOptions(f), ...renderReferences(),
  ];
  renderPaper(f);
  return track(promises);
}

function buildHeader() {
  const m = D.meta;
  const parts = [`${D.n_runs} runs`, `planners: ${D.planners.join(", ")}`];
  if (D.swept.length) parts.push(`swept: ${D.swept.join(", ")}`);
  if (m.created_utc) parts.push(`created ${m.created_utc}`);
  if (m.spec_hash) parts.push(`spec ${String(m.spec_hash).slice(0, 12)}`);
  if (m.master_seed !== undefined) parts.push(`seed ${m.master_seed}`);
  document.getElementById("batch-meta").textContent = parts.join(" · ");
  const warn = document.getElementById("warnings");
  if (D.stale.length) {
    const div = document.createElement("div");
    div.className = "warning";
    div.id = "warning-stale";
    div.textContent = "The statistics files do not match runs.csv ("
      + D.stale.join("; ") + "): every statistic below is recomputed from runs.csv.";
    warn.appendChild(div);
  }
  const v = m.versions ? Object.entries(m.versions).map(([k, x]) => `${k} ${x}`).join(", ") : "";
  document.getElementById("notes").textContent = [
    ...D.notes, `results: ${m.results_dir}`, `built ${m.built_utc} with plotly ${m.plotly}`,
    v ? `batch versions: ${v}` : "",
  ].filter(Boolean).join(" · ");
}

buildHeader();
buildFilters();
buildMapControls();
buildReferenceControls();
buildRunTableControls();
render().then(() => { window.dashboardReady = true; });
