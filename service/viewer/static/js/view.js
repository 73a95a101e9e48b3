// The map view: a canvas showing one stored map at its resolution (one image pixel per cell,
// no smoothing) in the map frame (REP-103: x right, y up), with pan (drag), zoom (wheel, about
// the cursor) and a scale bar. Layers (plan, robots) are drawn by callbacks in world metres.

const NICE = [1, 2, 5];

export class MapView {
  constructor(canvas) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.map = null; // {info, image}
    this.scale = 20; // [px/m]
    this.cx = 0; // world point at the canvas centre [m]
    this.cy = 0;
    this.layers = [];
    this.onClick = null; // (x, y) [m]
    this.onMove = null;
    this._drag = null;
    this._dirty = true;
    new ResizeObserver(() => this.resize()).observe(canvas);
    canvas.addEventListener("pointerdown", (e) => this._down(e));
    canvas.addEventListener("pointermove", (e) => this._moveEvent(e));
    canvas.addEventListener("pointerup", (e) => this._up(e));
    canvas.addEventListener("wheel", (e) => this._wheel(e), { passive: false });
    const frame = () => {
      if (this._dirty) this.draw();
      requestAnimationFrame(frame);
    };
    requestAnimationFrame(frame);
  }

  resize() {
    const r = this.canvas.getBoundingClientRect();
    this.canvas.width = Math.max(1, Math.round(r.width));
    this.canvas.height = Math.max(1, Math.round(r.height));
    this.invalidate();
  }

  invalidate() { this._dirty = true; }

  setMap(info, image) {
    this.map = info ? { info, image } : null;
    this.fit();
  }

  fit() {
    if (!this.map) return this.invalidate();
    const { info } = this.map;
    const w = info.width * info.resolution, h = info.height * info.resolution;
    this.cx = info.origin.x + w / 2;
    this.cy = info.origin.y + h / 2;
    this.scale = 0.95 * Math.min(this.canvas.width / w, this.canvas.height / h);
    this.invalidate();
  }

  worldToScreen(x, y) {
    return [this.canvas.width / 2 + (x - this.cx) * this.scale,
      this.canvas.height / 2 - (y - this.cy) * this.scale];
  }

  screenToWorld(px, py) {
    return [this.cx + (px - this.canvas.width / 2) / this.scale,
      this.cy - (py - this.canvas.height / 2) / this.scale];
  }

  draw() {
    this._dirty = false;
    const { ctx, canvas } = this;
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.fillStyle = "#3a3f44";
    ctx.fillRect(0, 0, canvas.width, canvas.height);
    if (this.map) {
      const { info, image } = this.map;
      const [x0, y0] = this.worldToScreen(info.origin.x,
        info.origin.y + info.height * info.resolution);
      ctx.imageSmoothingEnabled = false;
      ctx.drawImage(image, x0, y0, info.width * info.resolution * this.scale,
        info.height * info.resolution * this.scale);
    }
    // Layers draw in world metres: x right, y up.
    ctx.setTransform(this.scale, 0, 0, -this.scale, canvas.width / 2 - this.cx * this.scale,
      canvas.height / 2 + this.cy * this.scale);
    for (const layer of this.layers) {
      ctx.save();
      layer(ctx, this);
      ctx.restore();
    }
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    this._scaleBar();
  }

  // Helpers for layers: widths in screen pixels.
  px(n) { return n / this.scale; }

  polyline(ctx, points, color, widthPx, dash = []) {
    if (points.length < 2) return;
    ctx.beginPath();
    ctx.moveTo(points[0][0], points[0][1]);
    for (const [x, y] of points.slice(1)) ctx.lineTo(x, y);
    ctx.strokeStyle = color;
    ctx.lineWidth = this.px(widthPx);
    ctx.setLineDash(dash.map((d) => this.px(d)));
    ctx.stroke();
    ctx.setLineDash([]);
  }

  dot(ctx, x, y, radiusPx, fill, stroke = null) {
    ctx.beginPath();
    ctx.arc(x, y, this.px(radiusPx), 0, 2 * Math.PI);
    ctx.fillStyle = fill;
    ctx.fill();
    if (stroke) { ctx.strokeStyle = stroke; ctx.lineWidth = this.px(1.5); ctx.stroke(); }
  }

  _scaleBar() {
    const { ctx, canvas } = this;
    const target = 120 / this.scale; // [m] about 120 px
    const exp = Math.floor(Math.log10(target));
    let length = NICE[0] * 10 ** exp;
    for (const n of NICE) if (n * 10 ** exp <= target) length = n * 10 ** exp;
    const w = length * this.scale, x = 16, y = canvas.height - 18;
    ctx.fillStyle = "rgba(255,255,255,0.85)";
    ctx.fillRect(x - 6, y - 18, w + 12, 26);
    ctx.strokeStyle = "#111";
    ctx.lineWidth = 2;
    ctx.beginPath();
    ctx.moveTo(x, y - 4); ctx.lineTo(x, y); ctx.lineTo(x + w, y); ctx.lineTo(x + w, y - 4);
    ctx.stroke();
    ctx.fillStyle = "#111";
    ctx.font = "12px system-ui, sans-serif";
    ctx.fillText(length >= 1 ? `${length} m` : `${Math.round(length * 100)} cm`, x + 2, y - 6);
  }

  _down(e) {
    this.canvas.setPointerCapture(e.pointerId);
    this._drag = { x: e.offsetX, y: e.offsetY, cx: this.cx, cy: this.cy, moved: false };
  }

  _moveEvent(e) {
    if (this.onMove) this.onMove(...this.screenToWorld(e.offsetX, e.offsetY));
    const d = this._drag;
    if (!d) return;
    const dx = e.offsetX - d.x, dy = e.offsetY - d.y;
    if (Math.hypot(dx, dy) > 4) d.moved = true;
    if (d.moved) {
      this.cx = d.cx - dx / this.scale;
      this.cy = d.cy + dy / this.scale;
      this.invalidate();
    }
  }

  _up(e) {
    const d = this._drag;
    this._drag = null;
    if (d && !d.moved && this.onClick) this.onClick(...this.screenToWorld(e.offsetX, e.offsetY));
  }

  _wheel(e) {
    e.preventDefault();
    const [wx, wy] = this.screenToWorld(e.offsetX, e.offsetY);
    this.scale = Math.min(5000, Math.max(0.01, this.scale * Math.exp(-e.deltaY * 0.0015)));
    // keep the world point under the cursor
    this.cx = wx - (e.offsetX - this.canvas.width / 2) / this.scale;
    this.cy = wy + (e.offsetY - this.canvas.height / 2) / this.scale;
    this.invalidate();
  }
}
