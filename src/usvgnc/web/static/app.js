// usvgnc web GUI: draw a path, simulate it, watch the run; supervise a live `usvgnc run`.
// Plain ES modules, no build step, nothing fetched from outside the server's origin.

import { ApiError, download, request, saveBlob, token } from "./api.js";
import { ScenarioForm } from "./form.js";
import { formatLatLon, nedToGeodetic } from "./geo.js";
import { LiveState, STALE_S } from "./live.js";
import { MapView } from "./map.js";
import { PathEditor, PathModel } from "./path.js";
import { bisect, Plot } from "./plot.js";

const $ = (id) => document.getElementById(id);
const DEG = 180 / Math.PI;
const COLORS = { path: "#0969da", A: "#8250df", B: "#bc4c00", course: "#1a7f37",
  target: "#1f2328", live: "#0b3d66", drawn: "#8c959f" };
const PLOT_INTERVAL_MS = 50; // time-series redraw during playback (20 Hz)
const MAX_ROWS = 5000; // trajectory rows asked of the server per run

const app = {
  ready: false,
  tab: "plan",
  schema: null,
  form: null,
  laws: [],
  preview: null, // POST /api/path/preview answer for the drawn path
  previewSeq: 0,
  previewTimer: 0,
  runs: [], // SimRun A (and B)
  runPathVersion: -1,
  running: false,
};
const player = { t: 0, playing: false, last: 0, frames: 0, lastPlotDraw: 0, plotT: 0 };
const model = new PathModel();
const live = new LiveState();

// ------------------------------------------------------------------------- errors
function showError(message) {
  $("error").textContent = message;
  $("error-bar").hidden = false;
}

function clearError() {
  $("error").textContent = "";
  $("error-bar").hidden = true;
}

function messageOf(err) {
  return err instanceof ApiError || err instanceof Error ? err.message : String(err);
}

/** Run an action; its failure goes to the error bar (never silently lost). */
async function guarded(action) {
  try {
    return await action();
  } catch (err) {
    showError(messageOf(err));
    return undefined;
  }
}

// ------------------------------------------------------------------------- map
const view = new MapView($("map"));
const editor = new PathEditor(model, view);
view.delegate = editor;

function boundsOf(pointLists) {
  const b = { nMin: Infinity, nMax: -Infinity, eMin: Infinity, eMax: -Infinity };
  for (const [ns, es] of pointLists) {
    for (let i = 0; i < ns.length; i++) {
      if (!isFinite(ns[i]) || !isFinite(es[i])) continue;
      b.nMin = Math.min(b.nMin, ns[i]);
      b.nMax = Math.max(b.nMax, ns[i]);
      b.eMin = Math.min(b.eMin, es[i]);
      b.eMax = Math.max(b.eMax, es[i]);
    }
  }
  return isFinite(b.nMin) ? b : null;
}

function fitView() {
  const lists = [];
  if (app.tab === "live") {
    const p = live.latest["/path"];
    if (p) lists.push([p.x, p.y]);
    if (live.trail.length) lists.push([live.trail.map((q) => q[0]), live.trail.map((q) => q[1])]);
  }
  if (app.preview) lists.push([app.preview.x, app.preview.y]);
  if (model.points.length) lists.push([model.points.map((p) => p[0]), model.points.map((p) => p[1])]);
  if (app.tab === "plan") for (const r of app.runs) lists.push([r.tr.x, r.tr.y]);
  const b = boundsOf(lists) || { nMin: -100, nMax: 100, eMin: -100, eMax: 100 };
  view.fit(b);
}

/** Fit the view when a run leaves it, or fills less than a tenth of it. */
function fitIfOutside() {
  const b = boundsOf(app.runs.map((r) => [r.tr.x, r.tr.y]));
  if (!b) return;
  const [x0, y0] = view.toScreen(b.nMax, b.eMin);
  const [x1, y1] = view.toScreen(b.nMin, b.eMax);
  const outside = x0 < 0 || y0 < 0 || x1 > view.width || y1 > view.height;
  const small = (x1 - x0) < view.width / 10 && (y1 - y0) < view.height / 10;
  if (outside || small) fitView();
}

function polyline(ctx, v, ns, es, upTo = ns.length) {
  ctx.beginPath();
  let pen = false;
  for (let i = 0; i < upTo; i++) {
    if (!isFinite(ns[i]) || !isFinite(es[i])) {
      pen = false;
      continue;
    }
    const [sx, sy] = v.toScreen(ns[i], es[i]);
    if (pen) ctx.lineTo(sx, sy);
    else ctx.moveTo(sx, sy);
    pen = true;
  }
  ctx.stroke();
}

/** Chevrons along a sampled path, every ~90 px, pointing the way it runs. */
function chevrons(ctx, v, ns, es, color) {
  let acc = 0;
  let prev = null;
  ctx.fillStyle = color;
  for (let i = 0; i < ns.length; i++) {
    const p = v.toScreen(ns[i], es[i]);
    if (prev) {
      const d = Math.hypot(p[0] - prev[0], p[1] - prev[1]);
      acc += d;
      if (acc > 90 && d > 0) {
        acc = 0;
        const a = Math.atan2(p[1] - prev[1], p[0] - prev[0]);
        ctx.save();
        ctx.translate(p[0], p[1]);
        ctx.rotate(a);
        ctx.beginPath();
        ctx.moveTo(5, 0);
        ctx.lineTo(-4, -4);
        ctx.lineTo(-4, 4);
        ctx.closePath();
        ctx.fill();
        ctx.restore();
      }
    }
    prev = p;
  }
}

function drawPreview(ctx, v, pv, color, width, dash = []) {
  if (!pv || !pv.x || pv.x.length < 2) return;
  ctx.strokeStyle = color;
  ctx.lineWidth = width;
  ctx.setLineDash(dash);
  ctx.lineJoin = "round";
  polyline(ctx, v, pv.x, pv.y);
  ctx.setLineDash([]);
  chevrons(ctx, v, pv.x, pv.y, color);
}

function drawHandles(ctx, v, faded) {
  const pts = model.points;
  if (model.usesWaypoints() && pts.length >= 2 && model.kind !== "points") {
    ctx.strokeStyle = "#8c959f";
    ctx.lineWidth = 1;
    ctx.setLineDash([4, 4]);
    const pl = model.kind === "line" ? [pts[0], pts[pts.length - 1]] : pts;
    polyline(ctx, v, pl.map((p) => p[0]), pl.map((p) => p[1]));
    ctx.setLineDash([]);
  }
  const handles = model.handles();
  if (handles.length > 400) return; // a dense imported track: its samples are the path
  ctx.font = "bold 10px system-ui, sans-serif";
  ctx.textAlign = "center";
  ctx.textBaseline = "middle";
  for (const h of handles) {
    const [sx, sy] = v.toScreen(h.n, h.e);
    ctx.globalAlpha = faded ? 0.6 : 1;
    if (h.type === "wp") {
      const sel = h.i === editor.selected;
      ctx.beginPath();
      ctx.arc(sx, sy, sel ? 8 : 6.5, 0, 2 * Math.PI);
      ctx.fillStyle = sel ? "#ffd33d" : h.i === 0 ? "#dafbe1" : "#ffffff";
      ctx.fill();
      ctx.strokeStyle = h.i === 0 ? COLORS.course : "#1f2328";
      ctx.lineWidth = 1.5;
      ctx.stroke();
      if (handles.length <= 60) {
        ctx.fillStyle = "#1f2328";
        ctx.fillText(String(h.i), sx, sy + 0.5);
      }
    } else {
      ctx.strokeStyle = "#1f2328";
      ctx.lineWidth = 1.5;
      ctx.strokeRect(sx - 6, sy - 6, 12, 12);
      ctx.beginPath();
      ctx.moveTo(sx - 10, sy);
      ctx.lineTo(sx + 10, sy);
      ctx.moveTo(sx, sy - 10);
      ctx.lineTo(sx, sy + 10);
      ctx.stroke();
    }
  }
  ctx.globalAlpha = 1;
}

