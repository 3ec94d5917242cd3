// The station page's 2-D instruments, drawn on canvases (page canvases or their
// OffscreenCanvas in the drawing worker): artificial horizon, compass, depth bar, and 20 s of
// roll, pitch and yaw. Angles in degrees, shown in -180..180. The parts that never change
// (aircraft symbol, card, scale, grid, legend) are drawn once into a cached layer.
export const wrap180 = (a) => ((((a + 180) % 360) + 360) % 360) - 180;
const layers = new WeakMap();
function layer(c, paint) {  // a cached canvas the size of c, painted once
  if (!layers.has(c)) {
    const l = typeof OffscreenCanvas === "function" ? new OffscreenCanvas(c.width, c.height)
      : Object.assign(document.createElement("canvas"), { width: c.width, height: c.height });
    paint(l.getContext("2d")); layers.set(c, l);
  }
  return layers.get(c);
}

export function horizon(c, roll, pitch) {  // sky/water split rolled and shifted by pitch
  const g = c.getContext("2d"), r = c.width / 2;
  g.save(); g.clearRect(0, 0, c.width, c.height);
  g.beginPath(); g.arc(r, r, r - 2, 0, 2 * Math.PI); g.clip();
  g.translate(r, r); g.rotate((-roll * Math.PI) / 180);
  const shift = (pitch / 90) * r;  // bow up: the horizon moves down
  g.fillStyle = "#3b78b0"; g.fillRect(-2 * r, -2 * r, 4 * r, 2 * r + shift);
  g.fillStyle = "#6b4a2b"; g.fillRect(-2 * r, shift, 4 * r, 2 * r);
  g.strokeStyle = "#fff"; g.lineWidth = 1; g.beginPath();
  for (const p of [-20, -10, 10, 20]) { const y = shift - (p / 90) * r; g.moveTo(-12, y); g.lineTo(12, y); }
  g.stroke(); g.restore();
  g.drawImage(layer(c, (l) => {  // the fixed aircraft symbol
    l.strokeStyle = "#f2c14e"; l.lineWidth = 3; l.beginPath();
    l.moveTo(r - 40, r); l.lineTo(r - 12, r); l.moveTo(r + 12, r); l.lineTo(r + 40, r); l.stroke();
    l.beginPath(); l.arc(r, r, 3, 0, 2 * Math.PI); l.stroke();
  }), 0, 0);
}

export function compass(c, yaw) {  // heading card, north up; the needle is the bow's heading
  const g = c.getContext("2d"), r = c.width / 2;
  g.clearRect(0, 0, c.width, c.height);
  g.drawImage(layer(c, (l) => {
    l.strokeStyle = "#4a6070"; l.lineWidth = 3; l.beginPath(); l.arc(r, r, r - 4, 0, 2 * Math.PI); l.stroke();
    l.fillStyle = "#e6edf3"; l.font = "13px system-ui"; l.textAlign = "center"; l.textBaseline = "middle";
    [["N", 0], ["E", 90], ["S", 180], ["W", 270]].forEach(([t, a]) => {
      const q = (a - 90) * Math.PI / 180; l.fillText(t, r + (r - 16) * Math.cos(q), r + (r - 16) * Math.sin(q));
    });
  }), 0, 0);
  const q = ((yaw - 90) * Math.PI) / 180;
  g.strokeStyle = "#e53935"; g.lineWidth = 4; g.beginPath(); g.moveTo(r, r);
  g.lineTo(r + (r - 28) * Math.cos(q), r + (r - 28) * Math.sin(q)); g.stroke();
}

export function depthBar(c, depth) {  // 0..5 m, surface at the top; null: no depth sensor
  const g = c.getContext("2d");
  g.clearRect(0, 0, c.width, c.height);
  g.drawImage(layer(c, (l) => {
    l.fillStyle = "#2b3a4a"; l.fillRect(12, 0, 16, c.height);
    l.fillStyle = "#9fb3c8"; l.font = "10px system-ui"; l.fillText("0", 0, 9); l.fillText("5 m", 0, c.height - 2);
  }), 0, 0);
  if (depth != null) { g.fillStyle = "#4fc3f7"; g.fillRect(12, 0, 16, Math.min(1, Math.max(0, depth / 5)) * c.height); }
}

const COLORS = ["#ef5350", "#66bb6a", "#42a5f5"];
// Rows [t s, roll, pitch, yaw] of the last 20 s, in -180..180; a wrap (a jump over 180)
// breaks the line instead of drawing a full-height jump.
export function plot(c, history) {
  const g = c.getContext("2d"), left = 34, w = c.width - left, h = c.height - 18;
  g.clearRect(0, 0, c.width, c.height);
  g.drawImage(layer(c, (l) => {  // axis in degrees, time labels, legend
    l.font = "11px system-ui"; l.fillStyle = "#b8c7d6"; l.strokeStyle = "#2b3a4a";
    for (const v of [180, 90, 0, -90, -180]) {
      const y = h / 2 - (v / 180) * (h / 2 - 4);
      l.beginPath(); l.moveTo(left, y); l.lineTo(c.width, y); l.stroke(); l.fillText(`${v}°`, 0, y + 4);
    }
    l.fillText("−20 s", left, c.height - 4); l.fillText("now", c.width - 24, c.height - 4);
    ["roll", "pitch", "yaw"].forEach((n, k) => { l.fillStyle = COLORS[k]; l.fillText(n, left + 60 + 50 * k, c.height - 4); });
  }), 0, 0);
  if (history.length < 2) return;
  const t1 = history[history.length - 1][0];
  g.lineWidth = 1.5;
  [1, 2, 3].forEach((k) => {
    g.strokeStyle = COLORS[k - 1]; g.beginPath();
    let prev = null;
    for (const row of history) {
      const v = wrap180(row[k]);
      const x = left + w * (1 - (t1 - row[0]) / 20), y = h / 2 - (v / 180) * (h / 2 - 4);
      if (prev === null || Math.abs(v - prev) > 180) g.moveTo(x, y); else g.lineTo(x, y);
      prev = v;
    }
    g.stroke();
  });
}
