// Small line plots on a canvas: time series (Figs. 11-12 of the paper) and the curvature
// of the path along its abscissa. Each series has its own abscissa array, so the live
// plots can mix topics that arrive at different instants.

import { niceStep } from "./map.js";

function ticks(lo, hi, approx) {
  const step = niceStep((hi - lo) / approx || 1);
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) out.push(v);
  return { step, values: out };
}

function fmt(v, step) {
  if (!isFinite(v)) return "—";
  const d = step >= 1 ? 0 : Math.min(6, Math.ceil(-Math.log10(step)));
  return v.toFixed(d);
}

/** Index of the last element of sorted `arr` that is <= x (-1 when none). */
export function bisect(arr, x) {
  let lo = 0;
  let hi = arr.length - 1;
  if (hi < 0 || arr[0] > x) return -1;
  while (lo < hi) {
    const mid = (lo + hi + 1) >> 1;
    if (arr[mid] <= x) lo = mid;
    else hi = mid - 1;
  }
  return lo;
}

export class Plot {
  /**
   * @param {HTMLCanvasElement} canvas
   * @param {object} opts title, unit, xLabel, wrap (angle period in the plotted unit:
   *   jumps over half of it are not joined)
   */
  constructor(canvas, opts) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.title = opts.title;
    this.unit = opts.unit || "";
    this.xLabel = opts.xLabel || "t (s)";
    this.wrap = opts.wrap || 0;
    this.live = Boolean(opts.live); // y range follows every redraw
    this.minSpan = opts.minSpan || 0; // smallest y span shown (plotted unit)
    this.series = []; // {x: [], y: [], color, dash, label}
    this.xRange = [0, 1];
    this.xMax = Infinity; // draw samples up to here (the animation's time)
    this.cursor = null;
    this.yFixed = null;
    this.drawCount = 0;
    this.width = 1;
    this.height = 1;
    this._resize();
    new ResizeObserver(() => this._resize()).observe(canvas);
  }

  _resize() {
    const rect = this.canvas.getBoundingClientRect();
    const dpr = window.devicePixelRatio || 1;
    this.width = Math.max(1, Math.floor(rect.width));
    this.height = Math.max(1, Math.floor(rect.height));
    this.canvas.width = Math.round(this.width * dpr);
    this.canvas.height = Math.round(this.height * dpr);
    this.ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    this.draw();
  }

  setSeries(series, xRange) {
    this.series = series;
    if (xRange) this.xRange = xRange;
    this._yRange = null;
  }

  _computeYRange() {
    let lo = Infinity;
    let hi = -Infinity;
    const [x0, x1] = this.xRange;
    for (const s of this.series) {
      for (let i = 0; i < s.x.length; i++) {
        if (s.x[i] < x0 || s.x[i] > x1) continue;
        const v = s.y[i];
        if (v < lo) lo = v;
        if (v > hi) hi = v;
      }
    }
    if (!isFinite(lo)) return [-1, 1];
    const span = Math.max(hi - lo, this.minSpan, 1e-9 + Math.abs(hi) * 1e-6);
    const mid = (lo + hi) / 2;
    const half = (span / 2) * 1.08;
    return [mid - half, mid + half];
  }

  /** Redraw; the y range follows the data in the x range unless `yFixed` is set. */
  draw() {
    const ctx = this.ctx;
    const W = this.width;
    const H = this.height;
    const left = 46;
    const right = 8;
    const top = 16;
    const bottom = 18;
    const pw = Math.max(1, W - left - right);
    const ph = Math.max(1, H - top - bottom);
    ctx.clearRect(0, 0, W, H);
    ctx.fillStyle = "#ffffff";
    ctx.fillRect(0, 0, W, H);
    const [x0, x1] = this.xRange;
    if (!this._yRange || this.live) this._yRange = this.yFixed || this._computeYRange();
    const [y0, y1] = this._yRange;
    const X = (x) => left + ((x - x0) / (x1 - x0 || 1)) * pw;
    const Y = (y) => top + (1 - (y - y0) / (y1 - y0 || 1)) * ph;

    ctx.font = "10px system-ui, sans-serif";
    ctx.lineWidth = 1;
    const yt = ticks(y0, y1, Math.max(3, ph / 24));
    ctx.textAlign = "right";
    ctx.textBaseline = "middle";
    for (const v of yt.values) {
      const y = Math.round(Y(v)) + 0.5;
      ctx.strokeStyle = Math.abs(v) < yt.step / 2 ? "#9aa5b1" : "#eaeef2";
      ctx.beginPath();
      ctx.moveTo(left, y);
      ctx.lineTo(left + pw, y);
      ctx.stroke();
      ctx.fillStyle = "#57606a";
      ctx.fillText(fmt(v, yt.step), left - 4, y);
    }
    const xt = ticks(x0, x1, Math.max(2, pw / 70));
    ctx.textAlign = "center";
    ctx.textBaseline = "top";
    for (const v of xt.values) {
      const x = Math.round(X(v)) + 0.5;
      ctx.strokeStyle = "#eaeef2";
      ctx.beginPath();
      ctx.moveTo(x, top);
      ctx.lineTo(x, top + ph);
      ctx.stroke();
      ctx.fillStyle = "#57606a";
      ctx.fillText(fmt(v, xt.step), x, top + ph + 3);
    }
    ctx.strokeStyle = "#8c959f";
    ctx.strokeRect(left + 0.5, top + 0.5, pw, ph);

    ctx.save();
    ctx.beginPath();
    ctx.rect(left, top, pw, ph);
    ctx.clip();
    for (const s of this.series) {
      ctx.strokeStyle = s.color;
      ctx.lineWidth = s.width || 1.5;
      ctx.setLineDash(s.dash || []);
      ctx.beginPath();
      let pen = false;
      let prev = null;
      const n = s.x.length;
      const first = Math.max(0, bisect(s.x, x0));
      for (let i = first; i < n; i++) {
        const xv = s.x[i];
        if (xv > this.xMax || xv > x1) break;
        const yv = s.y[i];
        if (!isFinite(yv)) {
          pen = false;
          continue;
        }
        const px = X(xv);
        const py = Y(yv);
        if (pen && !(this.wrap && Math.abs(yv - prev) > this.wrap / 2)) ctx.lineTo(px, py);
        else ctx.moveTo(px, py);
        pen = true;
        prev = yv;
      }
      ctx.stroke();
    }
    ctx.setLineDash([]);
    if (this.cursor !== null && this.cursor >= x0 && this.cursor <= x1) {
      const x = Math.round(X(this.cursor)) + 0.5;
      ctx.strokeStyle = "#cf222e";
      ctx.lineWidth = 1;
      ctx.beginPath();
      ctx.moveTo(x, top);
      ctx.lineTo(x, top + ph);
      ctx.stroke();
    }
    ctx.restore();

    // title and legend
    ctx.textAlign = "left";
    ctx.textBaseline = "top";
    ctx.font = "bold 11px system-ui, sans-serif";
    ctx.fillStyle = "#1f2328";
    const title = this.unit ? `${this.title} (${this.unit})` : this.title;
    ctx.fillText(title, left, 2);
    let lx = left + ctx.measureText(title).width + 12;
    ctx.font = "10px system-ui, sans-serif";
    for (const s of this.series) {
      if (!s.label) continue;
      ctx.strokeStyle = s.color;
      ctx.setLineDash(s.dash || []);
      ctx.lineWidth = 2;
      ctx.beginPath();
      ctx.moveTo(lx, 8);
      ctx.lineTo(lx + 16, 8);
      ctx.stroke();
      ctx.setLineDash([]);
      ctx.fillStyle = "#1f2328";
      ctx.fillText(s.label, lx + 19, 3);
      lx += 24 + ctx.measureText(s.label).width;
    }
    if (this.xLabel) {
      ctx.textAlign = "right";
      ctx.fillStyle = "#57606a";
      ctx.fillText(this.xLabel, W - right, 3);
    }
    this.drawCount += 1;
  }
}