function arrow(ctx, sx, sy, angle, lengthPx, color, dash) {
  // angle: from north, clockwise (screen: x = sin, y = -cos)
  const ex = sx + Math.sin(angle) * lengthPx;
  const ey = sy - Math.cos(angle) * lengthPx;
  ctx.strokeStyle = color;
  ctx.fillStyle = color;
  ctx.lineWidth = 2;
  ctx.setLineDash(dash || []);
  ctx.beginPath();
  ctx.moveTo(sx, sy);
  ctx.lineTo(ex, ey);
  ctx.stroke();
  ctx.setLineDash([]);
  const a = Math.atan2(ey - sy, ex - sx);
  ctx.beginPath();
  ctx.moveTo(ex, ey);
  ctx.lineTo(ex - 8 * Math.cos(a - 0.4), ey - 8 * Math.sin(a - 0.4));
  ctx.lineTo(ex - 8 * Math.cos(a + 0.4), ey - 8 * Math.sin(a + 0.4));
  ctx.closePath();
  ctx.fill();
}

/** The boat at (n, e) with heading psi, its heading and course arrows, and target P. */
function drawVehicle(ctx, v, s, color, label) {
  const [sx, sy] = v.toScreen(s.x, s.y);
  if (s.xp !== undefined && isFinite(s.xp)) {
    const [px, py] = v.toScreen(s.xp, s.yp);
    ctx.strokeStyle = COLORS.target;
    ctx.lineWidth = 1;
    ctx.setLineDash([2, 3]);
    ctx.beginPath();
    ctx.moveTo(sx, sy);
    ctx.lineTo(px, py);
    ctx.stroke();
    ctx.setLineDash([]);
    ctx.fillStyle = "#ffffff";
    ctx.strokeStyle = COLORS.target;
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    ctx.moveTo(px, py - 6);
    ctx.lineTo(px + 6, py);
    ctx.lineTo(px, py + 6);
    ctx.lineTo(px - 6, py);
    ctx.closePath();
    ctx.fill();
    ctx.stroke();
  }
  if (s.chi !== undefined && isFinite(s.chi)) arrow(ctx, sx, sy, s.chi, 46, COLORS.course, [5, 3]);
  arrow(ctx, sx, sy, s.psi, 40, color);
  const L = Math.max(2.4 * v.scale, 24); // Charlie is 2.4 m long; never below 24 px
  const B = L * 0.42;
  const c = Math.cos(s.psi);
  const sn = Math.sin(s.psi);
  const pt = (f, r) => [sx + f * sn + r * c, sy - f * c + r * sn];
  const hull = [pt(0.55 * L, 0), pt(0.15 * L, B / 2), pt(-0.45 * L, B / 2), pt(-0.45 * L, -B / 2),
    pt(0.15 * L, -B / 2)];
  ctx.beginPath();
  ctx.moveTo(...hull[0]);
  for (const p of hull.slice(1)) ctx.lineTo(...p);
  ctx.closePath();
  ctx.fillStyle = color;
  ctx.fill();
  ctx.strokeStyle = "#1f2328";
  ctx.lineWidth = 1.5;
  ctx.stroke();
  if (label) {
    ctx.font = "bold 12px system-ui, sans-serif";
    ctx.fillStyle = color;
    ctx.textAlign = "left";
    ctx.textBaseline = "bottom";
    ctx.fillText(label, sx + L * 0.6 + 4, sy - 4);
  }
}

function drawLegend(ctx, entries) {
  ctx.font = "11px system-ui, sans-serif";
  const w = 8 + Math.max(...entries.map((e) => ctx.measureText(e[1]).width)) + 30;
  const h = entries.length * 16 + 8;
  const x0 = 46;
  const y0 = 22;
  ctx.fillStyle = "rgba(255,255,255,0.88)";
  ctx.fillRect(x0, y0, w, h);
  ctx.strokeStyle = "#d0d7de";
  ctx.lineWidth = 1;
  ctx.strokeRect(x0 + 0.5, y0 + 0.5, w, h);
  entries.forEach(([color, text, dash], k) => {
    const y = y0 + 12 + k * 16;
    ctx.strokeStyle = color;
    ctx.lineWidth = 2.5;
    ctx.setLineDash(dash || []);
    ctx.beginPath();
    ctx.moveTo(x0 + 6, y);
    ctx.lineTo(x0 + 26, y);
    ctx.stroke();
    ctx.setLineDash([]);
    ctx.fillStyle = "#1f2328";
    ctx.textAlign = "left";
    ctx.textBaseline = "middle";
    ctx.fillText(text, x0 + 30, y);
  });
}

function drawPlanLayers(ctx, v) {
  drawPreview(ctx, v, app.preview, COLORS.path, 3);
  drawHandles(ctx, v, false);
  const legend = [[COLORS.path, "path"]];
  for (const run of app.runs) {
    const s = run.at(player.t);
    ctx.globalAlpha = 0.22;
    ctx.strokeStyle = run.color;
    ctx.lineWidth = 2;
    polyline(ctx, v, run.tr.x, run.tr.y);
    ctx.globalAlpha = 1;
    ctx.lineWidth = 2.5;
    polyline(ctx, v, run.tr.x, run.tr.y, s.i + 1);
    drawVehicle(ctx, v, s, run.color, app.runs.length > 1 ? run.label : "");
    legend.push([run.color, `run ${run.label}: ${run.summary}`]);
  }
  if (app.runs.length) {
    legend.push([app.runs[0].color, "heading ψ"], [COLORS.course, "course χ", [5, 3]],
      [COLORS.target, "◆ virtual target P", [2, 3]]);
  }
  drawLegend(ctx, legend);
}

