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
  const MAX_ROWS = 500;
  const okIdx = [];
  for (let i = 0; i < N; i++) if (R.status[i] === "ok") okIdx.push(i);

  mark("parse");
  const state = { brush: {}, text: "", sortCol: null, sortDir: 1, selected: null,
                  filtered: [], shownRows: 0, trajectoryPoints: 0, ready: false, timings };
  const api = {
    data: D, state: state, nRuns: N,
    plotted: () => okIdx.length,
    filteredKeys: () => state.filtered.map((i) => R.key[i]),
    showRun: (key) => showRun(R.key.indexOf(key)),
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
  function parcoordsTrace() {
    return {
      type: "parcoords",
      line: colorCol ? { color: okIdx.map((i) => R[colorCol][i]), colorscale: "Viridis",
                         showscale: true, colorbar: { title: { text: dimByCol[colorCol] ?
                         dimByCol[colorCol].label : colorCol, side: "right" }, thickness: 12 } } : {},
      labelfont: { size: 12 }, tickfont: { size: 11 }, rangefont: { size: 10 }, labelangle: -20,
      dimensions: dims.map((d) => {
        const out = { label: d.short, values: okIdx.map((i) => d.value(i)) };
        if (d.categorical) {
          out.tickvals = d.categories.map((_, k) => k);
          out.ticktext = d.categories;
          out.range = [-0.5, Math.max(d.categories.length - 0.5, 0.5)];
        }
        return out;
      }),
    };
  }
  Plotly.newPlot(pcDiv, [parcoordsTrace()], { margin: { l: 60, r: 80, t: 70, b: 20 } },
                 { displaylogo: false, responsive: true });
  mark("parcoords");
  pcDiv.on("plotly_restyle", () => {
    const pdims = pcDiv.data[0].dimensions;
    state.brush = {};
    pdims.forEach((pd, k) => {
      let cr = pd.constraintrange;
      if (!cr || !cr.length) return;
      if (!Array.isArray(cr[0])) cr = [cr];
      state.brush[dims[k].column] = cr.map((r) => [Math.min(r[0], r[1]), Math.max(r[0], r[1])]);
    });
    update();
  });

  // ---------------------------------------------------------------- filters
  const OPS = { "=": (a, b) => a === b, "==": (a, b) => a === b, "!=": (a, b) => a !== b,
                "<": (a, b) => a < b, "<=": (a, b) => a <= b, ">": (a, b) => a > b,
                ">=": (a, b) => a >= b };
  function parseFilter(text) {
    const terms = text.split(/\s*(?:,|\band\b)\s*/i).map((t) => t.trim()).filter(Boolean);
    return terms.map((t) => {
      const m = t.match(/^([A-Za-z_][A-Za-z0-9_]*)\s*(==|!=|<=|>=|=|<|>)\s*(.+)$/);
      if (m && R[m[1]] !== undefined) {
        const col = m[1], op = OPS[m[2]], rawv = m[3].replace(/^["']|["']$/g, "");
        const num = Number(rawv);
        return (i) => {
          const v = R[col][i];
          if (v === null || v === undefined) return false;
          return typeof v === "number" && !Number.isNaN(num) ? op(v, num) : op(String(v), rawv);
        };
      }
      const needle = t.toLowerCase();
      return (i) => COLS.some((c) => R[c][i] !== null && String(R[c][i]).toLowerCase().includes(needle));
    });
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
  for (const sel of [sx, sy]) {
    for (const d of dims) {
      const o = document.createElement("option");
      o.value = d.column; o.textContent = d.label; sel.appendChild(o);
    }
  }
  const firstParam = dims.find((d) => !d.categorical && d.kind === "parameter");
  sx.value = (firstParam || dims[0] || {}).column || "";
  sy.value = R.dv_total_mps ? "dv_total_mps" : (dims[1] || dims[0] || {}).column || "";
  const scDiv = document.getElementById("scatter");
  function hoverText(i) {
    return "<b>" + R.key[i] + "</b><br>" + COLS.filter((c) => c !== "key" && c !== "message")
      .map((c) => c + " = " + fmt(R[c][i])).join("<br>");
  }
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
    Plotly.react(scDiv, [
      { type: "scattergl", mode: "markers", name: "filtered out", x: out.x, y: out.y,
        customdata: out.customdata, text: out.text, hoverinfo: "text",
        marker: { color: "#c8c8c8", size: 6 } },
      { type: "scattergl", mode: "markers", name: "selection", x: inn.x, y: inn.y,
        customdata: inn.customdata, text: inn.text, hoverinfo: "text",
        marker: { color: "#1f77b4", size: 7 } },
    ], { margin: { l: 60, r: 10, t: 10, b: 50 }, xaxis: axis(dx), yaxis: axis(dy),
         legend: { orientation: "h", y: 1.08 }, hovermode: "closest" },
    { displaylogo: false, responsive: true });
  }
  sx.addEventListener("change", drawScatter);
  sy.addEventListener("change", drawScatter);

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
  function nodes(key, name, scale) {
    const j = trajIndex[key], ch = channel(name);
    if (j === undefined || !ch) return [];
    return Array.from(ch.slice(T.offsets[j], T.offsets[j + 1]), (v) => (Number.isNaN(v) ? null : v * (scale || 1)));
  }
  function showRun(i) {
    if (i < 0 || i >= N) return;
    const key = R.key[i];
    state.selected = key;
    document.getElementById("run-title").textContent = key + " — " + COLS.filter((c) => dimByCol[c] &&
      dimByCol[c].kind === "parameter").map((c) => c + "=" + fmt(R[c][i])).join(", ") +
      (R.status[i] === "ok" ? "" : " (" + R.status[i] + ": " + (R.message[i] || "") + ")");
    const t = nodes(key, "t_s");
    state.trajectoryPoints = t.length;
    const panel = (y, name, ax, unit) => ({ x: t, y: y, name: name + " (" + unit + ")", xaxis: "x" + ax,
                                              yaxis: "y" + ax, mode: "lines", line: { width: 1.8 } });
    Plotly.react("trajectory", t.length ? [
      panel(nodes(key, "alt_m", 1e-3), "altitude", "", "km"),
      panel(nodes(key, "speed_mps", 1e-3), "speed", "2", "km/s"),
      panel(nodes(key, "fpa_deg"), "flight-path angle", "3", "deg"),
      panel(nodes(key, "heat_w_cm2"), "heat rate", "4", "W/cm²"),
    ] : [], { grid: { rows: 2, columns: 2, pattern: "independent" }, showlegend: false,
              margin: { l: 55, r: 10, t: 24, b: 36 },
              annotations: t.length ? [] : [{ text: "no trajectory stored for this run",
                                               showarrow: false, x: 0.5, y: 0.5, xref: "paper", yref: "paper" }],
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
    Plotly.restyle(pcDiv, Object.fromEntries(dims.map((_, k) => ["dimensions[" + k + "].constraintrange", [null]])));
    state.brush = {};
    update();
  });
  update();
  scDiv.on("plotly_click", (ev) => {
    if (ev && ev.points && ev.points.length) showRun(ev.points[0].customdata);
  });
  state.ready = true;
})();
