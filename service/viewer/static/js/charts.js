// A time chart of one velocity against its limits (like Figure 11 of the seed paper): the
// measured value (odometry) solid, the commanded value dashed, the limits as red lines.

const WINDOW = 30; // [s] shown

export class VelocityChart {
  constructor(canvas, label, unit) {
    this.canvas = canvas;
    this.label = label;
    this.unit = unit;
    this.samples = []; // [t, measured, commanded]
    this.limits = [];
  }

  clear() { this.samples = []; this.limits = []; this.draw(); }

  add(t, measured, commanded, limits) {
    this.samples.push([t, measured, commanded]);
    while (this.samples.length && this.samples[0][0] < t - WINDOW) this.samples.shift();
    this.limits = limits;
  }

  draw() {
    const { canvas } = this;
    const ctx = canvas.getContext("2d");
    const w = canvas.width, h = canvas.height, left = 36, top = 14, bottom = 16;
    ctx.clearRect(0, 0, w, h);
    ctx.font = "11px system-ui, sans-serif";
    ctx.fillStyle = "#333";
    ctx.fillText(`${this.label} [${this.unit}]`, left, 11);
    const values = [...this.limits, 0];
    for (const [, m, c] of this.samples) values.push(m, c ?? m);
    let lo = Math.min(...values), hi = Math.max(...values);
    const pad = 0.1 * (hi - lo || 1);
    lo -= pad; hi += pad;
    const t1 = this.samples.length ? this.samples[this.samples.length - 1][0] : 0;
    const t0 = t1 - WINDOW;
    const X = (t) => left + ((t - t0) / WINDOW) * (w - left - 4);
    const Y = (v) => top + ((hi - v) / (hi - lo)) * (h - top - bottom);
    ctx.strokeStyle = "#ccc";
    ctx.lineWidth = 1;
    ctx.beginPath(); ctx.moveTo(left, Y(0)); ctx.lineTo(w - 4, Y(0)); ctx.stroke();
    ctx.fillStyle = "#666";
    ctx.fillText(hi.toFixed(2), 2, top + 8);
    ctx.fillText(lo.toFixed(2), 2, h - bottom);
    ctx.fillText(`${WINDOW} s`, w - 30, h - 3);
    ctx.strokeStyle = "#d33";
    ctx.setLineDash([4, 3]);
    for (const limit of this.limits) {
      ctx.beginPath(); ctx.moveTo(left, Y(limit)); ctx.lineTo(w - 4, Y(limit)); ctx.stroke();
    }
    const series = (index, color, dash) => {
      ctx.strokeStyle = color;
      ctx.setLineDash(dash);
      ctx.lineWidth = 1.5;
      ctx.beginPath();
      let started = false;
      for (const s of this.samples) {
        if (s[index] === null || s[index] === undefined) continue;
        if (started) ctx.lineTo(X(s[0]), Y(s[index]));
        else { ctx.moveTo(X(s[0]), Y(s[index])); started = true; }
      }
      ctx.stroke();
    };
    series(2, "#888", [3, 2]);
    series(1, "#1a56db", []);
    ctx.setLineDash([]);
  }
}