function drawLiveLayers(ctx, v) {
  drawPreview(ctx, v, app.preview, COLORS.drawn, 2, [6, 4]);
  drawHandles(ctx, v, true);
  const p = live.latest["/path"];
  if (p) drawPreview(ctx, v, { x: p.x, y: p.y }, COLORS.live, 3);
  if (live.trail.length > 1) {
    ctx.strokeStyle = COLORS.A;
    ctx.lineWidth = 2.5;
    polyline(ctx, v, live.trail.map((q) => q[0]), live.trail.map((q) => q[1]));
  }
  const nav = live.latest["/navigation"];
  if (nav) {
    const g = live.latest["/guidance"];
    const stale = live.navAgeS() > STALE_S;
    drawVehicle(ctx, v, {
      x: nav.x, y: nav.y, psi: nav.psi,
      chi: Math.hypot(nav.vx, nav.vy) > 0.05 ? Math.atan2(nav.vy, nav.vx) : undefined,
      xp: g ? g.x_p : undefined, yp: g ? g.y_p : undefined,
    }, stale ? "#8c959f" : COLORS.A, stale ? "stale" : "");
  }
  drawLegend(ctx, [[COLORS.live, "vehicle's path"], [COLORS.drawn, "drawn path (to upload)", [6, 4]],
    [COLORS.A, "vehicle, heading ψ"], [COLORS.course, "course χ", [5, 3]],
    [COLORS.target, "◆ virtual target P", [2, 3]]]);
}

view.layers = (ctx, v) => (app.tab === "live" ? drawLiveLayers(ctx, v) : drawPlanLayers(ctx, v));

// the cursor readout: local metres, and latitude/longitude about the origin when one is set
function currentOrigin() {
  if (app.tab === "live") {
    const m = live.latest["/meta"];
    if (m && m.origin_lat_deg !== null && m.origin_lat_deg !== undefined) {
      return [m.origin_lat_deg, m.origin_lon_deg];
    }
  }
  try {
    return app.form ? app.form.get("geo.origin") || null : null;
  } catch {
    return null;
  }
}

view.onHover = (world) => {
  if (!world) return;
  const [n, e] = world;
  $("readout-ned").textContent = `N ${n.toFixed(1)} m  E ${e.toFixed(1)} m`;
  const origin = currentOrigin();
  $("readout-geo").textContent = origin ? formatLatLon(...nedToGeodetic(origin, n, e)) : "";
  $("readout-geo").title = origin ? "local approximation about the origin (≈0.1 m within 2 km)" : "";
};
view.onView = () => {
  $("readout-zoom").textContent = `${(1 / view.scale).toPrecision(2)} m/px`;
};

// ------------------------------------------------------------------------- path panel
function numberInput(id, value, attrs = {}) {
  const input = document.createElement("input");
  input.type = "number";
  input.step = "any";
  input.id = id;
  input.value = String(value);
  for (const [k, v] of Object.entries(attrs)) input.setAttribute(k, v);
  return input;
}

function paramRow(labelText, ...inputs) {
  const row = document.createElement("div");
  row.className = "row";
  const label = document.createElement("label");
  label.textContent = labelText;
  label.htmlFor = inputs[0].id;
  row.append(label, ...inputs);
  return row;
}

function onParam(input, apply) {
  input.addEventListener("change", () => {
    const v = Number(input.value);
    if (input.value.trim() === "" || !isFinite(v)) {
      $("path-msg").textContent = `${input.id}: not a number`;
      return;
    }
    model.remember();
    apply(v);
    model.changed("param");
  });
}

function renderPathParams() {
  const box = $("path-params");
  box.replaceChildren();
  const k = model.kind;
  if (k === "polyline") {
    const r = numberInput("p-turn-radius", model.turnRadius, { min: "0.1", "data-testid": "turn-radius" });
    onParam(r, (v) => { model.turnRadius = v; });
    box.append(paramRow("turn_radius (m)", r));
  } else if (k === "arc") {
    const cn = numberInput("p-arc-cn", model.arc.center[0]);
    const ce = numberInput("p-arc-ce", model.arc.center[1]);
    const rad = numberInput("p-arc-radius", model.arc.radius, { min: "0.1" });
    const st = numberInput("p-arc-start", model.arc.start_deg);
    const sw = numberInput("p-arc-sweep", model.arc.sweep_deg);
    onParam(cn, (v) => { model.arc.center = [v, model.arc.center[1]]; });
    onParam(ce, (v) => { model.arc.center = [model.arc.center[0], v]; });
    onParam(rad, (v) => { model.arc.radius = v; });
    onParam(st, (v) => { model.arc.start_deg = v; });
    onParam(sw, (v) => { model.arc.sweep_deg = v; });
    box.append(paramRow("center N, E (m)", cn, ce), paramRow("radius (m)", rad),
      paramRow("start_deg", st), paramRow("sweep_deg (+ clockwise)", sw));
  } else if (k === "bell") {
    const variant = document.createElement("select");
    variant.id = "p-bell-variant";
    for (const name of ["paper", "sharp"]) {
      const o = document.createElement("option");
      o.value = name;
      o.textContent = name === "paper" ? "paper (0.045 / 0.047 1/m)" : "sharp (0.063 1/m)";
      variant.append(o);
    }
    variant.value = model.bell.variant;
    variant.addEventListener("change", () => {
      model.remember();
      model.bell.variant = variant.value;
      model.changed("param");
    });
    const on = numberInput("p-bell-on", model.bell.origin[0]);
    const oe = numberInput("p-bell-oe", model.bell.origin[1]);
    const hd = numberInput("p-bell-heading", model.bell.heading_deg);
    onParam(on, (v) => { model.bell.origin = [v, model.bell.origin[1]]; });
    onParam(oe, (v) => { model.bell.origin = [model.bell.origin[0], v]; });
    onParam(hd, (v) => { model.bell.heading_deg = v; });
    box.append(paramRow("variant", variant), paramRow("origin N, E (m)", on, oe),
      paramRow("heading_deg", hd));
  }
}

function renderWaypointList() {
  const list = $("waypoint-list");
  const pts = model.points;
  $("wp-count").textContent = String(pts.length);
  if (!$("waypoint-list-box").open) return;
  list.replaceChildren();
  const shown = Math.min(pts.length, 200);
  for (let i = 0; i < shown; i++) {
    const row = document.createElement("div");
    row.className = `wp-row${i === editor.selected ? " selected" : ""}`;
    const idx = document.createElement("span");
    idx.textContent = String(i);
    const n = numberInput(`wp-${i}-n`, pts[i][0], { "aria-label": `waypoint ${i} north (m)` });
    const e = numberInput(`wp-${i}-e`, pts[i][1], { "aria-label": `waypoint ${i} east (m)` });
    onParam(n, (v) => { model.points[i] = [v, model.points[i][1]]; });
    onParam(e, (v) => { model.points[i] = [model.points[i][0], v]; });
    const del = document.createElement("button");
    del.type = "button";
    del.className = "small";
    del.textContent = "×";
    del.title = `delete waypoint ${i}`;
    del.addEventListener("click", () => model.remove(i));
    row.append(idx, n, e, del);
    list.append(row);
  }
  if (pts.length > shown) {
    const more = document.createElement("p");
    more.className = "hint";
    more.textContent = `… and ${pts.length - shown} more`;
    list.append(more);
  }
}

