/* tradespace explorer: parallel coordinates, linked scatter, runs table, trajectories.
   Data: the JSON in #tradespace-data (written by tradespace.report.explorer). */
(function () {
  "use strict";
  const t0 = performance.now();
  const timings = {};
  const mark = (name) => { timings[name] = Math.round(performance.now() - t0); };
  const D = JSON.parse(document.getElementById("tradespace-data").textContent);
  const R = D.runs;
  const COLS = D.columns;
  const N = (R.key || []).length;
  const IDS = D.ids || R.key;          // a run's id: its key (several studies: study/key)
  const UNITS = D.units || {};
  const LIMITS = D.limits || [];       // [{column, values, labels}]: lines on the scatter
  const MAX_ROWS = 500;
  const okIdx = [];
  for (let i = 0; i < N; i++) if (R.status[i] === "ok") okIdx.push(i);
  // a successful run graded suspect (the store's quality column): marked everywhere
  const isSuspect = (i) => typeof (R.quality || [])[i] === "string" &&
    R.quality[i].startsWith("suspect");

  mark("parse");
  const state = { brush: {}, text: "", sortCol: null, sortDir: 1, selected: null,
                  filtered: [], shownRows: 0, trajectoryPoints: 0, ready: false, timings };
  const api = {
    data: D, state: state, nRuns: N,
    plotted: () => okIdx.length,
    filteredKeys: () => state.filtered.map((i) => R.key[i]),
    suspectKeys: () => okIdx.filter(isSuspect).map((i) => R.key[i]),
    showRun: (key) => showRun(R.key.indexOf(key)),
    colorBy: (col) => { document.getElementById("scatter-color").value = col; drawScatter(); },
  };
  window.tradespaceExplorer = api;

  document.getElementById("title").textContent = "Explorer: " + D.study;
  document.getElementById("subtitle").textContent =
    (D.description ? D.description + " — " : "") + N + " runs, " + okIdx.length +
    " successful" + (D.trajectories.stride > 1 ? "; trajectories keep every " +
    D.trajectories.stride + "th node" : "");

  // ---------------------------------------------------------------- dimensions
  const dims = D.dimensions.map((d) => {
    const raw = R[d.column];
    const dim = { column: d.column, label: d.label, short: d.short || d.label,
                  kind: d.kind, categorical: d.categorical };
    if (d.categorical) {
      const cats = [...new Set(raw.map((v) => String(v)))].sort();
      dim.categories = cats;
      dim.code = (v) => (v === null || v === undefined ? null : cats.indexOf(String(v)));
    } else {
      dim.code = (v) => (v === null || v === undefined ? null : Number(v));
    }
    dim.value = (i) => dim.code(raw[i]);
    return dim;
  });
  const dimByCol = Object.fromEntries(dims.map((d) => [d.column, d]));

  function fmt(v) {
    if (v === null || v === undefined) return "";
    if (typeof v === "number") {
      if (Number.isInteger(v)) return String(v);
      const a = Math.abs(v);
      return a !== 0 && (a < 1e-3 || a >= 1e6) ? v.toExponential(3) : String(+v.toPrecision(6));
    }
    return String(v);
  }

  // ---------------------------------------------------------------- parallel coordinates
  const pcDiv = document.getElementById("parcoords");
  const colorCol = R.dv_total_mps ? "dv_total_mps" : dims.length ? dims[dims.length - 1].column : null;
  let pc = null;

  // ---------------------------------------------------------------- filters
  const OPS = { "=": (a, b) => a === b, "==": (a, b) => a === b, "!=": (a, b) => a !== b,
                "<": (a, b) => a < b, "<=": (a, b) => a <= b, ">": (a, b) => a > b,
                ">=": (a, b) => a >= b };
  const ORDERING = new Set(["<", "<=", ">", ">="]);
  const isNumeric = (col) => R[col].some((v) => typeof v === "number");
  /* A filter is terms joined by "," or "and": "column op value" (op: = == != < <= > >=)
     or plain text (rows containing it). A term that uses an operator but does not read
     as "column op value" is not applied, and its problem is returned as the message. */
  function parseTerm(t) {
    const m = t.match(/^([A-Za-z_][A-Za-z0-9_]*)\s*(==|!=|<=|>=|=|<|>)\s*(.+)$/);
    if (!m) {
      if (/[<>=!]/.test(t)) {
        return { error: "cannot read \u201c" + t + "\u201d: write column op value, e.g. " +
                        "dv_total_mps < 900" };
      }
      const needle = t.toLowerCase();
      return { pred: (i) => COLS.some((c) => R[c][i] !== null &&
                                       String(R[c][i]).toLowerCase().includes(needle)) };
    }
    const col = m[1], op = OPS[m[2]], rawv = m[3].replace(/^["']|["']$/g, "");
    if (R[col] === undefined) {
      return { error: "unknown column \u201c" + col + "\u201d; columns: " + COLS.join(", ") };
    }
    const num = Number(rawv);
    if (ORDERING.has(m[2]) && isNumeric(col) && (rawv.trim() === "" || Number.isNaN(num))) {
      return { error: "\u201c" + rawv + "\u201d is not a number (" + col + " " + m[2] + " \u2026)" };
    }
    return { pred: (i) => {
      const v = R[col][i];
      if (v === null || v === undefined) return false;
      return typeof v === "number" && !Number.isNaN(num) ? op(v, num) : op(String(v), rawv);
    } };
  }
  function parseFilter(text) {
    const terms = text.split(/\s*(?:,|\band\b)\s*/i).map((t) => t.trim()).filter(Boolean);
    const parsed = terms.map(parseTerm);
    const errors = parsed.filter((p) => p.error).map((p) => p.error);
    state.filterError = errors.length ? "filter not applied: " + errors.join("; ") : "";
    const box = document.getElementById("filter-error");
    box.textContent = state.filterError;
    box.hidden = !state.filterError;
    document.getElementById("filter").classList.toggle("invalid", !!state.filterError);
    return errors.length ? [] : parsed.map((p) => p.pred);
  }
  function passes(i, preds) {
    for (const col in state.brush) {
      const v = dimByCol[col].value(i);
      if (v === null || Number.isNaN(v)) return false;
      if (!state.brush[col].some((r) => v >= r[0] && v <= r[1])) return false;
    }
    return preds.every((p) => p(i));
  }

  // ---------------------------------------------------------------- scatter
  const sx = document.getElementById("scatter-x"), sy = document.getElementById("scatter-y");
  const sc = document.getElementById("scatter-color");
  const withUnit = (c) => (UNITS[c] ? c + " (" + UNITS[c] + ")" : c);
  const option = (sel, value, text) => {
    const o = document.createElement("option");
    o.value = value; o.textContent = text; sel.appendChild(o);
  };
  for (const sel of [sx, sy]) for (const d of dims) option(sel, d.column, d.label);
  option(sc, "", "(none)");
  // colour by any column: the dimensions, then every other column of the table
  for (const d of dims) option(sc, d.column, d.label);
  for (const c of COLS) if (!dimByCol[c] && c !== "key") option(sc, c, withUnit(c));
  const firstParam = dims.find((d) => !d.categorical && d.kind === "parameter");
  sx.value = (firstParam || dims[0] || {}).column || "";
  sy.value = R.dv_total_mps ? "dv_total_mps" : (dims[1] || dims[0] || {}).column || "";
  const scDiv = document.getElementById("scatter");
  // Plotly reads tags (<b>, <br>, <a>, ...) and entities in hover text: every value is
  // escaped, so a solver's words are shown as written
  const hoverEscape = (v) => String(v).replace(/&/g, "&amp;").replace(/</g, "&lt;")
    .replace(/>/g, "&gt;");
  function hoverText(i) {
    return "<b>" + hoverEscape(R.key[i]) + "</b><br>" + COLS.filter((c) => c !== "key" &&
      c !== "message").map((c) => hoverEscape(c + " = " + fmt(R[c][i]))).join("<br>");
  }
  /* Marker colours of the runs ``idx`` by column ``col``: numbers as they are, text
     by its rank among the column's distinct values (named on the colour bar). */
  function colorValues(col, idx) {
    const raw = R[col];
    if (isNumeric(col)) return { values: idx.map((i) => raw[i]), ticks: null };
    const cats = [...new Set(raw.map((v) => String(v)))].sort();
    return { values: idx.map((i) => cats.indexOf(String(raw[i]))),
             ticks: { tickvals: cats.map((_, k) => k), ticktext: cats } };
  }
  function selectionMarker(idx) {
    if (!sc.value || !R[sc.value]) return { color: "#1f77b4", size: 7 };
    const cv = colorValues(sc.value, idx);
    return { color: cv.values, size: 7, colorscale: "Viridis", showscale: true,
             colorbar: Object.assign({ title: { text: withUnit(sc.value), side: "right" },
                                       thickness: 12 }, cv.ticks || {}) };
  }
  /* Dashed lines at the limits on the scatter's axes: every value of a limit on the
     axis of the peak it bounds, 0 on the axis of its margin (api.limitLines()). */
  function limitShapes(dx, dy) {
    const shapes = [], annotations = [];
    for (const [d, ax] of [[dx, "x"], [dy, "y"]]) {
      for (const l of LIMITS) {
        if (l.column !== d.column) continue;
        l.values.forEach((v, k) => {
          const line = ax === "x" ? { x0: v, x1: v, y0: 0, y1: 1, xref: "x", yref: "paper" }
            : { y0: v, y1: v, x0: 0, x1: 1, yref: "y", xref: "paper" };
          shapes.push(Object.assign({ type: "line", name: "limit:" + l.column,
                                      line: { color: "#B22222", dash: "dash", width: 1 } }, line));
          annotations.push(Object.assign({ text: l.labels[k], showarrow: false,
            font: { size: 10, color: "#B22222" } }, ax === "x"
            ? { x: v, y: 1, xref: "x", yref: "paper", yanchor: "bottom" }
            : { x: 1, y: v, xref: "paper", yref: "y", xanchor: "right", yanchor: "bottom" }));
        });
      }
    }
    return { shapes, annotations };
  }
  api.limitLines = () => ((scDiv.layout || {}).shapes || []).map((s) => ({
    name: s.name, axis: s.xref === "x" ? "x" : "y", value: s.xref === "x" ? s.x0 : s.y0 }));

  // a suspect run's point is ringed (its marker's outline), in either trace
  function ringSuspect(marker, idx) {
    marker.line = { color: idx.map((i) => (isSuspect(i) ? "#d95f02" : "rgba(0,0,0,0)")),
                    width: idx.map((i) => (isSuspect(i) ? 3 : 0)) };
    return marker;
  }
  api.suspectPlotted = () => (scDiv.data || []).flatMap((t) =>
    (t.customdata || []).filter(isSuspect).map((i) => R.key[i]));

  function drawScatter() {
    const dx = dimByCol[sx.value], dy = dimByCol[sy.value];
    if (!dx || !dy) return;
    const inSet = new Set(state.filtered);
    const pts = (sel) => {
      const idx = okIdx.filter((i) => inSet.has(i) === sel);
      return { x: idx.map((i) => dx.value(i)), y: idx.map((i) => dy.value(i)),
               customdata: idx, text: idx.map(hoverText) };
    };
    const out = pts(false), inn = pts(true);
    const axis = (d) => {
      const a = { title: { text: d.label }, zeroline: false };
      if (d.categorical) { a.tickvals = d.categories.map((_, k) => k); a.ticktext = d.categories; }
      return a;
    };
    const lim = limitShapes(dx, dy);
    Plotly.react(scDiv, [
      { type: "scattergl", mode: "markers", name: "filtered out", x: out.x, y: out.y,
        customdata: out.customdata, text: out.text, hoverinfo: "text",
        marker: ringSuspect({ color: "#c8c8c8", size: 6 }, out.customdata) },
      { type: "scattergl", mode: "markers", name: "selection", x: inn.x, y: inn.y,
        customdata: inn.customdata, text: inn.text, hoverinfo: "text",
        marker: ringSuspect(selectionMarker(inn.customdata), inn.customdata) },
    ], { margin: { l: 60, r: 10, t: 10, b: 50 }, xaxis: axis(dx), yaxis: axis(dy),
         legend: { orientation: "h", y: 1.08 }, hovermode: "closest",
         shapes: lim.shapes, annotations: lim.annotations },
    { displaylogo: false, responsive: true });
  }
  sx.addEventListener("change", drawScatter);
  sy.addEventListener("change", drawScatter);
  sc.addEventListener("change", drawScatter);

  // ---------------------------------------------------------------- table
  const thead = document.querySelector("#runs thead"), tbody = document.querySelector("#runs tbody");
  const hr = document.createElement("tr");
  COLS.forEach((c) => {
    const th = document.createElement("th");
    th.textContent = c; th.dataset.col = c;
    th.addEventListener("click", () => {
      state.sortDir = state.sortCol === c ? -state.sortDir : 1;
      state.sortCol = c; update();
    });
    hr.appendChild(th);
  });
  thead.appendChild(hr);
  function sorted(idx) {
    const c = state.sortCol;
    if (!c) return idx;
    const dir = state.sortDir;
    return idx.slice().sort((a, b) => {
      const va = R[c][a], vb = R[c][b];
      if (va === null && vb === null) return 0;
      if (va === null) return 1;
      if (vb === null) return -1;
      return (typeof va === "number" && typeof vb === "number" ? va - vb
              : String(va).localeCompare(String(vb))) * dir;
    });
  }
  function drawTable() {
    const rows = sorted(state.filtered).slice(0, MAX_ROWS);
    const frag = document.createDocumentFragment();
    for (const i of rows) {
      const tr = document.createElement("tr");
      tr.dataset.key = R.key[i];
      if (R.status[i] !== "ok") tr.className = "failed";
      else if (isSuspect(i)) { tr.className = "suspect"; tr.title = R.quality[i]; }
      if (R.key[i] === state.selected) tr.classList.add("selected");
      for (const c of COLS) {
        const td = document.createElement("td");
        const v = R[c][i];
        td.textContent = fmt(v);
        if (typeof v !== "number") td.className = "text";
        if (c === "message" && v) td.title = v;
        tr.appendChild(td);
      }
      tr.addEventListener("click", () => showRun(i));
      frag.appendChild(tr);
    }
    tbody.replaceChildren(frag);
    state.shownRows = rows.length;
    document.querySelectorAll("#runs th").forEach((th) => {
      th.classList.toggle("sorted-asc", th.dataset.col === state.sortCol && state.sortDir > 0);
      th.classList.toggle("sorted-desc", th.dataset.col === state.sortCol && state.sortDir < 0);
    });
    document.getElementById("count").textContent =
      state.filtered.length + " of " + N + " runs";
    document.getElementById("more").textContent = state.filtered.length > MAX_ROWS ?
      "showing the first " + MAX_ROWS + " rows; narrow the selection or download it as CSV" : "";
  }

  // ---------------------------------------------------------------- CSV download
  let csvUrl = null;
  function csvCell(v) {
    if (v === null || v === undefined) return "";
    const s = String(v);
    return /[",\n]/.test(s) ? '"' + s.replace(/"/g, '""') + '"' : s;
  }
  function updateDownload() {
    const lines = [COLS.join(",")];
    for (const i of sorted(state.filtered)) lines.push(COLS.map((c) => csvCell(R[c][i])).join(","));
    if (csvUrl) URL.revokeObjectURL(csvUrl);
    csvUrl = URL.createObjectURL(new Blob([lines.join("\n") + "\n"], { type: "text/csv" }));
    const a = document.getElementById("download");
    a.href = csvUrl;
    a.download = D.study + "_selection.csv";
    api.csv = () => lines.join("\n") + "\n";
  }

  // ---------------------------------------------------------------- trajectories
  const T = D.trajectories;
  const decoded = {};
  function channel(name) {
    if (!(name in decoded)) {
      const c = T.channels[name];
      if (!c) { decoded[name] = null; return null; }
      const bin = atob(c.b64), bytes = new Uint8Array(bin.length);
      for (let k = 0; k < bin.length; k++) bytes[k] = bin.charCodeAt(k);
      const q = new Uint16Array(bytes.buffer), out = new Float64Array(q.length);
      for (let k = 0; k < q.length; k++) out[k] = q[k] === 65535 ? NaN : c.lo + q[k] / 65534 * c.span;
      decoded[name] = out;
    }
    return decoded[name];
  }
  const trajIndex = Object.fromEntries(T.keys.map((k, j) => [k, j]));
  function nodes(id, name, scale) {
    const j = trajIndex[id], ch = channel(name);
    if (j === undefined || !ch) return [];
    return Array.from(ch.slice(T.offsets[j], T.offsets[j + 1]), (v) => (Number.isNaN(v) ? null : v * (scale || 1)));
  }
  function showRun(i) {
    if (i < 0 || i >= N) return;
    const key = IDS[i];
    state.selected = R.key[i];
    // a failed run's title is its reason (the first line of its message), not the
    // solver's log of attempts
    const reason = (D.reasons && D.reasons[i]) || "";
    document.getElementById("run-title").textContent = R.key[i] + " — " + COLS.filter((c) => dimByCol[c] &&
      dimByCol[c].kind === "parameter").map((c) => c + "=" + fmt(R[c][i])).join(", ") +
      (R.status[i] === "ok" ? "" : " (" + R.status[i] + ": " + reason + ")");
    const t = nodes(key, "t_s");
    state.trajectoryPoints = t.length;
    // a failed run's stored trajectory is its best iterate, not a solution
    const failedIterate = R.status[i] !== "ok" && t.length > 0;
    state.trajectoryKind = !t.length ? "none" : failedIterate ? "best iterate (failed)"
      : "solution";
    if (failedIterate) {
      document.getElementById("run-title").textContent += " — best iterate (failed)";
    }
    const qLim = ((D.node_limits || {}).heat_rate_w_cm2 || [])[i];
    const panel = (y, name, ax, unit) => ({ x: t, y: y, name: name + " (" + unit + ")", xaxis: "x" + ax,
                                              yaxis: "y" + ax, mode: "lines", line: { width: 1.8 } });
    Plotly.react("trajectory", t.length ? [
      panel(nodes(key, "alt_km"), "altitude", "", "km"),
      panel(nodes(key, "speed_mps", 1e-3), "speed", "2", "km/s"),
      panel(nodes(key, "fpa_deg"), "flight-path angle", "3", "deg"),
      panel(nodes(key, "heat_rate_w_cm2"), "heat rate", "4", "W/cm²"),
    ] : [], { grid: { rows: 2, columns: 2, pattern: "independent" }, showlegend: false,
              margin: { l: 55, r: 10, t: 24, b: 36 },
              annotations: !t.length ? [{ text: "no trajectory stored for this run",
                                          showarrow: false, x: 0.5, y: 0.5, xref: "paper", yref: "paper" }]
                : failedIterate ? [{ text: "best iterate (failed)", showarrow: false, x: 0.5,
                                     y: 1.04, xref: "paper", yref: "paper",
                                     font: { color: "#B22222", size: 12 } }] : [],
              shapes: t.length && qLim !== null && qLim !== undefined ? [{
                type: "line", name: "limit:heat_rate_w_cm2", xref: "x4 domain", x0: 0, x1: 1,
                yref: "y4", y0: qLim, y1: qLim, line: { color: "#B22222", dash: "dash", width: 1 } }] : [],
              yaxis: { title: { text: "alt (km)" } }, yaxis2: { title: { text: "V (km/s)" } },
              yaxis3: { title: { text: "γ (deg)" } }, yaxis4: { title: { text: "q̇ (W/cm²)" } },
              xaxis3: { title: { text: "t (s)" } }, xaxis4: { title: { text: "t (s)" } } },
      { displaylogo: false, responsive: true });
    const ctl = [];
    (T.arms || []).forEach((a) => {
      const y = nodes(key, a);
      if (y.some((v) => v !== null)) {
        ctl.push({ x: t, y: y, name: a.replace("_deg", ""), mode: "lines", line: { shape: "hv", width: 1.2 } });
      }
    });
    ctl.push({ x: t, y: nodes(key, "alpha_deg"), name: "α", mode: "lines", line: { shape: "hv", width: 2 } });
    ctl.push({ x: t, y: nodes(key, "bank_deg"), name: "σ", mode: "lines", yaxis: "y2",
               line: { shape: "hv", width: 2, dash: "dot" } });
    Plotly.react("controls", t.length ? ctl : [], { margin: { l: 55, r: 55, t: 10, b: 36 },
      xaxis: { title: { text: "t (s)" } }, yaxis: { title: { text: "arms, α (deg)" } },
      yaxis2: { title: { text: "σ (deg)" }, overlaying: "y", side: "right" },
      legend: { orientation: "h", y: -0.35, font: { size: 10 } } }, { displaylogo: false, responsive: true });
    drawTable();
  }

  // ---------------------------------------------------------------- wiring
  function update() {
    const preds = parseFilter(state.text);
    state.filtered = [];
    for (let i = 0; i < N; i++) if (passes(i, preds)) state.filtered.push(i);
    mark("filter");
    drawTable();
    mark("table");
    if (pc) pc.highlight(new Set(state.filtered));
    drawScatter();
    mark("scatter");
    updateDownload();
    mark("csv");
  }
  let timer = null;
  document.getElementById("filter").addEventListener("input", (e) => {
    clearTimeout(timer);
    timer = setTimeout(() => { state.text = e.target.value; update(); }, 150);
  });
  document.getElementById("clear").addEventListener("click", () => {
    document.getElementById("filter").value = "";
    state.text = "";
    pc.clear();
    state.brush = {};
    update();
  });
  pc = parallelCoordinates(pcDiv, dims, okIdx, colorCol, () => {
    state.brush = pc.brushes();
    update();
  });
  mark("parcoords");
  api.parcoords = pc;
  update();
  scDiv.on("plotly_click", (ev) => {
    if (ev && ev.points && ev.points.length) showRun(ev.points[0].customdata);
  });
  window.addEventListener("resize", () => pc.draw());
  state.interactive = true;
  state.ready = true;
  mark("ready");

  // ---------------------------------------------------------------- parallel coordinates
  /* Canvas 2D lines (every run; coloured when selected) under an SVG of axes, ticks and
     brushes: drag along an axis to keep a range of it, click the axis to clear it. */
  function parallelCoordinates(root, dims, rows, colorCol, onBrush) {
    const NS = "http://www.w3.org/2000/svg";
    const canvas = document.createElement("canvas"), svg = document.createElementNS(NS, "svg");
    root.style.position = "relative";
    for (const e of [canvas, svg]) { e.style.position = "absolute"; e.style.left = "0"; e.style.top = "0"; }
    root.append(canvas, svg);
    const M = { l: 48, r: 110, t: 62, b: 22 };
    const scales = dims.map((d) => {
      const vals = rows.map((i) => d.value(i)).filter((v) => v !== null && !Number.isNaN(v));
      let lo = d.categorical ? -0.5 : Math.min(...vals);
      let hi = d.categorical ? d.categories.length - 0.5 : Math.max(...vals);
      if (!(hi > lo)) { lo -= 0.5; hi += 0.5; }
      return { lo, hi };
    });
    const cvals = colorCol ? rows.map((i) => R[colorCol][i]) : [];
    const cfin = cvals.filter((v) => v !== null);
    const cmin = Math.min(...cfin), cmax = Math.max(...cfin);
    const VIRIDIS = ["#440154", "#482878", "#3e4a89", "#31688e", "#26828e", "#1f9e89", "#35b779",
                     "#6ece58", "#b5de2b", "#fde725"];
    const color = (v) => (v === null || !(cmax > cmin) ? VIRIDIS[4]
      : VIRIDIS[Math.min(9, Math.max(0, Math.floor((v - cmin) / (cmax - cmin) * 10)))]);
    const brush = {};      // axis index -> [v0, v1]
    let selected = null;   // Set of run indices, or null (all)
    let W = 0, H = 0;
    const x = (k) => M.l + (dims.length > 1 ? k * (W - M.l - M.r) / (dims.length - 1) : (W - M.l - M.r) / 2);
    const y = (k, v) => M.t + (1 - (v - scales[k].lo) / (scales[k].hi - scales[k].lo)) * (H - M.t - M.b);
    const inv = (k, py) => scales[k].lo + (1 - (py - M.t) / (H - M.t - M.b)) * (scales[k].hi - scales[k].lo);
    function ticks(k) {
      const d = dims[k];
      if (d.categorical) return d.categories.map((c, j) => [j, c]);
      const { lo, hi } = scales[k], span = hi - lo;
      const mag = Math.pow(10, Math.floor(Math.log10(span / 5)));
      const step = [1, 2, 5, 10].map((f) => f * mag).find((st) => span / st <= 6);
      const out = [];
      for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) {
        out.push([v, fmt(+v.toPrecision(10))]);
      }
      return out;
    }
    function el(tag, attrs, parent) {
      const e = document.createElementNS(NS, tag);
      for (const a in attrs) e.setAttribute(a, attrs[a]);
      (parent || svg).appendChild(e);
      return e;
    }
    function drawLines() {
      const dpr = window.devicePixelRatio || 1, ctx = canvas.getContext("2d");
      canvas.width = W * dpr; canvas.height = H * dpr;
      canvas.style.width = W + "px"; canvas.style.height = H + "px";
      ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
      ctx.clearRect(0, 0, W, H);
      ctx.lineWidth = 1;
      const path = (i) => {
        let pen = false;
        dims.forEach((d, k) => {
          const v = d.value(i);
          if (v === null || Number.isNaN(v)) { pen = false; return; }
          const px = x(k), py = y(k, v);
          if (pen) ctx.lineTo(px, py); else { ctx.moveTo(px, py); pen = true; }
        });
      };
      ctx.strokeStyle = "rgba(160,160,160,0.25)";
      ctx.beginPath();
      rows.forEach((i) => { if (selected && !selected.has(i)) path(i); });
      ctx.stroke();
      const buckets = new Map();
      rows.forEach((i, j) => {
        if (selected && !selected.has(i)) return;
        const c = color(cvals[j]);
        if (!buckets.has(c)) buckets.set(c, []);
        buckets.get(c).push(i);
      });
      ctx.globalAlpha = rows.length > 2000 ? 0.35 : 0.7;
      for (const [c, idx] of buckets) { ctx.strokeStyle = c; ctx.beginPath(); idx.forEach(path); ctx.stroke(); }
      ctx.globalAlpha = 1;
    }
    function drawAxes() {
      svg.replaceChildren();
      svg.setAttribute("width", W); svg.setAttribute("height", H);
      dims.forEach((d, k) => {
        const g = el("g", { class: "pc-axis", "data-col": d.column });
        const px = x(k);
        el("line", { x1: px, x2: px, y1: M.t, y2: H - M.b, stroke: "#333", "stroke-width": 1 }, g);
        for (const [v, label] of ticks(k)) {
          const py = y(k, v);
          el("line", { x1: px - 4, x2: px, y1: py, y2: py, stroke: "#333" }, g);
          const t = el("text", { x: px - 6, y: py + 3.5, "text-anchor": "end", "font-size": 10.5,
                                 fill: "#333" }, g);
          t.textContent = label;
        }
        const lab = el("text", { x: px, y: M.t - 10, "text-anchor": "start", "font-size": 12,
                                 fill: "#111", transform: `rotate(-24 ${px} ${M.t - 10})` }, g);
        lab.textContent = d.short || d.label;
        el("title", {}, lab).textContent = d.label;
        if (brush[k]) {
          const y0 = y(k, Math.max(...brush[k])), y1 = y(k, Math.min(...brush[k]));
          el("rect", { class: "pc-brush", x: px - 7, width: 14, y: y0, height: Math.max(1, y1 - y0),
                       fill: "rgba(31,119,180,0.25)", stroke: "#1f77b4" }, g);
        }
        const hit = el("rect", { class: "pc-hit", x: px - 10, width: 20, y: M.t,
                                 height: H - M.t - M.b, fill: "transparent",
                                 style: "cursor: ns-resize" }, g);
        hit.addEventListener("mousedown", (e) => startBrush(e, k));
      });
      if (colorCol) {   // colour bar
        const x0 = W - M.r + 56, h = H - M.t - M.b;
        const grad = el("linearGradient", { id: "pc-grad", x1: 0, y1: 1, x2: 0, y2: 0 }, el("defs", {}));
        VIRIDIS.forEach((c, j) => el("stop", { offset: j / 9, "stop-color": c }, grad));
        el("rect", { x: x0, y: M.t, width: 10, height: h, fill: "url(#pc-grad)" });
        for (const [v, py] of [[cmin, M.t + h], [cmax, M.t]]) {
          el("text", { x: x0 + 14, y: py + 4, "font-size": 10.5, fill: "#333" }).textContent =
            fmt(+v.toPrecision(4));
        }
        el("text", { x: x0 + 5, y: M.t - 10, "text-anchor": "middle", "font-size": 11,
                     fill: "#333" }).textContent = (dimByCol[colorCol] || {}).short || colorCol;
      }
    }
    function startBrush(e, k) {
      e.preventDefault();
      const top = root.getBoundingClientRect().top;
      // within 4 px of an axis end means "to the end", so the extreme values are kept
      const snap = (py) => {
        const c = Math.min(Math.max(py, M.t), H - M.b);
        return c - M.t < 4 ? M.t - 1e-6 : H - M.b - c < 4 ? H - M.b + 1e-6 : c;
      };
      const y0 = snap(e.clientY - top);
      let moved = false;
      const move = (ev) => {
        const y1 = snap(ev.clientY - top);
        if (Math.abs(y1 - y0) < 3 && !moved) return;
        moved = true;
        brush[k] = [inv(k, y0), inv(k, y1)];
        drawAxes();
      };
      const up = () => {
        window.removeEventListener("mousemove", move);
        window.removeEventListener("mouseup", up);
        if (!moved) delete brush[k];
        drawAxes();
        onBrush();
      };
      window.addEventListener("mousemove", move);
      window.addEventListener("mouseup", up);
    }
    function draw() {
      W = root.clientWidth; H = root.clientHeight;
      drawLines(); drawAxes();
    }
    draw();
    return {
      draw,
      highlight(set) { selected = set.size === N ? null : set; drawLines(); },
      brushes() {
        const out = {};
        for (const k in brush) out[dims[k].column] = [[Math.min(...brush[k]), Math.max(...brush[k])]];
        return out;
      },
      clear() { for (const k in brush) delete brush[k]; drawAxes(); },
      lines: () => rows.length,
    };
  }
})();
