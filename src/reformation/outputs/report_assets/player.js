/* reformation report: the canvas player, the link timeline, tabs and sortable tables.
 * No library, no request: the data of each run is a JSON block of base64 float32 arrays
 * (reformation/outputs/report.py packs them), decoded when its tab is first shown.
 * window.reformationReport exposes the state the tests read (ready, openMs, players). */
"use strict";
(function () {
  const C = {
    follower: "#1f77b4", leader: "#2ca02c", up: "#1f77b4", down: "#d62728", obstacle: "#ff7f0e",
    trail: "#c8c8c8", grid: "#ececec", label: "#777777", cursor: "#222222", ring: "#ff7f0e",
  };
  const SPEEDS = [0.1, 0.25, 0.5, 1, 2, 5, 10, 20, 50, 100];
  const TRAIL_SECONDS = 5, TRAIL_AGENTS = 50;
  const report = window.reformationReport = { ready: false, openMs: null, players: {}, active: null, errors: [] };
  window.addEventListener("error", (e) => report.errors.push(String(e.message)));

  function decode(b64, Type) {
    const bin = atob(b64), n = bin.length, bytes = new Uint8Array(n);
    for (let i = 0; i < n; i++) bytes[i] = bin.charCodeAt(i);
    return Type === Uint8Array ? bytes : new Type(bytes.buffer);
  }
  function fmt(x, digits) {
    if (x === null || x === undefined || !isFinite(x)) return "-";
    const a = Math.abs(x);
    if (a !== 0 && (a < 1e-3 || a >= 1e5)) return x.toExponential(2);
    return x.toFixed(digits === undefined ? 3 : digits);
  }
  function niceStep(span, count) {
    const raw = span / Math.max(1, count), p = Math.pow(10, Math.floor(Math.log10(raw)));
    const m = raw / p;
    return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
  }

  class Player {
    constructor(root, data) {
      this.root = root;
      this.data = data;
      this.n = data.agents; this.m = data.obstacles; this.l = data.links; this.leader = data.leader;
      this.t = decode(data.t, Float32Array);
      this.frames = this.t.length;
      this.pos = decode(data.positions, Float32Array);
      this.obs = decode(data.obstaclePositions, Float32Array);
      this.err = decode(data.error, Float32Array);
      this.clear = decode(data.clearance, Float32Array);
      this.pairs = decode(data.pairs, Int32Array);
      this.up = decode(data.linkUp, Uint8Array);
      this.upStride = (this.l + 7) >> 3;
      this.avoid = decode(data.avoiding, Uint8Array);
      this.avoidStride = (this.n + 7) >> 3;
      this.head = data.headings ? decode(data.headings, Float32Array) : null;
      this.frame = 0;
      this.playing = false;
      this.hover = -1;
      this.agentLinks = this.linksOfAgents();
      this.q = (s) => root.querySelector(s);
      this.canvas = this.q("canvas.view");
      this.ctx = this.canvas.getContext("2d");
      this.tip = this.q(".tip");
      this.playButton = this.q("button.play");
      this.scrub = this.q("input.scrub");
      this.clockText = this.q(".clock");
      this.live = this.q(".live");
      this.timeline = this.q("canvas.timeline");
      this.tctx = this.timeline.getContext("2d");
      this.scrub.max = String(this.frames - 1);
      this.setupSpeeds();
      this.bind();
      this.layout();
      this.draw();
    }

    // --- data ---------------------------------------------------------------------------
    x(f, i) { return this.pos[(f * this.n + i) * 2]; }
    y(f, i) { return this.pos[(f * this.n + i) * 2 + 1]; }
    linkUp(f, k) { return (this.up[f * this.upStride + (k >> 3)] >> (k & 7)) & 1; }
    avoiding(f, i) { return (this.avoid[f * this.avoidStride + (i >> 3)] >> (i & 7)) & 1; }
    time() { return this.t[this.frame]; }
    agentPositions(f) {
      const g = f === undefined ? this.frame : f, out = [];
      for (let i = 0; i < this.n; i++) out.push([this.x(g, i), this.y(g, i)]);
      return out;
    }
    linksOfAgents() {
      const count = new Int32Array(this.n + 1), p = this.pairs;
      for (let k = 0; k < this.l; k++) { count[p[2 * k] + 1]++; count[p[2 * k + 1] + 1]++; }
      for (let i = 0; i < this.n; i++) count[i + 1] += count[i];
      const fill = count.slice(0, this.n), list = new Int32Array(2 * this.l);
      for (let k = 0; k < this.l; k++) { list[fill[p[2 * k]]++] = k; list[fill[p[2 * k + 1]]++] = k; }
      return { start: count, list: list };
    }
    nearestFrame(time) {
      let lo = 0, hi = this.frames - 1;
      while (lo < hi) { const mid = (lo + hi) >> 1; if (this.t[mid] < time) lo = mid + 1; else hi = mid; }
      if (lo > 0 && time - this.t[lo - 1] <= this.t[lo] - time) lo--;
      return lo;
    }
    lastFrameAtOrBefore(time) {
      let lo = 0, hi = this.frames - 1;
      while (lo < hi) { const mid = (lo + hi + 1) >> 1; if (this.t[mid] <= time + 1e-6) lo = mid; else hi = mid - 1; }
      return lo;
    }

    // --- controls -----------------------------------------------------------------------
    setupSpeeds() {
      const d = this.data.duration, dflt = d > 0 ? Number((d / Math.min(Math.max(d, 10), 20)).toPrecision(3)) : 1;
      const speeds = SPEEDS.indexOf(dflt) >= 0 ? SPEEDS : SPEEDS.concat([dflt]).sort((a, b) => a - b);
      const sel = this.speedSelect = this.q("select.speed");
      sel.textContent = "";
      for (const s of speeds) {
        const o = document.createElement("option");
        o.value = String(s); o.textContent = s + "x"; o.selected = s === dflt;
        sel.appendChild(o);
      }
      this.speed = dflt;
    }
    bind() {
      this.playButton.addEventListener("click", () => { this.toggle(); report.active = this; });
      this.scrub.addEventListener("input", () => { this.pause(); this.seekFrame(Number(this.scrub.value)); report.active = this; });
      this.speedSelect.addEventListener("change", () => { this.speed = Number(this.speedSelect.value); });
      this.canvas.addEventListener("mousemove", (e) => this.onHover(e));
      this.canvas.addEventListener("mouseleave", () => { this.hover = -1; this.tip.hidden = true; });
      const seekAt = (e) => {
        const r = this.timeline.getBoundingClientRect(), g = this.tgeom;
        const time = g.t0 + (e.clientX - r.left - g.left) / g.width * (g.t1 - g.t0);
        this.pause(); this.seekFrame(this.nearestFrame(time)); report.active = this;
      };
      this.timeline.addEventListener("mousedown", (e) => { this.dragging = true; seekAt(e); });
      this.timeline.addEventListener("mousemove", (e) => { if (this.dragging) seekAt(e); });
      window.addEventListener("mouseup", () => { this.dragging = false; });
      this.tick = this.tick.bind(this);
    }
    play() {
      if (this.playing) return;
      if (this.frame >= this.frames - 1) this.frame = 0;
      this.playing = true;
      this.clock = this.t[this.frame];
      this.last = performance.now();
      this.playButton.innerHTML = "&#10073;&#10073; pause";
      this.playButton.setAttribute("aria-label", "pause");
      requestAnimationFrame(this.tick);
    }
    pause() {
      this.playing = false;
      this.playButton.innerHTML = "&#9654; play";
      this.playButton.setAttribute("aria-label", "play");
    }
    toggle() { if (this.playing) this.pause(); else this.play(); }
    tick(now) {
      if (!this.playing) return;
      this.clock += Math.max(0, now - this.last) / 1000 * this.speed;
      this.last = now;
      const end = this.t[this.frames - 1];
      const f = this.clock >= end ? this.frames - 1 : this.lastFrameAtOrBefore(this.clock);
      if (f !== this.frame) { this.frame = f; this.draw(); }
      if (this.clock >= end) { this.pause(); return; }
      requestAnimationFrame(this.tick);
    }
    seekFrame(f) {
      this.frame = Math.min(Math.max(0, Math.round(f)), this.frames - 1);
      this.clock = this.t[this.frame];
      this.draw();
    }
    seekTime(time) { this.seekFrame(this.nearestFrame(time)); }
    step(k) { this.pause(); this.seekFrame(this.frame + k); }

    // --- geometry -----------------------------------------------------------------------
    layout() {
      const b = this.data.bounds, xr = b[1] - b[0] || 1, yr = b[3] - b[2] || 1;
      const w = Math.max(240, Math.floor(this.root.querySelector(".stage").clientWidth || 800));
      const h = Math.round(Math.min(Math.max(w * yr / xr, 240), Math.max(320, 0.72 * (window.innerHeight || 800))));
      this.dpr = window.devicePixelRatio || 1;
      this.w = w; this.h = h;
      for (const [cv, cw, ch] of [[this.canvas, w, h]]) {
        cv.width = Math.round(cw * this.dpr); cv.height = Math.round(ch * this.dpr);
        cv.style.width = cw + "px"; cv.style.height = ch + "px";
      }
      const s = this.scale = Math.min(w / xr, h / yr);
      this.ox = (w - s * xr) / 2 - s * b[0];
      this.oy = (h - s * yr) / 2 + s * b[3];
      this.radius = this.n <= TRAIL_AGENTS ? 6 : Math.min(5, Math.max(1.6, Math.sqrt(w * h / this.n) / 7));
      this.background = this.drawBackground();
      this.layoutTimeline(w);
    }
    toCss(x, y) { return [this.ox + this.scale * x, this.oy - this.scale * y]; }
    drawBackground() {
      const cv = document.createElement("canvas");
      cv.width = this.canvas.width; cv.height = this.canvas.height;
      const g = cv.getContext("2d"), b = this.data.bounds;
      g.setTransform(this.dpr, 0, 0, this.dpr, 0, 0);
      g.fillStyle = "#ffffff"; g.fillRect(0, 0, this.w, this.h);
      const step = niceStep(Math.max(b[1] - b[0], b[3] - b[2]), 8);
      g.strokeStyle = C.grid; g.lineWidth = 1; g.fillStyle = C.label; g.font = "10px sans-serif";
      g.beginPath();
      for (let v = Math.ceil(b[0] / step) * step; v <= b[1]; v += step) {
        const [px] = this.toCss(v, 0); g.moveTo(px, 0); g.lineTo(px, this.h);
      }
      for (let v = Math.ceil(b[2] / step) * step; v <= b[3]; v += step) {
        const [, py] = this.toCss(0, v); g.moveTo(0, py); g.lineTo(this.w, py);
      }
      g.stroke();
      for (let v = Math.ceil(b[0] / step) * step; v <= b[1]; v += step) {
        const [px] = this.toCss(v, 0); g.fillText(String(Number(v.toPrecision(6))), px + 2, this.h - 3);
      }
      for (let v = Math.ceil(b[2] / step) * step; v <= b[3]; v += step) {
        const [, py] = this.toCss(0, v); g.fillText(String(Number(v.toPrecision(6))), 2, py - 2);
      }
      g.fillText("x, y [m]", this.w - 46, 12);
      for (const wall of this.data.walls || []) {      // walls: filled outlines, or lines
        const q = wall.points; g.beginPath();
        for (let i = 0; i < q.length; i += 2) {
          const [px, py] = this.toCss(q[i], q[i + 1]);
          if (i === 0) g.moveTo(px, py); else g.lineTo(px, py);
        }
        if (wall.fill) { g.closePath(); g.fillStyle = "#595959"; g.fill(); }
        else { g.strokeStyle = "#333333"; g.lineWidth = 2.5; g.lineCap = "round"; g.stroke(); g.lineCap = "butt"; }
      }
      g.fillStyle = C.label;
      if (this.m) {                                    // the obstacles' whole tracks, dotted
        g.strokeStyle = C.obstacle; g.globalAlpha = 0.45; g.setLineDash([2, 3]); g.beginPath();
        const stride = Math.max(1, Math.floor(this.frames * this.m / 200000));
        for (let j = 0; j < this.m; j++) {
          for (let f = 0; f < this.frames; f += stride) {
            const [px, py] = this.toCss(this.obs[(f * this.m + j) * 2], this.obs[(f * this.m + j) * 2 + 1]);
            if (f === 0) g.moveTo(px, py); else g.lineTo(px, py);
          }
        }
        g.stroke(); g.setLineDash([]); g.globalAlpha = 1;
      }
      return cv;
    }

    // --- drawing ------------------------------------------------------------------------
    draw() {
      const g = this.ctx, f = this.frame, n = this.n, r = this.radius;
      g.setTransform(1, 0, 0, 1, 0, 0);
      g.drawImage(this.background, 0, 0);
      g.setTransform(this.dpr, 0, 0, this.dpr, 0, 0);
      if (n <= TRAIL_AGENTS && this.frames > 1) {       // 5 s trails
        const dt = (this.t[this.frames - 1] - this.t[0]) / (this.frames - 1) || 1;
        const k0 = Math.max(0, f - Math.round(TRAIL_SECONDS / dt));
        g.strokeStyle = C.trail; g.lineWidth = 1; g.beginPath();
        for (let i = 0; i < n; i++) {
          for (let k = k0; k <= f; k++) {
            const [px, py] = this.toCss(this.x(k, i), this.y(k, i));
            if (k === k0) g.moveTo(px, py); else g.lineTo(px, py);
          }
        }
        g.stroke();
      }
      const lw = n <= TRAIL_AGENTS ? 2 : 0.8;
      for (const want of [1, 0]) {                      // links of A: up solid blue, down dashed red
        g.beginPath();
        for (let k = 0; k < this.l; k++) {
          if (this.linkUp(f, k) !== want) continue;
          const a = this.pairs[2 * k], c = this.pairs[2 * k + 1];
          const [ax, ay] = this.toCss(this.x(f, a), this.y(f, a)), [cx, cy] = this.toCss(this.x(f, c), this.y(f, c));
          g.moveTo(ax, ay); g.lineTo(cx, cy);
        }
        g.strokeStyle = want ? C.up : C.down; g.lineWidth = want ? lw : lw + 0.6;
        g.setLineDash(want ? [] : [5, 3]); g.stroke();
      }
      g.setLineDash([]);
      if (this.head) {                                  // headings
        g.strokeStyle = "#262626"; g.lineWidth = 1; g.beginPath();
        for (let i = 0; i < n; i++) {
          const [px, py] = this.toCss(this.x(f, i), this.y(f, i)), th = this.head[f * n + i], len = 2.6 * r;
          g.moveTo(px, py); g.lineTo(px + len * Math.cos(th), py - len * Math.sin(th));
        }
        g.stroke();
      }
      g.fillStyle = C.follower; g.beginPath();          // agents; the leader last, green
      for (let i = 0; i < n; i++) {
        if (i === this.leader) continue;
        const [px, py] = this.toCss(this.x(f, i), this.y(f, i));
        g.moveTo(px + r, py); g.arc(px, py, r, 0, 2 * Math.PI);
      }
      g.fill();
      g.strokeStyle = C.ring; g.lineWidth = Math.max(1, r / 3); g.beginPath();   // avoiding: an orange ring
      let avoiding = 0;
      for (let i = 0; i < n; i++) {
        if (!this.avoiding(f, i)) continue;
        avoiding++;
        const [px, py] = this.toCss(this.x(f, i), this.y(f, i));
        g.moveTo(px + r + 1.5, py); g.arc(px, py, r + 1.5, 0, 2 * Math.PI);
      }
      g.stroke();
      if (this.leader >= 0 && this.leader < n) {
        const [px, py] = this.toCss(this.x(f, this.leader), this.y(f, this.leader));
        g.fillStyle = C.leader; g.beginPath(); g.arc(px, py, r * (n > TRAIL_AGENTS ? 1.8 : 1), 0, 2 * Math.PI); g.fill();
      }
      if (this.m) {                                     // obstacles: X, and the protection radius dotted
        const s = this.m <= 20 ? 6 : 3.5, pr = this.data.protectionRadius;
        g.strokeStyle = C.obstacle; g.lineWidth = this.m <= 20 ? 2.5 : 1.5; g.beginPath();
        for (let j = 0; j < this.m; j++) {
          const [px, py] = this.toCss(this.obs[(f * this.m + j) * 2], this.obs[(f * this.m + j) * 2 + 1]);
          g.moveTo(px - s, py - s); g.lineTo(px + s, py + s); g.moveTo(px - s, py + s); g.lineTo(px + s, py - s);
        }
        g.stroke();
        if (pr) {
          g.lineWidth = 1; g.setLineDash([2, 3]); g.beginPath();
          for (let j = 0; j < this.m; j++) {
            const [px, py] = this.toCss(this.obs[(f * this.m + j) * 2], this.obs[(f * this.m + j) * 2 + 1]);
            g.moveTo(px + pr * this.scale, py); g.arc(px, py, pr * this.scale, 0, 2 * Math.PI);
          }
          g.stroke(); g.setLineDash([]);
        }
      }
      let down = 0, maxErr = 0;
      for (let k = 0; k < this.l; k++) down += 1 - this.linkUp(f, k);
      for (let i = 0; i < n; i++) maxErr = Math.max(maxErr, this.err[f * n + i]);
      const c = this.clear[f];
      this.clockText.textContent = "t = " + this.t[f].toFixed(2) + " s";
      this.live.textContent = "clearance " + (c >= 0 ? fmt(c) + " m" : "- (no obstacle)") + " · max error " +
        fmt(maxErr) + " m · links down " + down + " of " + this.l + " · avoiding " + avoiding + " of " + n +
        " agents · instant " + (f + 1) + " of " + this.frames;
      this.scrub.value = String(f);
      if (this.hover >= 0) this.showTip();
      this.drawTimeline();
    }

    // --- hover --------------------------------------------------------------------------
    onHover(e) {
      const rect = this.canvas.getBoundingClientRect(), mx = e.clientX - rect.left, my = e.clientY - rect.top;
      let best = -1, bestD = Math.max(8, this.radius + 4);
      for (let i = 0; i < this.n; i++) {
        const [px, py] = this.toCss(this.x(this.frame, i), this.y(this.frame, i));
        const d = Math.hypot(px - mx, py - my);
        if (d <= bestD) { bestD = d; best = i; }
      }
      this.hover = best;
      this.mouse = [mx, my];
      if (best < 0) { this.tip.hidden = true; return; }
      this.showTip();
    }
    showTip() {
      const f = this.frame, i = this.hover, n = this.n, lines = [];
      const x = this.x(f, i), y = this.y(f, i);
      lines.push("agent " + (i + 1) + (i === this.leader ? " · leader" : " · follower"));
      lines.push("position (" + fmt(x, 2) + ", " + fmt(y, 2) + ") m");
      if (this.frames > 1) {
        const a = Math.max(0, f - 1), b = Math.min(this.frames - 1, f + 1), dt = this.t[b] - this.t[a];
        const v = dt > 0 ? Math.hypot(this.x(b, i) - this.x(a, i), this.y(b, i) - this.y(a, i)) / dt : 0;
        lines.push("speed " + fmt(v) + " m/s");
      }
      lines.push("formation error " + fmt(this.err[f * n + i]) + " m");
      lines.push("avoidance " + (this.avoiding(f, i) ? "active" : "off"));
      if (this.head) lines.push("heading " + (this.head[f * n + i] * 180 / Math.PI).toFixed(1) + "°");
      const s = this.agentLinks.start, downLabels = [];
      let upCount = 0;
      for (let q = s[i]; q < s[i + 1]; q++) {
        const k = this.agentLinks.list[q];
        if (this.linkUp(f, k)) upCount++;
        else downLabels.push((this.pairs[2 * k] + 1) + "-" + (this.pairs[2 * k + 1] + 1));
      }
      lines.push("links " + upCount + " up, " + downLabels.length + " down" +
        (downLabels.length ? ": " + downLabels.slice(0, 6).join(", ") + (downLabels.length > 6 ? ", ..." : "") : ""));
      if (this.m) {
        let best = -1, bestD = Infinity;
        for (let j = 0; j < this.m; j++) {
          const d = Math.hypot(this.obs[(f * this.m + j) * 2] - x, this.obs[(f * this.m + j) * 2 + 1] - y);
          if (d < bestD) { bestD = d; best = j; }
        }
        const pr = this.data.protectionRadius;
        lines.push("nearest obstacle " + (best + 1) + " at " + fmt(bestD) + " m" +
          (pr ? (bestD <= pr ? " (inside its protection radius, " : " (protection radius ") + fmt(pr, 2) + " m)" : ""));
      } else {
        lines.push("no obstacles");
      }
      this.tip.textContent = lines.join("\n");
      this.tip.hidden = false;
      const [px, py] = this.toCss(x, y), tw = this.tip.offsetWidth, th = this.tip.offsetHeight;
      const left = px + 14 + tw > this.w ? px - 14 - tw : px + 14, top = Math.min(Math.max(0, py - th / 2), this.h - th);
      this.tip.style.left = Math.max(0, left) + "px";
      this.tip.style.top = Math.max(0, top) + "px";
    }

    // --- link timeline ------------------------------------------------------------------
    layoutTimeline(w) {
      const tl = this.data.timeline, rows = tl.rows.length, strip = 40, row = 13, axis = 18;
      const h = strip + rows * row + axis + 6;
      this.timeline.width = Math.round(w * this.dpr); this.timeline.height = Math.round(h * this.dpr);
      this.timeline.style.width = w + "px"; this.timeline.style.height = h + "px";
      const t0 = this.t[0], t1 = this.t[this.frames - 1] > t0 ? this.t[this.frames - 1] : t0 + 1;
      this.tgeom = { left: 52, width: w - 60, t0: t0, t1: t1, strip: strip, row: row, h: h };
      const cv = document.createElement("canvas");
      cv.width = this.timeline.width; cv.height = this.timeline.height;
      const g = cv.getContext("2d"), G = this.tgeom, X = (time) => G.left + (time - t0) / (t1 - t0) * G.width;
      g.setTransform(this.dpr, 0, 0, this.dpr, 0, 0);
      g.fillStyle = "#ffffff"; g.fillRect(0, 0, w, h);
      g.font = "10px sans-serif"; g.fillStyle = C.label;
      const ct = decode(tl.countT, Float32Array), cnt = decode(tl.count, Float32Array), top = Math.max(1, tl.maxDown);
      g.fillText("links", 4, 14); g.fillText("down", 4, 25); g.fillText(String(top), G.left - 14, 10);
      g.strokeStyle = "#dddddd"; g.strokeRect(G.left, 2, G.width, strip - 6);
      g.fillStyle = C.down; g.globalAlpha = 0.75; g.beginPath(); g.moveTo(X(ct[0] || t0), strip - 4);
      for (let k = 0; k < cnt.length; k++) {
        const x0 = X(ct[k]), x1 = k + 1 < cnt.length ? X(ct[k + 1]) : X(t1), yy = strip - 4 - cnt[k] / top * (strip - 8);
        g.lineTo(x0, yy); g.lineTo(x1, yy);
      }
      g.lineTo(X(t1), strip - 4); g.closePath(); g.fill(); g.globalAlpha = 1;
      tl.rows.forEach((r, q) => {
        const y = strip + q * row;
        g.fillStyle = C.label; g.fillText(r.label, 4, y + row - 3);
        g.fillStyle = "#cfe0ef"; g.fillRect(G.left, y + row / 2 - 1, G.width, 2);
        g.fillStyle = C.down;
        for (const [a, b] of r.down) g.fillRect(X(a), y + 2, Math.max(1.5, X(b) - X(a)), row - 4);
      });
      const ay = strip + rows * row + 2;
      g.strokeStyle = "#999999"; g.beginPath(); g.moveTo(G.left, ay); g.lineTo(G.left + G.width, ay); g.stroke();
      g.fillStyle = C.label;
      const step = niceStep(t1 - t0, 10);
      for (let v = Math.ceil(t0 / step) * step; v <= t1 + 1e-9; v += step) {
        g.fillRect(X(v), ay, 1, 4); g.fillText(String(Number(v.toPrecision(6))), X(v) - 6, ay + 14);
      }
      g.fillText("t [s]", 4, ay + 14);
      this.timelineBackground = cv;
      const note = this.q(".timeline-note");
      note.textContent = tl.everDown === 0 ? "No link of A went down." :
        tl.everDown + " of " + this.l + " links went down at some instant" +
        (tl.everDown > rows ? "; the " + rows + " down the longest have a row" : "") + " (from every recorded step).";
    }
    drawTimeline() {
      const g = this.tctx, G = this.tgeom;
      g.setTransform(1, 0, 0, 1, 0, 0);
      g.drawImage(this.timelineBackground, 0, 0);
      g.setTransform(this.dpr, 0, 0, this.dpr, 0, 0);
      const x = G.left + (this.t[this.frame] - G.t0) / (G.t1 - G.t0) * G.width;
      g.strokeStyle = C.cursor; g.lineWidth = 1.5; g.beginPath(); g.moveTo(x, 0); g.lineTo(x, G.h - 20); g.stroke();
    }
  }

  // --- the page: tabs, keyboard, sortable tables ------------------------------------------
  function playerOf(section) {
    const k = section.dataset.section;
    if (section.dataset.kind !== "run") return null;
    if (!report.players[k]) {
      const block = document.getElementById("run-data-" + k);
      report.players[k] = new Player(section.querySelector(".player"), JSON.parse(block.textContent));
    }
    return report.players[k];
  }
  function show(k) {
    document.querySelectorAll("section.report-section").forEach((s) => { s.hidden = s.dataset.section !== String(k); });
    document.querySelectorAll("button.tab").forEach((b) => {
      b.setAttribute("aria-selected", b.dataset.section === String(k) ? "true" : "false");
    });
    const section = document.getElementById("section-" + k);
    for (const p of Object.values(report.players)) p.pause();
    const p = playerOf(section);
    report.active = p;
    if (p) { p.layout(); p.draw(); }
  }
  function sortBy(th) {
    const table = th.closest("table"), col = Array.prototype.indexOf.call(th.parentNode.children, th);
    const asc = th.getAttribute("aria-sort") !== "ascending", numeric = th.dataset.type === "number";
    table.querySelectorAll("th").forEach((h) => h.setAttribute("aria-sort", "none"));
    th.setAttribute("aria-sort", asc ? "ascending" : "descending");
    const body = table.tBodies[0], rows = Array.from(body.rows);
    const key = (r) => r.cells[col].dataset.sort;
    rows.sort((a, b) => {
      const ka = key(a), kb = key(b);
      if (ka === "" || kb === "") return (ka === "") - (kb === "");      // blanks last, either way
      const d = numeric ? Number(ka) - Number(kb) : ka.localeCompare(kb);
      return asc ? d : -d;
    });
    for (const r of rows) body.appendChild(r);
  }

  function init() {
    document.querySelectorAll("button.tab").forEach((b) => b.addEventListener("click", () => show(b.dataset.section)));
    document.querySelectorAll("table.sortable th").forEach((th) => {
      th.addEventListener("click", () => sortBy(th));
      th.addEventListener("keydown", (e) => { if (e.key === "Enter" || e.key === " ") { e.preventDefault(); sortBy(th); } });
    });
    document.addEventListener("keydown", (e) => {
      const p = report.active, tag = e.target && e.target.tagName;
      if (!p || e.ctrlKey || e.metaKey || e.altKey || tag === "SELECT" || tag === "TEXTAREA" || tag === "TH" ||
          (tag === "INPUT" && e.target.type !== "range")) return;
      const k = e.key;
      if (k === " ") p.toggle();
      else if (k === "ArrowRight") p.step(e.shiftKey ? 10 : 1);
      else if (k === "ArrowLeft") p.step(e.shiftKey ? -10 : -1);
      else if (k === "Home") { p.pause(); p.seekFrame(0); }
      else if (k === "End") { p.pause(); p.seekFrame(p.frames - 1); }
      else return;
      e.preventDefault();
    });
    document.addEventListener("keyup", (e) => { if (e.key === " " && e.target && e.target.tagName === "BUTTON") e.preventDefault(); });
    let resizing = null;
    window.addEventListener("resize", () => {
      clearTimeout(resizing);
      resizing = setTimeout(() => { const p = report.active; if (p) { p.layout(); p.draw(); } }, 100);
    });
    show(0);
    report.openMs = performance.now();
    report.ready = true;
    document.documentElement.dataset.ready = "true";
  }
  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", init);
  else init();
})();