function renderPathInfo() {
  const table = model.table();
  const pv = app.preview;
  let text;
  if (!table) text = model.why;
  else if (pv) {
    const cmax = pv.curvature.reduce((m, c) => Math.max(m, Math.abs(c)), 0);
    text = `length ${pv.length_m.toFixed(1)} m · max |c_c| ${cmax.toFixed(3)} 1/m` +
      `${pv.closed ? " · closed" : ""}`;
  } else text = "computing the path…";
  if (model.kind === "line" && model.points.length > 2) text += " · a line uses the first and last waypoint";
  $("path-info").textContent = text;
  $("undo").disabled = !model.canUndo();
}

function schedulePreview() {
  clearTimeout(app.previewTimer);
  app.previewTimer = setTimeout(updatePreview, 120);
}

async function updatePreview() {
  const table = model.table();
  const seq = ++app.previewSeq;
  if (!table) {
    app.preview = null;
    $("path-msg").textContent = "";
    afterPreview();
    return;
  }
  try {
    const pv = await request("POST", "/api/path/preview", { json: { path: table } });
    if (seq !== app.previewSeq) return; // a newer edit is on its way
    app.preview = pv;
    $("path-msg").textContent = "";
  } catch (err) {
    if (seq !== app.previewSeq) return;
    app.preview = null;
    $("path-msg").textContent = messageOf(err);
  }
  afterPreview();
}

function afterPreview() {
  renderPathInfo();
  drawCurvature();
  view.requestDraw();
  updateLiveButtons();
}

let shownKind = model.kind;
model.onChange = (why) => {
  // the parameter fields follow edits made elsewhere (undo, import, a dragged handle)
  if (model.kind !== shownKind || why === "undo" || why === "set" ||
      (why === "drag" && !model.usesWaypoints())) {
    shownKind = model.kind;
    renderPathParams();
  }
  if (app.runs.length && model.version !== app.runPathVersion) {
    $("run-state").textContent = "path edited since the run: Run again to simulate it";
  }
  $("path-kind").value = model.kind;
  renderWaypointList();
  renderPathInfo();
  view.requestDraw();
  schedulePreview();
};

editor.onSelect = () => renderWaypointList();

$("path-kind").addEventListener("change", () => {
  model.remember();
  model.kind = $("path-kind").value;
  editor.select(-1);
  model.changed("kind");
});
$("waypoint-list-box").addEventListener("toggle", renderWaypointList);

// tools
function setTool(tool) {
  editor.setTool(tool);
  for (const b of document.querySelectorAll(".tool")) {
    b.classList.toggle("active", b.dataset.tool === tool);
    b.setAttribute("aria-pressed", String(b.dataset.tool === tool));
  }
}
for (const b of document.querySelectorAll(".tool")) {
  b.addEventListener("click", () => setTool(b.dataset.tool));
}
$("undo").addEventListener("click", () => model.undo());
$("clear-path").addEventListener("click", () => {
  model.clear();
  editor.select(-1);
});
$("fit").addEventListener("click", fitView);

// ------------------------------------------------------------------------- import / export
$("import-file").addEventListener("change", async (ev) => {
  const input = ev.target;
  const file = input.files && input.files[0];
  input.value = ""; // the same file may be chosen again
  if (!file) return;
  clearError();
  await guarded(async () => {
    const fd = new FormData();
    fd.append("file", file, file.name);
    const origin = currentPlanOrigin();
    if (origin) {
      fd.append("origin_lat_deg", String(origin[0]));
      fd.append("origin_lon_deg", String(origin[1]));
    }
    fd.append("turn_radius_m", String(model.turnRadius));
    const resp = await request("POST", "/api/path/import", { form: fd });
    model.setTable(resp.path); // only now: a bad file changes nothing
    editor.select(-1);
    if (resp.origin) app.form.set("geo.origin", resp.origin);
    app.preview = resp.preview || null;
    afterPreview();
    fitView();
    $("path-msg").textContent = "";
    $("path-info").textContent = `${file.name}: ${model.points.length} points` +
      (app.preview ? `, ${app.preview.length_m.toFixed(1)} m` : "");
  });
});

function currentPlanOrigin() {
  try {
    return app.form ? app.form.get("geo.origin") || null : null;
  } catch {
    return null;
  }
}

for (const b of document.querySelectorAll("[data-export]")) {
  b.addEventListener("click", () => guarded(async () => {
    clearError();
    const table = model.table();
    if (!table) throw new Error(`nothing to export: ${model.why}`);
    const fmt = b.dataset.export;
    await download("POST", `/api/path/export?format=${fmt}`, `path.${fmt}`,
      { path: table, origin: currentPlanOrigin() });
  }));
}

// ------------------------------------------------------------------------- runs
const wrapPi = (a) => a - 2 * Math.PI * Math.floor((a + Math.PI) / (2 * Math.PI));

class SimRun {
  constructor(label, resp, color, scenario) {
    this.label = label;
    this.color = color;
    this.scenario = scenario;
    this.tr = resp.trajectory;
    this.t = this.tr.t;
    this.n = this.t.length;
    this.metrics = resp.metrics || {};
    this.runId = resp.run_id || null;
    this.columns = resp.columns || {};
    const tr = this.tr;
    if (tr.x_p && tr.y_p) {
      this.xp = tr.x_p;
      this.yp = tr.y_p;
    } else if (tr.psi_f && tr.s1 && tr.y1) {
      // P from the Serret-Frenet errors: (x - x_P, y - y_P) = R(psi_f) (s1, y1)
      this.xp = tr.x.map((x, i) => x - (Math.cos(tr.psi_f[i]) * tr.s1[i] - Math.sin(tr.psi_f[i]) * tr.y1[i]));
      this.yp = tr.y.map((y, i) => y - (Math.sin(tr.psi_f[i]) * tr.s1[i] + Math.cos(tr.psi_f[i]) * tr.y1[i]));
    }
    const g = scenario.guidance || {};
    const sp = scenario.speed || {};
    this.summary = `${g.law || "lapierre"}, adaptation ${sp.adaptation === false ? "off" : "on"}`;
    const deg = (a) => (a ? a.map((x) => x * DEG) : []);
    const deltaUnit = (this.columns.delta && this.columns.delta.unit) || "rad";
    this.plot = {
      psi: deg(tr.psi), r: deg(tr.r), rRef: deg(tr.r_ref),
      delta: deltaUnit === "rad" ? deg(tr.delta) : tr.delta || [],
      deltaUnit: deltaUnit === "rad" ? "deg" : deltaUnit,
    };
  }

  get tEnd() {
    return this.t[this.n - 1];
  }

  /** The state at time t (linear between samples; angles through the wrap). */
  at(t) {
    const tr = this.tr;
    const i = Math.max(0, bisect(this.t, t));
    const j = Math.min(i + 1, this.n - 1);
    const span = this.t[j] - this.t[i];
    const f = span > 0 ? Math.min(1, Math.max(0, (t - this.t[i]) / span)) : 0;
    const lerp = (a) => a[i] + f * (a[j] - a[i]);
    const alerp = (a) => wrapPi(a[i] + f * wrapPi(a[j] - a[i]));
    return {
      i, t, x: lerp(tr.x), y: lerp(tr.y), psi: alerp(tr.psi), chi: tr.chi ? alerp(tr.chi) : undefined,
      xp: this.xp ? lerp(this.xp) : undefined, yp: this.yp ? lerp(this.yp) : undefined,
      u: tr.u[i], y1: tr.y1 ? tr.y1[i] : undefined,
    };
  }
}

function scenarioB(a) {
  const b = JSON.parse(JSON.stringify(a));
  const law = $("b-law").value;
  if (law) b.guidance = { ...(b.guidance || {}), law };
  if ($("b-adaptation").value === "flip") {
    const on = !(a.speed && a.speed.adaptation === false);
    b.speed = { ...(b.speed || {}), adaptation: !on };
  }
  return b;
}

function everyFor(scenario) {
  const sim = scenario.simulation || {};
  const steps = (sim.duration || 300) / (sim.dt || 0.1);
  return Math.max(1, Math.ceil(steps / MAX_ROWS));
}

async function simulate(scenario) {
  return request("POST", `/api/simulate?every=${everyFor(scenario)}`, { json: scenario });
}

async function run() {
  if (app.running) return;
  clearError();
  app.form.clearErrors();
  const table = model.table();
  if (!table) {
    showError(`nothing to simulate: ${model.why}`);
    return;
  }
  let scenario;
  try {
    scenario = app.form.values();
  } catch (err) {
    showError(messageOf(err));
    return;
  }
  scenario.path = table;
  const scenarios = [scenario];
  if ($("b-enabled").checked) scenarios.push(scenarioB(scenario));
  app.running = true;
  $("run").disabled = true;
  $("run").textContent = "Running…";
  const version = model.version;
  try {
    const answers = await Promise.all(scenarios.map(simulate));
    pause();
    app.runs = answers.map((resp, k) => new SimRun(k ? "B" : "A", resp, k ? COLORS.B : COLORS.A,
      scenarios[k]));
    app.runPathVersion = version;
    $("run-state").textContent = app.runs.map((r) => `${r.label}: ${r.summary}`).join(" · ");
    fillMetrics();
    setPlanPlots();
    fitIfOutside();
    player.t = 0;
    $("scrub").max = String(tEnd());
    play();
  } catch (err) {
    const msg = messageOf(err);
    showError(msg);
    if (app.form.showServerError(msg) === null && /(^|\s)path[.:]/.test(msg)) {
      $("path-msg").textContent = msg;
    }
  } finally {
    app.running = false;
    $("run").disabled = false;
    $("run").textContent = "Run";
    updatePlayerButtons();
  }
}

$("run").addEventListener("click", run);

// ------------------------------------------------------------------------- player
function tEnd() {
  return app.runs.reduce((m, r) => Math.max(m, r.tEnd), 0);
}

function speedup() {
  return Number($("speedup").value) || 1;
}

function play() {
  if (!app.runs.length) return;
  if (player.t >= tEnd()) player.t = 0;
  player.playing = true;
  player.last = performance.now();
  requestAnimationFrame(tick);
  updatePlayerButtons();
}

function pause() {
  player.playing = false;
  updatePlayerButtons();
}

function tick(now) {
  if (!player.playing) return;
  const dt = Math.max(0, (now - player.last) / 1000);
  player.last = now;
  player.t = Math.min(tEnd(), player.t + dt * speedup());
  if (player.t >= tEnd()) player.playing = false;
  renderFrame(now, !player.playing);
  if (player.playing) requestAnimationFrame(tick);
  else updatePlayerButtons();
}

function renderFrame(now, forcePlots) {
  view.draw();
  player.frames += 1;
  if (forcePlots || now - player.lastPlotDraw >= PLOT_INTERVAL_MS) {
    player.lastPlotDraw = now;
    drawPlanPlots();
  }
  $("clock").textContent = `t = ${player.t.toFixed(1)} / ${tEnd().toFixed(0)} s`;
  $("scrub").value = String(player.t);
}

function updatePlayerButtons() {
  const has = app.runs.length > 0;
  $("pause").disabled = !has;
  $("step").disabled = !has;
  $("reset").disabled = !has;
  $("scrub").disabled = !has;
  $("pause").textContent = player.playing ? "Pause" : player.t > 0 && player.t < tEnd() ? "Resume" : "Play";
  for (const [k, label] of [["a", "A"], ["b", "B"]]) {
    const r = app.runs.find((x) => x.label === label);
    $(`dl-traj-${k}`).disabled = !r;
    $(`dl-metrics-${k}`).disabled = !r;
    if (k === "b") {
      $("dl-traj-b").hidden = !r;
      $("dl-metrics-b").hidden = !r;
    }
  }
}

$("pause").addEventListener("click", () => (player.playing ? pause() : play()));
$("step").addEventListener("click", () => {
  pause();
  const r = app.runs[0];
  const i = bisect(r.t, player.t + 1e-9);
  player.t = Math.min(tEnd(), i + 1 < r.n ? r.t[i + 1] : tEnd());
  renderFrame(performance.now(), true);
  updatePlayerButtons();
});
$("reset").addEventListener("click", () => {
  pause();
  player.t = 0;
  renderFrame(performance.now(), true);
  updatePlayerButtons();
});
$("scrub").addEventListener("input", () => {
  pause();
  player.t = Number($("scrub").value);
  renderFrame(performance.now(), true);
});

// ------------------------------------------------------------------------- metrics
function formatValue(v) {
  if (v === null || v === undefined) return "—";
  if (typeof v === "number") {
    if (Number.isInteger(v)) return String(v);
    const a = Math.abs(v);
    return a !== 0 && (a < 1e-3 || a >= 1e6) ? v.toExponential(3) : v.toFixed(a < 1 ? 4 : a < 100 ? 3 : 1);
  }
  if (typeof v === "boolean") return v ? "yes" : "no";
  if (typeof v === "object") {
    const text = JSON.stringify(v);
    return text.length > 80 ? `${text.slice(0, 77)}…` : text;
  }
  return String(v);
}

function fillMetrics() {
  const box = $("metrics");
  box.replaceChildren();
  const keys = [];
  for (const r of app.runs) for (const k of Object.keys(r.metrics)) if (!keys.includes(k)) keys.push(k);
  const table = document.createElement("table");
  table.className = "metrics-table";
  const head = document.createElement("tr");
  head.append(...["metric", ...app.runs.map((r) => `run ${r.label}`)].map((t) => {
    const th = document.createElement("th");
    th.textContent = t;
    return th;
  }));
  const thead = document.createElement("thead");
  thead.append(head);
  const tbody = document.createElement("tbody");
  for (const k of keys) {
    const tr = document.createElement("tr");
    tr.dataset.metric = k;
    const th = document.createElement("th");
    th.textContent = k;
    tr.append(th);
    for (const r of app.runs) {
      const td = document.createElement("td");
      td.textContent = formatValue(r.metrics[k]);
      td.title = JSON.stringify(r.metrics[k]);
      tr.append(td);
    }
    tbody.append(tr);
  }
  table.append(thead, tbody);
  box.append(table);
}

function trajectoryCsv(r) {
  const cols = Object.keys(r.tr);
  const lines = [cols.join(",")];
  for (let i = 0; i < r.n; i++) lines.push(cols.map((c) => r.tr[c][i]).join(","));
  return `${lines.join("\n")}\n`;
}

function downloadRun(label, what) {
  const r = app.runs.find((x) => x.label === label);
  if (!r) return;
  guarded(async () => {
    if (what === "trajectory") {
      if (r.runId) await download("GET", `/api/runs/${encodeURIComponent(r.runId)}/trajectory.csv`, `trajectory_${label}.csv`);
      else saveBlob(new Blob([trajectoryCsv(r)], { type: "text/csv" }), `trajectory_${label}.csv`);
    } else if (r.runId) {
      await download("GET", `/api/runs/${encodeURIComponent(r.runId)}/metrics.json`, `metrics_${label}.json`);
    } else {
      saveBlob(new Blob([JSON.stringify(r.metrics, null, 2)], { type: "application/json" }),
        `metrics_${label}.json`);
    }
  });
}
$("dl-traj-a").addEventListener("click", () => downloadRun("A", "trajectory"));
$("dl-metrics-a").addEventListener("click", () => downloadRun("A", "metrics"));
$("dl-traj-b").addEventListener("click", () => downloadRun("B", "trajectory"));
$("dl-metrics-b").addEventListener("click", () => downloadRun("B", "metrics"));

// ------------------------------------------------------------------------- plots
const plots = {
  y1: new Plot($("plot-y1"), { title: "y1 cross-track", unit: "m", minSpan: 1 }),
  u: new Plot($("plot-u"), { title: "u_ref, u", unit: "m/s", minSpan: 0.2 }),
  psi: new Plot($("plot-psi"), { title: "ψ heading", unit: "deg", wrap: 360, minSpan: 10 }),
  r: new Plot($("plot-r"), { title: "r_ref, r", unit: "deg/s", minSpan: 2 }),
  delta: new Plot($("plot-delta"), { title: "δ rudder", unit: "deg", minSpan: 2 }),
};
const curvature = new Plot($("curvature"), { title: "curvature c_c", unit: "1/m", xLabel: "s (m)",
  minSpan: 0.02 });

function setPlanPlots() {
  const range = [0, Math.max(tEnd(), 1e-3)];
  const S = (r, y, extra = {}) => ({ x: r.t, y, color: r.color, ...extra });
  const runs = app.runs;
  const two = runs.length > 1;
  const L = (r, name) => (two ? `${r.label} ${name}` : name);
  plots.y1.setSeries(runs.map((r) => S(r, r.tr.y1, { label: two ? r.label : "" })), range);
  plots.u.setSeries(runs.flatMap((r) => [S(r, r.tr.u_ref, { dash: [5, 3], label: L(r, "u_ref") }),
    S(r, r.tr.u, { label: L(r, "u") })]), range);
  plots.psi.setSeries(runs.map((r) => S(r, r.plot.psi, { label: two ? r.label : "" })), range);
  plots.r.setSeries(runs.flatMap((r) => [S(r, r.plot.rRef, { dash: [5, 3], label: L(r, "r_ref") }),
    S(r, r.plot.r, { label: L(r, "r") })]), range);
  plots.delta.unit = runs.length ? runs[0].plot.deltaUnit : "deg";
  plots.delta.setSeries(runs.map((r) => S(r, r.plot.delta, { label: two ? r.label : "" })), range);
  for (const p of Object.values(plots)) {
    p.live = false;
    p.yFixed = null;
  }
  drawPlanPlots();
}

function drawPlanPlots() {
  for (const p of Object.values(plots)) {
    p.xMax = player.t;
    p.cursor = app.runs.length ? player.t : null;
    p.draw();
  }
  player.plotT = player.t;
  drawCurvature();
}

function drawCurvature() {
  const pv = app.preview;
  if (pv && pv.s && pv.s.length) {
    curvature.setSeries([{ x: pv.s, y: pv.curvature, color: COLORS.path }],
      [pv.s[0], Math.max(pv.s[pv.s.length - 1], pv.s[0] + 1e-3)]);
    curvature.cursor = null;
    const r = app.runs[0];
    if (r && r.xp && app.tab === "plan") {
      // the target's abscissa on the drawn path: its nearest sample
      const s = r.at(player.t);
      let best = 0;
      let bestD = Infinity;
      for (let i = 0; i < pv.x.length; i++) {
        const d = (pv.x[i] - s.xp) ** 2 + (pv.y[i] - s.yp) ** 2;
        if (d < bestD) {
          bestD = d;
          best = i;
        }
      }
      if (bestD < 4) curvature.cursor = pv.s[best];
    }
  } else {
    curvature.setSeries([], [0, 1]);
  }
  curvature.draw();
}

// ------------------------------------------------------------------------- supervise
function setLivePlots() {
  const s = live.s;
  const t1 = live.tNow();
  const first = Math.min(...Object.values(s).map((a) => (a.t.length ? a.t[0] : Infinity)));
  const t0 = Math.max(isFinite(first) ? first : t1, t1 - 120);
  const range = [t0, Math.max(t1, t0 + 10)];
  const L = (a, color, label, dash) => ({ x: a.t, y: a.v, color, label, dash });
  plots.y1.setSeries([L(s.y1, COLORS.A, "")], range);
  plots.u.setSeries([L(s.uRef, COLORS.A, "u_ref", [5, 3]), L(s.u, COLORS.A, "u")], range);
  plots.psi.setSeries([L(s.psi, COLORS.A, "")], range);
  plots.r.setSeries([L(s.rRef, COLORS.A, "r_ref", [5, 3]), L(s.r, COLORS.A, "r")], range);
  plots.delta.unit = "plant unit";
  plots.delta.setSeries([L(s.delta, COLORS.A, "")], range);
  for (const p of Object.values(plots)) {
    p.live = true;
    p.xMax = Infinity;
    p.cursor = null;
    p.draw();
  }
}

function tile(id, text, state) {
  const t = $(id);
  t.querySelector(".tile-value").textContent = text;
  t.classList.remove("ok", "warn", "bad", "stale");
  if (state) t.classList.add(state);
}

const fixed = (v, d) => (v === undefined || v === null || !isFinite(v) ? "—" : Number(v).toFixed(d));

function renderLive() {
  const nav = live.latest["/navigation"];
  const g = live.latest["/guidance"];
  const cmd = live.latest["/command"];
  const timing = live.latest["/timing"];
  const age = live.navAgeS();
  const stale = !nav || age > STALE_S;
  // header pill
  const pill = $("runtime-state");
  pill.textContent = !live.wsOpen ? "server link lost" : live.runtime ? "vehicle: connected" : "vehicle: not connected";
  pill.className = `pill ${!live.wsOpen ? "pill-bad" : live.runtime ? "pill-ok" : "pill-off"}`;
  if (app.tab !== "live") return;

  const linkEvent = live.lastEvent("link");
  if (!live.wsOpen) tile("tile-link", "server link lost", "bad");
  else if (!live.runtime) tile("tile-link", "no runtime", "stale");
  else if (nav && age > STALE_S) tile("tile-link", `no data ${age.toFixed(0)} s`, "bad");
  else tile("tile-link", linkEvent && linkEvent.t !== null ? linkEvent.detail : "connected", "ok");

  const modeEvent = live.lastEvent("mode");
  const gm = live.guidanceMode();
  const modeText = [modeEvent ? modeEvent.detail : null, gm].filter(Boolean).join(" · ") || "—";
  tile("tile-mode", modeText, gm === "follow" ? "ok" : gm ? "warn" : "");
  const state = stale ? "stale" : "";
  if (g) {
    const y1 = g.y1;
    tile("tile-y1", `${fixed(y1, 2)} m`, stale ? "stale" : Math.abs(y1) > 10 ? "bad" : Math.abs(y1) > 3 ? "warn" : "ok");
  }
  if (nav) {
    tile("tile-u", `${fixed(nav.u, 2)} / ${g ? fixed(g.u_ref, 2) : "—"} m/s`, state);
    tile("tile-psi", `${fixed(((nav.psi * DEG) + 360) % 360, 0)}°`, state);
    tile("tile-fix", `${fixed(nav.fix_age_s, 1)} s`, nav.fix_age_s > 2 ? "bad" : state || "ok");
  }
  const fs = live.lastEvent("failsafe");
  tile("tile-failsafe", fs ? `${fs.detail}${fs.t !== null ? ` (t ${fixed(fs.t, 0)} s)` : ""}` : "none", fs ? "bad" : "ok");
  if (cmd) {
    tile("tile-command", cmd.sent ? `${fixed(cmd.vx, 2)} m/s, ${fixed(cmd.yaw_rate * DEG, 1)}°/s`
      : `not sent: ${cmd.reason}`, cmd.sent ? "ok" : "warn");
  }
  if (timing) {
    tile("tile-timing", `latency p50 ${fixed(timing.p50_s * 1e3, 1)} ms · p99 ${fixed(timing.p99_s * 1e3, 1)} ms` +
      ` · period ${fixed(timing.period_s * 1e3, 0)} ms · missed ${timing.missed}`,
    timing.missed > 0 ? "warn" : "ok");
  }
  const rows = [];
  if (g) {
    rows.push(["t", `${fixed(g.t, 1)} s`], ["s", `${fixed(g.s, 1)} m`], ["s1", `${fixed(g.s1, 2)} m`],
      ["β", `${fixed(g.beta * DEG, 1)}°`], ["φ", `${fixed(g.phi * DEG, 1)}°`],
      ["r_ref", `${fixed(g.r_ref * DEG, 2)}°/s`], ["c_c", `${fixed(g.c_c, 4)} 1/m`],
      ["leg · direction", `${g.leg} · ${g.direction > 0 ? "forward" : "backward"}`]);
  }
  if (nav) {
    rows.push(["position N, E", `${fixed(nav.x, 1)}, ${fixed(nav.y, 1)} m`],
      ["r", `${fixed(nav.r * DEG, 2)}°/s`], ["source", nav.source]);
    if (nav.lat_deg !== null && nav.lat_deg !== undefined) {
      rows.push(["lat, lon", formatLatLon(nav.lat_deg, nav.lon_deg)]);
    }
  }
  const meta = live.latest["/meta"];
  if (meta) rows.push(["law · plant", `${meta.law} · ${meta.plant}`], ["rate", `${meta.rate_hz} Hz`]);
  const tbody = $("live-values");
  tbody.replaceChildren(...rows.map(([k, v]) => {
    const tr = document.createElement("tr");
    const th = document.createElement("th");
    th.textContent = k;
    const td = document.createElement("td");
    td.textContent = v;
    tr.append(th, td);
    return tr;
  }));
  const ol = $("events");
  ol.replaceChildren(...live.events.slice(-50).reverse().map((e) => {
    const li = document.createElement("li");
    li.className = `ev ev-${e.kind}`;
    const b = document.createElement("b");
    b.textContent = e.kind;
    li.append(b, ` ${e.t !== null && e.t !== undefined ? `t ${fixed(e.t, 1)} s ` : ""}${e.detail}`);
    return li;
  }));
  updateLiveButtons();
  if (nav && $("follow-vehicle").checked) view.keepInView(nav.x, nav.y);
  setLivePlots();
  view.requestDraw();
}

let liveFrame = 0;
live.onUpdate = () => {
  if (liveFrame) return;
  liveFrame = requestAnimationFrame(() => {
    liveFrame = 0;
    renderLive();
  });
};
setInterval(() => live.onUpdate(), 1000); // staleness shows even when nothing arrives

function updateLiveButtons() {
  const connected = live.wsOpen && live.runtime;
  $("stop").disabled = !connected;
  $("upload-path").disabled = !connected || !model.table() || !app.preview;
  if (!connected) $("stop-confirm-box").hidden = true;
}

let stopTimer = 0;
$("stop").addEventListener("click", () => {
  $("stop-confirm-box").hidden = false;
  $("command-msg").textContent = "Confirm within 6 s to stop commanding and ask the autopilot to HOLD.";
  clearTimeout(stopTimer);
  stopTimer = setTimeout(cancelStop, 6000);
  $("stop-confirm").focus();
});

function cancelStop() {
  clearTimeout(stopTimer);
  if (!$("stop-confirm-box").hidden) $("command-msg").textContent = "stop cancelled";
  $("stop-confirm-box").hidden = true;
}
$("stop-cancel").addEventListener("click", cancelStop);
$("stop-confirm").addEventListener("click", () => {
  clearTimeout(stopTimer);
  $("stop-confirm-box").hidden = true;
  guarded(async () => {
    clearError();
    await request("POST", "/api/live/stop");
    $("command-msg").textContent = `stop sent at ${new Date().toLocaleTimeString()}; ` +
      "the vehicle's answer appears in the events";
  });
});

$("upload-path").addEventListener("click", () => {
  const table = model.table();
  if (!table || !app.preview) return;
  const origin = currentPlanOrigin() || (() => {
    const m = live.latest["/meta"];
    return m && m.origin_lat_deg !== null && m.origin_lat_deg !== undefined ? [m.origin_lat_deg, m.origin_lon_deg] : null;
  })();
  let text = `${table.kind}, ${model.usesWaypoints() ? `${model.points.length} waypoints, ` : ""}` +
    `${app.preview.length_m.toFixed(1)} m`;
  text += origin ? `, origin ${formatLatLon(origin[0], origin[1])}` : ", in the vehicle's local frame";
  $("upload-summary").textContent = text;
  const dlg = $("upload-dialog");
  dlg.returnValue = "";
  dlg.dataset.origin = JSON.stringify(origin);
  dlg.showModal();
  $("upload-cancel").focus();
});
$("upload-dialog").addEventListener("close", () => {
  const dlg = $("upload-dialog");
  if (dlg.returnValue !== "send") return;
  const table = model.table();
  const origin = JSON.parse(dlg.dataset.origin || "null");
  guarded(async () => {
    clearError();
    await request("POST", "/api/live/path", { json: { path: table, origin } });
    $("command-msg").textContent = `path sent at ${new Date().toLocaleTimeString()}`;
  });
});

// ------------------------------------------------------------------------- tabs, keys
function setTab(tab) {
  app.tab = tab;
  $("tab-plan").classList.toggle("active", tab === "plan");
  $("tab-live").classList.toggle("active", tab === "live");
  $("tab-plan").setAttribute("aria-selected", String(tab === "plan"));
  $("tab-live").setAttribute("aria-selected", String(tab === "live"));
  $("plan-left").hidden = tab !== "plan";
  $("live-left").hidden = tab !== "live";
  $("plan-bottom").hidden = tab !== "plan";
  $("plan-right").hidden = tab !== "plan";
  $("plots-title").textContent = tab === "live" ? "Live (last 120 s)" : "Time series";
  if (tab === "live") {
    live.refresh();
    renderLive();
  } else {
    pause();
    if (app.runs.length) setPlanPlots();
    else for (const p of Object.values(plots)) {
      p.setSeries([], [0, 1]);
      p.live = false;
      p.draw();
    }
  }
  view.requestDraw();
}
$("tab-plan").addEventListener("click", () => setTab("plan"));
$("tab-live").addEventListener("click", () => setTab("live"));
$("error-close").addEventListener("click", clearError);

document.addEventListener("keydown", (ev) => {
  const tag = ev.target && ev.target.tagName;
  if (["INPUT", "SELECT", "TEXTAREA"].includes(tag) || $("upload-dialog").open) return;
  if (ev.key === "Escape") {
    cancelStop();
    return;
  }
  if ((ev.ctrlKey || ev.metaKey) && ev.key.toLowerCase() === "z") {
    ev.preventDefault();
    model.undo();
    return;
  }
  if (ev.ctrlKey || ev.metaKey || ev.altKey) return;
  const tools = { a: "draw", i: "insert", d: "delete", p: "pan" };
  const k = ev.key.toLowerCase();
  if (tools[k]) setTool(tools[k]);
  else if (k === "f") fitView();
  else if ((ev.key === "Delete" || ev.key === "Backspace") && editor.selected >= 0) {
    model.remove(editor.selected);
    editor.select(-1);
  } else if (ev.key === " " && (ev.target === document.body || ev.target === view.canvas) &&
             app.tab === "plan" && app.runs.length) {
    ev.preventDefault();
    if (player.playing) pause();
    else play();
  }
});

// ------------------------------------------------------------------------- start
async function start() {
  view.fit({ nMin: -100, nMax: 100, eMin: -100, eMax: 100 });
  renderPathParams();
  renderPathInfo();
  drawCurvature();
  setTab("plan");
  if (!token) {
    showError("This page needs the session token: open the URL that `usvgnc serve` printed " +
      "(it ends in ?token=…).");
  }
  try {
    const health = await request("GET", "/api/health");
    $("server-state").textContent = `server ok · v${health.version}`;
    $("server-state").className = "pill pill-ok";
  } catch (err) {
    $("server-state").textContent = "server: no answer";
    $("server-state").className = "pill pill-bad";
    showError(messageOf(err));
  }
  try {
    const [schema, demo, laws] = await Promise.all([
      request("GET", "/api/scenario/schema"),
      request("GET", "/api/scenario/default").catch(() => null),
      request("GET", "/api/laws").catch(() => null),
    ]);
    app.schema = schema;
    app.demo = demo && demo.scenario ? demo.scenario : null;
    // the form starts at the schema's defaults: the initial pose follows the drawn path
    app.form = new ScenarioForm($("scenario-form"), schema, {}, {
      hoist: {
        "guidance.law": [$("main-settings"), "guidance law"],
        "vehicle.model": [$("main-settings"), "plant"],
        "speed.adaptation": [$("main-settings"), "speed adaptation"],
        "simulation.duration": [$("main-settings"), "duration"],
        "geo.origin": [$("origin-slot"), "lat, lon (deg)"],
      },
      onChange: (key) => {
        if (key === "geo.origin") view.requestDraw();
      },
    });
    const lawField = app.form.fields.get("guidance.law");
    app.laws = (laws && laws.laws) || (lawField ? lawField.schema.enum : []);
    const bLaw = $("b-law");
    bLaw.replaceChildren();
    const same = document.createElement("option");
    same.value = "";
    same.textContent = "same as A";
    bLaw.append(same);
    for (const name of app.laws) {
      const o = document.createElement("option");
      o.value = name;
      o.textContent = name;
      bLaw.append(o);
    }
    $("reset-form").addEventListener("click", () => app.form.reset());
    $("demo").disabled = !app.demo;
    $("demo").addEventListener("click", () => guarded(async () => {
      app.form.reset(app.demo);
      if (app.demo.path) model.setTable(app.demo.path);
      await updatePreview();
      fitView();
    }));
    $("download-scenario").addEventListener("click", () => guarded(async () => {
      const sc = app.form.values();
      const table = model.table();
      if (table) sc.path = table;
      saveBlob(new Blob([`${JSON.stringify(sc, null, 2)}\n`], { type: "application/json" }), "scenario.json");
    }));
  } catch (err) {
    $("scenario-form").textContent = "";
    showError(`the scenario form could not be built: ${messageOf(err)}`);
    return;
  }
  live.start();
  updatePlayerButtons();
  app.ready = true;
  document.body.dataset.ready = "true";
}

// ------------------------------------------------------------------------- debug hooks
// For the browser tests and for a curious operator's console; read-only views of state.
window.usvgnc = {
  state() {
    const a = app.runs[0];
    const vehicle = a ? a.at(player.t) : null;
    const nav = live.latest["/navigation"];
    return {
      ready: app.ready,
      tab: app.tab,
      tool: editor.tool,
      path: { kind: model.kind, n_points: model.points.length, points: model.points.map((p) => [...p]),
        table: model.table(), version: model.version },
      preview: app.preview ? { n: app.preview.x.length, length_m: app.preview.length_m } : null,
      view: { center_n: view.centerN, center_e: view.centerE, scale_px_m: view.scale,
        width: view.width, height: view.height, draws: view.drawCount },
      run: a ? {
        t: player.t, t_end: tEnd(), playing: player.playing, speedup: speedup(),
        frames: player.frames, plot_t: player.plotT,
        plot_draws: Object.values(plots).reduce((n, p) => n + p.drawCount, 0),
        vehicles: app.runs.map((r) => {
          const s = r.at(player.t);
          return { label: r.label, i: s.i, x: s.x, y: s.y, psi: s.psi, chi: s.chi, xp: s.xp, yp: s.yp };
        }),
        vehicle: { x: vehicle.x, y: vehicle.y, psi: vehicle.psi },
        run_ids: app.runs.map((r) => r.runId),
      } : null,
      metrics: app.runs.map((r) => r.metrics),
      error: $("error-bar").hidden ? "" : $("error").textContent,
      live: {
        ws_open: live.wsOpen, runtime_connected: live.runtime, messages: live.messages,
        vehicle: nav ? { x: nav.x, y: nav.y, psi: nav.psi } : null, trail: live.trail.length,
        path_points: live.latest["/path"] ? live.latest["/path"].x.length : 0,
        events: live.events.length,
      },
    };
  },
  toScreen: (n, e) => view.toScreen(n, e),
  toWorld: (sx, sy) => view.toWorld(sx, sy),
};

start();
